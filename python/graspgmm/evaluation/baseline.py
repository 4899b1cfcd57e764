"""The nearest-grasp baseline: the training grasp nearest to a query in the model's query space."""

from __future__ import annotations

import numpy as np

import graspgmm

__all__ = [
    "NearestGraspBaseline",
]


_IDENTITY = np.array([0.0, 0, 0, 0, 0, 0, 1])


class NearestGraspBaseline:
    """The nearest training grasp in the model's normalized query space.

    The lookup is :class:`graspgmm.NearestGrasps`, an exact scan in the Rust core, so that its
    time compares with the planner's; :meth:`features` gives the same normalized features in
    numpy (the tests check the two against brute force).

    Parameters
    ----------
    model : graspgmm.GmmModel
        Supplies the orientation encoding and the normalization of the query dims.
    hand_pose : ndarray, shape (N, 7)
        Training palm poses (object frame).
    joints : ndarray, shape (N, n_out)
        Training output joints.
    """

    def __init__(self, model, hand_pose: np.ndarray, joints: np.ndarray) -> None:
        self.encoding = model.orientation_encoding
        qd = list(model.query_dims)
        self.mean = np.asarray(model.mean)[qd]
        self.scale = np.asarray(model.scale)[qd]
        self.hand_pose = np.ascontiguousarray(hand_pose, dtype=float)
        self.joints = np.ascontiguousarray(joints, dtype=float)
        self.core = graspgmm.NearestGrasps(model, self.hand_pose, self.joints)

    def features(self, poses: np.ndarray) -> np.ndarray:
        """Normalized query features, shape (N, n_query), of palm poses (N, 7)."""
        poses = np.asarray(poses, dtype=float).reshape(-1, 7)
        enc = graspgmm.encode_orientation(np.ascontiguousarray(poses[:, 3:]), self.encoding)
        return (np.hstack([poses[:, :3], enc]) - self.mean) / self.scale

    def query(self, poses: np.ndarray) -> np.ndarray:
        """Index of the nearest training grasp, shape (N,), for poses (N, 7) (object frame)."""
        return self.core.query(np.asarray(poses, dtype=float).reshape(-1, 7), _IDENTITY)[0]

    def lookup(self, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One query as a user calls it: the palm pose (7,) and output joints (n_out,)."""
        _, _, hand, joints = self.core.lookup(pose, _IDENTITY)
        return hand, joints

    def time_lookups(self, poses: np.ndarray) -> np.ndarray:
        """Nanoseconds of each lookup in the core, one call at a time, shape (N,)."""
        return self.core.time_lookups(np.asarray(poses, dtype=float).reshape(-1, 7), _IDENTITY)

    @property
    def nbytes(self) -> int:
        """Memory of the lookup in the core: the features, the stored poses and joints."""
        return int(self.core.nbytes)


def model_nbytes(model) -> int:
    """Memory of the model's arrays (priors, means, covariances, normalization)."""
    return int(
        sum(np.asarray(a).nbytes for a in (model.priors, model.means, model.covariances))
        + np.asarray(model.mean).nbytes
        + np.asarray(model.scale).nbytes
    )
