"""Per-component trust radii: how far from its mean each component's grasps stay good.

The success rule picks one σ for the whole mixture, the smallest that keeps success high
(0.1-0.2 on the Table I rows), so the planner lands every projected query next to a component
mean. Some components hold good grasps over a much larger part of their ellipsoid than others.
:func:`trust_radii` grows each component's radius separately, along a grid of Mahalanobis
radii, while the grasps the planner would return on that radius (its shell, sampled in random
directions) are executed and pass; the model stores them as ``metadata["component_sigma"]``
and the planner projects onto them in place of σ (``Planner(..., trust_radii=None)``).
"""

from __future__ import annotations

import numpy as np

import graspgmm
from graspgmm.evaluation.evaluate import EvaluationError, load_inputs, planned_success
from graspgmm.scenario import DEFAULT_MAX_PENETRATION, ExecutorSpec
from graspgmm.selection import subset_model
from graspgmm.sim.judge import EXEC_COLUMNS, execute_all, passes_criteria

__all__ = ["TRUST_GRID", "TRUST_LANDING_SEED", "TRUST_SEED", "shell_queries", "trust_radii"]

#: Seed of the shell samples (no evaluation, K or σ rule uses it).
TRUST_SEED = 15485863
#: Mahalanobis radii tried, in order, above the model's planner σ.
TRUST_GRID = (0.2, 0.3, 0.5, 0.75, 1.0, 1.5, 2.0)
#: Share of a shell's sampled grasps that must pass for its radius to be trusted.
DEFAULT_TRUST_MIN_SUCCESS = 0.95
#: Shell samples per component and radius of ``graspgmm fit --trust-samples`` by default.
DEFAULT_TRUST_SAMPLES = 24
#: Seed of the held-out queries that shrink radii by the planner's landings (not the
#: evaluation's, the K rule's or the prunings').
TRUST_LANDING_SEED = 32452843
#: Least landings on a component before its landings can shrink its radius.
TRUST_MIN_LANDINGS = 3
#: Most rounds of shrinking.
TRUST_LANDING_ROUNDS = 3
#: The σ of the planner that regresses the fingers at a shell point: far above any radius, so
#: that every shell point is planned where it is (not projected).
_KEEP_SIGMA = 1e3


def shell_queries(model, component: int, radius: float, n: int, seed: int) -> np.ndarray:
    """``n`` queries at Mahalanobis distance ``radius`` from component ``component``.

    In the normalized query space, ``z = μ + radius · L u`` with ``Σ_qq = L Lᵀ`` and ``u``
    uniform on the unit sphere, so that ``(z − μ)ᵀ Σ_qq⁻¹ (z − μ) = radius²``; then
    ``x = z · scale + mean``. The directions come from ``default_rng([seed, component])``, so
    every radius of a component uses the same directions (a radius's shell is the previous
    one's, scaled).

    Parameters
    ----------
    model : graspgmm.GmmModel
    component, n, seed : int
    radius : float

    Returns
    -------
    ndarray, shape (n, len(model.query_dims))
        Queries in the model's units (metres and the orientation encoding's numbers).
    """
    qd = np.asarray(model.query_dims)
    mu = np.asarray(model.means)[component, qd]
    cov = np.asarray(model.covariances)[component][np.ix_(qd, qd)]
    u = np.random.default_rng([int(seed), int(component)]).normal(size=(int(n), len(qd)))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    z = mu + float(radius) * u @ np.linalg.cholesky(cov).T
    return z * np.asarray(model.scale)[qd] + np.asarray(model.mean)[qd]


