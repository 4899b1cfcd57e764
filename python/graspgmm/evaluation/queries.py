"""Evaluation queries: palm poses around an object at a surface distance, and object-pose noise.

Query ``i`` draws from its own generator ``default_rng([seed, i])``, so every query depends only
on ``seed`` and ``i``, never on the number of workers.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from graspgmm.errors import EvaluationError

__all__ = [
    "SurfaceDistance",
    "object_noise",
    "perturb_hand_poses",
    "sample_queries",
]

DEFAULT_MIN_DISTANCE = 0.03
DEFAULT_MAX_DISTANCE = 0.50
DEFAULT_NOISE_POS = 0.005
DEFAULT_NOISE_ROT_DEG = 3.0


class SurfaceDistance:
    """Exact unsigned distance from points to a mesh surface, without rtree.

    A k-d tree over ``n_samples`` area-uniform surface samples gives, for each point, the
    faces of its ``k`` nearest samples, and the exact distance ``u`` to the nearest of those
    triangles: an upper bound. The nearest triangle is within ``u`` of the point, so its
    bounding box is too; the result is the exact minimum over the triangles whose box is
    within ``u`` (usually a few), so it equals a brute-force minimum over every triangle.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    n_samples, k : int
    """

    def __init__(self, mesh, n_samples: int = 20000, k: int = 16) -> None:
        import trimesh

        self._trimesh = trimesh
        rng = np.random.default_rng(20110302)  # fixed: the geometry is a function of the mesh
        pts, fidx = trimesh.sample.sample_surface(mesh, n_samples, seed=rng)
        self.tree = cKDTree(pts)
        self.face_of = np.asarray(fidx)
        self.triangles = np.asarray(mesh.triangles, dtype=float)
        self.lo = self.triangles.min(axis=1)  # (F, 3) bounding boxes of the triangles
        self.hi = self.triangles.max(axis=1)
        self.k = int(min(k, n_samples))
        # Points per block of the box test: about 2e6 box-point pairs at a time.
        self._block = max(1, 2_000_000 // len(self.triangles))

    def _to_faces(self, points: np.ndarray, faces: np.ndarray) -> np.ndarray:
        closest = self._trimesh.triangles.closest_point(self.triangles[faces], points)
        return np.linalg.norm(closest - points, axis=1)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Distances, shape (N,), of ``points`` (N, 3) to the surface (m)."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        _, nn = self.tree.query(points, k=self.k)
        nn = nn.reshape(len(points), -1)
        rep = np.repeat(points, nn.shape[1], axis=0)
        upper = self._to_faces(rep, self.face_of[nn].reshape(-1)).reshape(nn.shape).min(axis=1)
        out = upper.copy()
        for s in range(0, len(points), self._block):
            p = points[s : s + self._block]
            # Point-to-box distance: the norm of the per-axis gaps outside [lo, hi].
            gap = np.maximum(self.lo[None] - p[:, None], 0.0) + np.maximum(
                p[:, None] - self.hi[None], 0.0
            )
            near = np.einsum("nfi,nfi->nf", gap, gap) <= upper[s : s + len(p), None] ** 2
            rows, faces = np.nonzero(near)
            if len(rows):
                np.minimum.at(out, s + rows, self._to_faces(p[rows], faces))
        return out


def sample_queries(
    obj,
    n: int,
    seed: int,
    *,
    min_distance: float = DEFAULT_MIN_DISTANCE,
    max_distance: float = DEFAULT_MAX_DISTANCE,
    distance: SurfaceDistance | None = None,
    tol: float = 1e-5,
) -> tuple[np.ndarray, np.ndarray]:
    """The paper's random initial hand poses around an object.

    Parameters
    ----------
    obj : GraspObject
    n : int
        Number of queries, > 0.
    seed : int
        Query ``i`` uses ``default_rng([seed, i])``.
    min_distance, max_distance : float
        Distance range from the surface (m).
    distance : SurfaceDistance, optional
        Reused when given (it costs a surface sampling).
    tol : float
        Accuracy of the distance (m).

    Returns
    -------
    poses : ndarray, shape (n, 7)
        Palm poses (object frame), quaternions with ``qw >= 0``.
    target : ndarray, shape (n,)
        The drawn surface distances (m); ``distance(poses[:, :3])`` matches to ``tol``.
    """
    if not (0 < min_distance <= max_distance):
        raise EvaluationError(f"need 0 < min_distance <= max_distance, got {min_distance}")
    dist = SurfaceDistance(obj.mesh) if distance is None else distance
    c = np.asarray(obj.center_of_mass, dtype=float)
    big_r = float(np.max(np.linalg.norm(obj.mesh.vertices - c, axis=1)))
    u = np.empty((n, 3))
    d = np.empty(n)
    quats = np.empty((n, 4))
    for i in range(n):
        rng = np.random.default_rng([seed, i])
        v = rng.normal(size=3)
        u[i] = v / np.linalg.norm(v)
        d[i] = rng.uniform(min_distance, max_distance)
        quats[i] = Rotation.random(random_state=rng).as_quat()
    r = big_r + d  # every surface point lies within big_r of c: distance >= d here
    active = np.ones(n, dtype=bool)
    for _ in range(500):
        if not active.any():
            break
        gap = dist(c + r[active, None] * u[active]) - d[active]
        step = np.maximum(gap, 0.0)
        r[active] -= step
        idx = np.flatnonzero(active)
        active[idx[step < tol]] = False
    quats[quats[:, 3] < 0] *= -1
    return np.c_[c + r[:, None] * u, quats], d


def object_noise(n: int, seed: int, pos_sigma: float, rot_sigma_deg: float) -> np.ndarray:
    """Object-pose perturbations, one per query, from ``default_rng([seed, i, 1])``.

    Returns
    -------
    ndarray, shape (n, 6)
        Translation (m) and rotation vector (rad, about the centre of mass).
    """
    if not (np.isfinite(pos_sigma) and pos_sigma >= 0):
        raise EvaluationError(f"position noise must be finite and >= 0, got {pos_sigma}")
    if not (np.isfinite(rot_sigma_deg) and rot_sigma_deg >= 0):
        raise EvaluationError(f"rotation noise must be finite and >= 0, got {rot_sigma_deg}")
    out = np.empty((n, 6))
    for i in range(n):
        rng = np.random.default_rng([seed, i, 1])
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        out[i, :3] = rng.normal(0.0, pos_sigma, 3)
        out[i, 3:] = axis * rng.normal(0.0, np.radians(rot_sigma_deg))
    return out


def perturb_hand_poses(poses: np.ndarray, noise: np.ndarray, center: np.ndarray) -> np.ndarray:
    """Hand poses in the frame of the truly placed object.

    The object really sits at ``T(x) = R (x - c) + c + t``; a hand at world pose ``H`` is at
    ``T^-1 H`` in the object's own frame, which is what the scene (object at the origin) runs.

    Parameters
    ----------
    poses : ndarray, shape (N, 7)
    noise : ndarray, shape (N, 6)
        From :func:`object_noise`.
    center : ndarray, shape (3,)

    Returns
    -------
    ndarray, shape (N, 7)
    """
    rot = Rotation.from_rotvec(noise[:, 3:])
    inv = rot.inv()
    pos = inv.apply(poses[:, :3] - center - noise[:, :3]) + center
    q = (inv * Rotation.from_quat(poses[:, 3:])).as_quat()
    q[q[:, 3] < 0] *= -1
    return np.c_[pos, q]


def hand_motion(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position distance (m) and rotation angle (deg) between pose sets (N, 7); each (N,)."""
    dp = np.linalg.norm(a[:, :3] - b[:, :3], axis=1)
    dot = np.abs(np.einsum("ij,ij->i", a[:, 3:], b[:, 3:]))
    dot /= np.linalg.norm(a[:, 3:], axis=1) * np.linalg.norm(b[:, 3:], axis=1)
    return dp, np.degrees(2 * np.arccos(np.clip(dot, 0.0, 1.0)))
