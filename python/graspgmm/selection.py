"""Model selection by simulated success: K, sigma and the components a model keeps."""

from __future__ import annotations

import inspect
import time

import numpy as np

import graspgmm
from graspgmm.evaluation.evaluate import (
    PLANNED_OPTIONS,
    EvaluationError,
    check_run_options,
    load_inputs,
    planned_runs,
    planned_success,
)
from graspgmm.parallel import in_process
from graspgmm.poses import mean_grasps
from graspgmm.scenario import DEFAULT_MAX_PENETRATION, ExecutorSpec
from graspgmm.sim.judge import EXEC_COLUMNS, Executor, execute_all, passes_criteria

__all__ = [
    "LIFT_SEED",
    "SUCCESS_SEED",
    "fit_model_by_success",
    "rechoose_sigma",
    "success_scores",
]

#: Seed offset of the queries that choose K by success (``graspgmm fit``, ``graspgmm table``):
#: K is never chosen on the final evaluation's queries (seed 0 by default).
SUCCESS_SEED = 7919
#: Held-out queries per K of the success rule.
DEFAULT_SUCCESS_QUERIES = 300
#: The success rule's K sweep. Small K never win on success and their failed grasps are the
#: slowest to execute; thin parts (the ashtray, the airplane) want 100 or more components.
DEFAULT_SUCCESS_K_RANGE = (10, 160)
DEFAULT_SUCCESS_K_STEP = 10


def _hand_defaults(hand):
    """The ``[fit]`` defaults of ``hand`` (a built-in name or a hand file's path); a hand that
    cannot be loaded has none, so that its dataset's fit fails where the hand is needed."""
    from graspgmm.hands import HandDefaults, HandError, get_hand

    try:
        return get_hand(str(hand)).defaults
    except HandError:
        return HandDefaults()


def lift_prune_queries_for(hand) -> int:
    """The lift pruning's default queries for ``hand``: its hand file's ``[fit]
    lift_prune_queries`` (the Barrett 600, the iCub 200: its lift test is 3-4 times slower),
    else 0, off."""
    return int(_hand_defaults(hand).lift_prune_queries or 0)


def validate_components(
    fit_result,
    dataset_path,
    ks=None,
    *,
    workers: int = 1,
    max_penetration: float = DEFAULT_MAX_PENETRATION,
    progress: bool = False,
) -> dict[int, np.ndarray]:
    """Execute every component's mean grasp; the model of each K keeps the ones that succeed.

    A Gaussian fitted to grasps from two sides of a thin part has a mean that grasps neither
    (on the GraspIt! P-51 at K = 160, 90 of 160 means fail), and the planner's projection lands
    near that mean. The masks go to ``fit_result.component_masks``, so that
    :meth:`~graspgmm.fitting.export.FitResult.model_for` exports only the kept components (priors
    renormalized; metadata ``components_validated``). A K whose means all fail keeps all.

    Parameters
    ----------
    fit_result : graspgmm.fitting.export.FitResult
    dataset_path : path
        The training set the fit used (its metadata name the hand, object and contact model).
    ks : iterable of int, optional
        Default: every K fitted.
    workers, max_penetration, progress
        As in :func:`evaluate`.

    Returns
    -------
    dict of int to ndarray of bool, shape (K,)
    """
    fits = fit_result.fits
    ks = fits.ks.tolist() if ks is None else [int(k) for k in ks]
    fit_result.component_masks.clear()
    models = [fit_result.model_for(k) for k in ks]
    _, _, ds, _ = load_inputs(None, dataset_path, models[0])
    grasps = [mean_grasps(m) for m in models]
    poses = np.concatenate([g[0] for g in grasps])
    outputs = np.concatenate([g[1] for g in grasps])
    spec = ExecutorSpec.from_metadata(ds.metadata, max_penetration)
    ok = passes_criteria(
        execute_all(spec, poses, outputs, workers, progress, desc="validate components")
    )
    masks, a = {}, 0
    for k in ks:
        masks[k] = ok[a : a + k]
        a += k
    fit_result.component_masks.update(masks)
    return masks


