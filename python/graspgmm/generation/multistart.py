"""Starts and results of the iCub multistart: random initial conditions for the grasp NLP
(:mod:`graspgmm.generation.nlp`) and the clustering of its solutions into distinct optima.
"""

from __future__ import annotations

import numpy as np

from graspgmm.generation.nlp import NlpSettings, cross
from graspgmm.hands.icub import ICubHand
from graspgmm.superquadric import Superquadric

__all__ = ["canonical_under_symmetry", "distinct_optima", "initial_guess", "matrix_to_quat"]


def initial_guess(
    hand: ICubHand, obj: Superquadric, rng: np.random.Generator, settings: NlpSettings | None = None
) -> np.ndarray:
    """A random initial condition spread over the space around the object.

    The palm faces the object from a uniformly random direction ``u`` at 1-4 cm from the
    surface point along ``u`` (palm z = -u) with a uniformly random roll; joints uniform
    in the middle 80 % of their ranges; forces share the object's weight and squeeze
    along ``-u``.

    Parameters
    ----------
    hand : ICubHand
    obj : Superquadric
    rng : numpy.random.Generator
    settings : NlpSettings, optional

    Returns
    -------
    ndarray, shape (33,)
    """
    s = settings or NlpSettings()
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    surface = obj.project(u * obj.characteristic_radius)
    pos = surface + u * rng.uniform(0.01, 0.04)
    z = -u
    a = rng.normal(size=3)
    x_axis = a - (a @ z) * z
    x_axis /= np.linalg.norm(x_axis)
    rot = np.column_stack([x_axis, cross(z, x_axis), z])
    quat = matrix_to_quat(rot)
    lo, hi = hand.lower, hand.upper
    theta = lo + (hi - lo) * rng.uniform(0.1, 0.9, size=len(lo))
    w = s.gravity * obj.mass
    forces = np.tile([0.0, 0.0, w / 3.0], 3) + np.concatenate([-0.5 * u] * 3)
    internal = np.zeros(9)
    return np.concatenate([pos, quat, theta, forces, internal])


def canonical_under_symmetry(
    hand_pose: np.ndarray, obj: Superquadric
) -> tuple[np.ndarray, np.ndarray]:
    """Palm positions (N, 3) and rotations (N, 3, 3) moved by the object's own rotations.

    A superquadric is symmetric under half turns about its three axes; with ``a1 == a2``
    and ``eps2 == 1`` (round section) also under any turn about z. Each grasp is replaced
    by its image with the palm position at azimuth 0 (round) or with ``x, y >= 0``, and
    (round) ``z >= 0``, so that symmetric copies of one grasp coincide. Reflections are not
    used: the hand is chiral.
    """
    from scipy.spatial.transform import Rotation

    pos = np.array(hand_pose[:, :3], dtype=float) - obj.center_of_mass
    rot = Rotation.from_quat(hand_pose[:, 3:]).as_matrix()
    n = len(pos)
    g = np.tile(np.eye(3), (n, 1, 1))
    if np.isclose(obj.a1, obj.a2) and np.isclose(obj.eps2, 1.0):
        az = np.arctan2(pos[:, 1], pos[:, 0])
        g = Rotation.from_rotvec(np.outer(-az, [0.0, 0.0, 1.0])).as_matrix()
        flip = (g @ pos[:, :, None])[:, 2, 0] < 0
        g[flip] = np.diag([1.0, -1.0, -1.0]) @ g[flip]  # half turn about x
    else:
        x_neg, y_neg = pos[:, 0] < 0, pos[:, 1] < 0
        g[x_neg & y_neg] = np.diag([-1.0, -1.0, 1.0])  # half turn about z
        g[x_neg & ~y_neg] = np.diag([-1.0, 1.0, -1.0])  # about y
        g[~x_neg & y_neg] = np.diag([1.0, -1.0, -1.0])  # about x
    return (g @ pos[:, :, None])[:, :, 0], g @ rot


def distinct_optima(
    hand_pose: np.ndarray,
    joints: np.ndarray,
    obj: Superquadric | None = None,
    *,
    position_tol: float = 0.01,
    angle_tol_deg: float = 15.0,
    joint_tol: float = 0.1,
) -> np.ndarray:
    """Cluster grasps into distinct optima by pose and joint distance.

    Greedy leader clustering in input order: a grasp joins the first cluster whose leader
    is within ``position_tol`` (m) in palm position, ``angle_tol_deg`` in palm rotation and
    ``joint_tol`` (rad) in every joint, else it leads a new cluster. With ``obj`` the poses
    are first moved by the object's symmetries (:func:`canonical_under_symmetry`), so that
    copies of one grasp about a cylinder's axis count once.

    Parameters
    ----------
    hand_pose : ndarray, shape (N, 7)
    joints : ndarray, shape (N, n_out)
    obj : Superquadric, optional
    position_tol, angle_tol_deg, joint_tol : float

    Returns
    -------
    ndarray of int, shape (N,)
        Cluster label of each grasp; ``labels.max() + 1`` distinct optima.
    """
    from scipy.spatial.transform import Rotation

    hand_pose = np.asarray(hand_pose, dtype=float)
    joints = np.asarray(joints, dtype=float)
    if obj is None:
        pos = hand_pose[:, :3]
        rot = Rotation.from_quat(hand_pose[:, 3:]).as_matrix()
    else:
        pos, rot = canonical_under_symmetry(hand_pose, obj)
    cos_tol = np.cos(np.deg2rad(angle_tol_deg))
    labels = np.full(len(pos), -1)
    leaders: list[int] = []
    for i in range(len(pos)):
        if leaders:
            li = np.array(leaders)
            # cos of the relative rotation angle: (trace(Ra^T Rb) - 1) / 2
            cos_ang = (np.einsum("kij,ij->k", rot[li], rot[i]) - 1.0) / 2.0
            near = (
                (np.linalg.norm(pos[li] - pos[i], axis=1) <= position_tol)
                & (cos_ang >= cos_tol)
                & (np.abs(joints[li] - joints[i]).max(axis=1) <= joint_tol)
            )
            hit = np.flatnonzero(near)
            if len(hit):
                labels[i] = labels[li[hit[0]]]
                continue
        labels[i] = len(leaders)
        leaders.append(i)
    return labels


def matrix_to_quat(r: np.ndarray) -> np.ndarray:
    """Quaternion (x, y, z, w) with ``w >= 0`` of a rotation matrix (3, 3)."""
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(r).as_quat()
    return q if q[3] >= 0 else -q
