"""How close to the hand, how steady and how varied the planned grasps are.

The paper plans for a hand that reaches while the object moves: the grasp it returns should be
near the hand, move little when the hand or the object moves a little, and differ across the
hand's approaches. Three measures, each for the planner and for a lookup baseline alike:

* **hand motion**: from the query pose to the returned grasp, in metres, degrees and the model's
  normalized query space (:func:`hand_motion`, :func:`normalized_motion`);
* **continuity**: each query and a neighbour 1 cm and 5° from it (:func:`neighbour_queries`);
  how far their two grasps are (median, p95) and how often the choice switches, to another
  component or another stored grasp (:func:`continuity`);
* **variety**: how many distinct grasps the queries get, two grasps being the same within 5 mm
  and 5° (:func:`distinct_grasps`).

Nothing here runs the simulator: the measures cost one more batch of plans.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from graspgmm.errors import EvaluationError
from graspgmm.evaluation.queries import hand_motion

__all__ = [
    "CONTINUITY_STEP_DEG",
    "CONTINUITY_STEP_M",
    "VARIETY_TOLERANCE_DEG",
    "VARIETY_TOLERANCE_M",
    "closeness_summary",
    "continuity",
    "distinct_grasps",
    "grasp_clusters",
    "neighbour_queries",
    "normalized_motion",
]

#: The neighbour query's distance from its query: 1 cm along a random direction, 5° about a
#: random axis (a hand in a 1 kHz loop moves this much in well under a second).
CONTINUITY_STEP_M = 0.01
CONTINUITY_STEP_DEG = 5.0
#: Two grasps closer than this in position and in angle count as one for the variety.
VARIETY_TOLERANCE_M = 0.005
VARIETY_TOLERANCE_DEG = 5.0


def normalized_motion(features, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance between pose sets (N, 7) in the model's normalized query space, shape (N,).

    ``features`` maps poses (N, 7) to normalized query features, e.g.
    :meth:`graspgmm.evaluation.baseline.NearestGraspBaseline.features` (position and encoded
    orientation, ``(x - mean) / scale``): the space the planner's Mahalanobis distances and the
    baseline's lookup live in.
    """
    return np.linalg.norm(features(a) - features(b), axis=1)


def neighbour_queries(
    poses: np.ndarray,
    seed: int,
    step_m: float = CONTINUITY_STEP_M,
    step_deg: float = CONTINUITY_STEP_DEG,
) -> np.ndarray:
    """For each pose (N, 7), a neighbour exactly ``step_m`` and ``step_deg`` from it.

    Neighbour ``i`` draws a direction and an axis, uniform on the sphere, from
    ``default_rng([seed, i, 2])``: it depends on ``seed`` and ``i`` alone. The rotation is
    applied in the hand's own frame, ``R' = R · exp(step · axis)``, so the angle between the two
    orientations is ``step_deg`` whatever ``R``.

    Raises
    ------
    EvaluationError
        For a step that is negative or not finite.
    """
    if not (np.isfinite(step_m) and step_m >= 0 and np.isfinite(step_deg) and step_deg >= 0):
        raise EvaluationError(f"bad continuity step: {step_m} m, {step_deg} deg")
    poses = np.asarray(poses, dtype=float).reshape(-1, 7)
    n = len(poses)
    dirs, axes = np.empty((n, 3)), np.empty((n, 3))
    for i in range(n):
        rng = np.random.default_rng([seed, i, 2])
        d, a = rng.normal(size=3), rng.normal(size=3)
        dirs[i], axes[i] = d / np.linalg.norm(d), a / np.linalg.norm(a)
    rot = Rotation.from_quat(poses[:, 3:]) * Rotation.from_rotvec(axes * np.radians(step_deg))
    q = rot.as_quat()
    q[q[:, 3] < 0] *= -1
    return np.c_[poses[:, :3] + step_m * dirs, q]