def success_scores(fit_result, dataset_path, ks=None, **kwargs) -> dict[int, float]:
    """Planned-grasp success per K of a sweep, for ``choose_k(sweep, "scores", scores=...)``.

    Every K's model (:meth:`~graspgmm.fitting.export.FitResult.model_for`) is measured by the light
    path, :func:`planned_success`, on the same queries; all executions run in one pool.

    Parameters
    ----------
    fit_result : graspgmm.fitting.export.FitResult
    dataset_path : path
        The training set the fit used.
    ks : iterable of int, optional
        Default: every K of the sweep.
    **kwargs
        Options of :func:`planned_success` (:data:`PLANNED_OPTIONS`: ``queries``, ``seed``,
        ``sigma``, ``workers``, ``check_geometry``, ...). ``seed`` defaults to
        :data:`SUCCESS_SEED`, not :func:`evaluate`'s 0, so that K is not chosen on the
        final report's queries; ``progress`` defaults to False. ``validate`` (default True)
        first runs :func:`validate_components`, so that each K is scored, and exported, with
        the components whose mean grasp succeeds; False keeps every component (the paper's
        mixture).

    Returns
    -------
    dict of int to float

    Raises
    ------
    EvaluationError
        Unknown options, an empty ``ks``, a K the sweep did not fit, bad option values.
    """
    validate = bool(kwargs.pop("validate", True))
    unknown = sorted(set(kwargs) - set(PLANNED_OPTIONS))
    if unknown:
        raise EvaluationError(
            f"success_scores: unknown option(s) {', '.join(unknown)}; known: "
            + ", ".join(PLANNED_OPTIONS)
        )
    fits = fit_result.fits
    ks = fits.ks.tolist() if ks is None else list(dict.fromkeys(int(k) for k in ks))
    if not ks:
        raise EvaluationError("success_scores: no K to evaluate")
    missing = sorted(set(ks) - set(fits.ks.tolist()))
    if missing:
        raise EvaluationError(
            f"success_scores: K = {missing} not fitted (the sweep has {fits.ks.tolist()})"
        )
    opts = _planned_options(kwargs, [kwargs.get("sigma")])
    workers = opts["workers"]
    if validate:
        validate_components(
            fit_result,
            dataset_path,
            ks,
            workers=workers,
            max_penetration=opts["max_penetration"],
            progress=opts["progress"],
        )
    else:
        fit_result.component_masks.clear()
    models = [fit_result.model_for(k) for k in ks]
    sigma = opts.pop("sigma")
    rates = _planned_rates(models, [sigma] * len(ks), dataset_path, opts)
    return dict(zip(ks, rates, strict=True))


#: The planner thresholds :func:`choose_sigma` tries, the paper's first.
SIGMA_GRID = (1.0, 0.5, 0.2, 0.1)


def choose_sigma(
    fit_result, dataset_path, k: int, sigmas=SIGMA_GRID, **kwargs
) -> tuple[float, dict[float, float]]:
    """The planner threshold σ by grasp success, for the model of K ``k``.

    With validated components (:func:`validate_components`) a projection that lands nearer the
    mean grasp succeeds more often: at the K of Table I, σ = 0.2 raised success over σ = 1 on
    every Barrett object measured (docs/results.md). σ is chosen like K, by
    :func:`planned_success` on held-out queries (seed :data:`SUCCESS_SEED` by default), and
    the model carries it: ``fit_result.base_metadata["planner_sigma"]``, which the planner
    uses by default (ties keep the larger σ, the paper's side).

    Parameters
    ----------
    fit_result : graspgmm.fitting.export.FitResult
    dataset_path : path
    k : int
        A K of the sweep.
    sigmas : iterable of float
    **kwargs
        Options of :func:`planned_success` except ``sigma`` (``queries``, ``seed``, ...).

    Returns
    -------
    sigma : float
    scores : dict of float to float
    """
    sigmas = _sigma_candidates("choose_sigma", sigmas, kwargs)
    fit_result.base_metadata.pop("planner_sigma", None)
    scores = _sigma_scores(fit_result.model_for(k), dataset_path, sigmas, kwargs)
    return _record_sigma(fit_result, scores), scores


def _sigma_candidates(who: str, sigmas, kwargs: dict) -> list[float]:
    """The σ candidates, distinct and largest first; EvaluationError for none, or for a
    ``sigma`` among the options (the candidates go in ``sigmas``)."""
    if "sigma" in kwargs:
        raise EvaluationError(f"{who}: pass the candidates as `sigmas`, not `sigma`")
    out = sorted({float(s) for s in sigmas}, reverse=True)
    if not out:
        raise EvaluationError(f"{who}: no sigma to evaluate")
    return out


