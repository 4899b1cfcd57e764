"""The features a mixture is fitted on: palm position, encoded orientation and output joints,
normalized to zero mean and unit variance per dimension.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import graspgmm
from graspgmm.errors import FittingError

__all__ = [
    "DEFAULT_ENCODING",
    "Normalization",
    "dataset_features",
    "feature_matrix",
    "near_cut_fraction",
]

DEFAULT_ENCODING = "rot6"
#: Angle (rad) from an encoding's discontinuity within which a rotation counts as "near the cut".
NEAR_CUT_ANGLE = np.deg2rad(10.0)
NEAR_CUT_WARN = 0.05


def feature_matrix(
    hand_pose: np.ndarray, joints: np.ndarray, encoding: str = DEFAULT_ENCODING
) -> np.ndarray:
    """The GMM's data: position, encoded orientation, output joints.

    Parameters
    ----------
    hand_pose : ndarray, shape (N, 7)
        Palm poses in the object frame, ``(x, y, z, qx, qy, qz, qw)``; the quaternion's sign is
        irrelevant (see the module docstring).
    joints : ndarray, shape (N, n_out)
        Model-output joints.
    encoding : {"rot6", "axis_angle", "euler"}

    Returns
    -------
    ndarray, shape (N, 3 + dim(encoding) + n_out)

    Raises
    ------
    FittingError
        Unknown encoding, wrong shapes, or non-finite rows (the message lists the first rows).
    """
    if encoding not in graspgmm.ENCODINGS:
        raise FittingError(
            f"unknown orientation encoding {encoding!r}; known: {', '.join(graspgmm.ENCODINGS)}"
        )
    hand_pose = np.asarray(hand_pose, dtype=np.float64)
    joints = np.asarray(joints, dtype=np.float64)
    if hand_pose.ndim != 2 or hand_pose.shape[1] != 7:
        raise FittingError(f"hand_pose must have shape (N, 7), got {hand_pose.shape}")
    if joints.ndim != 2 or joints.shape[0] != hand_pose.shape[0]:
        raise FittingError(
            f"joints must have shape (N, n_out) with N = {len(hand_pose)}, got {joints.shape}"
        )
    bad = ~np.isfinite(hand_pose).all(axis=1) | ~np.isfinite(joints).all(axis=1)
    if bad.any():
        rows = np.flatnonzero(bad)
        shown = ", ".join(str(r) for r in rows[:5]) + (", ..." if len(rows) > 5 else "")
        raise FittingError(f"{len(rows)} rows contain NaN or infinity (rows {shown})")
    if len(hand_pose) == 0:
        raise FittingError("the dataset is empty: no grasp to fit")
    try:
        enc = graspgmm.encode_orientation(hand_pose[:, 3:], encoding)
    except graspgmm.GraspGmmError as exc:
        raise FittingError(f"cannot encode the orientations: {exc}") from None
    return np.hstack([hand_pose[:, :3], enc, joints])


def dataset_features(dataset, encoding: str = DEFAULT_ENCODING) -> tuple[np.ndarray, list[str]]:
    """:func:`feature_matrix` of a :class:`~graspgmm.dataset.GraspDataset`, with column names.

    Returns
    -------
    x : ndarray, shape (N, D)
    names : list of str, length D
    """
    x = feature_matrix(dataset.hand_pose, dataset.joints, encoding)
    d_enc = graspgmm.encoding_dim(encoding)
    names = ["x", "y", "z", *[f"{encoding}[{i}]" for i in range(d_enc)]]
    names += list(dataset.metadata.get("output_joints", []))
    names += [f"joint[{i}]" for i in range(len(names), x.shape[1])]
    return x, names[: x.shape[1]]


def near_cut_fraction(quaternions: np.ndarray, encoding: str) -> float:
    """Fraction of rotations within 10° of the encoding's discontinuity (0 for ``rot6``).

    ``euler``: roll or yaw within 10° of ±π, or pitch within 10° of ±π/2 (gimbal lock).
    ``axis_angle``: angle above π − 10° (the axis flips) or below 10° (the axis is undefined).

    Parameters
    ----------
    quaternions : ndarray, shape (N, 4)
    encoding : str

    Returns
    -------
    float
    """
    q = np.asarray(quaternions, dtype=np.float64)
    if len(q) == 0 or encoding == "rot6":
        return 0.0
    e = graspgmm.encode_orientation(q, encoding)
    if encoding == "euler":
        near = (
            (np.abs(e[:, 0]) > np.pi - NEAR_CUT_ANGLE)
            | (np.abs(e[:, 2]) > np.pi - NEAR_CUT_ANGLE)
            | (np.abs(e[:, 1]) > np.pi / 2 - NEAR_CUT_ANGLE)
        )
    elif encoding == "axis_angle":
        near = (e[:, 3] > np.pi - NEAR_CUT_ANGLE) | (e[:, 3] < NEAR_CUT_ANGLE)
    else:
        raise FittingError(f"unknown orientation encoding {encoding!r}")
    return float(near.mean())


@dataclass(frozen=True)
class Normalization:
    """Per-dimension affine map ``z = (x - mean) / scale`` to zero mean and unit variance.

    Attributes
    ----------
    mean, scale : ndarray, shape (D,)
        ``scale`` is the population standard deviation; a dimension whose standard deviation is
        below ``1e-12 * max(1, |mean|)`` (constant in the data) gets scale 1, so that it stays
        finite (all zeros) and the covariance regularization alone gives it a small variance.
    """

    mean: np.ndarray
    scale: np.ndarray

    @classmethod
    def fit(cls, x: np.ndarray) -> Normalization:
        """The normalization of data ``x``, shape (N, D)."""
        mean = x.mean(axis=0)
        std = x.std(axis=0)
        constant = std <= 1e-12 * np.maximum(1.0, np.abs(mean))
        return cls(mean=mean, scale=np.where(constant, 1.0, std))

    def apply(self, x: np.ndarray) -> np.ndarray:
        """Physical (N, D) -> normalized (N, D)."""
        return (x - self.mean) / self.scale

    def invert(self, z: np.ndarray) -> np.ndarray:
        """Normalized (N, D) -> physical (N, D)."""
        return z * self.scale + self.mean
