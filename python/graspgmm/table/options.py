"""The settings of a table run, and the pipeline settings they give each row."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from graspgmm.pipeline import STEPS, EvalSettings, FitSettings
from graspgmm.selection import (
    DEFAULT_LANDING_QUERIES,
    DEFAULT_SUCCESS_K_RANGE,
    DEFAULT_SUCCESS_K_STEP,
    DEFAULT_SUCCESS_QUERIES,
    lift_prune_queries_for,
)
from graspgmm.table.rows import DEFAULT_STARTS, Row

__all__ = [
    "DEFAULT_LIFT_QUERIES",
    "DEFAULT_QUERIES",
    "TableOptions",
    "repo_root",
]

#: Evaluation queries per row, as the paper's Table I.
DEFAULT_QUERIES = 3000
#: Queries of the evaluation's lift test per row.
DEFAULT_LIFT_QUERIES = 100


def repo_root() -> Path:
    """The repository this package runs from (when it runs from a checkout)."""
    return Path(__file__).resolve().parents[3]


@dataclass
class TableOptions:
    """Settings of a table run (the CLI's options).

    Attributes
    ----------
    queries : int
        Evaluation queries per row.
    starts : int or None
        IPOPT starts per iCub row (default: the row's).
    candidates : int or None
        Lattice candidates for every Barrett row (default: the row's own).
    candidates_scale : float
        Factor on the Barrett rows' default candidates (ignored with ``candidates``).
    components : str
        ``success``, ``auto``, ``cv``, ``bic`` or an integer K.
    success_queries : int
        Queries per K with ``components="success"``.
    landing_queries : int
        With ``components="success"``: queries per round of the landing pruning; 0 skips it.
    lift_prune_queries : int or None
        With ``components="success"``: queries of the lift pruning; 0 skips it; None: the
        hand file's ``[fit] lift_prune_queries`` (:meth:`lift_prune_for`).
    lift_min_hold : float or None
        The lift pruning's bar; None: the hand's (:meth:`lift_min_hold_for`).
    lift_rounds : int or None
        The lift pruning's most rounds; None: the hand's (:meth:`lift_rounds_for`).
    k_range, k_step : (int, int), int
        The sweep of the K choice.
    encoding : str
    seed : int
        Seed of generation, fitting and evaluation.
    sigma : float or None
        The planner's threshold; None: with ``components="success"``, chosen by success at the
        chosen K and carried by the model, else 1.
    lift_queries : int
        Queries run through the lift test in each evaluation.
    validated_baseline : bool
        The checked evaluation also judges the nearest validated training grasp.
    trust_samples : int
        Last step of the fit: per-component trust radii from this many grasps per component
        and radius (0: off, one σ).
    workers : int
    graspit_dir : Path or None
    progress : bool
    report_only : bool
        Run no step: report what the folder holds (steps without an up-to-date output are
        left out, with a note).
    rerun : tuple of str
        Steps of :data:`graspgmm.pipeline.STEPS` to run again even when up to date; each
        forces the steps after it too.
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
    k_range: tuple[int, int] = DEFAULT_SUCCESS_K_RANGE
    k_step: int = DEFAULT_SUCCESS_K_STEP
    encoding: str = "rot6"
    seed: int = 0
    sigma: float | None = None
    lift_queries: int = DEFAULT_LIFT_QUERIES
    validated_baseline: bool = False
    trust_samples: int = 0
    workers: int = 1
    graspit_dir: Path | None = None
    progress: bool = True
    report_only: bool = False
    rerun: tuple[str, ...] = ()

    @property
    def success_seed(self) -> int:
        """Seed of the queries that choose K: never the evaluation's."""
        from graspgmm.selection import SUCCESS_SEED

        return self.seed + SUCCESS_SEED

    def lift_prune_for(self, row: Row) -> int:
        """Queries of the lift pruning in ``row``'s fit (0: none)."""
        if self.components != "success":
            return 0
        if self.lift_prune_queries is not None:
            return int(self.lift_prune_queries)
        return lift_prune_queries_for(row.hand)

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
            return int(self.starts or row.size or DEFAULT_STARTS)
        if self.candidates is not None:
            return int(self.candidates)
        return max(1, round(row.size * self.candidates_scale))

    def fit_settings(self, row: Row) -> FitSettings:
        """The pipeline's fit settings for ``row``, the hand's defaults resolved."""
        return FitSettings(
            components=self.components,
            k_range=tuple(self.k_range),
            k_step=self.k_step,
            encoding=self.encoding,
            seed=self.seed,
            success_queries=self.success_queries,
            success_seed=self.success_seed,
            sigma=self.sigma,
            landing_queries=self.landing_queries,
            lift_prune_queries=self.lift_prune_for(row),
            lift_min_hold=self.lift_min_hold_for(row),
            lift_rounds=self.lift_rounds_for(row),
            workers=self.workers,
            trust_samples=self.trust_samples,
        )

    def evaluations(self) -> list[EvalSettings]:
        """The two evaluations of every row: the geometry check off, then on."""
        return [
            EvalSettings(
                queries=self.queries,
                seed=self.seed,
                sigma=self.sigma,
                lift_queries=self.lift_queries,
                check_geometry=check,
                workers=self.workers,
                validated_baseline=self.validated_baseline and check,
            )
            for check in (False, True)
        ]
