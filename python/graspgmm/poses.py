"""Rigid poses as 7-vectors ``(x, y, z, qx, qy, qz, qw)``, with the quaternion last (scipy's and
PyBullet's order).

Small closed-form helpers for loops that run per tick (the moving-object demo's 1 kHz loop,
the viewer's callbacks), where building a ``scipy.spatial.transform.Rotation`` per call would
cost tens of microseconds; the test suite checks them against scipy.
"""

from __future__ import annotations

import math

import numpy as np

import graspgmm

__all__ = ["angle", "compose", "mean_grasps", "quat_conj", "quat_mul", "relative", "rotate"]


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a · b`` of two quaternions ``(x, y, z, w)``, shape (4,)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion), shape (4,)."""
    return np.array([-q[0], -q[1], -q[2], q[3]])


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``v`` (3,) rotated by the unit quaternion ``q``.

    ``v' = v + w t + u × t`` with ``t = 2 u × v`` (``q = (u, w)``): two cross products, no matrix.
    """
    u, w = q[:3], q[3]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def angle(a: np.ndarray, b: np.ndarray) -> float:
    """Rotation angle (rad, in [0, π]) between two unit quaternions.

    ``2 atan2(|r_xyz|, |r_w|)`` of ``r = b a⁻¹``: accurate near 0, where ``2 acos(|w|)`` is not.
    """
    r = quat_mul(b, quat_conj(a))
    return 2.0 * math.atan2(float(np.linalg.norm(r[:3])), abs(float(r[3])))


def compose(frame: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """``frame · pose``: ``pose``, given in ``frame``, in ``frame``'s parent frame, shape (7,)."""
    q = quat_mul(frame[3:], pose[3:])
    return np.r_[frame[:3] + rotate(frame[3:], pose[:3]), q / np.linalg.norm(q)]


def relative(frame: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """``frame⁻¹ · pose``: ``pose`` expressed in ``frame``, shape (7,), with ``qw >= 0``."""
    qi = quat_conj(frame[3:])
    q = quat_mul(qi, pose[3:])
    q = q / np.linalg.norm(q)
    return np.r_[rotate(qi, pose[:3] - frame[:3]), q if q[3] >= 0 else -q]


def mean_grasps(model: graspgmm.GmmModel) -> tuple[np.ndarray, np.ndarray]:
    """Each component's mean as a grasp: palm pose in the object frame and model outputs.

    The means are normalized, ``x = z · scale + mean`` (docs/model-format.md); the query's
    orientation is decoded by the planner's own code (:func:`graspgmm.decode_orientation`).

    Parameters
    ----------
    model : graspgmm.GmmModel
        With an orientation encoding (position, encoded orientation, then the outputs).

    Returns
    -------
    poses : ndarray, shape (K, 7)
    outputs : ndarray, shape (K, n_outputs)

    Raises
    ------
    graspgmm.ModelError
        When the model has no orientation encoding (its queries are no poses).
    """
    enc = model.orientation_encoding
    if enc is None:
        raise graspgmm.ModelError("the model has no orientation encoding: its means are no poses")
    x = model.means * model.scale + model.mean
    q = x[:, model.query_dims]
    quat = graspgmm.decode_orientation(q[:, 3:], enc)
    return np.c_[q[:, :3], quat], x[:, model.output_dims]