def _planned_rates(models: list, sigmas: list, dataset_path, kwargs: dict) -> list[float]:
    """Success of each ``models[i]`` planned at ``sigmas[i]``, all on the same queries (seed
    :data:`SUCCESS_SEED` unless ``kwargs`` give one) in one pool: each equals its own
    :func:`planned_success` call (an execution depends only on its grasp), without a worker
    pool started per call."""
    unknown = sorted(set(kwargs) - set(PLANNED_OPTIONS) | ({"sigma"} & set(kwargs)))
    if unknown:
        raise EvaluationError(f"unknown option(s) {', '.join(unknown)}")
    opts = _planned_options(kwargs, sigmas)
    opts.pop("sigma")
    _, _, ds, ds_path = load_inputs(None, dataset_path, models[0])
    runs = planned_runs(models, ds, ds_path, sigmas=sigmas, sigma=None, **opts)
    return [r["summary"]["success_rate"] for r in runs]


def _planned_options(kwargs: dict, sigmas: list) -> dict:
    """:func:`planned_success`'s options at their defaults (seed :data:`SUCCESS_SEED`, no
    progress bar) with ``kwargs`` over them, checked, each of ``sigmas`` too."""
    sig = inspect.signature(planned_success).parameters
    opts = {k: sig[k].default for k in PLANNED_OPTIONS}
    opts.update(seed=SUCCESS_SEED, progress=False)
    opts.update(kwargs)
    for s in sigmas or [None]:
        queries, workers = check_run_options(
            opts["queries"], opts["workers"], opts["seed"], s, opts["max_penetration"]
        )
    opts.update(queries=queries, workers=workers)
    return opts


def _sigma_scores(model, dataset_path, sigmas, kwargs: dict) -> dict[float, float]:
    """Success of ``model`` at each σ, on the same queries (:func:`_planned_rates`)."""
    sigmas = list(sigmas)
    rates = _planned_rates([model] * len(sigmas), sigmas, dataset_path, kwargs)
    return dict(zip(sigmas, rates, strict=True))


def _record_sigma(fit_result, scores: dict) -> float:
    """The best σ of ``scores`` (ties: the larger), recorded as the model's ``planner_sigma``
    with ``sigma_success``."""
    sigmas = sorted(scores, reverse=True)
    best = max(sigmas, key=lambda s: (scores[s], s))
    fit_result.base_metadata["planner_sigma"] = best
    fit_result.base_metadata["sigma_success"] = {
        "sigmas": sigmas,
        "success": [float(scores[s]) for s in sigmas],
    }
    return best


#: K candidates (the best by success at σ = 1) whose σ is chosen before K is final.
SIGMA_K_CANDIDATES = 3


def choose_k_and_sigma(
    fit_result,
    dataset_path,
    scores: dict,
    sigmas=SIGMA_GRID,
    top=SIGMA_K_CANDIDATES,
    scores_sigma: float | None = None,
    **kwargs,
) -> tuple[int, float, dict]:
    """K and σ together: σ by :func:`choose_sigma` for each of the ``top`` K that scored best
    at σ = 1 (``scores``, from :func:`success_scores`), then the pair with the highest success.

    K alone is scored at σ = 1, and a smaller σ helps models of many components more than
    models of few, so the best K at σ = 1 need not be the best pair. Ties keep the better K at
    σ = 1. The winner's σ is the model's (``planner_sigma``, ``sigma_success``); metadata
    ``k_sigma``: the K tried and their σ scores.

    ``scores_sigma``: the σ ``scores`` were measured at by :func:`success_scores` with the
    same options and models; that σ's runs are then taken from ``scores`` instead of run
    again. None (default): every pair is run.

    Returns
    -------
    k : int
    sigma : float
    sigma_scores : dict of float to float
        The winner's.
    """
    from graspgmm.fitting.em import choose_k

    first = choose_k(fit_result.sweep, "scores", scores=scores)
    ranked = [first] + [
        kk for kk in sorted(scores, key=lambda kk: (-scores[kk], kk)) if kk != first
    ]
    sigmas = _sigma_candidates("choose_k_and_sigma", sigmas, kwargs)
    # Every (K, σ) pair in one pool: as choose_sigma for each K, on the same queries.
    fit_result.base_metadata.pop("planner_sigma", None)
    top_k = ranked[: max(1, int(top))]
    known = None if scores_sigma is None else float(scores_sigma)
    pairs = [(kk, sg) for kk in top_k for sg in sigmas if sg != known]
    rates = _planned_rates(
        [fit_result.model_for(kk) for kk, _ in pairs], [sg for _, sg in pairs], dataset_path, kwargs
    )
    measured = dict(zip(pairs, rates, strict=True))
    measured.update({(kk, known): scores[kk] for kk in top_k if known in sigmas})
    tried = [(kk, {sg: measured[(kk, sg)] for sg in sigmas}) for kk in top_k]
    # max() keeps the first of equal pairs: the better K at σ = 1, then the larger σ.
    k, sc = max(tried, key=lambda t: max(t[1].values()))
    sigma = _record_sigma(fit_result, sc)  # the last choose_sigma recorded another K's
    fit_result.base_metadata["k_sigma"] = [
        {
            "k": int(kk),
            "sigmas": sorted(v, reverse=True),
            "success": [float(v[sg]) for sg in sorted(v, reverse=True)],
        }
        for kk, v in tried
    ]
    return int(k), float(sigma), sc


