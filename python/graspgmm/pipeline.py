"""Generate -> fit -> evaluate as one function, each step resumable.

:func:`run_pipeline` runs the library's own code for one hand and object:

1. **generate**: the task of :func:`graspgmm.generation.tasks.build_task`, run by
   :func:`graspgmm.generation.runner.run` (resumable by chunks);
2. **fit**: :func:`graspgmm.fitting.export.fit_dataset`, then with ``components="success"``
   K, σ and the components chosen by simulated success
   (:func:`graspgmm.selection.fit_model_by_success`);
3. **evaluate**: :func:`graspgmm.evaluation.evaluate.evaluate`, once per
   :class:`EvalSettings` (the geometry check off, on, or both).

Resuming
--------
Each step writes a manifest ``STATE/<name>.<step>.json`` holding the SHA-256 of its inputs (the
settings that change its output and the hashes of its input files) and of its output. A step is
skipped when its output exists, the manifest's input hash equals the current one and the
output's hash equals the recorded one. A changed or damaged output, or an unreadable manifest,
makes the step run again; fitting is deterministic, so a refit of a damaged model writes the
same file and the evaluation after it is still skipped. A generation killed half-way resumes
from its finished chunks; a parts folder left by other settings is removed.

The inputs are settings and files, not the code: after an upgrade, finished steps are still
skipped. ``rerun=(STEP,)`` forces ``STEP`` and every step after it (:data:`STEPS` order); a
forced generation starts over. A manifest of another format (:data:`MANIFEST_VERSION`) is
refused with :class:`ManifestVersionError`. Each manifest records the git commit of the code
that ran the step (``code_commit``) when the package runs from a git checkout.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

import graspgmm
from graspgmm.console import stdout_to_stderr
from graspgmm.errors import TooFewGraspsError
from graspgmm.fitting.em import DEFAULT_N_INIT, DEFAULT_REG_COVAR
from graspgmm.fitting.features import DEFAULT_ENCODING
from graspgmm.outputs import json_clean, sha256_file, write_json
from graspgmm.parallel import reused_pools
from graspgmm.selection import (
    DEFAULT_SUCCESS_K_RANGE,
    DEFAULT_SUCCESS_K_STEP,
    DEFAULT_SUCCESS_QUERIES,
    SUCCESS_SEED,
)
from graspgmm.trust_radii import DEFAULT_TRUST_MIN_SUCCESS, trust_radii

if TYPE_CHECKING:
    from graspgmm.generation.tasks import GenerationSpec

__all__ = [
    "MANIFEST_VERSION",
    "STEPS",
    "EvalSettings",
    "FitSettings",
    "ManifestVersionError",
    "NotRun",
    "PipelineError",
    "PipelinePaths",
    "PipelineResult",
    "Step",
    "StepLog",
    "code_commit",
    "run_pipeline",
    "sha256_json",
]

#: Format of the step manifests; a manifest of another format is refused.
MANIFEST_VERSION = "graspgmm-pipeline-2"
#: The steps, in order (``rerun=(STEP,)`` forces ``STEP`` and those after it).
STEPS = ("generate", "fit", "evaluate", "evaluate_checked")


class PipelineError(ValueError):
    """Bad pipeline settings, or a step whose output cannot be used."""


class ManifestVersionError(PipelineError):
    """A step manifest written in another format than :data:`MANIFEST_VERSION`."""


class NotRun(PipelineError):
    """A step without an up-to-date output in a ``report_only`` run."""


# ---------------------------------------------------------------- files and hashes


def sha256_json(obj) -> str:
    """SHA-256 (hex) of ``obj`` as JSON with sorted keys."""
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()


def _repo_root() -> Path:
    return Path(__file__).resolve().parents[2]


def code_commit() -> str | None:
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


# ---------------------------------------------------------------- steps


@dataclass
class StepLog:
    """What happened to one step.

    Attributes
    ----------
    name, step : str
        The run's name (a table row) and the step of :data:`STEPS`.
    status : str
        ``ran``, ``skipped`` (output up to date), ``redone`` (output changed or damaged, or
        forced, run again) or ``unavailable`` (not run: see ``note``).
    seconds : float or None
        Wall time of the run that produced the output (also for skipped steps).
    note : str
    """

    name: str
    step: str
    status: str
    seconds: float | None = None
    note: str = ""


class Step:
    """One resumable step: an output file and a manifest with input and output hashes.

    Parameters
    ----------
    state_dir : path
        Folder of the manifests.
    name, step : str
    output : path
    inputs : dict
        Everything that changes the output (JSON-serialisable after :func:`json_clean`).
    """

    def __init__(self, state_dir: Path, name: str, step: str, output: Path, inputs: dict) -> None:
        self.manifest = Path(state_dir) / f"{name}.{step}.json"
        self.name, self.step, self.output = name, step, Path(output)
        self.inputs = json_clean(inputs)
        self.inputs_sha256 = sha256_json(self.inputs)
        self.record: dict | None = None
        self.why = ""

    def up_to_date(self) -> bool:
        """Whether the output exists, matches its manifest and the manifest these inputs.

        Raises
        ------
        ManifestVersionError
            The manifest was written in another format.
        """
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
        if rec.get("version") != MANIFEST_VERSION:
            raise ManifestVersionError(
                f"{self.manifest} is a manifest of format {rec.get('version')!r}, not "
                f"{MANIFEST_VERSION!r}: redo the steps with --rerun generate, or use a new --out"
            )
        if rec["inputs_sha256"] != self.inputs_sha256:
            self.why = "inputs changed"
            return False
        if not self.output.is_file():
            self.why = f"{self.output.name} is missing"
            return False
        if sha256_file(self.output) != rec["output_sha256"]:
            self.why = f"{self.output.name} differs from the file this step wrote (damaged?)"
            return False
        self.record = rec
        return True

    @property
    def status(self) -> str:
        """``ran`` for a first run, ``redone`` when an output or manifest was there."""
        return "redone" if self.why and self.why != "no manifest" else "ran"

    def done(self, seconds: float, extra: dict | None = None) -> None:
        """Record the finished output in the manifest."""
        rec = {
            "name": self.name,
            "step": self.step,
            "output": self.output.name,
            "inputs": self.inputs,
            "inputs_sha256": self.inputs_sha256,
            "output_sha256": sha256_file(self.output),
            "seconds": float(seconds),
            "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "version": MANIFEST_VERSION,
            "code_commit": code_commit(),
        }
        rec.update(json_clean(extra or {}))
        write_json(self.manifest, rec)
        self.record = rec


# ---------------------------------------------------------------- settings


@dataclass(frozen=True)
class FitSettings:
    """Settings of the fit step.

    Attributes
    ----------
    components : str
        ``success`` (K, σ and components by simulated success), ``auto``, ``cv``, ``bic`` or
        an integer K.
    k_range, k_step : (int, int), int
        The sweep.
    encoding : str
    seed : int
        Seed of EM.
    success_queries : int
        Queries per K with ``components="success"``.
    success_seed : int
        Seed of those queries (not the evaluation's).
    sigma : float or None
        With ``components="success"``: None chooses σ by success, a number fixes it.
    landing_queries, lift_prune_queries : int
        Queries of the landing and lift prunings (0: off).
    lift_min_hold : float or None
    lift_rounds : int or None
        The lift pruning's bar and rounds (None: the hand's, :mod:`graspgmm.selection`).
    geometry : bool
        The model carries the hand and object geometry, so that its planner checks its
        placements (and the success rule scores with the check on).
    workers : int
    progress : bool
    restarts, reg_covar : int, float
        EM restarts per K and the covariance regularization (normalized units).
    hand : str or None
        Refuse a dataset of any other hand.
    validate : bool
        With ``components="success"``: drop the components whose mean grasp fails.
    trust_samples : int
        Last, grow per-component trust radii with this many grasps per component and radius
        (:func:`graspgmm.trust_radii.trust_radii`; 0: off, one σ for all).
    trust_min_success : float
        The share of those grasps that must pass (and hold) for a radius to be trusted.
    trust_landing_queries : int
        Then held-out queries per round whose landings step radii back (0: off).
    """

    components: str = "success"
    k_range: tuple[int, int] = DEFAULT_SUCCESS_K_RANGE
    k_step: int = DEFAULT_SUCCESS_K_STEP
    encoding: str = DEFAULT_ENCODING
    seed: int = 0
    success_queries: int = DEFAULT_SUCCESS_QUERIES
    success_seed: int = SUCCESS_SEED
    sigma: float | None = None
    landing_queries: int = 0
    lift_prune_queries: int = 0
    lift_min_hold: float | None = None
    lift_rounds: int | None = None
    geometry: bool = False
    workers: int = 1
    progress: bool = False
    restarts: int = DEFAULT_N_INIT
    reg_covar: float = DEFAULT_REG_COVAR
    hand: str | None = None
    validate: bool = True
    trust_samples: int = 0
    trust_min_success: float = DEFAULT_TRUST_MIN_SUCCESS
    trust_landing_queries: int = 0

    def inputs(self) -> dict:
        """The settings that change the model, for the manifest."""
        success = self.components == "success"
        out = {
            "components": self.components,
            "k_range": list(self.k_range),
            "k_step": self.k_step,
            "encoding": self.encoding,
            "seed": self.seed,
            "geometry": self.geometry,
        }
        # Only when they differ from the defaults, so a table run's manifests name what it set.
        if (self.restarts, self.reg_covar) != (DEFAULT_N_INIT, DEFAULT_REG_COVAR):
            out.update(restarts=self.restarts, reg_covar=self.reg_covar)
        if success and not self.validate:
            out["validate"] = False
        if self.trust_samples:
            out.update(trust_samples=self.trust_samples, trust_min_success=self.trust_min_success)
            if self.trust_landing_queries:
                out["trust_landing_queries"] = self.trust_landing_queries
        if success:
            out.update(
                success_queries=self.success_queries,
                success_seed=self.success_seed,
                sigma=self.sigma,
                landing_queries=self.landing_queries,
                lift_prune_queries=self.lift_prune_queries,
                lift_min_hold=self.lift_min_hold if self.lift_prune_queries else None,
                lift_rounds=self.lift_rounds if self.lift_prune_queries else None,
            )
        return out


@dataclass(frozen=True)
class EvalSettings:
    """Settings of one evaluation step.

    Attributes
    ----------
    queries, seed : int
    sigma : float or None
        None: the model's σ (or 1).
    lift_queries : int
        Queries run through the lift test (at most ``queries``).
    check_geometry : bool
        The planner's plan-time geometry check.
    core_batch : bool
        Also time one ``plan_batch`` call (``core_batch_plan_us`` in the summary).
    workers : int
    validated_baseline : bool
        Also judge the nearest validated training grasp (``validated_baseline`` in the
        summary; about 24 executions per training grasp).
    """

    queries: int = 3000
    seed: int = 0
    sigma: float | None = None
    lift_queries: int = 100
    check_geometry: bool = False
    core_batch: bool = True
    workers: int = 1
    validated_baseline: bool = False

    @property
    def step(self) -> str:
        """``evaluate`` or ``evaluate_checked``."""
        return "evaluate_checked" if self.check_geometry else "evaluate"

    def inputs(self) -> dict:
        """The settings that change the summary, for the manifest."""
        return {
            "queries": self.queries,
            "seed": self.seed,
            "sigma": self.sigma,
            "lift_queries": min(self.lift_queries, self.queries),
            "check_geometry": self.check_geometry,
            # Only when on: a manifest written before this option stays up to date.
            **({"validated_baseline": True} if self.validated_baseline else {}),
        }


@dataclass(frozen=True)
class PipelinePaths:
    """Where a pipeline writes: the dataset, the model, the evaluations and the manifests.

    ``evaluations`` maps a step name (``evaluate``, ``evaluate_checked``) to its summary file.
    """

    dataset: Path
    model: Path
    state: Path
    evaluations: dict[str, Path] = field(default_factory=dict)

    @classmethod
    def in_folder(cls, out: str | os.PathLike, name: str) -> PipelinePaths:
        """The table's layout: ``data/NAME.npz``, ``models/NAME.json``, ``eval/NAME.json``
        (``NAME.checked.json``), ``state/``."""
        out = Path(out)
        return cls(
            out / "data" / f"{name}.npz",
            out / "models" / f"{name}.json",
            out / "state",
            {
                "evaluate": out / "eval" / f"{name}.json",
                "evaluate_checked": out / "eval" / f"{name}.checked.json",
            },
        )


@dataclass
class PipelineResult:
    """The outcome of :func:`run_pipeline`.

    Attributes
    ----------
    logs : list of StepLog
    grasps : int or None
        Grasps in the dataset (None when unknown).
    fit : dict
        The fit step's record (``k``, ``rule``, and the success rule's choices).
    fit_result : graspgmm.fitting.export.FitResult or None
        The sweep, when the fit ran in this call (None when skipped).
    summaries : dict of str to dict
        The evaluation summaries by step name.
    """

    logs: list[StepLog] = field(default_factory=list)
    grasps: int | None = None
    fit: dict = field(default_factory=dict)
    fit_result: object | None = None
    summaries: dict[str, dict] = field(default_factory=dict)


# ---------------------------------------------------------------- the steps' work


def generate(spec: GenerationSpec, size: int, out: Path, seed: int, workers: int, *, desc: str):
    """Generate ``size`` work items of ``spec`` into ``out``; returns the dataset."""
    from graspgmm.generation.runner import run
    from graspgmm.generation.tasks import build_task, chunk_size

    task = build_task(spec, size)
    return run(
        task,
        size,
        out,
        seed,
        workers,
        chunk_size=chunk_size(spec.hand),
        progress=False,
        desc=desc,
    )


def fit_sweep(ds, data: Path, settings: FitSettings):
    """The K sweep (or the given K) of ``settings`` on the dataset ``ds`` read from ``data``,
    with the hand and object geometry when ``settings.geometry``; returns the FitResult.

    Raises
    ------
    graspgmm.errors.FittingError
        Bad data or options, or a geometry that cannot be exported.
    """
    from graspgmm.errors import FittingError
    from graspgmm.fitting.export import fit_dataset

    if not (settings.reg_covar > 0 and np.isfinite(settings.reg_covar)):
        raise FittingError(f"reg_covar must be a positive number, got {settings.reg_covar}")
    success = settings.components == "success"
    result = fit_dataset(
        ds,
        components="auto" if success else settings.components,
        k_range=tuple(settings.k_range),
        k_step=settings.k_step,
        encoding=settings.encoding,
        hand=settings.hand,
        seed=settings.seed,
        n_init=settings.restarts,
        reg_covar=settings.reg_covar,
        workers=settings.workers,
        progress=settings.progress,
        dataset_sha256=sha256_file(data),
    )
    # After the fit, so that bad options fail before any mesh work.
    if settings.geometry:
        from graspgmm.scenario import geometry_for_metadata

        try:
            result.geometry = geometry_for_metadata(ds.metadata)
        except (ValueError, OSError) as exc:
            raise FittingError(
                f"cannot export the hand and object geometry ({exc}); fit without it "
                "(graspgmm fit --no-geometry)"
            ) from None
        result.model = result.model_for(result.k, result.rule)
    return result


@reused_pools()  # the selection's dozens of execution batches share one worker pool
def fit(data: Path, out: Path, settings: FitSettings) -> tuple[dict, object]:
    """Fit the model of the dataset ``data`` into ``out``; returns (record, FitResult)."""
    from graspgmm.dataset import GraspDataset

    ds = GraspDataset.load(data)
    if len(ds) == 0:
        raise TooFewGraspsError(f"{data} holds no grasps; generate more candidates")
    success = settings.components == "success"
    t0 = time.perf_counter()
    result = fit_sweep(ds, data, settings)
    # Wall time per phase: a profile for the manifest, never in the model.
    phases = {"sweep": time.perf_counter() - t0}
    info: dict = {"k": int(result.k), "rule": result.rule}
    model = result.model
    if success:
        from graspgmm.selection import SIGMA_GRID, fit_model_by_success

        k, scores, model = fit_model_by_success(
            result,
            data,
            sigmas=SIGMA_GRID if settings.sigma is None else None,
            landing_queries=settings.landing_queries,
            lift_queries=settings.lift_prune_queries,
            lift_min_hold=settings.lift_min_hold,
            lift_rounds=settings.lift_rounds,
            queries=settings.success_queries,
            seed=settings.success_seed,
            workers=settings.workers,
            sigma=settings.sigma,
            progress=settings.progress,
            validate=settings.validate,
            timings=phases,
        )
        md = model.metadata
        info = {"k": int(k), "rule": "success", "k_auto": int(result.k)}
        info["scores"] = {str(kk): float(v) for kk, v in sorted(scores.items())}
        info["components_kept"] = int(model.n_components)
        if settings.landing_queries:
            info["landing"] = md["components_landing"]["rounds"]
        if settings.lift_prune_queries:
            info["lift_pruning"] = md["components_lift"]["rounds"]
        if settings.sigma is None:
            ss = md["sigma_success"]
            info["k_sigma"] = result.base_metadata["k_sigma"]
            info["sigma"] = float(md["planner_sigma"])
            pairs = sorted(zip(ss["sigmas"], ss["success"], strict=True))
            info["sigma_scores"] = {f"{sg:g}": float(v) for sg, v in pairs}
            if "sigma_pruned" in md:
                info["sigma_pruned"] = md["sigma_pruned"]
    if settings.trust_samples:
        t0 = time.perf_counter()
        model, _ = trust_radii(
            model,
            data,
            samples=settings.trust_samples,
            min_success=settings.trust_min_success,
            landing_queries=settings.trust_landing_queries,
            workers=settings.workers,
            progress=settings.progress,
        )
        info["trust_radii"] = model.metadata["component_sigma"]
        phases["trust_radii"] = time.perf_counter() - t0
    info["encoding"] = result.encoding
    info["seconds_by_phase"] = {k: round(v, 3) for k, v in phases.items()}
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.stem}.{os.getpid()}.tmp.json")
    model.save(tmp)
    os.replace(tmp, out)
    return info, result


def core_batch_us(model_path: Path, data: Path, n: int, seed: int, check: bool) -> float:
    """Per-plan time (µs) of one ``plan_batch`` call over ``n`` poses around the training
    poses (Rust core, all cores, no per-call Python overhead); best of 3.

    With ``check`` the planner runs the plan-time geometry check, the model carrying its
    dataset's geometry as :func:`graspgmm.evaluation.evaluate.evaluate` gives it.
    """
    from scipy.spatial.transform import Rotation

    from graspgmm.dataset import GraspDataset

    ds = GraspDataset.load(data)
    if check:
        from graspgmm.scenario import geometry_for_metadata

        model = graspgmm.GmmModel.load(model_path)
        if model.geometry is None:
            model = model.with_geometry(geometry_for_metadata(ds.metadata))
        planner = graspgmm.Planner(model, check_geometry=True)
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


@reused_pools()
def evaluate(model: Path, data: Path, out: Path, settings: EvalSettings) -> dict:
    """Evaluate ``model`` and write its summary to ``out``; returns the summary."""
    from graspgmm.evaluation.evaluate import evaluate as run_evaluation

    res = run_evaluation(
        model,
        dataset=data,
        queries=settings.queries,
        seed=settings.seed,
        sigma=settings.sigma,
        workers=settings.workers,
        progress=False,
        lift_queries=min(settings.lift_queries, settings.queries),
        check_geometry=settings.check_geometry,
        validated_baseline=settings.validated_baseline,
    )
    summary = json_clean(res["summary"])
    if settings.core_batch:
        summary["core_batch_plan_us"] = core_batch_us(
            model, data, settings.queries, settings.seed, settings.check_geometry
        )
    write_json(out, summary)
    return summary


# ---------------------------------------------------------------- the pipeline


def _load_json(path: Path, what: str) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise PipelineError(f"cannot read the {what} {path}: {exc}") from None


def hand_lift_inputs(hand) -> dict:
    """``{"lift": {...}}`` when ``hand``'s file sets a ``[lift]`` squeeze, else ``{}``: it
    changes every lift test, so the fit's and the evaluations' inputs carry it (and the
    manifests of hands without one stay valid)."""
    from graspgmm.hands import HandError, get_hand

    try:
        d = get_hand(str(hand)).defaults
    except HandError:
        return {}
    squeeze = {k: v for k, v in (("force", d.lift_force), ("torque", d.lift_torque)) if v}
    return {"lift": squeeze} if squeeze else {}


def _forced(rerun: Sequence[str], step: str) -> bool:
    i = STEPS.index(step)
    return any(STEPS.index(s) <= i for s in rerun)


def run_pipeline(
    name: str,
    spec: GenerationSpec,
    size: int,
    paths: PipelinePaths,
    *,
    fit_settings: FitSettings,
    evaluations: Sequence[EvalSettings] = (),
    seed: int = 0,
    workers: int = 1,
    generate_inputs: dict | None = None,
    rerun: Sequence[str] = (),
    report_only: bool = False,
    quiet: bool = True,
    on_step: Callable[[StepLog], None] | None = None,
    on_start: Callable[[str], None] | None = None,
) -> PipelineResult:
    """Generate, fit and evaluate one hand and object, skipping the steps that are up to date.

    Parameters
    ----------
    name : str
        Names the manifests (``STATE/<name>.<step>.json``).
    spec : GenerationSpec
    size : int
        Work items of the generator (lattice candidates, IPOPT starts).
    paths : PipelinePaths
    fit_settings : FitSettings
    evaluations : sequence of EvalSettings
        One evaluation step each; none: the pipeline ends with the model.
    seed, workers : int
        The generator's.
    generate_inputs : dict, optional
        Entries that replace or add to the spec's fields in the generation step's inputs (e.g.
        a mesh file's name and hash in place of its path, so that a folder can move).
    rerun : sequence of str
        Steps to run even when up to date, with every step after them.
    report_only : bool
        Run no step: a step without an up-to-date output raises :class:`NotRun`, except an
        evaluation after the first, which is logged ``unavailable``.
    quiet : bool
        Send PyBullet's output on file descriptor 1 to stderr.
    on_step : callable, optional
        Called with each :class:`StepLog` once the step is done or skipped.
    on_start : callable, optional
        Called with the step's name before it is checked.

    Returns
    -------
    PipelineResult

    Raises
    ------
    PipelineError
        Bad settings, an unusable output, a step not run with ``report_only``, or a manifest
        of another format (:class:`ManifestVersionError`).
    """
    bad = [s for s in rerun if s not in STEPS]
    if bad:
        raise PipelineError(f"unknown step {bad[0]!r} to rerun; steps: {', '.join(STEPS)}")
    if rerun and report_only:
        raise PipelineError("--rerun runs steps, --report-only runs none: choose one")
    res = PipelineResult()

    def log(entry: StepLog) -> None:
        res.logs.append(entry)
        if on_step is not None:
            on_step(entry)

    def start(step: str) -> None:
        if on_start is not None:
            on_start(step)

    def should_run(step: Step) -> bool:
        if _forced(rerun, step.step):
            step.why = "forced (--rerun)"
            return True
        if step.up_to_date():
            log(StepLog(name, step.step, "skipped", step.record["seconds"]))
            return False
        if report_only:
            why = f" ({step.why})" if step.why else ""
            raise NotRun(f"not run (--report-only): no up-to-date {step.step} output{why}")
        return True

    paths.state.mkdir(parents=True, exist_ok=True)
    data, model = paths.dataset, paths.model
    gen_inputs = {
        "spec": {**spec.__dict__, **(generate_inputs or {})},
        "size": int(size),
        "seed": int(seed),
        "graspgmm": graspgmm.__version__,
    }
    step = Step(paths.state, name, "generate", data, gen_inputs)
    start("generate")
    if should_run(step):
        status = step.status
        parts = data.with_name(data.name + ".parts")
        pending = paths.state / f"{name}.generate.pending.json"
        if _forced(rerun, "generate"):  # start over: no resuming from the forced run's parts
            pending.unlink(missing_ok=True)
        try:
            prev = json.loads(pending.read_text()) if pending.is_file() else {}
        except ValueError:
            prev = {}
        same = isinstance(prev, dict) and prev.get("inputs_sha256") == step.inputs_sha256
        if same and data.is_file() and not parts.exists() and not step.manifest.is_file():
            # Killed after the runner wrote the dataset, before the manifest: it is complete.
            step.done(data.stat().st_mtime - float(prev["started"]), {"grasps": None})
            log(StepLog(name, "generate", "skipped", step.record["seconds"]))
        else:
            if parts.is_dir() and not same:  # parts of other settings (or unknown): start over
                shutil.rmtree(parts)
            if not same:
                write_json(pending, {"inputs_sha256": step.inputs_sha256, "started": time.time()})
            data.parent.mkdir(parents=True, exist_ok=True)
            data.unlink(missing_ok=True)
            t0 = time.perf_counter()
            with stdout_to_stderr(quiet):
                ds = generate(spec, int(size), data, seed, workers, desc=name)
            step.done(time.perf_counter() - t0, {"grasps": len(ds)})
            pending.unlink(missing_ok=True)
            log(StepLog(name, "generate", status, step.record["seconds"], step.why))
    res.grasps = step.record.get("grasps")

    lift_inputs = hand_lift_inputs(spec.hand)
    fit_inputs = {
        "dataset_sha256": sha256_file(data),
        **fit_settings.inputs(),
        **lift_inputs,
        "graspgmm": graspgmm.__version__,
    }
    step = Step(paths.state, name, "fit", model, fit_inputs)
    start("fit")
    if should_run(step):
        status = step.status
        t0 = time.perf_counter()
        with stdout_to_stderr(quiet):
            info, res.fit_result = fit(data, model, fit_settings)
        step.done(time.perf_counter() - t0, {"fit": info})
        log(StepLog(name, "fit", status, step.record["seconds"], step.why))
    res.fit = step.record.get("fit", {})

    for i, ev in enumerate(evaluations):
        target = paths.evaluations[ev.step]
        eval_inputs = {
            "model_sha256": sha256_file(model),
            "dataset_sha256": sha256_file(data),
            **ev.inputs(),
            **lift_inputs,
            "graspgmm": graspgmm.__version__,
        }
        step = Step(paths.state, name, ev.step, target, eval_inputs)
        start(ev.step)
        try:
            run_it = should_run(step)
        except NotRun as exc:
            if i == 0:
                raise
            log(StepLog(name, ev.step, "unavailable", note=str(exc)))
            continue
        if run_it:
            status = step.status
            t0 = time.perf_counter()
            with stdout_to_stderr(quiet):
                evaluate(model, data, target, ev)
            step.done(time.perf_counter() - t0)
            log(StepLog(name, ev.step, status, step.record["seconds"], step.why))
        res.summaries[ev.step] = _load_json(target, "evaluation")
    return res
