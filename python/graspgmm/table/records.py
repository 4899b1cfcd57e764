"""The table's records: one flat dict per row, as the CSV and JSON files hold them."""

from __future__ import annotations

import csv
import os
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

from graspgmm.outputs import json_clean, write_json
from graspgmm.selection import (
    DEFAULT_SUCCESS_K_RANGE,
    DEFAULT_SUCCESS_K_STEP,
    DEFAULT_SUCCESS_QUERIES,
)
from graspgmm.table.options import (
    DEFAULT_QUERIES,
    TableOptions,
)
from graspgmm.table.rows import Row
from graspgmm.table.run import RowResult

__all__ = ["estimate_full_seconds", "table_records", "write_records"]


def _ci(summary: dict, key: str) -> list:
    """A summary's 95% interval ``key`` as ``[low, high]``, or two Nones."""
    ci = summary.get(key)
    return [None, None] if ci is None else list(ci)


def _closeness(s: dict, suffix: str, prefix: str = "") -> dict:
    """Hand motion, continuity and variety of one method of an evaluation summary (all None
    for a summary written before these measures)."""
    motion, jump, variety = (s.get(k) or {} for k in ("hand_motion", "continuity", "variety"))
    return {
        f"{prefix}hand_motion_m{suffix}": motion.get("position_median_m"),
        f"{prefix}hand_motion_deg{suffix}": motion.get("angle_median_deg"),
        f"{prefix}jump_median_m{suffix}": jump.get("position_median_m"),
        f"{prefix}jump_p95_m{suffix}": jump.get("position_p95_m"),
        f"{prefix}switch_rate{suffix}": jump.get("switch_rate"),
        f"{prefix}distinct_grasps{suffix}": variety.get("distinct_grasps"),
    }


def _validated(v: dict) -> dict:
    """The nearest validated training grasp's figures (all None when not measured)."""
    return {
        "validated_count": v.get("validated"),
        "validated_success": v.get("success_rate"),
        "validated_robust_success": v.get("robust_success_rate"),
        "validated_lift_rate": v.get("lift_rate"),
        "validated_lookup_us": (v.get("plan_time_core_us") or {}).get("p50"),
        **_closeness(v, "", "validated_"),
    }


def table_records(results: Sequence[RowResult]) -> list[dict]:
    """One flat record per row (the CSV's columns, the JSON's objects)."""
    from graspgmm.evaluation.evaluate import PAPER_TABLE_I

    recs = []
    for r in results:
        s, c = r.summary or {}, r.checked or {}
        b = s.get("baseline") or {}
        p = PAPER_TABLE_I.get(r.row.paper) if r.row.paper else None
        t = s.get("plan_time_us") or {}
        lift_lo, lift_hi = _ci(c, "lift_rate_ci95")
        rec = {
            "row": r.row.name,
            "robot": r.row.hand,
            "object": r.row.label.split("/", 1)[1],
            "generator_size": r.size,
            "training_size": s.get("training_size"),
            "quality_train": s.get("quality_train_mean"),
            "components": s.get("components"),
            "k_rule": s.get("k_rule"),
            "success": s.get("success_rate"),
            "quality_result": s.get("quality_result_mean"),
            "time_mean_us": t.get("mean"),
            "time_var_us2": t.get("var"),
            "time_p99_us": t.get("p99"),
            "core_batch_us": r.core_batch_us,
            "time_mean_us_checked": (c.get("plan_time_us") or {}).get("mean"),
            "time_p99_us_checked": (c.get("plan_time_us") or {}).get("p99"),
            "core_batch_us_checked": c.get("core_batch_plan_us"),
            "force_closure": s.get("force_closure_rate"),
            "force_closure_checked": c.get("force_closure_rate"),
            "collision_free": s.get("collision_free_rate"),
            "feasible": s.get("feasible_rate"),
            "robust_success": s.get("robust_success_rate"),
            "lift_rate": s.get("lift_rate"),
            "lift_rate_checked": c.get("lift_rate"),
            "lift_rate_checked_ci95_low": lift_lo,
            "lift_rate_checked_ci95_high": lift_hi,
            "lift_queries": s.get("lift_queries"),
            "success_checked": c.get("success_rate"),
            "collision_free_checked": c.get("collision_free_rate"),
            "robust_success_checked": c.get("robust_success_rate"),
            "fallback_rate_checked": c.get("fallback_rate"),
            "baseline_success": b.get("success_rate"),
            "baseline_robust_success": b.get("robust_success_rate"),
            "baseline_lift_rate": b.get("lift_rate"),
            "queries": s.get("queries"),
            **_closeness(c, "_checked"),
            **_closeness(c.get("baseline") or {}, "", "baseline_"),
            **_validated(c.get("validated_baseline") or {}),
            "seconds_generate": r.seconds("generate"),
            "seconds_fit": r.seconds("fit"),
            "seconds_evaluate": r.seconds("evaluate"),
            "seconds_evaluate_checked": r.seconds("evaluate_checked"),
            "paper_training_size": p[0] if p else None,
            "paper_quality_train": p[1] if p else None,
            "paper_components": p[2] if p else None,
            "paper_success": p[3] if p else None,
            "paper_quality_result": p[4] if p else None,
            "paper_time_mean_us": p[5] * 1e3 if p else None,
            "paper_time_var_us2": p[6] * 1e6 if p else None,
            "note": r.note,
        }
        recs.append(json_clean(rec))
    return recs


def estimate_full_seconds(rec: dict, opts: TableOptions, row: Row) -> float | None:
    """Linear extrapolation of a measured row to the default settings.

    Generation scales with the candidates (starts), the evaluations with the queries and the
    success-based fit with ``--success-queries`` and the number of K in the sweep (the EM time
    of the sweep is counted as if it scaled with the queries too, so this errs high for the
    fit). ``None`` when a step did not run.
    """
    parts = [rec["seconds_generate"], rec["seconds_fit"], rec["seconds_evaluate"]]
    if any(x is None for x in parts) or not rec.get("generator_size") or not rec.get("queries"):
        return None
    gen = parts[0] * row.size / rec["generator_size"]
    fit = parts[1]
    if opts.components == "success":

        def n_k(lo: int, hi: int, step: int) -> int:
            return len(set(range(lo, hi + 1, step)) | {hi})

        fit *= DEFAULT_SUCCESS_QUERIES / opts.success_queries
        fit *= n_k(*DEFAULT_SUCCESS_K_RANGE, DEFAULT_SUCCESS_K_STEP) / n_k(
            *opts.k_range, opts.k_step
        )
    ev = parts[2] * DEFAULT_QUERIES / rec["queries"]
    if rec["seconds_evaluate_checked"] is not None:
        ev += rec["seconds_evaluate_checked"] * DEFAULT_QUERIES / rec["queries"]
    return float(gen + fit + ev)


def write_records(
    out_dir: str | os.PathLike, results: Sequence[RowResult], opts: TableOptions
) -> list[Path]:
    """Write ``table.csv`` and ``table.json`` (the settings and the records) into ``out_dir``."""
    out = Path(out_dir)
    recs = table_records(results)
    with open(out / "table.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(recs[0]))
        w.writeheader()
        for rec in recs:
            w.writerow({k: "" if v is None else v for k, v in rec.items()})
    settings = asdict(opts)
    settings["graspit_dir"] = None if opts.graspit_dir is None else str(opts.graspit_dir)
    write_json(out / "table.json", {"settings": json_clean(settings), "rows": recs})
    return [out / "table.csv", out / "table.json"]