def fit_model_by_success(
    fit_result,
    dataset_path,
    sigmas=SIGMA_GRID,
    landing_queries: int = 0,
    lift_queries: int = 0,
    lift_min_hold: float | None = None,
    lift_rounds: int | None = None,
    timings: dict | None = None,
    **kwargs,
) -> tuple:
    """Choose K of a sweep by :func:`success_scores`, then K and σ together among the best K by
    :func:`choose_k_and_sigma`, export that K's model and, with ``landing_queries``, prune it
    by :func:`prune_by_landing`; with ``lift_queries``, then prune it by the lift test
    (:func:`prune_by_lift`). When the prunings dropped components, σ is scored again on what
    is left (:func:`rechoose_sigma`, same queries as σ's first choice).

    The model's metadata get ``k_rule = "success"`` and ``k_success``: the queries, the seed,
    the K evaluated, their success rates and the K the likelihood rule of the fit picked; and
    ``planner_sigma`` and ``sigma_success``.

    Parameters
    ----------
    fit_result : graspgmm.fitting.export.FitResult
        A sweep (:func:`graspgmm.fitting.export.fit_dataset` with a rule, not an explicit K).
    dataset_path : path
    sigmas : iterable of float or None
        Candidates for σ, tried at the chosen K; None keeps σ = 1 (no ``planner_sigma``).
    landing_queries : int
        Queries per round of :func:`prune_by_landing` (seed :data:`LANDING_SEED` plus the
        seed offset of ``seed``); 0 (default) skips it.
    lift_queries : int
        Queries of :func:`prune_by_lift` (seed :data:`LIFT_SEED` plus the seed offset); 0
        (default) skips it.
    lift_min_hold : float or None
        The lift pruning's bar (share of a component's grasps that must hold); None
        (default): the hand's, :func:`lift_min_hold_for`.
    lift_rounds : int or None
        The lift pruning's most rounds (each with fresh queries, run only while the previous
        one dropped components); None (default): the hand's, :func:`lift_rounds_for`.
    timings : dict, optional
        Filled with the wall time (s) of each phase that ran: ``k_success``, ``k_sigma``,
        ``landing``, ``lift``, ``sigma_again`` (a profile; never stored in the model, whose
        bytes depend on the inputs alone).
    **kwargs
        Passed to :func:`success_scores` (``ks``, ``validate`` and the options of
        :func:`planned_success`; K is scored at ``sigma``, by default 1).

    Returns
    -------
    k : int
    scores : dict of int to float
    model : graspgmm.GmmModel
    """
    from graspgmm.fitting.em import choose_k

    if fit_result.sweep is None:
        raise EvaluationError("choosing K by success needs a sweep, not an explicit K")
    for key in ("planner_sigma", "sigma_success", "k_sigma"):
        fit_result.base_metadata.pop(key, None)
    timings = {} if timings is None else timings
    clock = [time.perf_counter()]

    def lap(phase: str) -> None:
        now = time.perf_counter()
        timings[phase] = now - clock[0]
        clock[0] = now

    scores = success_scores(fit_result, dataset_path, **kwargs)
    k = choose_k(fit_result.sweep, "scores", scores=scores)
    lap("k_success")
    if sigmas is not None:
        opts = {k_: v for k_, v in kwargs.items() if k_ not in ("ks", "validate", "sigma")}
        # K was scored at kwargs' σ, or the planner's default 1 (planner_sigma was dropped).
        at = kwargs.get("sigma") or 1.0
        k, _, _ = choose_k_and_sigma(
            fit_result, dataset_path, scores, sigmas, scores_sigma=at, **opts
        )
        lap("k_sigma")
    sig = inspect.signature(planned_success).parameters
    fit_result.base_metadata["k_success"] = {
        "queries": int(kwargs.get("queries", sig["queries"].default)),
        "seed": int(kwargs.get("seed", SUCCESS_SEED)),
        "ks": sorted(scores),
        "success": [float(scores[kk]) for kk in sorted(scores)],
        "k_likelihood": int(fit_result.k),
        "validated": bool(kwargs.get("validate", True)),
    }
    model = fit_result.model_for(k, rule="success")
    exported = model.n_components
    opts = {
        k_: v
        for k_, v in kwargs.items()
        if k_ in PLANNED_OPTIONS
        and k_ not in ("queries", "seed", "lift")
        and (k_ != "sigma" or sigmas is None)
    }
    offset = int(kwargs.get("seed", SUCCESS_SEED)) - SUCCESS_SEED
    if landing_queries:
        model, _ = prune_by_landing(
            model, dataset_path, queries=landing_queries, seed=LANDING_SEED + offset, **opts
        )
        lap("landing")
    if lift_queries:
        model, _ = prune_by_lift(
            model,
            dataset_path,
            lift_queries,
            LIFT_SEED + offset,
            min_success=lift_min_hold,
            rounds=lift_rounds,
            **opts,
        )
        lap("lift")
    if sigmas is not None and model.n_components < exported:
        model, _ = rechoose_sigma(
            model,
            dataset_path,
            sigmas,
            queries=int(kwargs.get("queries", sig["queries"].default)),
            seed=int(kwargs.get("seed", SUCCESS_SEED)),
            **opts,
        )
        lap("sigma_again")
    return k, scores, model


