"""Evaluate a model as Table I does: plan for sampled queries, execute the plans and the
nearest-grasp baseline in the simulator, and summarize success, quality, motion and time.

:func:`evaluate` is the full evaluation; :func:`planned_success` the light path (the planner's
nominal grasps only, the same code), which :mod:`graspgmm.selection` uses to choose K.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

import graspgmm
from graspgmm.errors import EvaluationError
from graspgmm.evaluation.baseline import NearestGraspBaseline, model_nbytes
from graspgmm.evaluation.closeness import (
    CONTINUITY_STEP_DEG,
    CONTINUITY_STEP_M,
    closeness_summary,
    neighbour_queries,
)
from graspgmm.evaluation.queries import (
    DEFAULT_MAX_DISTANCE,
    DEFAULT_MIN_DISTANCE,
    DEFAULT_NOISE_POS,
    DEFAULT_NOISE_ROT_DEG,
    hand_motion,
    object_noise,
    perturb_hand_poses,
    sample_queries,
)
from graspgmm.evaluation.stats import mean_rate, rate_interval_of, timing_stats
from graspgmm.evaluation.validation import validated_baseline_summary
from graspgmm.outputs import sha256_file
from graspgmm.scenario import DEFAULT_LIFT_MASS, DEFAULT_MAX_PENETRATION, ExecutorSpec
from graspgmm.sim.judge import (
    EXEC_COLUMNS,
    EXEC_FIELDS,
    Executor,
    execute_all,
    passes_criteria,
)

__all__ = [
    "PAPER_TABLE_I",
    "PLANNED_OPTIONS",
    "EvaluationError",
    "evaluate",
    "find_dataset",
    "planned_success",
]

#: The paper's Table I: (robot/object, training size, quality train, K, success, quality
#: result, time mean ms, time variance ms).
PAPER_TABLE_I = {
    ("icub", "cylinder"): (621, 0.0965, 40, 0.90, 0.1008, 9.1, 0.0001),
    ("icub", "cuboid"): (532, 0.1317, 40, 0.89, 0.1224, 9.4, 0.0007),
    ("barrett", "ashtray"): (1560, 0.0975, 15, 1.00, 0.1644, 4.3, 0.0001),
    ("barrett", "shoe"): (629, 0.0019, 25, 0.99, 0.0034, 6.9, 0.0001),
    ("barrett", "joystick"): (1500, 0.0061, 20, 0.98, 0.0064, 5.9, 0.0002),
    ("barrett", "airplane"): (1374, 0.0002, 55, 0.85, 0.0003, 15.1, 0.0003),
}


_IDENTITY = np.array([0.0, 0, 0, 0, 0, 0, 1])


def find_dataset(model_path: Path, metadata: dict, dataset: Path | None = None) -> Path:
    """The model's training set: ``dataset`` if given, else the ``.npz`` next to the model
    whose SHA-256 is the model's ``dataset_sha256``.

    Raises
    ------
    EvaluationError
        When none is found, or the given file's hash differs from the model's.
    """
    want = metadata.get("dataset_sha256")
    if dataset is not None:
        dataset = Path(dataset)
        if not dataset.is_file():
            raise EvaluationError(f"dataset file {dataset} does not exist")
        if want is not None and sha256_file(dataset) != want:
            raise EvaluationError(
                f"{dataset} is not the training set of the model (SHA-256 differs from the "
                "model's dataset_sha256)"
            )
        return dataset
    if want is not None:
        folder = Path(model_path).parent
        cands = sorted(folder.glob("*.npz"), key=lambda p: p.stem != Path(model_path).stem)
        for c in cands:
            if sha256_file(c) == want:
                return c
    raise EvaluationError(
        f"cannot find the training set of {model_path} (no .npz with its dataset_sha256 next "
        "to it); pass --dataset"
    )


def _check_positive_int(name: str, v) -> int:
    if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
        raise EvaluationError(f"{name} must be a positive integer, got {v!r}")
    return int(v)


def check_run_options(queries, workers, seed, sigma, max_penetration) -> tuple[int, int]:
    """Validate the options every evaluation shares; returns ``(queries, workers)``."""
    queries = _check_positive_int("queries", queries)
    workers = _check_positive_int("workers", workers)
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise EvaluationError(f"seed must be a non-negative integer, got {seed!r}")
    if sigma is not None and not (np.isfinite(sigma) and sigma > 0):
        raise EvaluationError(f"sigma must be a positive finite number, got {sigma}")
    if not (np.isfinite(max_penetration) and max_penetration >= 0):
        raise EvaluationError(f"max penetration must be finite and >= 0, got {max_penetration}")
    return queries, workers


def load_inputs(model_path, dataset, model) -> tuple:
    """The model (loaded unless given), its metadata, its training set and the set's path.

    Raises
    ------
    EvaluationError
        Missing or invalid model file, an in-memory model without its dataset, a dataset
        that is not the model's (hash, hand).
    """
    from graspgmm.dataset import GraspDataset
    from graspgmm.hands import get_hand

    if model is None:
        if model_path is None:
            raise EvaluationError("no model: pass a model file or model=")
        model_path = Path(model_path)
        if not model_path.is_file():
            raise EvaluationError(f"model file {model_path} does not exist")
        try:
            model = graspgmm.GmmModel.load(model_path)
        except graspgmm.GraspGmmError as exc:
            raise EvaluationError(f"cannot load the model {model_path}: {exc}") from None
    elif dataset is None:
        raise EvaluationError("an in-memory model needs its dataset")
    meta = dict(model.metadata)
    get_hand(str(meta.get("hand")))  # unknown hand: HandError (a ValueError) before any work
    if dataset is None or model_path is not None:
        ds_path = find_dataset(Path(model_path), meta, None if dataset is None else Path(dataset))
    else:
        ds_path = Path(dataset)
    ds = GraspDataset.load(ds_path)
    if ds.metadata.get("hand") != meta.get("hand"):
        raise EvaluationError(
            f"the model is for hand {meta.get('hand')!r}, its dataset for "
            f"{ds.metadata.get('hand')!r}"
        )
    return model, meta, ds, ds_path


def with_geometry(models: list, metadata: dict, check_geometry: bool) -> list:
    """``models``, each with a geometry section when the check is on (from the dataset's hand
    and object, built once, for the models that have none)."""
    if not check_geometry or all(m.geometry is not None for m in models):
        return list(models)
    from graspgmm.scenario import geometry_for_metadata

    try:
        geom = geometry_for_metadata(metadata)
        return [m if m.geometry is not None else m.with_geometry(geom) for m in models]
    except (graspgmm.GraspGmmError, ValueError) as exc:
        raise EvaluationError(
            f"cannot attach the hand and object geometry for the check: {exc} "
            "(evaluate with --no-check to skip it)"
        ) from None


def make_planner(
    model, sigma, check_geometry, max_attempts, max_penetration, backoff_steps
) -> graspgmm.Planner:
    """The planner of an evaluation (validates the fallback options)."""
    ranges = (
        ("max_attempts", max_attempts, 1, graspgmm.MAX_ATTEMPTS),
        ("backoff_steps", backoff_steps, 0, graspgmm.MAX_BACKOFF_STEPS),
    )
    for name, v, lo, hi in ranges:
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or not lo <= v <= hi:
            raise EvaluationError(f"{name} must be an integer from {lo} to {hi}, got {v!r}")
    # The planner's check is twice as strict as the judge: the exported hulls may lie up to about
    # 0.5 mm inside the true shapes (docs/geometry-format.md); on the iCub cylinder this raised
    # PyBullet's collision-free rate of checked plans from 82% to 99% (docs/results.md).
    return graspgmm.Planner(
        model,
        sigma=None if sigma is None else float(sigma),
        check_geometry=bool(check_geometry),
        max_attempts=int(max_attempts),
        max_penetration=0.5 * float(max_penetration),
        backoff_steps=int(backoff_steps),
    )


def _plan(planner, q_poses: np.ndarray) -> tuple:
    """One ``plan_batch`` with the object at the origin: ``(batch, poses, joints)``."""
    batch = planner.plan_batch(q_poses, _IDENTITY)
    return batch, np.asarray(batch.hand_pose), np.asarray(batch.joints)


#: Summary fields of :func:`_plan_summary` that open :func:`evaluate`'s summary, and those of
#: the geometry check.
_HEAD_FIELDS = (
    "hand",
    "object",
    "queries",
    "components",
    "training_size",
    "encoding",
    "sigma",
    "trust_radii",
    "seed",
    "success_rate",
    "force_closure_rate",
    "collision_free_rate",
    "feasible_rate",
    "projected_rate",
)


_CHECK_FIELDS = (
    "check_geometry",
    "max_attempts",
    "backoff_steps",
    "planner_collision_free_rate",
    "fallback_rate",
)


def _plan_summary(
    model, meta: dict, ds, ds_path: Path, plan_nom: np.ndarray, batch, planner, **opts
) -> dict:
    """The planner's fields of a summary, shared by :func:`evaluate` and
    :func:`planned_success` (``opts``: queries, sigma, seed, max_attempts, backoff_steps,
    max_penetration, min_distance, max_distance)."""
    ok = passes_criteria(plan_nom)
    return {
        "hand": str(meta.get("hand")),
        "object": str(meta.get("object")),
        "queries": int(opts["queries"]),
        "components": int(model.n_components),
        "training_size": int(meta.get("training_size", len(ds))),
        "encoding": model.orientation_encoding,
        "sigma": float(planner.sigma),
        # The per-component radii the planner projected onto in place of sigma, if any.
        "trust_radii": planner.radii.tolist() if planner.trust_radii else None,
        "seed": int(opts["seed"]),
        "success_rate": mean_rate(ok),
        "force_closure_rate": mean_rate(plan_nom[:, EXEC_COLUMNS["force_closure"]] > 0),
        "collision_free_rate": mean_rate(plan_nom[:, EXEC_COLUMNS["collision_free"]] > 0),
        "feasible_rate": mean_rate(plan_nom[:, EXEC_COLUMNS["feasible"]] > 0),
        "projected_rate": mean_rate(np.asarray(batch.projected)),
        "quality_train_mean": float(np.mean(ds.epsilon)),
        "quality_result_mean": float(np.mean(plan_nom[ok, EXEC_COLUMNS["epsilon"]]))
        if ok.any()
        else None,
        "check_geometry": bool(planner.checks_geometry),
        "max_attempts": int(opts["max_attempts"]),
        "backoff_steps": int(opts["backoff_steps"]),
        "planner_collision_free_rate": mean_rate(np.asarray(batch.collision_free))
        if batch.checked
        else None,
        "fallback_rate": mean_rate(np.asarray(batch.attempts) > 1) if batch.checked else None,
        "max_penetration_m": float(opts["max_penetration"]),
        "query_distance_m": [float(opts["min_distance"]), float(opts["max_distance"])],
        "dataset": str(ds_path),
    }


def _plan_per_query(q_poses, q_dist, batch, p_pose, p_joints, plan_nom) -> dict:
    """The planner's per-query arrays, shared by :func:`evaluate` and
    :func:`planned_success`."""
    return {
        "query_pose": q_poses,
        "query_distance": q_dist,
        "plan_pose": p_pose,
        "plan_joints": p_joints,
        "projected": np.asarray(batch.projected),
        "mahalanobis": np.asarray(batch.mahalanobis),
        "plan_clearance": np.asarray(batch.clearance),
        "plan_attempts": np.asarray(batch.attempts),
        "plan_component": np.asarray(batch.component),
        "plan": plan_nom,
    }


def evaluate(
    model_path: str | os.PathLike,
    *,
    dataset: str | os.PathLike | None = None,
    queries: int = 3000,
    seed: int = 0,
    sigma: float | None = None,
    workers: int = 1,
    noise_pos: float = DEFAULT_NOISE_POS,
    noise_rot_deg: float = DEFAULT_NOISE_ROT_DEG,
    max_penetration: float = DEFAULT_MAX_PENETRATION,
    min_distance: float = DEFAULT_MIN_DISTANCE,
    max_distance: float = DEFAULT_MAX_DISTANCE,
    progress: bool = True,
    model=None,
    lift_queries: int = 0,
    lift_mass: float = DEFAULT_LIFT_MASS,
    check_geometry: bool = True,
    max_attempts: int = 4,
    backoff_steps: int = 0,
    validated_baseline: bool = False,
) -> dict:
    """Evaluate a grasp model against the nearest-training-grasp baseline.

    Parameters
    ----------
    model_path : path
        Model JSON (``graspgmm fit``).
    dataset : path, optional
        Its training set (default: found by :func:`find_dataset`).
    queries, seed, sigma, workers : int, int, float, int
        Number of queries, run seed, the planner's Mahalanobis threshold, worker processes.
    noise_pos, noise_rot_deg : float
        Object-pose noise for robust success: position sigma (m), rotation sigma (degrees).
    max_penetration : float
        Penetration of the open hand at placement (m) above which a grasp is in collision.
    min_distance, max_distance : float
        Query distance range from the surface (m).
    progress : bool
        tqdm bars on stderr.
    model : graspgmm.GmmModel, optional
        Evaluate this model instead of loading ``model_path`` (then ``dataset`` is required).
    lift_queries : int
        Run the :class:`LiftTest` on the nominal grasps of both methods for the first
        ``lift_queries`` queries (0: none, ``lift_rate`` is null).
    lift_mass : float
        Object mass (kg) for the lift test.
    check_geometry : bool
        Plan with the core's geometry check and bounded fallback. A model file
        without a geometry section gets one from its dataset's hand and object
        (:func:`graspgmm.scenario.geometry_for_metadata`). ``False``: the paper's open-loop plan.
    max_attempts, backoff_steps : int
        The fallback's tries per query and back-off repairs per try (see
        :class:`graspgmm.Planner`).
    validated_baseline : bool
        Also judge the nearest *validated* training grasp
        (:func:`~graspgmm.evaluation.validation.validate_grasps`: replay, lift test and
        object noise per training grasp, about 4 + 20 executions each), in
        ``summary["validated_baseline"]``.

    Returns
    -------
    dict
        ``summary`` (the JSON fields), ``per_query`` (dict of arrays, shape (queries, ...)),
        ``spec`` (:class:`ExecutorSpec`) and ``renders`` data.
    """
    queries, workers = check_run_options(queries, workers, seed, sigma, max_penetration)
    model, meta, ds, ds_path = load_inputs(model_path, dataset, model)
    noise = object_noise(queries, seed, noise_pos, noise_rot_deg)
    (model,) = with_geometry([model], ds.metadata, check_geometry)
    planner = make_planner(
        model, sigma, check_geometry, max_attempts, max_penetration, backoff_steps
    )
    if isinstance(lift_queries, bool) or not isinstance(lift_queries, int | np.integer):
        raise EvaluationError(f"lift_queries must be an integer >= 0, got {lift_queries!r}")
    if lift_queries < 0 or not (np.isfinite(lift_mass) and lift_mass > 0):
        raise EvaluationError(f"bad lift test options: {lift_queries} queries, {lift_mass} kg")
    spec = ExecutorSpec.from_metadata(ds.metadata, max_penetration, lift_mass)
    ex = Executor(spec)  # also validates hand and object early, in this process
    obj = ex.obj

    t0 = time.perf_counter()
    q_poses, q_dist = sample_queries(
        obj, queries, seed, min_distance=min_distance, max_distance=max_distance
    )
    t_queries = time.perf_counter() - t0

    # Planning: one batch for the execution, then single calls for the timing.
    batch, p_pose, p_joints = _plan(planner, q_poses)
    ident = _IDENTITY.copy()
    for k in range(min(50, queries)):  # warm caches before timing
        planner.plan(q_poses[k], ident)
    plan_ns = np.empty(queries)
    for k in range(queries):
        a = time.perf_counter_ns()
        planner.plan(q_poses[k], ident)
        plan_ns[k] = time.perf_counter_ns() - a
    core_ns = np.asarray(planner.time_plans(q_poses, ident), dtype=float)

    base = NearestGraspBaseline(model, ds.hand_pose, ds.joints)
    b_idx = base.query(q_poses)
    for k in range(min(50, queries)):
        base.lookup(q_poses[k])
    look_ns = np.empty(queries)
    for k in range(queries):
        a = time.perf_counter_ns()
        base.lookup(q_poses[k])
        look_ns[k] = time.perf_counter_ns() - a
    look_core_ns = np.asarray(base.time_lookups(q_poses), dtype=float)

    # Continuity: each query's neighbour 1 cm and 5 deg away, planned and looked up.
    nb_poses = neighbour_queries(q_poses, seed)
    nb_batch, nb_pose, _ = _plan(planner, nb_poses)
    nb_idx = base.query(nb_poses)

    # Executions: planner nominal and perturbed, baseline perturbed, and each distinct
    # training grasp the baseline picked, nominal (a replay; the same for every query using it).
    c = obj.center_of_mass
    uniq, inv = np.unique(b_idx, return_inverse=True)
    all_pose = np.concatenate(
        [
            p_pose,
            perturb_hand_poses(p_pose, noise, c),
            perturb_hand_poses(ds.hand_pose[b_idx], noise, c),
            ds.hand_pose[uniq],
        ]
    )
    all_out = np.concatenate([p_joints, p_joints, ds.joints[b_idx], ds.joints[uniq]])
    n_lift = min(int(lift_queries), queries)
    lift = np.zeros(len(all_pose), dtype=bool)
    lift[:n_lift] = True
    lift[3 * queries :] = np.isin(uniq, b_idx[:n_lift])
    t1 = time.perf_counter()
    rows = execute_all(
        spec, all_pose, all_out, workers, progress, f"{spec.hand}/{obj.name}", ex, lift
    )
    t_exec = time.perf_counter() - t1
    n = queries
    plan_nom, plan_rob, base_rob = rows[:n], rows[n : 2 * n], rows[2 * n : 3 * n]
    base_nom = rows[3 * n :][inv]
    col = EXEC_COLUMNS
    success, rate = passes_criteria, mean_rate

    ps = _plan_summary(
        model,
        meta,
        ds,
        ds_path,
        plan_nom,
        batch,
        planner,
        queries=n,
        sigma=sigma,
        seed=seed,
        max_attempts=max_attempts,
        backoff_steps=backoff_steps,
        max_penetration=max_penetration,
        min_distance=min_distance,
        max_distance=max_distance,
    )
    mv_p, mv_a = hand_motion(q_poses, p_pose)
    bm_p, bm_a = hand_motion(q_poses, ds.hand_pose[b_idx])
    pkey = (str(meta.get("hand")), str(meta.get("object")))
    summary = {
        **{k: ps[k] for k in _HEAD_FIELDS},
        "success_rate_ci95": rate_interval_of(success(plan_nom)),
        "lift_rate": rate(plan_nom[:n_lift, col["lift"]] > 0) if n_lift else None,
        "lift_rate_ci95": rate_interval_of(plan_nom[:n_lift, col["lift"]] > 0),
        "lift_queries": n_lift,
        "lift_mass_kg": float(lift_mass),
        "quality_train_mean": ps["quality_train_mean"],
        "quality_result_mean": ps["quality_result_mean"],
        "plan_time_us": timing_stats(plan_ns),
        "plan_time_core_us": timing_stats(core_ns),
        **{k: ps[k] for k in _CHECK_FIELDS},
        "robust_success_rate": rate(success(plan_rob)),
        "robust_force_closure_rate": rate(plan_rob[:, col["force_closure"]] > 0),
        "robust_collision_free_rate": rate(plan_rob[:, col["collision_free"]] > 0),
        **closeness_summary(
            base.features, q_poses, p_pose, nb_pose, batch.component, nb_batch.component
        ),
        "continuity_step": {"position_m": CONTINUITY_STEP_M, "angle_deg": CONTINUITY_STEP_DEG},
        "memory_bytes": model_nbytes(model),
        "noise": {"position_sigma_m": float(noise_pos), "rotation_sigma_deg": float(noise_rot_deg)},
        "max_penetration_m": ps["max_penetration_m"],
        "query_distance_m": ps["query_distance_m"],
        "baseline": {
            "method": "nearest training grasp (exact scan in the Rust core, normalized query dims)",
            "success_rate": rate(success(base_nom)),
            "force_closure_rate": rate(base_nom[:, col["force_closure"]] > 0),
            "collision_free_rate": rate(base_nom[:, col["collision_free"]] > 0),
            "feasible_rate": rate(base_nom[:, col["feasible"]] > 0),
            "robust_success_rate": rate(success(base_rob)),
            "robust_force_closure_rate": rate(base_rob[:, col["force_closure"]] > 0),
            "robust_collision_free_rate": rate(base_rob[:, col["collision_free"]] > 0),
            "quality_result_mean": float(np.mean(base_nom[success(base_nom), col["epsilon"]]))
            if success(base_nom).any()
            else None,
            "lift_rate": rate(base_nom[:n_lift, col["lift"]] > 0) if n_lift else None,
            "lift_rate_ci95": rate_interval_of(base_nom[:n_lift, col["lift"]] > 0),
            "plan_time_us": timing_stats(look_ns),
            "plan_time_core_us": timing_stats(look_core_ns),
            **closeness_summary(
                base.features, q_poses, ds.hand_pose[b_idx], ds.hand_pose[nb_idx], b_idx, nb_idx
            ),
            "memory_bytes": int(base.nbytes),
            "distinct_grasps": len(uniq),
        },
        "paper": None,
        "dataset": ps["dataset"],
        "seconds": {
            "queries": t_queries,
            "execution": t_exec,
            "executions": len(all_pose),
            "workers": workers,
        },
    }
    if validated_baseline:
        summary["validated_baseline"] = validated_baseline_summary(
            model, ds, spec, ex, q_poses, nb_poses, noise, n_lift, workers, progress,
            noise_pos=noise_pos, noise_rot_deg=noise_rot_deg,
        )  # fmt: skip
    if pkey in PAPER_TABLE_I:
        t = PAPER_TABLE_I[pkey]
        summary["paper"] = {
            "training_size": t[0],
            "quality_train_mean": t[1],
            "components": t[2],
            "success_rate": t[3],
            "quality_result_mean": t[4],
            "time_mean_ms": t[5],
            "time_var_ms": t[6],
        }
    n_all = rows.shape[1] - len(EXEC_FIELDS)
    pq = _plan_per_query(q_poses, q_dist, batch, p_pose, p_joints, plan_nom)
    per_query = {
        **{k: pq[k] for k in ("query_pose", "query_distance", "plan_pose", "plan_joints")},
        **{k: pq[k] for k in ("projected", "mahalanobis")},
        "plan_time_us": plan_ns / 1e3,
        "plan_time_core_us": core_ns / 1e3,
        **{k: pq[k] for k in ("plan_clearance", "plan_attempts", "plan_component", "plan")},
        "plan_robust": plan_rob,
        "baseline_index": b_idx,
        "baseline": base_nom,
        "baseline_robust": base_rob,
        "baseline_time_us": look_ns / 1e3,
        "motion": np.c_[mv_p, mv_a, bm_p, bm_a],
        "noise": noise,
        "n_all": n_all,
    }
    ex.scene.close()
    return {"summary": summary, "per_query": per_query, "spec": spec}


#: Options of :func:`planned_success` (and of :func:`success_scores`, which passes them on).
PLANNED_OPTIONS = (
    "queries",
    "seed",
    "sigma",
    "workers",
    "max_penetration",
    "min_distance",
    "max_distance",
    "progress",
    "check_geometry",
    "max_attempts",
    "backoff_steps",
    "lift",
)


def planned_success(
    model_path: str | os.PathLike | None = None,
    *,
    dataset: str | os.PathLike | None = None,
    queries: int = 300,
    seed: int = 0,
    sigma: float | None = None,
    workers: int = 1,
    max_penetration: float = DEFAULT_MAX_PENETRATION,
    min_distance: float = DEFAULT_MIN_DISTANCE,
    max_distance: float = DEFAULT_MAX_DISTANCE,
    progress: bool = True,
    model=None,
    check_geometry: bool = True,
    max_attempts: int = 4,
    backoff_steps: int = 0,
    lift: bool = False,
) -> dict:
    """The light evaluation: plan the queries and execute only the planner's nominal grasps.

    The same queries, planner, :class:`Executor` and criteria as :func:`evaluate` (the
    geometry check on by default), without the timings, the baseline, the object-pose noise
    and the lift test: a quarter or less of :func:`evaluate`'s executions. With the same
    arguments, ``success_rate`` and every planner field equal :func:`evaluate`'s exactly
    (tested). Used to choose K by grasp success (:func:`success_scores`).

    Parameters
    ----------
    model_path, dataset, model
        As in :func:`evaluate`.
    queries, seed, sigma, workers, max_penetration, min_distance, max_distance, progress
        As in :func:`evaluate`; ``queries`` defaults to 300.
    check_geometry, max_attempts, backoff_steps
        As in :func:`evaluate`.
    lift : bool
        Also run :class:`LiftTest` on every planned grasp that meets the three criteria
        (the ``lift`` column of ``per_query["plan"]``: 1 held, 0 dropped or not a grasp;
        summary ``lift_rate``). Off by default: on a concave object a lift test costs
        about 20 executions.

    Returns
    -------
    dict
        ``summary`` (evaluate's planner fields: ``success_rate``, the per-criterion rates,
        ``projected_rate``, ``quality_result_mean``, the check's fields, ``lift_rate`` (None
        without ``lift``), ``seconds``),
        ``per_query`` (query and plan arrays, ``plan``: the executions, as in
        :func:`evaluate`) and ``spec``.

    Raises
    ------
    EvaluationError
        Bad options or files, as :func:`evaluate`.
    """
    queries, workers = check_run_options(queries, workers, seed, sigma, max_penetration)
    model, _, ds, ds_path = load_inputs(model_path, dataset, model)
    return planned_runs(
        [model],
        ds,
        ds_path,
        queries=queries,
        seed=seed,
        sigma=sigma,
        workers=workers,
        max_penetration=max_penetration,
        min_distance=min_distance,
        max_distance=max_distance,
        progress=progress,
        check_geometry=check_geometry,
        max_attempts=max_attempts,
        backoff_steps=backoff_steps,
        lift=bool(lift),
    )[0]


def planned_runs(
    models: list,
    ds,
    ds_path: Path,
    *,
    queries: int,
    workers: int,
    progress: bool,
    sigmas: list | None = None,
    **opts,
) -> list[dict]:
    """:func:`planned_success` of several models of one dataset on the same queries.

    The queries are sampled once and every model's grasps go through one :func:`execute_all`
    (one worker pool, one progress bar); an execution depends only on its pose and joints,
    so each result equals a separate :func:`planned_success` call. ``sigmas`` (one per
    model) replaces ``opts["sigma"]`` model by model: one model at several σ is several runs.
    """
    check, lift = opts["check_geometry"], opts.pop("lift", False)
    models = with_geometry(models, ds.metadata, check)
    sigmas = [opts["sigma"]] * len(models) if sigmas is None else list(sigmas)
    if len(sigmas) != len(models):
        raise EvaluationError(f"planned_runs: {len(sigmas)} sigmas for {len(models)} models")
    planners = [
        make_planner(
            m,
            sg,
            check,
            opts["max_attempts"],
            opts["max_penetration"],
            opts["backoff_steps"],
        )
        for m, sg in zip(models, sigmas, strict=True)
    ]
    spec = ExecutorSpec.from_metadata(ds.metadata, opts["max_penetration"])
    ex = Executor(spec)
    try:
        t0 = time.perf_counter()
        q_poses, q_dist = sample_queries(
            ex.obj,
            queries,
            opts["seed"],
            min_distance=opts["min_distance"],
            max_distance=opts["max_distance"],
        )
        t_queries = time.perf_counter() - t0
        plans = [_plan(p, q_poses) for p in planners]
        t1 = time.perf_counter()
        ks = ",".join(str(m.n_components) for m in models)
        rows = execute_all(
            spec,
            np.concatenate([p[1] for p in plans]),
            np.concatenate([p[2] for p in plans]),
            workers,
            progress,
            f"{spec.hand}/{ex.obj.name} K={ks}"
            if len(models) > 1
            else f"{spec.hand}/{ex.obj.name}",
            ex,
            np.full(queries * len(models), bool(lift)),
        )
        t_exec = time.perf_counter() - t1
    finally:
        ex.scene.close()
    out = []
    for j, (model, planner, (batch, p_pose, p_joints)) in enumerate(
        zip(models, planners, plans, strict=True)
    ):
        plan_nom = rows[j * queries : (j + 1) * queries]
        summary = _plan_summary(
            model,
            dict(model.metadata),
            ds,
            ds_path,
            plan_nom,
            batch,
            planner,
            queries=queries,
            **opts,
        )
        summary["lift_rate"] = mean_rate(plan_nom[:, EXEC_COLUMNS["lift"]] > 0) if lift else None
        summary["seconds"] = {
            "queries": t_queries,
            "execution": t_exec / len(models),
            "executions": queries,
            "workers": workers,
        }
        pq = _plan_per_query(q_poses, q_dist, batch, p_pose, p_joints, plan_nom)
        pq["n_all"] = rows.shape[1] - len(EXEC_FIELDS)
        out.append({"summary": summary, "per_query": pq, "spec": spec})
    return out