def _shell_grasps(planner, model, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The planner's grasps at shell points: palm poses (N, 7) and outputs (N, n_out)."""
    enc = model.orientation_encoding
    outputs = np.empty((len(queries), planner.n_outputs))
    for i, q in enumerate(queries):
        outputs[i] = planner.plan_query(q)[1]
    quat = graspgmm.decode_orientation(queries[:, 3:], enc)
    return np.c_[queries[:, :3], quat], outputs


def trust_radii(
    model,
    dataset_path,
    *,
    samples: int = DEFAULT_TRUST_SAMPLES,
    radii=TRUST_GRID,
    min_success: float = DEFAULT_TRUST_MIN_SUCCESS,
    lift: bool = True,
    seed: int = TRUST_SEED,
    landing_queries: int = 0,
    workers: int = 1,
    max_penetration: float = DEFAULT_MAX_PENETRATION,
    progress: bool = False,
) -> tuple:
    """Grow each component's radius while the grasps on it pass.

    Every component starts at the model's planner σ (``metadata["planner_sigma"]``, else 1),
    where the success rule and the pruning validated it. For each radius of ``radii`` above it,
    in order, every component still growing gets ``samples`` grasps on that radius
    (:func:`shell_queries`, the fingers by GMR at the point), executed in PyBullet and, with
    ``lift``, lift-tested; a component whose share of passing grasps is at least
    ``min_success`` takes the radius, the others stop growing. A uniform sample of the shell
    is the harder test: the planner's projected queries land on the side facing them, and its
    kept queries lie inside.

    Parameters
    ----------
    model : graspgmm.GmmModel
        With an orientation encoding.
    dataset_path : path
        Its training set (the hand, object and contact model).
    samples : int
        Grasps per component and radius (at least 1).
    radii : sequence of float
        Increasing radii; those at or below the planner σ are skipped.
    min_success : float
        In (0, 1].
    lift : bool
        A grasp passes only if it also holds in the lift test.
    seed : int
        Seed of the shell directions.
    landing_queries : int
        Then, per round (at most :data:`TRUST_LANDING_ROUNDS`), plan this many held-out
        queries (seed :data:`TRUST_LANDING_SEED` + round, geometry check on) with the radii
        found and execute (and, with ``lift``, lift-test) the grasps; a component with at least
        :data:`TRUST_MIN_LANDINGS` landings of which fewer than ``min_success`` pass steps its
        radius back down the grid (to the planner σ at the least). 0: off.
    workers, max_penetration, progress
        As in :func:`~graspgmm.evaluation.evaluate.evaluate`.

    Returns
    -------
    model : graspgmm.GmmModel
        The same mixture with ``metadata["component_sigma"]`` (K radii) and
        ``metadata["trust_radii"]``, the record below.
    record : dict
        ``rule``, ``samples``, ``min_success``, ``lift``, ``seed``, ``sigma`` (the start) and
        ``rounds``: per radius tried, the components tested and their shares of passing
        grasps; with ``landing_queries``, ``landing_queries`` and ``landings``: per round, the
        success and the components stepped back.

    Raises
    ------
    EvaluationError
        Bad options, or a model without an orientation encoding.
    """
    if isinstance(samples, bool) or not isinstance(samples, int | np.integer) or samples < 1:
        raise EvaluationError(f"samples must be a positive integer, got {samples!r}")
    if (
        isinstance(landing_queries, bool)
        or not isinstance(landing_queries, int | np.integer)
        or landing_queries < 0
    ):
        raise EvaluationError(
            f"landing_queries must be a non-negative integer, got {landing_queries!r}"
        )
    if not (isinstance(min_success, int | float) and 0.0 < min_success <= 1.0):
        raise EvaluationError(f"min_success must be in (0, 1], got {min_success!r}")
    grid = np.asarray(radii, dtype=float)
    if grid.ndim != 1 or not np.all(np.isfinite(grid) & (grid > 0)) or np.any(np.diff(grid) <= 0):
        raise EvaluationError(f"radii must be increasing positive numbers, got {radii!r}")
    if model.orientation_encoding is None:
        raise EvaluationError("trust radii need a pose model (an orientation encoding)")
    _, _, ds, _ = load_inputs(None, dataset_path, model)
    spec = ExecutorSpec.from_metadata(ds.metadata, max_penetration)
    start = float(model.metadata.get("planner_sigma") or 1.0)
    k = model.n_components
    radius = np.full(k, start)
    growing = np.ones(k, dtype=bool)
    planner = graspgmm.Planner(model, sigma=_KEEP_SIGMA, check_geometry=False)
    record = {
        "rule": "each component's radius grows along the grid while at least min_success of "
        "its planned grasps on that Mahalanobis radius (uniform directions) pass the three "
        "criteria" + (" and the lift test" if lift else ""),
        "samples": int(samples),
        "min_success": float(min_success),
        "lift": bool(lift),
        "seed": int(seed),
        "sigma": start,
        "rounds": [],
    }
    for r in grid[grid > start]:
        tested = np.flatnonzero(growing)
        if not len(tested):
            break
        queries = np.concatenate([shell_queries(model, c, r, samples, seed) for c in tested])
        poses, outputs = _shell_grasps(planner, model, queries)
        rows = execute_all(
            spec,
            poses,
            outputs,
            workers,
            progress,
            desc=f"trust radius {r:g}",
            lift=np.full(len(poses), bool(lift)),
        )
        ok = passes_criteria(rows)
        if lift:
            ok &= rows[:, EXEC_COLUMNS["lift"]] > 0
        share = ok.reshape(len(tested), samples).mean(axis=1)
        passed = share >= min_success
        radius[tested[passed]] = r
        growing[tested[~passed]] = False
        record["rounds"].append(
            {"radius": float(r), "tested": tested.tolist(), "success": share.tolist()}
        )
    steps = np.r_[start, grid[grid > start]]
    if landing_queries:
        record["landing_queries"] = int(landing_queries)
        record["landings"] = []
    for rnd in range(TRUST_LANDING_ROUNDS if landing_queries else 0):
        trusted = _with_radii(model, radius, record)
        run = planned_success(
            model=trusted,
            dataset=dataset_path,
            queries=int(landing_queries),
            seed=TRUST_LANDING_SEED + rnd,
            workers=workers,
            progress=progress,
            lift=lift,
            max_penetration=max_penetration,
        )
        pq = run["per_query"]
        ok = passes_criteria(pq["plan"])
        if lift:
            ok &= pq["plan"][:, EXEC_COLUMNS["lift"]] > 0
        landed = np.bincount(pq["plan_component"], minlength=k)
        good = np.bincount(pq["plan_component"], weights=ok, minlength=k)
        # share < min_success  <=>  good < min_success * landed (no division by zero)
        back = (landed >= TRUST_MIN_LANDINGS) & (good < min_success * landed) & (radius > start)
        record["landings"].append(
            {"success": float(ok.mean()), "stepped_back": np.flatnonzero(back).tolist()}
        )
        if not back.any():
            break
        for c in np.flatnonzero(back):
            radius[c] = steps[np.searchsorted(steps, radius[c]) - 1]
    trusted = _with_radii(model, radius, record)
    return trusted, record


def _with_radii(model, radius: np.ndarray, record: dict):
    """``model`` with ``radius`` as its trust radii and ``record`` as their record."""
    md = dict(model.metadata)
    md["component_sigma"] = radius.tolist()
    md["trust_radii"] = record
    return subset_model(model, np.ones(model.n_components, dtype=bool), md)