def rechoose_sigma(model, dataset_path, sigmas=SIGMA_GRID, **kwargs) -> tuple:
    """σ again, on a model the prunings changed: another σ replaces the model's only when it
    scores strictly higher.

    σ is chosen on the validated mixture (:func:`choose_k_and_sigma`), before
    :func:`prune_by_landing` and :func:`prune_by_lift` drop components. With few components
    left, the σ-boundary the planner projects onto can lie where every component's grasp
    collides, and the geometry check then has nothing to fall back on; σ is therefore scored
    again on what the prunings left. Keeping σ on ties leaves a model the prunings barely
    changed as it was.

    Parameters
    ----------
    model : graspgmm.GmmModel
        The pruned model; its ``planner_sigma`` (else 1) is the σ to beat.
    dataset_path : path
    sigmas : iterable of float
        Candidates; the model's σ is scored with them.
    **kwargs
        Options of :func:`planned_success` except ``sigma`` (``queries``, ``seed``, ...;
        ``seed`` defaults to :data:`SUCCESS_SEED`, the queries σ was first chosen on).

    Returns
    -------
    model : graspgmm.GmmModel
        The same components, with ``planner_sigma`` the winner and metadata ``sigma_pruned``.
    record : dict
        ``{"components", "from", "sigmas", "success", "planner_sigma"}``: the model's size,
        the σ it came with, the σ scored (largest first), their success, the σ kept.

    Raises
    ------
    EvaluationError
        ``sigma`` among the options, no candidate, or bad options of :func:`planned_success`.
    """
    candidates = set(_sigma_candidates("rechoose_sigma", sigmas, kwargs))
    current = float(model.metadata.get("planner_sigma", 1.0))
    grid = sorted(candidates | {current}, reverse=True)
    scores = _sigma_scores(model, dataset_path, grid, kwargs)
    best = max(grid, key=lambda s: (scores[s], s))
    chosen = best if scores[best] > scores[current] else current
    record = {
        "components": int(model.n_components),
        "from": current,
        "sigmas": grid,
        "success": [float(scores[s]) for s in grid],
        "planner_sigma": chosen,
    }
    md = dict(model.metadata)
    md["planner_sigma"] = chosen
    md["sigma_pruned"] = record
    return subset_model(model, np.ones(model.n_components, dtype=bool), md), record


