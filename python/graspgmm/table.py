"""``graspgmm table``: Table I of the paper, regenerated end to end (issue 6, item 5).

Every row runs three steps, each the library's own code path:

1. **generate** (:func:`graspgmm.generation.run`, resumable): the Barrett lattice generator
   in PyBullet, or the iCub IPOPT multistart (skipped with a note when cyipopt/Ipopt is
   missing); the dataset goes to ``DIR/data/<row>.npz``;
2. **fit** (:func:`graspgmm.fitting.fit_dataset`): K by the success of planned grasps in the
   simulator (``--components success``, the default: the sweep's models are each evaluated on
   ``--success-queries`` held-out queries with another seed than the final evaluation's) or
   by any other rule of ``graspgmm fit``; the model goes to ``DIR/models/<row>.json``;
3. **evaluate** (:func:`graspgmm.evaluation.evaluate`): ``--queries`` paper queries; the
   summary goes to ``DIR/eval/<row>.json``. When ``evaluate`` accepts ``check_geometry``
   (issue 7's plan-time collision check), a fourth step evaluates with the check on into
   ``DIR/eval/<row>.checked.json``.

Resuming
--------
Each step writes a manifest ``DIR/state/<row>.<step>.json`` holding the SHA-256 of its inputs
(the options that change its output and the hashes of its input files) and of its output. A
step is skipped when its output exists, the manifest's input hash equals the current one and
the output's hash equals the recorded one. An output that was changed or damaged (hash
mismatch), or a manifest that cannot be read, makes the step run again; since fitting is
deterministic, a refit of a damaged model reproduces the same file and the evaluation after it
is still skipped. A generation killed half-way resumes from its finished chunks
(``DIR/data/<row>.npz.parts/``); a parts folder left by other generation settings is removed.

The inputs are the options and files, not the code: after upgrading graspgmm (a new planner,
check or evaluator), finished steps are still skipped. ``--rerun STEP`` forces ``STEP`` and
every step after it in each selected row (:data:`STEPS` order: ``generate``, ``fit``,
``evaluate``, ``evaluate_checked``), so ``--rerun evaluate`` re-measures both evaluations with
the current code from the existing datasets and models, and ``--rerun evaluate_checked`` the
check-on one alone. A forced step counts as ``redone``; a forced generation starts over
(its parts folder is removed). A ``--rerun`` run that was interrupted redoes its finished rows
when started again with ``--rerun``; restart it with the remaining rows only. Each manifest
records the git commit of the code that ran the step (``code_commit``, when the package runs
from a git checkout).

Outputs
-------
``DIR/results.md`` (the Markdown section for ``docs/results.md``), ``DIR/table.csv`` and
``DIR/table.json`` (one record per row). ``--write-docs`` copies the section into
``docs/results.md`` between the marker comments :data:`BEGIN_MARKER` and :data:`END_MARKER`
(appended with the markers when they are missing), so the hand-written parts survive.

Duration
--------
Per-row wall times are measured and written into the table, and
:func:`estimate_full_seconds` extrapolates them to the default settings. Measured on this
project's shared 2-core machine, one worker, load average 3-5 (docs/results.md): a Barrett row
at 1,000 queries and the K choice on 200 queries x 8 K takes 5-9 min, plus 1.5-6 min for the
check-on evaluation; extrapolated to the defaults, 19-39 min per Barrett row, about 3.4 h for
the seven Barrett rows. An iCub row (IPOPT at ≈ 1-2 s per start, executions at ≈ 0.4 s each)
extrapolates to 3.5-5.5 h, so the whole table takes about 12-14 h on one worker.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import hashlib
import inspect
import json
import os
import shutil
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

import graspgmm
from graspgmm.argtypes import fraction, nonneg_int, positive_float, positive_int

__all__ = [
    "BEGIN_MARKER",
    "END_MARKER",
    "MD_COLUMNS",
    "MD_EXTRA_COLUMNS",
    "ROWS",
    "STEPS",
    "Row",
    "TableError",
    "TableOptions",
    "add_arguments",
    "build_table",
    "command_line",
    "estimate_full_seconds",
    "resolve_rows",
    "run_cli",
    "splice_docs",
]

BEGIN_MARKER = "<!-- table:begin -->"
END_MARKER = "<!-- table:end -->"
TABLE_VERSION = "graspgmm-table-1"
#: The steps of a row, in order (``--rerun STEP`` forces ``STEP`` and those after it).
STEPS = ("generate", "fit", "evaluate", "evaluate_checked")
#: Seed offset of the success-based K choice, as ``graspgmm fit --components success``: K is
#: not chosen on the final evaluation's queries.
SUCCESS_SEED_OFFSET = 7919
#: Default IPOPT starts for the iCub rows (docs/results.md: 1,500 give 995 and 878 verified grasps).
DEFAULT_STARTS = 1500
DEFAULT_QUERIES = 3000
DEFAULT_SUCCESS_QUERIES = 300
#: Queries per round of the landing pruning (:func:`graspgmm.evaluation.prune_by_landing`).
DEFAULT_LANDING_QUERIES = 2000
DEFAULT_LIFT_QUERIES = 100
#: Queries of the lift pruning (:func:`graspgmm.evaluation.prune_by_lift`) per hand, when
#: ``--lift-prune-queries`` is not given. An iCub lift test took 6-10 s against 2.3 s for the
#: Barrett hand (the iCub's link hulls and the object's 8,066-vertex hull, per simulated step;
#: about half that since the hull is coarsened to 0.1 mm); 200 of them added 16-33 min to the
#: 17 Dec iCub fits and took the cylinder's lift from 88 to 94% (docs/results.md).
DEFAULT_LIFT_PRUNE_QUERIES = {"barrett": 600, "icub": 200}
#: The sweep of ``graspgmm fit``'s success rule (``graspgmm.cli.SUCCESS_K_RANGE``).
DEFAULT_K_RANGE = (10, 160)
DEFAULT_K_STEP = 10
#: Candidates for an ad-hoc Barrett row on another built-in object (``barrett_<object>``).
DEFAULT_CANDIDATES = 2000

#: Columns of the Table I Markdown table (the paper's in brackets in each cell).
MD_COLUMNS = (
    "row",
    "robot/object",
    "training size",
    "quality train",
    "K",
    "success",
    "quality result",
    "time mean (µs)",
    "time variance (µs²)",
)
#: Columns of the second Markdown table (beyond the paper).
MD_EXTRA_COLUMNS = (
    "row",
    "success, check off / on",
    "collision-free, off / on",
    "check: fallbacks",
    "force-closure, off / on",
    "robust success, off / on",
    "lift rate, off / on (95% interval of on)",
    "baseline success / robust",
    "plan µs, Python call: off / on",
    "plan µs, core batch: off / on",
    "wall s: generate / fit / evaluate",
)


class TableError(ValueError):
    """Bad options to ``graspgmm table``, or a step whose output cannot be used."""


# ---------------------------------------------------------------- rows


@dataclass(frozen=True)
class Row:
    """One row of the table.

    Attributes
    ----------
    name : str
        File stem of the row's outputs (``barrett_ashtray``).
    hand : str
        ``barrett`` (lattice generator) or ``icub`` (IPOPT).
    object : str
        Built-in object name, or a mesh file name inside the GraspIt! folder (``graspit``).
    size : int
        Default lattice candidates (Barrett) or IPOPT starts (iCub).
    paper : tuple of str or None
        Key of :data:`graspgmm.evaluation.PAPER_TABLE_I`.
    graspit : bool
        The object is a file of ``--graspit-dir``.
    """

    name: str
    hand: str
    object: str
    size: int
    paper: tuple[str, str] | None
    graspit: bool = False

    @property
    def label(self) -> str:
        """``hand/object`` as printed in the table."""
        obj = f"{Path(self.object).stem} (GraspIt!)" if self.graspit else self.object
        return f"{self.hand}/{obj}"


#: The table's rows: Table I's six on the built-in objects, then the Barrett rows on the
#: GraspIt! originals. Sizes: docs/results.md's training-set runs.
ROWS: dict[str, Row] = {
    r.name: r
    for r in (
        Row("icub_cylinder", "icub", "cylinder", DEFAULT_STARTS, ("icub", "cylinder")),
        Row("icub_cuboid", "icub", "cuboid", DEFAULT_STARTS, ("icub", "cuboid")),
        Row("barrett_ashtray", "barrett", "ashtray", 4000, ("barrett", "ashtray")),
        Row("barrett_shoe", "barrett", "shoe", 5000, ("barrett", "shoe")),
        Row("barrett_joystick", "barrett", "joystick", 5000, ("barrett", "joystick")),
        Row("barrett_airplane", "barrett", "airplane", 15000, ("barrett", "airplane")),
        Row("graspit_ashtray", "barrett", "ashtray.stl", 4000, ("barrett", "ashtray"), True),
        Row("graspit_shoe", "barrett", "shoe.stl", 4000, ("barrett", "shoe"), True),
        Row(
            "graspit_airplane", "barrett", "airplane_p51.stl", 20000, ("barrett", "airplane"), True
        ),
    )
}
_GROUPS = {
    "all": list(ROWS),
    "table": [n for n, r in ROWS.items() if not r.graspit],
    "icub": [n for n, r in ROWS.items() if r.hand == "icub"],
    "barrett": [n for n, r in ROWS.items() if r.hand == "barrett" and not r.graspit],
    "graspit": [n for n, r in ROWS.items() if r.graspit],
}


def resolve_rows(spec: str | Sequence[str]) -> list[Row]:
    """Rows from names, groups and ad-hoc ``hand_object`` names.

    Parameters
    ----------
    spec : str or sequence of str
        Comma-separated or listed names: a row of :data:`ROWS`, a group (``all``, ``table``:
        the six rows of Table I, ``icub``, ``barrett``: the four Barrett rows on built-in
        objects, ``graspit``), or ``barrett_<object>`` / ``icub_<object>`` for another
        built-in object (e.g. ``barrett_cylinder``, :data:`DEFAULT_CANDIDATES` candidates).

    Returns
    -------
    list of Row
        In table order, without duplicates.

    Raises
    ------
    TableError
        For an unknown name.
    """
    from graspgmm.objects import BUILTIN_OBJECTS

    items = spec.split(",") if isinstance(spec, str) else [x for s in spec for x in s.split(",")]
    out: dict[str, Row] = {}
    for raw in items:
        name = raw.strip()
        if not name:
            continue
        if name in _GROUPS:
            out.update((n, ROWS[n]) for n in _GROUPS[name])
        elif name in ROWS:
            out[name] = ROWS[name]
        else:
            hand, _, obj = name.partition("_")
            if hand in ("barrett", "icub") and obj in BUILTIN_OBJECTS:
                if hand == "icub" and obj not in ("cylinder", "cuboid"):
                    raise TableError(f"the iCub generator knows cylinder and cuboid, not {obj!r}")
                size = DEFAULT_STARTS if hand == "icub" else DEFAULT_CANDIDATES
                out[name] = Row(name, hand, obj, size, None)
            else:
                known = ", ".join([*_GROUPS, *ROWS])
                raise TableError(
                    f"unknown row {name!r}; known: {known}, or barrett_<built-in object>"
                )
    if not out:
        raise TableError("no rows selected")
    order = list(ROWS)
    return sorted(out.values(), key=lambda r: order.index(r.name) if r.name in ROWS else 99)


# ---------------------------------------------------------------- options


def _repo_root() -> Path:
    return Path(__file__).resolve().parents[2]


def default_graspit_dir() -> Path:
    """``../shared/objects/graspit`` relative to the repository root."""
    return (_repo_root() / ".." / "shared" / "objects" / "graspit").resolve()


@dataclass
class TableOptions:
    """Settings of a table run (the CLI's options).

    Attributes
    ----------
    queries : int
        Evaluation queries per row.
    starts : int or None
        IPOPT starts per iCub row (default: the row's, 1,500).
    candidates : int or None
        Lattice candidates for every Barrett row (default: the row's own).
    candidates_scale : float
        Factor on the Barrett rows' default candidates (ignored with ``candidates``).
    components : str
        ``success``, ``auto``, ``cv``, ``bic`` or an integer K.
    success_queries : int
        Queries per K with ``components="success"``.
    landing_queries : int
        With ``components="success"``: queries per round of
        :func:`graspgmm.evaluation.prune_by_landing` at the chosen K and σ; 0 skips it.
    lift_prune_queries : int or None
        With ``components="success"``: queries of :func:`graspgmm.evaluation.prune_by_lift`
        after the landing pruning; 0 skips it; None (default): the hand's
        :data:`DEFAULT_LIFT_PRUNE_QUERIES` (:meth:`lift_prune_for`).
    lift_min_hold : float or None
        The lift pruning's bar; None (default): the hand's,
        :func:`graspgmm.evaluation.lift_min_hold_for` (:meth:`lift_min_hold_for`).
    lift_rounds : int or None
        The lift pruning's most rounds; None (default): the hand's,
        :func:`graspgmm.evaluation.lift_rounds_for` (:meth:`lift_rounds_for`).
    k_range, k_step : (int, int), int
        The sweep of the K choice.
    encoding : str
    seed : int
        Seed of generation, fitting and evaluation.
    sigma : float or None
        The planner's threshold; None (default): with ``components="success"``, chosen by
        success at the chosen K (:func:`graspgmm.evaluation.choose_sigma`) and carried by the
        model, else the paper's 1.
    lift_queries : int
        Queries run through the lift test in each evaluation.
    workers : int
    graspit_dir : Path or None
    progress : bool
    report_only : bool
        Run no step: report what the folder holds (steps without an up-to-date output are
        left out, with a note).
    rerun : tuple of str
        Steps of :data:`STEPS` to run again even when up to date; each forces the steps after
        it too (``("evaluate",)``: both evaluations).
    """

    queries: int = DEFAULT_QUERIES
    starts: int | None = None
    candidates: int | None = None
    candidates_scale: float = 1.0
    components: str = "success"
    success_queries: int = DEFAULT_SUCCESS_QUERIES
    landing_queries: int = DEFAULT_LANDING_QUERIES
    lift_prune_queries: int | None = None
    lift_min_hold: float | None = None
    lift_rounds: int | None = None
    k_range: tuple[int, int] = DEFAULT_K_RANGE
    k_step: int = DEFAULT_K_STEP
    encoding: str = "rot6"
    seed: int = 0
    sigma: float | None = None
    lift_queries: int = DEFAULT_LIFT_QUERIES
    workers: int = 1
    graspit_dir: Path | None = None
    progress: bool = True
    report_only: bool = False
    rerun: tuple[str, ...] = ()

    def lift_prune_for(self, row: Row) -> int:
        """Queries of the lift pruning in ``row``'s fit (0: none)."""
        if self.components != "success":
            return 0
        if self.lift_prune_queries is not None:
            return int(self.lift_prune_queries)
        return DEFAULT_LIFT_PRUNE_QUERIES.get(row.hand, 0)

    def lift_min_hold_for(self, row: Row) -> float:
        """The lift pruning's bar in ``row``'s fit."""
        from graspgmm.selection import lift_min_hold_for

        if self.lift_min_hold is not None:
            return float(self.lift_min_hold)
        return lift_min_hold_for(row.hand)

    def lift_rounds_for(self, row: Row) -> int:
        """The lift pruning's most rounds in ``row``'s fit."""
        from graspgmm.selection import lift_rounds_for

        if self.lift_rounds is not None:
            return int(self.lift_rounds)
        return lift_rounds_for(row.hand)

    def forced(self, step: str) -> bool:
        """Whether ``--rerun`` forces ``step`` (it or an earlier step was named)."""
        i = STEPS.index(step)
        return any(STEPS.index(s) <= i for s in self.rerun)

    def size(self, row: Row) -> int:
        """Candidates (Barrett) or starts (iCub) for ``row``."""
        if row.hand == "icub":
            return int(self.starts or row.size)
        if self.candidates is not None:
            return int(self.candidates)
        return max(1, round(row.size * self.candidates_scale))


# ---------------------------------------------------------------- steps and manifests


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _sha256_json(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()


def _write_json(path: Path, obj) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(obj, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, path)


def _json_clean(x):
    if isinstance(x, dict):
        return {str(k): _json_clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_clean(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


@dataclass
class StepLog:
    """What happened to one step of one row.

    Attributes
    ----------
    row, step : str
    status : str
        ``ran``, ``skipped`` (output up to date), ``redone`` (output changed or damaged, run
        again) or ``unavailable`` (not run: see ``note``).
    seconds : float or None
        Wall time of the run that produced the output (also for skipped steps).
    note : str
    """

    row: str
    step: str
    status: str
    seconds: float | None = None
    note: str = ""


class _Step:
    """One resumable step: output file + manifest with input and output hashes."""

    def __init__(self, state_dir: Path, row: str, step: str, output: Path, inputs: dict) -> None:
        self.manifest = state_dir / f"{row}.{step}.json"
        self.row, self.step, self.output = row, step, output
        self.inputs = _json_clean(inputs)
        self.inputs_sha256 = _sha256_json(self.inputs)
        self.record: dict | None = None
        self.why = ""

    def up_to_date(self) -> bool:
        """Whether the output exists, matches its manifest and the manifest these inputs."""
        if not self.manifest.is_file():
            self.why = "no manifest" if self.output.exists() else ""
            return False
        try:
            rec = json.loads(self.manifest.read_text())
            ok_keys = isinstance(rec, dict) and {"inputs_sha256", "output_sha256"} <= set(rec)
        except (OSError, ValueError):
            ok_keys = False
        if not ok_keys:
            self.why = f"unreadable manifest {self.manifest.name}"
            return False
        if rec["inputs_sha256"] != self.inputs_sha256:
            self.why = "inputs changed"
            return False
        if not self.output.is_file():
            self.why = f"{self.output.name} is missing"
            return False
        if _sha256_file(self.output) != rec["output_sha256"]:
            self.why = f"{self.output.name} differs from the file this step wrote (damaged?)"
            return False
        self.record = rec
        return True

    def done(self, seconds: float, extra: dict | None = None) -> None:
        """Record the finished output."""
        rec = {
            "row": self.row,
            "step": self.step,
            "output": self.output.name,
            "inputs": self.inputs,
            "inputs_sha256": self.inputs_sha256,
            "output_sha256": _sha256_file(self.output),
            "seconds": float(seconds),
            "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "version": TABLE_VERSION,
            "code_commit": _code_commit(),
        }
        rec.update(extra or {})
        _write_json(self.manifest, rec)
        self.record = rec


def _code_commit() -> str | None:
    """The commit of the checkout this package runs from (``+dirty`` when its tracked files
    under ``python/`` or ``crates/`` differ from it), or ``None`` outside a git checkout."""
    import subprocess

    root = _repo_root()
    if not (root / ".git").exists():
        return None
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "--short=12", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "-uno", "python", "crates"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return head + ("+dirty" if dirty else "")


def _quiet_stdout():
    """Context: file descriptor 1 to stderr (PyBullet prints its banner from C)."""
    import contextlib

    @contextlib.contextmanager
    def cm():
        sys.stdout.flush()
        saved = os.dup(1)
        os.dup2(2, 1)
        try:
            yield
        finally:
            sys.stdout.flush()
            os.dup2(saved, 1)
            os.close(saved)

    return cm()


def _evaluate_supports_check() -> bool:
    from graspgmm.evaluation.evaluate import evaluate

    return "check_geometry" in inspect.signature(evaluate).parameters


def _icub_available() -> tuple[bool, str]:
    from graspgmm.generation.optimization import IpoptMissingError, import_cyipopt

    try:
        import_cyipopt()
    except IpoptMissingError as exc:
        return False, str(exc).splitlines()[0]
    return True, ""


# ---------------------------------------------------------------- the run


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


def _object_source(row: Row, opts: TableOptions) -> tuple[str | None, str]:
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


def _generate(row: Row, source: str, size: int, out: Path, opts: TableOptions):
    from graspgmm import quality
    from graspgmm.generation import run
    from graspgmm.generation.runner import DEFAULT_CHUNK

    if row.hand == "icub":
        from graspgmm.generation.optimization import ICubOptimizationTask

        task, chunk = ICubOptimizationTask(source, mass=0.1), 25
    else:
        from graspgmm.generation.lattice import LatticeTask

        task = LatticeTask(
            "barrett",
            source,
            1.0,
            size,
            mu=quality.DEFAULT_MU,
            contact_model=quality.DEFAULT_CONTACT_MODEL,
        )
        chunk = DEFAULT_CHUNK
    with _quiet_stdout():
        return run(
            task,
            size,
            out,
            opts.seed,
            opts.workers,
            chunk_size=chunk,
            progress=False,
            desc=row.name,
        )


def _fit(data: Path, out: Path, opts: TableOptions) -> dict:
    from graspgmm.dataset import GraspDataset
    from graspgmm.fitting.export import fit_dataset

    ds = GraspDataset.load(data)
    if len(ds) == 0:
        raise TableError(f"{data} holds no grasps; generate more candidates")
    success = opts.components == "success"
    result = fit_dataset(
        ds,
        components="auto" if success else opts.components,
        k_range=opts.k_range,
        k_step=opts.k_step,
        encoding=opts.encoding,
        seed=opts.seed,
        workers=opts.workers,
        progress=False,
        dataset_sha256=_sha256_file(data),
    )
    info: dict = {"k": int(result.k), "rule": result.rule}
    model = result.model
    if success:
        from graspgmm.selection import SIGMA_GRID, fit_model_by_success

        # The same pipeline as `graspgmm fit`: K by success, K and sigma together, the
        # landing pruning, the lift pruning.
        with _quiet_stdout():
            k, scores, model = fit_model_by_success(
                result,
                data,
                sigmas=SIGMA_GRID if opts.sigma is None else None,
                landing_queries=opts.landing_queries,
                lift_queries=opts.lift_prune_queries,
                lift_min_hold=opts.lift_min_hold,
                lift_rounds=opts.lift_rounds,
                queries=opts.success_queries,
                seed=opts.seed + SUCCESS_SEED_OFFSET,
                workers=opts.workers,
                sigma=opts.sigma,
            )
        md = model.metadata
        info = {"k": int(k), "rule": "success", "k_auto": int(result.k)}
        info["scores"] = {str(kk): float(v) for kk, v in sorted(scores.items())}
        info["components_kept"] = int(model.n_components)
        if opts.landing_queries:
            info["landing"] = md["components_landing"]["rounds"]
        if opts.lift_prune_queries:
            info["lift_pruning"] = md["components_lift"]["rounds"]
        if opts.sigma is None:
            ss = md["sigma_success"]
            info["k_sigma"] = result.base_metadata["k_sigma"]
            info["sigma"] = float(md["planner_sigma"])
            pairs = sorted(zip(ss["sigmas"], ss["success"], strict=True))
            info["sigma_scores"] = {f"{sg:g}": float(v) for sg, v in pairs}
            if "sigma_pruned" in md:
                info["sigma_pruned"] = md["sigma_pruned"]
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.stem}.{os.getpid()}.tmp.json")
    model.save(tmp)
    os.replace(tmp, out)
    return info


def _core_batch_us(
    model_path: Path, data: Path, n: int, seed: int, check: bool | None = None
) -> float | None:
    """Per-plan time (µs) of one ``plan_batch`` call over ``n`` poses around the training
    poses (Rust core, all cores, no per-call Python overhead); best of 3.

    With ``check`` true the planner runs issue 7's geometry check (the model gets its
    dataset's geometry as :func:`graspgmm.evaluation.evaluate` gives it); ``None`` when the
    installed core cannot.
    """
    from scipy.spatial.transform import Rotation

    from graspgmm.dataset import GraspDataset

    ds = GraspDataset.load(data)
    if check:
        try:
            from graspgmm.scenario import geometry_for_metadata

            model = graspgmm.GmmModel.load(model_path)
            if model.geometry is None:
                model = model.with_geometry(geometry_for_metadata(ds.metadata))
            planner = graspgmm.Planner(model, check_geometry=True)
        except (ImportError, AttributeError, TypeError, ValueError):
            return None
    else:
        planner = graspgmm.Planner.load(model_path)
    rng = np.random.default_rng([seed, 4242])
    pos = ds.hand_pose[rng.integers(0, len(ds), n), :3] + rng.normal(0, 0.1, (n, 3))
    quat = Rotation.random(n, random_state=rng).as_quat()
    poses = np.ascontiguousarray(np.c_[pos, quat])
    ident = np.array([0.0, 0, 0, 0, 0, 0, 1])
    best = np.inf
    for _ in range(3):
        t = time.perf_counter_ns()
        planner.plan_batch(poses, ident)
        best = min(best, (time.perf_counter_ns() - t) / 1e3 / n)
    return float(best)


def _evaluate(model: Path, data: Path, out: Path, opts: TableOptions, check: bool | None) -> dict:
    from graspgmm.evaluation.evaluate import evaluate

    kwargs = {
        "dataset": data,
        "queries": opts.queries,
        "seed": opts.seed,
        "sigma": opts.sigma,
        "workers": opts.workers,
        "progress": False,
        "lift_queries": min(opts.lift_queries, opts.queries),
    }
    if check is not None:
        kwargs["check_geometry"] = check
    with _quiet_stdout():
        res = evaluate(model, **kwargs)
    summary = _json_clean(res["summary"])
    summary["core_batch_plan_us"] = _core_batch_us(model, data, opts.queries, opts.seed, check)
    _write_json(out, summary)
    return summary


def _load_json(path: Path, what: str) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise TableError(f"cannot read the {what} {path}: {exc}") from None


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
        Called with each :class:`StepLog` once the step is done or skipped.

    Returns
    -------
    list of RowResult
        One per row, in order. Rows whose steps cannot run (no Ipopt, no GraspIt! folder, a
        failing step) carry a note and no summary; the other rows still run.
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
    state = out / "state"
    check_supported = _evaluate_supports_check()
    n_steps = 4 if check_supported else 3
    icub_ok, icub_note = _icub_available()
    results = []
    bar = tqdm(
        total=len(rows) * n_steps,
        desc="table",
        unit="step",
        disable=not opts.progress,
        file=sys.stderr,
        dynamic_ncols=True,
    )

    def log(res: RowResult, entry: StepLog) -> None:
        res.logs.append(entry)
        bar.update(1)
        if on_step is not None:
            on_step(entry)

    try:
        for row in rows:
            res = RowResult(row)
            results.append(res)
            size = opts.size(row)
            res.size = size
            source, note = _object_source(row, opts)
            if row.hand == "icub" and not icub_ok:
                note = f"iCub rows need cyipopt/Ipopt: {icub_note}"
            if note:
                res.note = note
                for s in ("generate", "fit", "evaluate", "evaluate_checked")[:n_steps]:
                    log(res, StepLog(row.name, s, "unavailable", note=note))
                continue
            try:
                _run_row(res, row, source, size, out, state, opts, check_supported, bar, log)
            except (ValueError, OSError, _NotRun) as exc:  # a failed step: note it, go on
                res.note = str(exc) if isinstance(exc, _NotRun) else f"failed: {exc}"
                done = {entry.step for entry in res.logs}
                for s in ("generate", "fit", "evaluate", "evaluate_checked")[:n_steps]:
                    if s not in done:
                        log(res, StepLog(row.name, s, "unavailable", note=res.note))
    finally:
        bar.close()
    return results


class _NotRun(Exception):
    """A step without an up-to-date output in a ``report_only`` run."""


def _skip(step: _Step, opts: TableOptions) -> bool:
    """Whether ``step`` is up to date and not forced by ``--rerun`` (then ``step.why`` says
    why it runs)."""
    if opts.forced(step.step):
        step.why = "forced (--rerun)"
        return False
    return step.up_to_date()


def _require_run(opts: TableOptions, step: _Step) -> None:
    if opts.report_only:
        why = f" ({step.why})" if step.why else ""
        raise _NotRun(f"not run (--report-only): no up-to-date {step.step} output{why}")


def _run_row(res, row, source, size, out, state, opts, check_supported, bar, log) -> None:
    data = out / "data" / f"{row.name}.npz"
    model = out / "models" / f"{row.name}.json"
    gen_inputs = {
        "hand": row.hand,
        "object": row.object if not row.graspit else Path(source).name,
        "object_sha256": _sha256_file(Path(source)) if row.graspit else None,
        "size": size,
        "seed": opts.seed,
        "graspgmm": graspgmm.__version__,
    }
    step = _Step(state, row.name, "generate", data, gen_inputs)
    bar.set_description(f"{row.name}: generate")
    if _skip(step, opts):
        log(res, StepLog(row.name, "generate", "skipped", step.record["seconds"]))
    else:
        _require_run(opts, step)
        status = "redone" if step.why and step.why != "no manifest" else "ran"
        parts = data.with_name(data.name + ".parts")
        pending = state / f"{row.name}.generate.pending.json"
        if opts.forced("generate"):  # start over: no resuming from the forced run's parts
            pending.unlink(missing_ok=True)
        try:
            prev = json.loads(pending.read_text()) if pending.is_file() else {}
        except ValueError:
            prev = {}
        same = isinstance(prev, dict) and prev.get("inputs_sha256") == step.inputs_sha256
        if same and data.is_file() and not parts.exists() and not step.manifest.is_file():
            # Killed after the runner wrote the dataset, before the manifest: it is complete.
            step.done(data.stat().st_mtime - float(prev["started"]), {"grasps": None})
            log(res, StepLog(row.name, "generate", "skipped", step.record["seconds"]))
        else:
            if parts.is_dir() and not same:  # parts of other settings (or unknown): start over
                shutil.rmtree(parts)
            if not same:
                _write_json(pending, {"inputs_sha256": step.inputs_sha256, "started": time.time()})
            data.unlink(missing_ok=True)
            t0 = time.perf_counter()
            ds = _generate(row, source, size, data, opts)
            step.done(time.perf_counter() - t0, {"grasps": len(ds)})
            pending.unlink(missing_ok=True)
            log(res, StepLog(row.name, "generate", status, step.record["seconds"], step.why))

    lift_prune = opts.lift_prune_for(row)
    lift_hold = opts.lift_min_hold_for(row)
    lift_rounds = opts.lift_rounds_for(row)
    fit_inputs = {
        "dataset_sha256": _sha256_file(data),
        "components": opts.components,
        "success_queries": opts.success_queries if opts.components == "success" else None,
        "sigma": opts.sigma if opts.components == "success" else None,
        # 2: the success rule validates components and chooses sigma; 3: and prunes them by
        # their planned grasps' landings; 4: and chooses K and sigma together among the
        # best K (the fit is redone); 5: and scores sigma again when the prunings dropped
        # components.
        "success_rule": 5 if opts.components == "success" else None,
        "landing_queries": opts.landing_queries if opts.components == "success" else None,
        # Only when on, so that the manifests of fits without it stay valid.
        **({"lift_prune_queries": lift_prune} if lift_prune else {}),
        # Only when it is not the first bar (0.5), for the same reason.
        **({"lift_min_hold": lift_hold} if lift_prune and lift_hold != _FIRST_LIFT_BAR else {}),
        **({"lift_rounds": lift_rounds} if lift_prune and lift_rounds > _FIRST_LIFT_ROUNDS else {}),
        # The iCub rows' fits execute grasps against the superquadric's convex shape since
        # 17 Dec (the concave mesh before): older fits are redone, the Barrett rows' are not.
        **_contact_geometry(row),
        **({"lift_world": _LIFT_WORLD} if lift_prune else {}),
        "k_range": list(opts.k_range),
        "k_step": opts.k_step,
        "encoding": opts.encoding,
        "seed": opts.seed,
        "graspgmm": graspgmm.__version__,
    }
    step = _Step(state, row.name, "fit", model, fit_inputs)
    bar.set_description(f"{row.name}: fit")
    if _skip(step, opts):
        log(res, StepLog(row.name, "fit", "skipped", step.record["seconds"]))
    else:
        _require_run(opts, step)
        status = "redone" if step.why and step.why != "no manifest" else "ran"
        t0 = time.perf_counter()
        info = _fit(
            data,
            model,
            dataclasses.replace(
                opts,
                lift_prune_queries=lift_prune,
                lift_min_hold=lift_hold,
                lift_rounds=lift_rounds,
            ),
        )
        step.done(time.perf_counter() - t0, {"fit": info})
        log(res, StepLog(row.name, "fit", status, step.record["seconds"], step.why))
    fit_info = step.record.get("fit", {})

    checks: list[tuple[str, bool | None]] = [("evaluate", False if check_supported else None)]
    if check_supported:
        checks.append(("evaluate_checked", True))
    for name, check in checks:
        target = out / "eval" / (f"{row.name}.json" if not check else f"{row.name}.checked.json")
        eval_inputs = {
            "model_sha256": _sha256_file(model),
            "dataset_sha256": _sha256_file(data),
            "queries": opts.queries,
            "seed": opts.seed,
            "sigma": opts.sigma,
            "lift_queries": min(opts.lift_queries, opts.queries),
            # False and None (evaluate() without the option) are the same evaluation, so the
            # check-off step survives the option's arrival.
            "check_geometry": bool(check),
            "graspgmm": graspgmm.__version__,
            **_contact_geometry(row),
            **({"lift_world": _LIFT_WORLD} if min(opts.lift_queries, opts.queries) else {}),
        }
        step = _Step(state, row.name, name, target, eval_inputs)
        bar.set_description(f"{row.name}: {name}")
        if _skip(step, opts):
            log(res, StepLog(row.name, name, "skipped", step.record["seconds"]))
        elif check and opts.report_only:
            log(res, StepLog(row.name, name, "unavailable", note="not run (--report-only)"))
            continue
        else:
            _require_run(opts, step)
            status = "redone" if step.why and step.why != "no manifest" else "ran"
            t0 = time.perf_counter()
            _evaluate(model, data, target, opts, check)
            step.done(time.perf_counter() - t0)
            log(res, StepLog(row.name, name, status, step.record["seconds"], step.why))
        summary = _load_json(target, "evaluation")
        summary["k_rule"] = fit_info.get("rule")
        if check:
            res.checked = summary
        else:
            res.summary = summary
    res.core_batch_us = res.summary.get("core_batch_plan_us")


#: The lift bar of every fit before the bar was an option
#: (:data:`graspgmm.evaluation.DEFAULT_LIFT_MIN_HOLD`, then the only one).
_FIRST_LIFT_BAR = 0.5
#: Likewise the lift pruning's rounds (:data:`graspgmm.evaluation.DEFAULT_LIFT_ROUNDS`).
_FIRST_LIFT_ROUNDS = 1
#: Where a lift test runs, as a step input of the fits and evaluations that lift-test grasps:
#: since 18 Dec a fresh world per test (:class:`graspgmm.evaluation.LiftTest`), so that a
#: verdict no longer depends on the tests a worker ran before; steps made before are redone.
_LIFT_WORLD = "fresh per test"


def _contact_geometry(row: Row) -> dict:
    """The object shape grasps of ``row`` are executed against, as a step input, for the rows
    where it is not the concave mesh (:class:`graspgmm.evaluation.Executor`).

    The iCub rows also record the tolerances of the coarse hulls that bound the convex
    scene's distances (:data:`graspgmm.simulation.CONVEX_BOUND_TOLERANCE`) and shape the lift
    test's free body (:data:`graspgmm.evaluation.LIFT_HULL_TOLERANCE`, applied again after the
    erosion since 18 Dec): they change the closing steps and the lift's contacts slightly, so
    fits and evaluations made before are redone.
    """
    if row.hand != "icub":
        return {}
    from graspgmm.sim.lift import LIFT_HULL_TOLERANCE
    from graspgmm.sim.scene import CONVEX_BOUND_TOLERANCE

    return {
        "object_collision": "convex",
        "convex_bound_tolerance": CONVEX_BOUND_TOLERANCE,
        "lift_body_tolerance": LIFT_HULL_TOLERANCE,
    }


# ---------------------------------------------------------------- report


def _pct(x) -> str:
    return "–" if x is None else f"{100 * x:.1f}%"


def _interval_pct(lo, hi) -> str:
    """`` (81–94%)``, or nothing without an interval."""
    return "" if lo is None else f" ({100 * lo:.0f}–{100 * hi:.0f}%)"


def _num(x, fmt: str) -> str:
    return "–" if x is None else format(x, fmt)


def _lift_interval(summary: dict) -> list:
    """The Wilson 95% interval of a summary's lift rate, ``[low, high]``, or two Nones.

    Recomputed from the rate and its queries, so evaluations written before the summaries
    carried ``lift_rate_ci95`` get one too (the rate is a count over the queries)."""
    from graspgmm.evaluation.stats import rate_interval

    rate, n = summary.get("lift_rate"), summary.get("lift_queries")
    if rate is None or not n:
        return [None, None]
    return rate_interval(round(rate * n), n)


def table_records(results: Sequence[RowResult]) -> list[dict]:
    """One flat record per row (the CSV's columns, the JSON's objects)."""
    from graspgmm.evaluation.evaluate import PAPER_TABLE_I

    recs = []
    for r in results:
        s, c = r.summary or {}, r.checked or {}
        b = s.get("baseline") or {}
        p = PAPER_TABLE_I.get(r.row.paper) if r.row.paper else None
        t = s.get("plan_time_us") or {}
        lift_lo, lift_hi = _lift_interval(c)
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
            "queries": s.get("queries"),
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
        recs.append(_json_clean(rec))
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
        fit *= n_k(*DEFAULT_K_RANGE, DEFAULT_K_STEP) / n_k(*opts.k_range, opts.k_step)
    ev = parts[2] * DEFAULT_QUERIES / rec["queries"]
    if rec["seconds_evaluate_checked"] is not None:
        ev += rec["seconds_evaluate_checked"] * DEFAULT_QUERIES / rec["queries"]
    return float(gen + fit + ev)


def render_markdown(
    results: Sequence[RowResult], opts: TableOptions, *, check_supported: bool
) -> str:
    """The Table I section: settings, the paper's columns, the extra columns, notes."""
    recs = table_records(results)

    def paper(x, fmt):
        return "" if x is None else f" ({format(x, fmt)})"

    def ppct(x):
        return "" if x is None else f" ({100 * x:.0f}%)"

    comp = (
        f"K by grasp success on {opts.success_queries} queries per K (seed "
        f"{opts.seed + SUCCESS_SEED_OFFSET}), sweep K = {opts.k_range[0]}…{opts.k_range[1]} "
        f"step {opts.k_step}"
        if opts.components == "success"
        else f"K rule `{opts.components}`"
    )
    sizes = ", ".join(f"{r.row.name} {r.size}" for r in results if r.size)
    lines = [
        "## Table I (issue 6): `graspgmm table`",
        "",
        f"Written by `graspgmm table` ({time.strftime('%Y-%m-%d', time.gmtime())}). Settings: "
        f"{opts.queries} evaluation queries (seed {opts.seed}, "
        f"σ = {'by success' if opts.sigma is None else format(opts.sigma, 'g')}), "
        f"lift test on the first {opts.lift_queries} queries; {comp}; `{opts.encoding}` "
        f"encoding; generator sizes (lattice candidates, iCub IPOPT starts): {sizes}; "
        f"{opts.workers} worker(s).",
        "",
        "Our value first, the paper's in brackets. The paper's times (ms, ms²) are converted to "
        "µs and µs²; ours are single `Planner.plan` calls through Python.",
        "",
        "| " + " | ".join(MD_COLUMNS) + " |",
        "|" + "---|" * len(MD_COLUMNS),
    ]
    for rec in recs:
        lines.append(
            "| "
            + " | ".join(
                [
                    rec["row"],
                    f"{rec['robot']}/{rec['object']}",
                    _num(rec["training_size"], "d") + paper(rec["paper_training_size"], "d"),
                    _num(rec["quality_train"], ".4f") + paper(rec["paper_quality_train"], ".4f"),
                    _num(rec["components"], "d") + paper(rec["paper_components"], "d"),
                    _pct(rec["success"]) + ppct(rec["paper_success"]),
                    _num(rec["quality_result"], ".4f") + paper(rec["paper_quality_result"], ".4f"),
                    _num(rec["time_mean_us"], ".2f") + paper(rec["paper_time_mean_us"], ",.0f"),
                    _num(rec["time_var_us2"], ".3f") + paper(rec["paper_time_var_us2"], ",.0f"),
                ]
            )
            + " |"
        )
    lines += [
        "",
        "Beyond the paper: the check columns are issue 7's plan-time collision check "
        "(`evaluate(check_geometry=...)`; fallbacks: queries whose first plan collided, so "
        "that the planner tried further components, up to 4; the baseline's columns are the "
        "check-off evaluation's); robust success moves the "
        "object by 5 mm / 3° between planning and execution; the baseline replays the "
        "nearest training grasp; "
        '"core batch" is one `plan_batch` call over the queries divided by their number '
        "(Rust core on all cores, no per-call Python overhead).",
        "",
        "| " + " | ".join(MD_EXTRA_COLUMNS) + " |",
        "|" + "---|" * len(MD_EXTRA_COLUMNS),
    ]
    for rec in recs:
        lines.append(
            "| "
            + " | ".join(
                [
                    rec["row"],
                    f"{_pct(rec['success'])} / {_pct(rec['success_checked'])}",
                    f"{_pct(rec['collision_free'])} / {_pct(rec['collision_free_checked'])}",
                    _pct(rec["fallback_rate_checked"]),
                    f"{_pct(rec['force_closure'])} / {_pct(rec['force_closure_checked'])}",
                    f"{_pct(rec['robust_success'])} / {_pct(rec['robust_success_checked'])}",
                    f"{_pct(rec['lift_rate'])} / {_pct(rec['lift_rate_checked'])}"
                    + _interval_pct(
                        rec["lift_rate_checked_ci95_low"], rec["lift_rate_checked_ci95_high"]
                    ),
                    f"{_pct(rec['baseline_success'])} / {_pct(rec['baseline_robust_success'])}",
                    f"{_num(rec['time_mean_us'], '.2f')} / "
                    f"{_num(rec['time_mean_us_checked'], '.2f')}",
                    f"{_num(rec['core_batch_us'], '.3f')} / "
                    f"{_num(rec['core_batch_us_checked'], '.3f')}",
                    " / ".join(
                        _num(rec[k], ".0f")
                        for k in ("seconds_generate", "seconds_fit", "seconds_evaluate")
                    )
                    + (
                        f" + {rec['seconds_evaluate_checked']:.0f}"
                        if rec["seconds_evaluate_checked"] is not None
                        else ""
                    ),
                ]
            )
            + " |"
        )
    lines.append("")
    notes = []
    if not check_supported:
        notes.append(
            "The check-on columns are empty: `evaluate()` has no `check_geometry` option yet "
            "(issue 7); a rerun of `graspgmm table` once it has adds them without redoing the "
            "other steps."
        )
    for r in results:
        if r.note:
            notes.append(f"`{r.row.name}`: {r.note}")
    est = [
        (r.row.name, estimate_full_seconds(rec, opts, r.row))
        for r, rec in zip(results, recs, strict=True)
    ]
    est = [(n, e) for n, e in est if e is not None]
    if est:
        notes.append(
            "Linear extrapolation of the measured wall times to the default settings (lattice "
            "sizes of the rows, 3,000 queries, 300 success queries per K), same workers: "
            + ", ".join(f"{n} ≈ {e / 60:.0f} min" for n, e in est)
            + "."
        )
    if notes:
        lines += [*[f"* {n}" for n in notes], ""]
    lines += [
        "Reproduce (a rerun into the same folder skips every finished step; add "
        "`--rerun evaluate` to re-measure both evaluations with newer code from the same "
        "datasets and models):",
        "",
        "```",
        command_line([r.row for r in results], opts),
        "```",
        "",
        "Files of the run: `data/<row>.npz`, `models/<row>.json`, `eval/<row>.json` (and "
        "`<row>.checked.json`), `state/` (one manifest per step), `table.csv`, `table.json`.",
        "",
    ]
    return "\n".join(lines)


def command_line(rows: Sequence[Row], opts: TableOptions) -> str:
    """The ``graspgmm table`` command that reproduces ``opts`` on ``rows``."""
    args = ["graspgmm table --out DIR", f"--rows {','.join(r.name for r in rows)}"]
    defaults = TableOptions()
    flags = {
        "queries": "--queries",
        "starts": "--starts",
        "candidates": "--candidates",
        "candidates_scale": "--candidates-scale",
        "components": "--components",
        "success_queries": "--success-queries",
        "landing_queries": "--landing-queries",
        "lift_prune_queries": "--lift-prune-queries",
        "lift_min_hold": "--lift-min-hold",
        "lift_rounds": "--lift-rounds",
        "k_step": "--k-step",
        "encoding": "--encoding",
        "seed": "--seed",
        "sigma": "--sigma",
        "lift_queries": "--lift-queries",
    }
    for key, flag in flags.items():
        value = getattr(opts, key)
        if value != getattr(defaults, key):
            args.append(f"{flag} {value:g}" if isinstance(value, float) else f"{flag} {value}")
    if tuple(opts.k_range) != tuple(defaults.k_range):
        args.append(f"--k-range {opts.k_range[0]}:{opts.k_range[1]}")
    args.append(f"--workers {opts.workers}")
    return " ".join(args)


def splice_docs(doc: Path, section: str) -> None:
    """Put ``section`` between :data:`BEGIN_MARKER` and :data:`END_MARKER` of ``doc``.

    The rest of the file is kept byte for byte. Without markers the section is appended with
    them; a file with only one of them, or in the wrong order, is refused.

    Raises
    ------
    TableError
    """
    text = doc.read_text() if doc.is_file() else ""
    b, e = text.find(BEGIN_MARKER), text.find(END_MARKER)
    block = f"{BEGIN_MARKER}\n{section.rstrip()}\n{END_MARKER}"
    if b < 0 and e < 0:
        new = text.rstrip("\n") + ("\n\n" if text else "") + block + "\n"
    elif b < 0 or e < 0 or e < b or text.count(BEGIN_MARKER) > 1 or text.count(END_MARKER) > 1:
        raise TableError(f"{doc}: need exactly one {BEGIN_MARKER} before exactly one {END_MARKER}")
    else:
        new = text[:b] + block + text[e + len(END_MARKER) :]
    tmp = doc.with_name(f".{doc.name}.{os.getpid()}.tmp")
    tmp.write_text(new)
    os.replace(tmp, doc)


def write_outputs(
    out_dir: str | os.PathLike, results: Sequence[RowResult], opts: TableOptions
) -> list[Path]:
    """Write ``results.md``, ``table.csv`` and ``table.json`` into ``out_dir``."""
    out = Path(out_dir)
    recs = table_records(results)
    md = render_markdown(results, opts, check_supported=_evaluate_supports_check())
    (out / "results.md").write_text(md)
    with open(out / "table.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(recs[0]))
        w.writeheader()
        for rec in recs:
            w.writerow({k: "" if v is None else v for k, v in rec.items()})
    settings = asdict(opts)
    settings["graspit_dir"] = None if opts.graspit_dir is None else str(opts.graspit_dir)
    _write_json(out / "table.json", {"settings": _json_clean(settings), "rows": recs})
    return [out / "results.md", out / "table.csv", out / "table.json"]


# ---------------------------------------------------------------- CLI


def _k_range(text: str) -> tuple[int, int]:
    from graspgmm.commands.fit import _k_range as parse

    return parse(text)


def _components(text: str) -> str:
    if text in ("success", "auto", "cv", "bic") or (text.isdigit() and int(text) > 0):
        return text
    raise argparse.ArgumentTypeError(f"expected success, auto, cv, bic or K > 0, got {text!r}")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``graspgmm table``."""
    p.add_argument(
        "--out",
        type=Path,
        default=Path("table-out"),
        metavar="DIR",
        help="working folder: data/, models/, eval/, state/, results.md, table.csv, "
        "table.json (default table-out; created if missing, its parent must exist); a rerun "
        "resumes from it",
    )
    p.add_argument(
        "--rows",
        default="all",
        metavar="LIST",
        help="comma-separated rows or groups: all (default), table (Table I's six), "
        "icub, barrett (built-in objects), graspit, a row name such as "
        "barrett_shoe, or barrett_<built-in object>",
    )
    p.add_argument(
        "--queries",
        type=positive_int,
        default=DEFAULT_QUERIES,
        help=f"evaluation queries per row (default {DEFAULT_QUERIES})",
    )
    p.add_argument(
        "--starts",
        type=positive_int,
        default=None,
        help=f"IPOPT starts per iCub row (default {DEFAULT_STARTS})",
    )
    p.add_argument(
        "--candidates",
        type=positive_int,
        default=None,
        metavar="N",
        help="lattice candidates for every Barrett row, the Barrett generator's size "
        "knob (default: per row, 4,000-20,000)",
    )
    p.add_argument(
        "--candidates-scale",
        type=positive_float,
        default=1.0,
        metavar="F",
        help="factor on the rows' default candidates (default 1)",
    )
    p.add_argument(
        "--components",
        type=_components,
        default="success",
        metavar="success|auto|cv|bic|K",
        help="K rule (default success: every K of the sweep is evaluated in the "
        "simulator on --success-queries queries and the best kept)",
    )
    p.add_argument(
        "--success-queries",
        type=positive_int,
        default=DEFAULT_SUCCESS_QUERIES,
        help=f"queries per K with --components success (default {DEFAULT_SUCCESS_QUERIES})",
    )
    p.add_argument(
        "--landing-queries",
        type=nonneg_int,
        default=DEFAULT_LANDING_QUERIES,
        metavar="N",
        help="with --components success: queries per round of the landing pruning (the "
        "components whose planned grasps succeed less than 80%% of the time are dropped; "
        f"default {DEFAULT_LANDING_QUERIES}, 0: off)",
    )
    p.add_argument(
        "--lift-prune-queries",
        type=nonneg_int,
        default=None,
        metavar="N",
        help="with --components success: after the landing pruning, lift-test the planned "
        "grasps of N more held-out queries and drop the components whose grasps hold less "
        "often than --lift-min-hold (default: {barrett} on the Barrett rows, {icub} on the "
        "iCub rows, whose lift test is 3-4 times slower; 0: off)".format(
            **DEFAULT_LIFT_PRUNE_QUERIES
        ),
    )
    p.add_argument(
        "--lift-min-hold",
        type=fraction,
        default=None,
        metavar="F",
        help="with --components success: the share of a component's planned grasps that must "
        "hold in the lift pruning (default: 0.5 on the Barrett rows, 0.75 on the iCub rows)",
    )
    p.add_argument(
        "--lift-rounds",
        type=positive_int,
        default=None,
        metavar="N",
        help="with --components success: the lift pruning's most rounds, each on fresh "
        "queries and run only while the previous one dropped components (default: 1 on the "
        "Barrett rows, 2 on the iCub rows)",
    )
    p.add_argument(
        "--k-range",
        type=_k_range,
        default=DEFAULT_K_RANGE,
        metavar="LO:HI",
        help="sweep range of the K choice (default 10:160)",
    )
    p.add_argument(
        "--k-step", type=positive_int, default=DEFAULT_K_STEP, help="sweep step (default 10)"
    )
    p.add_argument(
        "--encoding",
        choices=graspgmm.ENCODINGS,
        default="rot6",
        help="orientation encoding (default rot6)",
    )
    p.add_argument("--seed", type=nonneg_int, default=0, help="seed of every step (default 0)")
    p.add_argument(
        "--sigma",
        type=positive_float,
        default=None,
        help="planner threshold (default: with --components success, chosen by success at "
        "the chosen K and stored in the model; else 1)",
    )
    p.add_argument(
        "--lift-queries",
        type=nonneg_int,
        default=DEFAULT_LIFT_QUERIES,
        help=f"lift-tested queries per evaluation (default {DEFAULT_LIFT_QUERIES}; "
        "≈ 0.5 s each per method)",
    )
    p.add_argument(
        "--workers",
        type=positive_int,
        default=os.cpu_count() or 1,
        help="worker processes for every step (default: all cores); results do not depend on it",
    )
    p.add_argument(
        "--graspit-dir",
        type=Path,
        default=None,
        metavar="DIR",
        help="folder of the GraspIt! STL files (default ../shared/objects/graspit "
        "beside the repository; its rows are skipped with a note when missing)",
    )
    p.add_argument(
        "--write-docs",
        action="store_true",
        help="copy the section into docs/results.md between the table markers",
    )
    p.add_argument(
        "--docs",
        type=Path,
        default=None,
        metavar="FILE",
        help="the file --write-docs edits (default: the repository's docs/results.md)",
    )
    p.add_argument(
        "--report-only",
        action="store_true",
        help="run no step: write the table from what --out already holds",
    )
    p.add_argument(
        "--rerun",
        type=_rerun,
        default=(),
        metavar="STEP",
        help="run STEP again in every selected row even when its output is up to date, and "
        "every step after it (steps: " + ", ".join(STEPS) + "; e.g. --rerun evaluate "
        "re-measures both evaluations with the installed code after an upgrade, from the "
        "folder's datasets and models); finished steps are otherwise skipped whatever the "
        "code version",
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def _rerun(text: str) -> tuple[str, ...]:
    steps = tuple(s.strip() for s in text.split(",") if s.strip())
    bad = [s for s in steps if s not in STEPS]
    if bad or not steps:
        raise argparse.ArgumentTypeError(f"expected steps among {', '.join(STEPS)}, got {text!r}")
    return steps


def options_from_args(args: argparse.Namespace) -> TableOptions:
    """:class:`TableOptions` from the parsed CLI options."""
    return TableOptions(
        queries=args.queries,
        starts=args.starts,
        candidates=args.candidates,
        candidates_scale=args.candidates_scale,
        components=args.components,
        success_queries=args.success_queries,
        landing_queries=args.landing_queries,
        lift_prune_queries=args.lift_prune_queries,
        lift_min_hold=args.lift_min_hold,
        lift_rounds=args.lift_rounds,
        k_range=tuple(args.k_range),
        k_step=args.k_step,
        encoding=args.encoding,
        seed=args.seed,
        sigma=args.sigma,
        lift_queries=args.lift_queries,
        workers=args.workers,
        graspit_dir=args.graspit_dir if args.graspit_dir is not None else default_graspit_dir(),
        progress=not args.no_progress,
        report_only=args.report_only,
        rerun=tuple(args.rerun),
    )


def run_cli(args: argparse.Namespace) -> int:
    """The ``graspgmm table`` handler: exit 0, or 1 when a selected row could not run.

    The working folder and, with ``--write-docs``, the docs file are checked before any row
    runs."""
    from graspgmm.outputs import check_dir, check_file

    rows = resolve_rows(args.rows)
    opts = options_from_args(args)
    if opts.components.isdigit() and int(opts.components) < 1:
        raise TableError("--components must be >= 1")
    check_dir(args.out, "table folder")
    doc = None
    if args.write_docs:
        doc = args.docs if args.docs is not None else _repo_root() / "docs" / "results.md"
        check_file(doc, "docs file")
    results = build_table(args.out, rows, opts)
    written = write_outputs(args.out, results, opts)
    if doc is not None:
        splice_docs(doc, (Path(args.out) / "results.md").read_text())
        written.append(doc)
    for r in results:
        s = r.summary
        runs = ", ".join(f"{x.step} {x.status}" for x in r.logs)
        line = (
            f"{r.row.name}: success {_pct(s['success_rate'])}, K = {s['components']} ({runs})"
            if s
            else f"{r.row.name}: {r.note}"
        )
        print(line)
    print("wrote " + ", ".join(str(w) for w in written))
    return 1 if any(r.note.startswith("failed") for r in results) else 0