def continuity(a: np.ndarray, b: np.ndarray, choice_a, choice_b) -> dict:
    """How far the grasps of neighbouring queries are, and how often the choice switches.

    Parameters
    ----------
    a, b : ndarray, shape (N, 7)
        The grasps planned for the queries and for their neighbours.
    choice_a, choice_b : array_like, shape (N,)
        What was chosen for each: the component (planner) or the stored grasp's index (lookup).

    Returns
    -------
    dict
        ``position_median_m``, ``position_p95_m``, ``angle_median_deg``, ``angle_p95_deg``,
        ``switch_rate`` (share of pairs whose choices differ), ``pairs``.
    """
    dp, da = hand_motion(np.asarray(a, float), np.asarray(b, float))
    if len(dp) == 0:
        raise EvaluationError("continuity needs at least one query pair")
    switched = np.asarray(choice_a) != np.asarray(choice_b)
    return {
        "position_median_m": float(np.median(dp)),
        "position_p95_m": float(np.percentile(dp, 95)),
        "angle_median_deg": float(np.median(da)),
        "angle_p95_deg": float(np.percentile(da, 95)),
        "switch_rate": float(np.mean(switched)),
        "pairs": len(dp),
    }


def grasp_clusters(
    poses: np.ndarray,
    tol_m: float = VARIETY_TOLERANCE_M,
    tol_deg: float = VARIETY_TOLERANCE_DEG,
) -> np.ndarray:
    """Leader clustering of palm poses (N, 7): each pose's cluster leader, shape (N,).

    In the given order, a pose joins the first earlier leader within ``tol_m`` in position and
    ``tol_deg`` in angle, or leads a cluster of its own. Deterministic; every pose is within one
    tolerance of its leader, and no two leaders are within one tolerance of each other.
    """
    poses = np.asarray(poses, dtype=float).reshape(-1, 7)
    cos_half = np.cos(np.radians(tol_deg) / 2)  # angle <= tol  <=>  |q1·q2| >= cos(tol / 2)
    quats = poses[:, 3:] / np.linalg.norm(poses[:, 3:], axis=1, keepdims=True)
    leaders: list[int] = []
    label = np.empty(len(poses), dtype=np.int64)
    for i, (p, q) in enumerate(zip(poses[:, :3], quats, strict=True)):
        if leaders:
            lead = np.asarray(leaders)
            same = (np.sum((poses[lead, :3] - p) ** 2, axis=1) <= tol_m**2) & (
                np.abs(quats[lead] @ q) >= cos_half
            )
            if same.any():
                label[i] = lead[np.argmax(same)]
                continue
        leaders.append(i)
        label[i] = i
    return label


def distinct_grasps(
    poses: np.ndarray,
    tol_m: float = VARIETY_TOLERANCE_M,
    tol_deg: float = VARIETY_TOLERANCE_DEG,
) -> int:
    """The number of distinct grasps among palm poses (N, 7): the clusters of
    :func:`grasp_clusters`."""
    return len(np.unique(grasp_clusters(poses, tol_m, tol_deg)))


def closeness_summary(features, queries, grasps, neighbour_grasps, choice, neighbour_choice):
    """A method's ``hand_motion``, ``continuity`` and ``variety`` fields of an evaluation
    summary.

    Parameters
    ----------
    features : callable
        Normalized query features of poses (:func:`normalized_motion`).
    queries, grasps, neighbour_grasps : ndarray, shape (N, 7)
        The queries, the grasps returned for them and for their neighbours.
    choice, neighbour_choice : array_like, shape (N,)
        The component or stored grasp behind each (:func:`continuity`).
    """
    dp, da = hand_motion(queries, grasps)
    return {
        "hand_motion": {
            "position_median_m": float(np.median(dp)),
            "angle_median_deg": float(np.median(da)),
            "normalized_median": float(np.median(normalized_motion(features, queries, grasps))),
        },
        "continuity": continuity(grasps, neighbour_grasps, choice, neighbour_choice),
        "variety": {
            "distinct_grasps": distinct_grasps(grasps),
            "position_tolerance_m": VARIETY_TOLERANCE_M,
            "angle_tolerance_deg": VARIETY_TOLERANCE_DEG,
        },
    }
