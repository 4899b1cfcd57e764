"""The evaluation report: Markdown, CSV and JSON, with renders of planned grasps."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np

from graspgmm.outputs import json_clean
from graspgmm.sim.judge import EXEC_FIELDS, Executor

__all__ = [
    "write_report",
]


def _ci(ci) -> str:
    """`` (95% interval a–b%)``, or nothing when there were no trials."""
    return "" if ci is None else f" (95% interval {100 * ci[0]:.1f}–{100 * ci[1]:.1f}%)"


def pct(x) -> str:
    return "–" if x is None else f"{100 * x:.1f}%"


def write_report(result: dict, out_dir: str | os.PathLike, renders: int = 0) -> list[Path]:
    """Write ``report.md``, ``results.csv`` (one row per query), ``results.json``.

    Parameters
    ----------
    result : dict
        From :func:`evaluate`.
    out_dir : path
        Created if missing (not its parent). Each file is written through a unique temp name
        and renamed, so a failed write leaves the previous file or none.
    renders : int
        Number of queries to render (initial pose beside the final grasp) into
        ``renders.png``; 0 for none.

    Returns
    -------
    list of Path
        The files written.
    """
    import io

    from graspgmm.outputs import check_dir, make_dir, write_text

    out = make_dir(check_dir(out_dir, "report folder"))
    s, pq = result["summary"], result["per_query"]
    written = [write_text(out / "results.json", json.dumps(json_clean(s), indent=2) + "\n")]

    n = s["queries"]
    header = ["query", "distance_m", *[f"query_{k}" for k in "x y z qx qy qz qw".split()]]
    header += [f"plan_{k}" for k in "x y z qx qy qz qw".split()]
    header += [f"plan_joint{j}" for j in range(pq["plan_joints"].shape[1])]
    header += ["projected", "mahalanobis", "plan_time_us"]
    groups = ("plan", "plan_robust", "baseline", "baseline_robust")
    for g in groups:
        header += [f"{g}_{f}" for f in EXEC_FIELDS] + [f"{g}_success"]
    header += ["baseline_index", "baseline_time_us"]
    header += ["plan_motion_m", "plan_motion_deg", "baseline_motion_m", "baseline_motion_deg"]
    with io.StringIO(newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for i in range(n):
            row = [i, f"{pq['query_distance'][i]:.6f}"]
            row += [f"{v:.9g}" for v in pq["query_pose"][i]]
            row += [f"{v:.9g}" for v in pq["plan_pose"][i]]
            row += [f"{v:.9g}" for v in pq["plan_joints"][i]]
            row += [int(pq["projected"][i]), f"{pq['mahalanobis'][i]:.6g}"]
            row += [f"{pq['plan_time_us'][i]:.3f}"]
            for g in groups:
                r = pq[g][i]
                row += [int(r[0]), int(r[1]), int(r[2]), f"{r[3]:.6g}", f"{r[4]:.6g}", int(r[5])]
                row += ["" if np.isnan(r[6]) else int(r[6])]
                row += [int(r[0] > 0 and r[1] > 0 and r[2] > 0)]
            row += [int(pq["baseline_index"][i]), f"{pq['baseline_time_us'][i]:.3f}"]
            row += [f"{v:.6g}" for v in pq["motion"][i]]
            w.writerow(row)
        written.append(write_text(out / "results.csv", f.getvalue()))

    if renders > 0:
        written.append(_render(result, out / "renders.png", renders))

    p = s.get("paper") or {}
    b = s["baseline"]
    t, bt = s["plan_time_us"], b["plan_time_us"]

    def q(x):
        return "–" if x is None else f"{x:.4f}"

    radii = s.get("trust_radii")
    if radii:  # per-component radii replace sigma
        lo, mid, hi = np.min(radii), np.median(radii), np.max(radii)
        sigma = f"trust radii {lo:g}–{hi:g} (median {mid:g})"
    else:
        sigma = f"sigma = {s['sigma']}"

    lines = [
        f"# Evaluation: {s['hand']} / {s['object']}",
        "",
        f"{n} queries (seed {s['seed']}), {s['query_distance_m'][0] * 100:.0f}–"
        f"{s['query_distance_m'][1] * 100:.0f} cm from the surface, orientation uniform on "
        f"SO(3); K = {s['components']}, {s['encoding']} encoding, {sigma}. "
        f"Training set: `{s['dataset']}`.",
        "",
        "## Table I (paper's columns; the paper's value in brackets)",
        "",
        "| robot/object | training data | quality (train) | Gaussians | success | "
        "quality (result) | time mean (µs) | time variance (µs²) |",
        "|---|---|---|---|---|---|---|---|",
        f"| {s['hand']}/{s['object']} | {s['training_size']} ({p.get('training_size', '–')}) | "
        f"{q(s['quality_train_mean'])} ({p.get('quality_train_mean', '–')}) | "
        f"{s['components']} ({p.get('components', '–')}) | {pct(s['success_rate'])} "
        f"({pct(p.get('success_rate'))}) | {q(s['quality_result_mean'])} "
        f"({p.get('quality_result_mean', '–')}) | {t['mean']:.1f} "
        f"({p['time_mean_ms'] * 1e3:.0f}) | {t['var']:.1f} "
        f"({p['time_var_ms'] * 1e6:.0f}) |"
        if p
        else f"| {s['hand']}/{s['object']} | {s['training_size']} | {q(s['quality_train_mean'])}"
        f" | {s['components']} | {pct(s['success_rate'])} | {q(s['quality_result_mean'])} | "
        f"{t['mean']:.1f} | {t['var']:.1f} |",
        "",
        "The paper's times (ms, variance in ms²) are converted to µs and µs². Ours are single "
        "`Planner.plan` calls measured through Python, call overhead included"
        + (
            f"; in the Rust core alone (`Planner.time_plans`) the mean is "
            f"{s['plan_time_core_us']['mean']:.2f} µs (variance "
            f"{s['plan_time_core_us']['var']:.2f} µs², p99 {s['plan_time_core_us']['p99']:.2f} µs)."
            if s.get("plan_time_core_us")
            else "."
        ),
        "",
        (
            f"Geometry check on: up to {s['max_attempts']} tries per query, "
            f"{s['backoff_steps']} back-off step(s) per try; the planner judged "
            f"{pct(s['planner_collision_free_rate'])} of its placements collision-free and fell "
            f"back on {pct(s['fallback_rate'])} of the queries."
            if s.get("check_geometry")
            else "Geometry check off: the paper's open-loop plan."
        ),
        "",
        "## Planner against the nearest training grasp",
        "",
        "| | GMM planner | nearest training grasp |",
        "|---|---|---|",
        f"| success (all three criteria) | {pct(s['success_rate'])} | {pct(b['success_rate'])} |",
        f"| force-closure | {pct(s['force_closure_rate'])} | {pct(b['force_closure_rate'])} |",
        f"| collision-free (≤ {s['max_penetration_m'] * 1e3:g} mm) | "
        f"{pct(s['collision_free_rate'])} | {pct(b['collision_free_rate'])} |",
        f"| feasible | {pct(s['feasible_rate'])} | {pct(b['feasible_rate'])} |",
        f"| robust success (object noise {s['noise']['position_sigma_m'] * 1e3:g} mm, "
        f"{s['noise']['rotation_sigma_deg']:g}°) | {pct(s['robust_success_rate'])} | "
        f"{pct(b['robust_success_rate'])} |",
        f"| robust force-closure | {pct(s['robust_force_closure_rate'])} | "
        f"{pct(b['robust_force_closure_rate'])} |",
        f"| robust collision-free | {pct(s['robust_collision_free_rate'])} | "
        f"{pct(b['robust_collision_free_rate'])} |",
        f"| mean epsilon of successes | {q(s['quality_result_mean'])} | "
        f"{q(b['quality_result_mean'])} |",
        f"| time mean / p50 / p99 / max (µs) | {t['mean']:.1f} / {t['p50']:.1f} / "
        f"{t['p99']:.1f} / {t['max']:.1f} | {bt['mean']:.1f} / {bt['p50']:.1f} / "
        f"{bt['p99']:.1f} / {bt['max']:.1f} |",
        f"| memory (bytes) | {s['memory_bytes']} | {b['memory_bytes']} |",
        f"| median hand motion (cm, deg) | {s['hand_motion']['position_median_m'] * 100:.1f}, "
        f"{s['hand_motion']['angle_median_deg']:.0f} | "
        f"{b['hand_motion']['position_median_m'] * 100:.1f}, "
        f"{b['hand_motion']['angle_median_deg']:.0f} |",
        *_closeness_lines(s, b),
        *_validated_lines(s),
        "",
        f"Queries projected by the planner: {pct(s['projected_rate'])}. The baseline picked "
        f"{b['distinct_grasps']} distinct training grasps. "
        + (
            f"Lift test ({s['lift_queries']} queries, {s['lift_mass_kg']:g} kg, gravity along "
            f"±x, ±y, ±z for 1 s each, < 2 cm and < 10°): planner {pct(s['lift_rate'])}"
            f"{_ci(s.get('lift_rate_ci95'))}, baseline {pct(b['lift_rate'])}"
            f"{_ci(b.get('lift_rate_ci95'))}."
            if s["lift_queries"]
            else "Lift test: not run (--lift-queries 0)."
        ),
        "",
        f"Execution: {s['seconds']['executions']} grasps in {s['seconds']['execution']:.1f} s "
        f"on {s['seconds']['workers']} worker(s).",
        "",
        "Files: `results.json` (this summary), `results.csv` (one row per query)"
        + (", `renders.png` (initial pose | planned grasp, one query per row)" if renders else "")
        + ".",
        "",
    ]
    written.append(write_text(out / "report.md", "\n".join(lines)))
    return written


def _closeness_lines(s: dict, b: dict) -> list[str]:
    """Rows of the planner-baseline table on continuity and variety (a summary written before
    these measures has none)."""
    if "continuity" not in s:
        return []
    step, sc, bc = s["continuity_step"], s["continuity"], b["continuity"]

    def jump(c: dict) -> str:
        return (
            f"{c['position_median_m'] * 100:.1f} / {c['position_p95_m'] * 100:.1f} cm, "
            f"{c['angle_median_deg']:.0f}° / {c['angle_p95_deg']:.0f}°"
        )

    tol = s["variety"]
    return [
        f"| median hand motion, normalized query space | "
        f"{s['hand_motion']['normalized_median']:.2f} | "
        f"{b['hand_motion']['normalized_median']:.2f} |",
        f"| grasp jump for a query moved {step['position_m'] * 100:g} cm and "
        f"{step['angle_deg']:g}° (median / p95) | {jump(sc)} | {jump(bc)} |",
        f"| choice switched (component / stored grasp) | {pct(sc['switch_rate'])} | "
        f"{pct(bc['switch_rate'])} |",
        f"| distinct grasps ({tol['position_tolerance_m'] * 1e3:g} mm, "
        f"{tol['angle_tolerance_deg']:g}°) | {tol['distinct_grasps']} | "
        f"{b['variety']['distinct_grasps']} |",
    ]


def _validated_lines(s: dict) -> list[str]:
    """The nearest validated training grasp, below the planner-baseline table."""
    v = s.get("validated_baseline")
    if not v:
        return []
    lines = [
        "",
        f"Nearest validated training grasp: {v['validated']} of {v['of']} training grasps "
        f"pass replay, the lift test and {v['draws']} object-noise draws "
        f"({pct(v['validated_rate'])}).",
    ]
    if not v["validated"]:
        return lines
    c, m = v["continuity"], v["hand_motion"]
    lines += [
        "",
        "| nearest validated grasp | |",
        "|---|---|",
        f"| success / robust success | {pct(v['success_rate'])} / "
        f"{pct(v['robust_success_rate'])} |",
        f"| lift | {pct(v['lift_rate'])}{_ci(v.get('lift_rate_ci95'))} |",
        f"| median hand motion (cm, deg; normalized) | {m['position_median_m'] * 100:.1f}, "
        f"{m['angle_median_deg']:.0f}; {m['normalized_median']:.2f} |",
        f"| grasp jump (median / p95) | {c['position_median_m'] * 100:.1f} / "
        f"{c['position_p95_m'] * 100:.1f} cm, {c['angle_median_deg']:.0f}° / "
        f"{c['angle_p95_deg']:.0f}° |",
        f"| stored grasp switched | {pct(c['switch_rate'])} |",
        f"| distinct grasps | {v['variety']['distinct_grasps']} |",
        f"| lookup in the core, median (µs) | {v['plan_time_core_us']['p50']:.2f} |",
        f"| memory (bytes) | {v['memory_bytes']} |",
    ]
    return lines


def _render(result: dict, path: Path, count: int) -> Path:
    """Initial pose (open hand) beside the executed grasp, for the first ``count`` queries
    (successes first)."""
    import matplotlib.image

    from graspgmm.sim.render import render_grasp

    pq, spec = result["per_query"], result["spec"]
    ok = (pq["plan"][:, 0] > 0) & (pq["plan"][:, 1] > 0) & (pq["plan"][:, 2] > 0)
    order = np.r_[np.flatnonzero(ok), np.flatnonzero(~ok)][:count]
    ex = Executor(spec)
    size = 240
    tiles = []
    n_f = len(EXEC_FIELDS)
    lo, hi = ex.out_lo, ex.out_hi
    for i in order:
        q_open = ex.hand.pregrasp_joints(np.clip(pq["plan_joints"][i], lo, hi))
        left = render_grasp(ex.scene, pq["query_pose"][i], q_open, size)
        right = render_grasp(ex.scene, pq["plan_pose"][i], pq["plan"][i, n_f:], size)
        tiles.append(np.concatenate([left, right], axis=1))
    ex.scene.close()
    grid = np.concatenate(tiles, axis=0) if tiles else np.full((size, 2 * size, 3), 255, np.uint8)
    matplotlib.image.imsave(path, grid)
    return path
