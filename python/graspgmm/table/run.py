"""Running the table: every selected row through :func:`graspgmm.pipeline.run_pipeline`."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from graspgmm.outputs import sha256_file
from graspgmm.pipeline import (
    STEPS,
    ManifestVersionError,
    NotRun,
    PipelinePaths,
    StepLog,
    run_pipeline,
)
from graspgmm.table.options import TableOptions
from graspgmm.table.rows import Row, TableError

__all__ = ["RowResult", "build_table", "icub_available", "object_source"]


@dataclass
class RowResult:
    """The outcome of one row: its summaries, step logs and notes."""

    row: Row
    logs: list[StepLog] = field(default_factory=list)
    summary: dict | None = None
    checked: dict | None = None
    core_batch_us: float | None = None
    size: int | None = None
    note: str = ""

    def seconds(self, step: str) -> float | None:
        """Wall time of ``step`` (``None`` when it did not run)."""
        for log in self.logs:
            if log.step == step:
                return log.seconds
        return None


def icub_available() -> tuple[bool, str]:
    """Whether the iCub generator can run, and why not."""
    from graspgmm.generation.nlp import IpoptMissingError, import_cyipopt

    try:
        import_cyipopt()
    except IpoptMissingError as exc:
        return False, str(exc).splitlines()[0]
    return True, ""


def object_source(row: Row, opts: TableOptions) -> tuple[str | None, str]:
    """The generator's object argument and a note (non-empty when unavailable)."""
    if not row.graspit:
        return row.object, ""
    folder = opts.graspit_dir
    if folder is None or not Path(folder).is_dir():
        return None, f"GraspIt! folder {folder} not found (--graspit-dir)"
    path = Path(folder) / row.object
    if not path.is_file():
        return None, f"{path} not found"
    return str(path.resolve()), ""


def _run_row(res: RowResult, source: str, out: Path, opts: TableOptions, bar, log) -> None:
    from graspgmm.generation.tasks import GenerationSpec
    from graspgmm.hands import get_hand

    row = res.row
    # A GraspIt! mesh is named by its file name and hash, so that its folder can move.
    gen_inputs = (
        {"object": Path(source).name, "object_sha256": sha256_file(source)} if row.graspit else {}
    )
    result = run_pipeline(
        row.name,
        # The hand's own approach default, stated: it is part of the step's recorded inputs.
        GenerationSpec(row.hand, source, approach=get_hand(row.hand).defaults.approach),
        res.size,
        PipelinePaths.in_folder(out, row.name),
        fit_settings=opts.fit_settings(row),
        evaluations=opts.evaluations(),
        seed=opts.seed,
        workers=opts.workers,
        generate_inputs=gen_inputs,
        rerun=opts.rerun,
        report_only=opts.report_only,
        on_step=log,
        on_start=lambda step: bar.set_description(f"{row.name}: {step}"),
    )
    for name, summary in result.summaries.items():
        summary["k_rule"] = result.fit.get("rule")
        if name == "evaluate_checked":
            res.checked = summary
        else:
            res.summary = summary
    res.core_batch_us = (res.summary or {}).get("core_batch_plan_us")


def build_table(
    out_dir: str | os.PathLike,
    rows: Sequence[Row],
    opts: TableOptions,
    *,
    on_step: Callable[[StepLog], None] | None = None,
) -> list[RowResult]:
    """Run (or resume) every step of every row.

    Parameters
    ----------
    out_dir : path
        ``data/``, ``models/``, ``eval/`` and ``state/`` are created inside.
    rows : sequence of Row
    opts : TableOptions
    on_step : callable, optional
        Called with each :class:`~graspgmm.pipeline.StepLog` once the step is done or skipped.

    Returns
    -------
    list of RowResult
        One per row, in order. Rows whose steps cannot run (no Ipopt, no GraspIt! folder, a
        failing step) carry a note and no summary; the other rows still run.

    Raises
    ------
    TableError
        Bad options, or a manifest of an older format in the folder.
    """
    from tqdm import tqdm

    bad = [x for x in opts.rerun if x not in STEPS]
    if bad:
        raise TableError(f"unknown step {bad[0]!r} to rerun; steps: {', '.join(STEPS)}")
    if opts.rerun and opts.report_only:
        raise TableError("--rerun runs steps, --report-only runs none: choose one")
    out = Path(out_dir)
    for sub in ("data", "models", "eval", "state"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    icub_ok, icub_note = icub_available()
    results = []
    bar = tqdm(
        total=len(rows) * len(STEPS),
        desc="table",
        unit="step",
        disable=not opts.progress,
        file=sys.stderr,
        dynamic_ncols=True,
    )

    def logger(res: RowResult) -> Callable[[StepLog], None]:
        def log(entry: StepLog) -> None:
            res.logs.append(entry)
            bar.update(1)
            if on_step is not None:
                on_step(entry)

        return log

    def fill(res: RowResult, note: str) -> None:
        done = {entry.step for entry in res.logs}
        for s in STEPS:
            if s not in done:
                logger(res)(StepLog(res.row.name, s, "unavailable", note=note))

    try:
        for row in rows:
            res = RowResult(row, size=opts.size(row))
            results.append(res)
            source, note = object_source(row, opts)
            if row.hand == "icub" and not icub_ok:
                note = f"iCub rows need cyipopt/Ipopt: {icub_note}"
            if note:
                res.note = note
                fill(res, note)
                continue
            try:
                _run_row(res, source, out, opts, bar, logger(res))
            except ManifestVersionError as exc:
                raise TableError(str(exc)) from None
            except (ValueError, OSError) as exc:  # a failed step: note it, go on
                res.note = str(exc) if isinstance(exc, NotRun) else f"failed: {exc}"
                fill(res, res.note)
    finally:
        bar.close()
    return results