#: Seed of the queries whose landings prune components (:func:`prune_by_landing`): neither
#: the K choice's (:data:`SUCCESS_SEED`) nor the final evaluation's (0).
LANDING_SEED = 104729
#: :func:`prune_by_landing`'s defaults: queries per round, the least success a component's
#: landings must reach, the landings below which a component is not judged, rounds.
DEFAULT_LANDING_QUERIES = 2000
DEFAULT_LANDING_MIN_SUCCESS = 0.8
DEFAULT_LANDING_MIN_COUNT = 3
DEFAULT_LANDING_ROUNDS = 3
#: Seed of the queries whose lift tests prune components (``prune_by_landing(judge="lift")``):
#: none of :data:`SUCCESS_SEED`, :data:`LANDING_SEED` and the evaluation's 0.
LIFT_SEED = 1299709
#: ``prune_by_landing(judge="lift")``'s defaults: the least share of a component's planned
#: grasps that must hold in the lift test, and its rounds (each lift test costs about 20
#: executions, so one round). Training grasps replayed hold 20-95% (docs/evaluation.md), so
#: the bar is lower than the landing bar.
DEFAULT_LIFT_MIN_HOLD = 0.5
DEFAULT_LIFT_ROUNDS = 1


def lift_min_hold_for(hand) -> float:
    """The least share of a component's planned grasps that must hold in the lift test, for
    ``hand``: its hand file's ``[fit] lift_min_hold``, else :data:`DEFAULT_LIFT_MIN_HOLD`.

    The built-in iCub's is 0.75: on the 1,500-start iCub cuboid (judged on the concave mesh,
    before the convex contact geometry) the bar of 0.5 left 40 components whose planned grasps
    held 86.7% of the time on 150 evaluation queries; 0.75 dropped two more and held 90.0%,
    success 98.0 -> 98.7% (docs/results.md, "iCub cuboid at 1,500 starts").
    """
    v = _hand_defaults(hand).lift_min_hold
    return float(DEFAULT_LIFT_MIN_HOLD if v is None else v)


def lift_rounds_for(hand) -> int:
    """The lift pruning's most rounds for ``hand``: its hand file's ``[fit] lift_rounds``,
    else :data:`DEFAULT_LIFT_ROUNDS`.

    The built-in iCub's is 2: one round of 200 queries can keep a component that held too few
    of its grasps by chance; a second round of fresh queries drops it (docs/fitting.md). A
    second round runs only when the first dropped components.
    """
    v = _hand_defaults(hand).lift_rounds
    return int(DEFAULT_LIFT_ROUNDS if v is None else v)


#: What ``prune_by_landing`` judges a landing by: the metadata key of its record and the rule.
_JUDGES = {
    "success": (
        "components_landing",
        "components whose planned grasps on held-out queries succeed less often than "
        "min_success (with at least min_landings of them) are dropped, round by round",
    ),
    "lift": (
        "components_lift",
        "components whose planned grasps on held-out queries hold in the lift test less often "
        "than min_success (a grasp failing the three criteria does not hold; with at least "
        "min_landings of them) are dropped, round by round",
    ),
}


def subset_model(model, keep: np.ndarray, metadata: dict | None = None):
    """The mixture of ``model``'s components where ``keep`` is true, priors renormalized.

    Parameters
    ----------
    model : graspgmm.GmmModel
    keep : ndarray of bool, shape (K,)
        At least one true.
    metadata : dict, optional
        Replaces the model's (``n_components`` is set, and ``component_sigma`` subset, either
        way).

    Returns
    -------
    graspgmm.GmmModel
        With the model's normalization, encoding and geometry.
    """
    keep = np.asarray(keep, dtype=bool)
    if keep.shape != (model.n_components,) or not keep.any():
        raise EvaluationError(
            f"keep must be {model.n_components} booleans, at least one true; got {keep.shape}"
        )
    md = dict(model.metadata if metadata is None else metadata)
    md["n_components"] = int(keep.sum())
    radii = md.get("component_sigma")
    if isinstance(radii, list) and len(radii) == len(keep):  # radii follow their components
        md["component_sigma"] = [r for r, k in zip(radii, keep, strict=True) if k]
    w = np.asarray(model.priors)[keep]
    return graspgmm.GmmModel(
        w / w.sum(),
        np.asarray(model.means)[keep],
        np.asarray(model.covariances)[keep],
        list(model.query_dims),
        list(model.output_dims),
        np.asarray(model.mean),
        np.asarray(model.scale),
        model.orientation_encoding,
        md,
        geometry=model.geometry,
    )


