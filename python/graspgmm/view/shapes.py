"""Poses, Euler angles and meshes for the viewer: plain numpy, no viser.

Poses are the project's 7-vectors ``(x, y, z, qx, qy, qz, qw)``; viser writes quaternions
``(w, x, y, z)``, converted here at the one place they meet. Roll, pitch and yaw are the
``euler`` orientation encoding, ``R = Rz(yaw) Ry(pitch) Rx(roll)``, decoded by the planner's own
code (:func:`graspgmm.decode_orientation`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

import graspgmm
from graspgmm.poses import quat_mul, rotate

__all__ = [
    "IDENTITY",
    "compose",
    "format_pose",
    "hull_mesh",
    "merge_meshes",
    "open_outputs",
    "pose_from_rpy_deg",
    "rpy_deg_of",
    "wxyz",
    "xyzw",
]

#: The identity pose, shape (7,).
IDENTITY = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])


def wxyz(q_xyzw: Sequence[float]) -> tuple[float, float, float, float]:
    """A quaternion ``(x, y, z, w)`` as viser's ``(w, x, y, z)``."""
    x, y, z, w = (float(v) for v in q_xyzw)
    return (w, x, y, z)


def xyzw(q_wxyz: Sequence[float]) -> np.ndarray:
    """Viser's ``(w, x, y, z)`` as the project's ``(x, y, z, w)``, shape (4,)."""
    w, x, y, z = (float(v) for v in q_wxyz)
    return np.array([x, y, z, w])


def compose(a: Sequence[float], b: Sequence[float]) -> np.ndarray:
    """The pose ``a · b`` (``b`` expressed in the frame ``a``), shape (7,), ``qw >= 0``."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    qa = a[3:] / np.linalg.norm(a[3:])
    q = quat_mul(qa, b[3:] / np.linalg.norm(b[3:]))
    if q[3] < 0:
        q = -q
    return np.r_[a[:3] + rotate(qa, b[:3]), q]


def pose_from_rpy_deg(position: Sequence[float], rpy_deg: Sequence[float]) -> np.ndarray:
    """A pose from a position (m) and roll, pitch, yaw in degrees, shape (7,).

    The quaternion is the planner's decoding of the ``euler`` encoding, with ``qw >= 0``.
    """
    rpy = np.deg2rad(np.asarray(rpy_deg, dtype=float)).reshape(1, 3)
    q = graspgmm.decode_orientation(rpy, "euler")[0]
    if q[3] < 0:
        q = -q
    return np.r_[np.asarray(position, dtype=float), q]


def rpy_deg_of(pose: Sequence[float]) -> np.ndarray:
    """Roll, pitch, yaw (degrees) of a pose's orientation, shape (3,)."""
    q = np.asarray(pose, dtype=float)[3:].reshape(1, 4)
    return np.rad2deg(graspgmm.encode_orientation(q / np.linalg.norm(q), "euler")[0])


def format_pose(pose: Sequence[float], digits: int = 6) -> str:
    """A pose as ``x y z qx qy qz qw`` with ``digits`` decimals (the panel's text)."""
    return " ".join(f"{float(v):.{digits}f}" for v in pose)


def hull_mesh(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The convex hull of ``points`` as a triangle mesh with outward faces.

    Parameters
    ----------
    points : ndarray, shape (n, 3)
        At least 4 non-coplanar points (a geometry hull).

    Returns
    -------
    vertices : ndarray, shape (n, 3)
    faces : ndarray, shape (m, 3), int
    """
    from scipy.spatial import ConvexHull

    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    faces = ConvexHull(pts).simplices.astype(np.int64)
    # Qhull's simplices carry no orientation: turn each one to face away from the centre.
    a, b, c = pts[faces[:, 0]], pts[faces[:, 1]], pts[faces[:, 2]]
    inward = np.einsum("ij,ij->i", np.cross(b - a, c - a), a - pts.mean(axis=0)) < 0
    faces[inward] = faces[inward][:, ::-1]
    return pts, faces


def merge_meshes(meshes: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Several ``(vertices, faces)`` meshes as one (faces re-indexed); empty input gives
    empty arrays of shapes (0, 3)."""
    if not meshes:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    offsets = np.cumsum([0] + [len(v) for v, _ in meshes[:-1]])
    vertices = np.concatenate([v for v, _ in meshes])
    faces = np.concatenate([f + o for (_, f), o in zip(meshes, offsets, strict=True)])
    return vertices, faces


def open_outputs(model: graspgmm.GmmModel) -> np.ndarray:
    """The outputs of the hand drawn at the query: the training set's mean outputs (the
    normalization mean), clipped to each output joint's limits, shape (n_outputs,)."""
    out = np.asarray(model.mean, dtype=float)[model.output_dims].copy()
    geometry: Mapping[str, Any] = model.geometry or {}
    for j in geometry.get("hand", {}).get("joints", []):
        i = j.get("value", {}).get("output")
        if i is not None and i < len(out):
            out[i] = min(max(out[i], float(j["lower"])), float(j["upper"]))
    return out
