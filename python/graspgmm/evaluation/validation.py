"""Validating training grasps one by one: the strong lookup baseline's stored set.

A user who wants no model can validate the training grasps once and look up the nearest valid
one. A grasp is *valid* when it passes what the planner's components must pass
(:mod:`graspgmm.selection`): it succeeds when replayed, it holds in the lift test, and it still
succeeds when the object's pose is off by the evaluation's noise (5 mm, 3°) in each of
``draws`` independent draws.
"""

from __future__ import annotations

import numpy as np

from graspgmm.errors import EvaluationError
from graspgmm.evaluation.baseline import NearestGraspBaseline
from graspgmm.evaluation.closeness import (
    closeness_summary,
)
from graspgmm.evaluation.queries import object_noise, perturb_hand_poses
from graspgmm.evaluation.stats import mean_rate, rate_interval_of, timing_stats
from graspgmm.sim.judge import EXEC_COLUMNS, execute_all, passes_criteria

__all__ = ["DEFAULT_DRAWS", "VALIDATION_SEED", "validate_grasps", "validated_baseline_summary"]

#: Object-pose noise draws per grasp; a grasp must succeed in all of them.
DEFAULT_DRAWS = 3
#: Seed of the validation's noise: other draws than any evaluation's (seeds 0, 1, ...).
VALIDATION_SEED = 104729


def validate_grasps(
    spec,
    hand_pose: np.ndarray,
    joints: np.ndarray,
    *,
    noise_pos: float,
    noise_rot_deg: float,
    draws: int = DEFAULT_DRAWS,
    workers: int = 1,
    progress: bool = True,
    executor=None,
    center: np.ndarray | None = None,
) -> dict:
    """Replay, lift-test and perturb every stored grasp.

    Parameters
    ----------
    spec : graspgmm.scenario.ExecutorSpec
        The scene (hand, object, judge) the grasps were made in.
    hand_pose : ndarray, shape (N, 7)
    joints : ndarray, shape (N, n_out)
    noise_pos, noise_rot_deg : float
        The object-pose noise: position sigma (m), rotation sigma (degrees).
    draws : int
        Noise draws per grasp; draw ``j`` of grasp ``i`` is
        :func:`~graspgmm.evaluation.queries.object_noise` row ``i * draws + j`` of
        :data:`VALIDATION_SEED`.
    workers, progress, executor
        As :func:`graspgmm.sim.judge.execute_all`.
    center : ndarray, shape (3,), optional
        The object's centre of mass (the noise rotates about it); default: the executor's.

    Returns
    -------
    dict
        ``valid``, ``success``, ``lift``, ``robust`` (bool arrays, shape (N,)) and
        ``executions``.

    Raises
    ------
    EvaluationError
        For ``draws`` < 1 or no grasp.
    """
    n = len(hand_pose)
    if isinstance(draws, bool) or not isinstance(draws, int | np.integer) or draws < 1:
        raise EvaluationError(f"draws must be a positive integer, got {draws!r}")
    if n == 0:
        raise EvaluationError("no grasp to validate")
    if center is None:
        if executor is None:
            raise EvaluationError("validate_grasps needs the object's centre or an executor")
        center = executor.obj.center_of_mass
    noise = object_noise(n * draws, VALIDATION_SEED, noise_pos, noise_rot_deg)
    rep = np.repeat(np.arange(n), draws)
    poses = np.concatenate([hand_pose, perturb_hand_poses(hand_pose[rep], noise, center)])
    outs = np.concatenate([joints, joints[rep]])
    lift = np.r_[np.ones(n, dtype=bool), np.zeros(n * draws, dtype=bool)]
    rows = execute_all(spec, poses, outs, workers, progress, "validate", executor, lift)
    success = passes_criteria(rows[:n])
    held = rows[:n, EXEC_COLUMNS["lift"]] > 0
    robust = passes_criteria(rows[n:]).reshape(n, draws).all(axis=1)
    return {
        "valid": success & held & robust,
        "success": success,
        "lift": held,
        "robust": robust,
        "executions": len(poses),
    }


def validated_baseline_summary(
    model, ds, spec, ex, q_poses, nb_poses, noise, n_lift, workers, progress, **noise_opts
) -> dict:
    """The summary of the nearest *validated* training grasp, judged on the evaluation's queries
    (and their neighbours ``nb_poses``) and object ``noise``: its nominal verdicts and lift are
    the validation's (a verdict depends on the grasp alone), its robust success is executed.
    ``noise_opts``: ``noise_pos`` and ``noise_rot_deg`` of :func:`validate_grasps`."""
    val = validate_grasps(
        spec, ds.hand_pose, ds.joints, workers=workers, progress=progress, executor=ex,
        **noise_opts,
    )  # fmt: skip
    keep = np.flatnonzero(val["valid"])
    head = {
        "method": "nearest validated training grasp (success, lift, "
        f"{DEFAULT_DRAWS} noise draws; exact scan in the Rust core)",
        "draws": DEFAULT_DRAWS,
        "validated": len(keep),
        "of": len(ds),
        "validated_rate": mean_rate(val["valid"]),
        "validation_lift_rate": mean_rate(val["lift"]),
        "validation_robust_rate": mean_rate(val["robust"]),
        "validation_executions": int(val["executions"]),
    }
    if not len(keep):
        return head
    base = NearestGraspBaseline(model, ds.hand_pose[keep], ds.joints[keep])
    idx, nb_idx = keep[base.query(q_poses)], keep[base.query(nb_poses)]
    rob = execute_all(
        spec, perturb_hand_poses(ds.hand_pose[idx], noise, ex.obj.center_of_mass),
        ds.joints[idx], workers, progress, "validated baseline", ex,
    )  # fmt: skip
    look_ns = np.asarray(base.time_lookups(q_poses), dtype=float)
    held = val["lift"][idx[:n_lift]]
    return {
        **head,
        "success_rate": mean_rate(val["success"][idx]),
        "robust_success_rate": mean_rate(passes_criteria(rob)),
        "lift_rate": mean_rate(held) if n_lift else None,
        "lift_rate_ci95": rate_interval_of(held),
        "plan_time_core_us": timing_stats(look_ns),
        **closeness_summary(
            base.features, q_poses, ds.hand_pose[idx], ds.hand_pose[nb_idx], idx, nb_idx
        ),
        "memory_bytes": int(base.nbytes),
    }