def prune_by_landing(
    model,
    dataset_path,
    *,
    queries: int = DEFAULT_LANDING_QUERIES,
    seed: int = LANDING_SEED,
    min_success: float = DEFAULT_LANDING_MIN_SUCCESS,
    min_landings: int = DEFAULT_LANDING_MIN_COUNT,
    rounds: int = DEFAULT_LANDING_ROUNDS,
    workers: int = 1,
    progress: bool = False,
    judge: str = "success",
    **kwargs,
) -> tuple:
    """Drop the components whose planned grasps fail: the planner's own landings, judged.

    A component's mean grasp can succeed while the grasps the planner actually returns near
    it fail: the projection lands on the ends of its long axes, and on thin parts a grasp
    1-2 mm from a good one can lose force closure (on the built-in airplane one component
    received 61 of 1,000 queries and 42 of them failed, with its mean grasp and 15 of 16
    random points as near succeeding). So the model plans ``queries`` held-out queries
    (:func:`planned_success`, seed ``seed + round``), each executed grasp is credited to the
    component that produced it, and every component with at least ``min_landings`` landings
    and a success rate below ``min_success`` is dropped. The queries of a dropped component
    land elsewhere, so this repeats, with fresh queries, until nothing is dropped or for
    ``rounds`` rounds. All components are never dropped.

    With ``judge="lift"`` a landing counts as good only when it also holds in
    :class:`LiftTest` (``planned_success(lift=True)``): force closure says a grasp could
    resist any wrench with unbounded finger forces, the lift test that the hand's bounded
    torques hold the object. On the built-in airplane, whose thin parts many components
    grasp, that is where the planner's grasps fall short (docs/results.md).

    Parameters
    ----------
    model : graspgmm.GmmModel
        With its planner σ in its metadata (``planner_sigma``) unless ``sigma`` is given.
    dataset_path : path
        The training set (its metadata name the hand, object and contact model).
    queries, seed, min_success, min_landings, rounds
        As above; ``queries`` 0 returns the model unchanged.
    workers, progress
        As in :func:`evaluate`.
    judge : {"success", "lift"}
        What makes a landing good: the three criteria, or those and the lift test.
    **kwargs
        Other options of :func:`planned_success` (``sigma``, ``check_geometry``, ...).

    Returns
    -------
    model : graspgmm.GmmModel
        The kept components, priors renormalized; metadata ``components_landing`` (judge
        ``"lift"``: ``components_lift``) records the rule and each round (``components``,
        ``success``, ``dropped`` as indices into that round's model; with the lift judge also
        ``lift``, the share of held grasps).
    record : dict
        That metadata entry.

    Raises
    ------
    EvaluationError
        Bad options (negative counts, ``min_success`` outside [0, 1]) or files.
    """
    for name, v in (("queries", queries), ("rounds", rounds), ("min_landings", min_landings)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 0:
            raise EvaluationError(f"{name} must be a non-negative integer, got {v!r}")
    if not (isinstance(min_success, int | float) and 0.0 <= min_success <= 1.0):
        raise EvaluationError(f"min_success must be in [0, 1], got {min_success!r}")
    if judge not in _JUDGES:
        raise EvaluationError(f"judge must be one of {', '.join(_JUDGES)}, got {judge!r}")
    unknown = sorted(set(kwargs) - set(PLANNED_OPTIONS))
    fixed = [k for k in ("queries", "seed", "lift") if k in kwargs]
    if unknown or fixed:
        raise EvaluationError(f"prune_by_landing: unknown option(s) {', '.join(unknown + fixed)}")
    key, rule = _JUDGES[judge]
    lift = judge == "lift"
    record = {
        "judge": judge,
        "queries": int(queries),
        "seed": int(seed),
        "min_success": float(min_success),
        "min_landings": int(min_landings),
        "rule": rule,
        "rounds": [],
    }
    for r in range(int(rounds) if queries else 0):
        # The lift tests come after, only as many as the verdicts need (_lift_verdicts).
        run = planned_success(
            model=model,
            dataset=dataset_path,
            queries=int(queries),
            seed=int(seed) + r,
            workers=workers,
            progress=progress,
            **kwargs,
        )
        pq = run["per_query"]
        k = model.n_components
        ok = passes_criteria(pq["plan"])
        landed = np.bincount(pq["plan_component"], minlength=k)
        if lift:
            ok, tests = _lift_verdicts(run, ok, k, min_success, min_landings, workers, progress)
        good = np.bincount(pq["plan_component"], weights=ok, minlength=k)
        # success < min_success  <=>  good < min_success * landed (no division by zero)
        bad = (landed >= min_landings) & (good < min_success * landed)
        if bad.all():
            bad[:] = False
        rd = {
            "components": int(k),
            "success": float(run["summary"]["success_rate"]),
            "dropped": np.flatnonzero(bad).tolist(),
        }
        if lift:
            rd.update(tests)
        record["rounds"].append(rd)
        if not bad.any():
            break
        model = subset_model(model, ~bad)
    md = dict(model.metadata)
    md[key] = record
    return subset_model(model, np.ones(model.n_components, dtype=bool), md), record


def _lift_verdicts(
    run: dict, ok: np.ndarray, k: int, min_success: float, min_landings: int, workers, progress
) -> tuple[np.ndarray, dict]:
    """Lift-test a round's good landings, component by component, only until each verdict of
    :func:`prune_by_landing` is settled; the verdicts equal those of testing every landing.

    A component with ``L`` landings is kept when at least ``h = ⌈min_success · L⌉`` of them
    hold (for integers, ``held ≥ m L  ⇔  held ≥ ⌈m L⌉``). So each pass tests, in query order,
    the next ``h − held`` untested good landings of every open component: it is kept once
    ``held`` reaches ``h``, dropped once the untested ones cannot make up the gap, and a
    component below ``min_landings`` needs no test. A lift test depends only on its grasp (a
    fresh world each), so the order and batching change no result.

    Returns
    -------
    held : ndarray, shape (queries,), bool
        True for a landing that was tested and held (untested ones count as not held: their
        component's verdict is settled either way).
    record : dict
        ``lift_tests`` (run), ``lift_landings`` (good landings an exhaustive pass would test)
        and ``lift_held`` (share of the tests that held).
    """
    import math

    pq = run["per_query"]
    comp = pq["plan_component"]
    landed = np.bincount(comp, minlength=k)
    held = np.zeros(len(ok), dtype=bool)
    tested = np.zeros(len(ok), dtype=bool)
    need = np.array([math.ceil(min_success * n) for n in landed])
    queue = [np.flatnonzero(ok & (comp == c)) for c in range(k)]
    open_ = landed >= min_landings
    spec, ex = run["spec"], None
    try:
        while True:
            batch = []
            for c in np.flatnonzero(open_):
                gap = need[c] - int(held[comp == c].sum())
                left = queue[c][~tested[queue[c]]]
                if gap <= 0 or len(left) < gap:
                    open_[c] = False  # kept, or dropped: the verdict is settled
                else:
                    batch.extend(left[:gap].tolist())
            if not batch:
                break
            idx = np.asarray(sorted(batch))
            if ex is None and in_process(workers):
                ex = Executor(spec)
            rows = execute_all(
                spec,
                pq["plan_pose"][idx],
                pq["plan_joints"][idx],
                workers,
                progress,
                f"{spec.hand} lift tests",
                ex,
                np.ones(len(idx), dtype=bool),
            )
            tested[idx] = True
            held[idx] = rows[:, EXEC_COLUMNS["lift"]] > 0
    finally:
        if ex is not None:
            ex.close()
    n = int(tested.sum())
    record = {
        "lift_tests": n,
        "lift_landings": int(ok.sum()),
        "lift_held": float(held.sum() / n) if n else None,
    }
    return held, record


def prune_by_lift(model, dataset_path, queries: int, seed: int = LIFT_SEED, **kwargs) -> tuple:
    """``prune_by_landing(judge="lift")`` with the lift defaults of the model's hand (the bar,
    :func:`lift_min_hold_for`, and the rounds, :func:`lift_rounds_for`); ``kwargs`` as there
    (``min_success=None`` and ``rounds=None`` mean the hand's)."""
    hand = model.metadata.get("hand")
    if kwargs.get("min_success") is None:
        kwargs["min_success"] = lift_min_hold_for(hand)
    if kwargs.get("rounds") is None:
        kwargs["rounds"] = lift_rounds_for(hand)
    return prune_by_landing(
        model, dataset_path, queries=int(queries), seed=int(seed), judge="lift", **kwargs
    )
