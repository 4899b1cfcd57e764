"""The nearest-grasp baseline: the training grasp nearest to a query in the model's query space."""

from __future__ import annotations

import pickle

import numpy as np
from scipy.spatial import cKDTree

import graspgmm

__all__ = [
    "NearestGraspBaseline",
]


class NearestGraspBaseline:
    """The nearest training grasp in the model's normalized query space (k-d tree).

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
        self.points = self.features(self.hand_pose)
        self.tree = cKDTree(self.points)

    def features(self, poses: np.ndarray) -> np.ndarray:
        """Normalized query features, shape (N, n_query), of palm poses (N, 7)."""
        poses = np.asarray(poses, dtype=float).reshape(-1, 7)
        enc = graspgmm.encode_orientation(np.ascontiguousarray(poses[:, 3:]), self.encoding)
        return (np.hstack([poses[:, :3], enc]) - self.mean) / self.scale

    def query(self, poses: np.ndarray) -> np.ndarray:
        """Index of the nearest training grasp, shape (N,), for poses (N, 7)."""
        return self.tree.query(self.features(poses))[1].astype(np.int64)

    def lookup(self, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One query as a user calls it: the palm pose (7,) and output joints (n_out,)."""
        i = int(self.tree.query(self.features(pose)[0])[1])
        return self.hand_pose[i], self.joints[i]

    @property
    def nbytes(self) -> int:
        """Memory of the tree (its pickled form: nodes, indices, data) plus the stored grasps."""
        return len(pickle.dumps(self.tree)) + self.hand_pose.nbytes + self.joints.nbytes


def model_nbytes(model) -> int:
    """Memory of the model's arrays (priors, means, covariances, normalization)."""
    return int(
        sum(np.asarray(a).nbytes for a in (model.priors, model.means, model.covariances))
        + np.asarray(model.mean).nbytes
        + np.asarray(model.scale).nbytes
    )
