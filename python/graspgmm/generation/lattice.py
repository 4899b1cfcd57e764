"""The lattice sampler of the paper (section III.A.2) and its grasp-evaluation task.

Hand positions lie on a cubic lattice in a shell around the object (between ``min_distance``
and ``max_distance`` from the surface, outside). Lattice points near sharply curving surface
(edges, thin parts, where the surface normals of nearby points disagree) are repeated up to
``1 + density_gain`` times, so the sampling there is denser. Each candidate gets its own
perturbation: the position moves within its lattice cell, the palm normal (z) points at the
object's centre of mass (``aim="center"``, the paper's rule) or against the nearest surface
normal (``aim="surface"``) or either with probability 1/2 (``aim="mixed"``), tilted by a
small random angle; the roll about the palm normal is uniform, and the output joints (Barrett:
spread) are uniform within their limits.

:class:`LatticeTask` evaluates candidate ``i``: place the hand open, reject it if it penetrates
the object by more than ``max_penetration``, close the fingers, collect the contacts, keep it
when it is force-closure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from graspgmm import quality
from graspgmm.dataset import GraspRecord
from graspgmm.hands import get_hand
from graspgmm.objects import GraspObject, load_object
from graspgmm.sim.judge import Criteria, close_and_judge

__all__ = ["Lattice", "LatticeTask", "build_lattice"]

_AIMS = ("center", "surface", "mixed")


@dataclass(frozen=True)
class Lattice:
    """Base hand positions and the surface data needed to aim them.

    Attributes
    ----------
    points : ndarray, shape (K, 3)
        Lattice positions (with repeats where the surface curves sharply), object frame, in a
        fixed shuffled order so that any prefix covers the whole shell.
    surface_normals : ndarray, shape (K, 3)
        Outward normal of the surface point nearest to each position.
    spacing : float
        Lattice spacing (m).
    """

    points: np.ndarray
    surface_normals: np.ndarray
    spacing: float


def build_lattice(
    obj: GraspObject,
    n_target: int,
    *,
    min_distance: float = 0.005,
    max_distance: float = 0.09,
    density_gain: float = 2.0,
    n_surface: int = 20000,
) -> Lattice:
    """Lattice of about ``n_target`` hand positions around the object.

    The spacing is found by bisection so that the shell holds at least ``n_target`` points
    (with curvature repeats); the geometry uses a fixed internal seed, so the lattice is a
    function of the object and the parameters only.

    Parameters
    ----------
    obj : GraspObject
    n_target : int
        Wanted number of positions, > 0.
    min_distance, max_distance : float
        Shell around the surface (m), ``0 <= min < max``.
    density_gain : float
        Extra repeats at the most sharply curving surface (0: uniform lattice).
    n_surface : int
        Surface samples used for distances, normals and curvature.

    Returns
    -------
    Lattice
    """
    if not (0 <= min_distance < max_distance):
        raise ValueError(
            f"need 0 <= min_distance < max_distance, got {min_distance}, {max_distance}"
        )
    if n_target < 1 or density_gain < 0:
        raise ValueError("n_target must be >= 1 and density_gain >= 0")
    rng = np.random.default_rng(20110301)
    pts, fidx = trimesh.sample.sample_surface(obj.mesh, n_surface, seed=rng)
    normals = obj.mesh.face_normals[fidx]
    tree = cKDTree(pts)
    _, nn = tree.query(pts, k=16)
    # 0 on flat patches, towards 1 where nearby normals point every way (edges, thin parts).
    curv = 1.0 - np.linalg.norm(normals[nn].mean(axis=1), axis=1)
    curv = curv / max(float(curv.max()), 1e-12)
    lo, hi = obj.mesh.bounds
    lo, hi = lo - max_distance, hi + max_distance

    def shell(h: float):
        axes = [np.arange(a + h / 2, b, h) for a, b in zip(lo, hi, strict=True)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        d, j = tree.query(grid)
        outside = np.einsum("ij,ij->i", grid - pts[j], normals[j]) > 0
        keep = outside & (d >= min_distance) & (d <= max_distance)
        reps = 1 + np.rint(density_gain * curv[j[keep]]).astype(int)
        return grid[keep], normals[j[keep]], reps

    vol = float(np.prod(hi - lo))
    a, b = 1e-3, vol ** (1 / 3)
    for _ in range(40):
        h = np.sqrt(a * b)
        if shell(h)[2].sum() >= n_target:
            a = h
        else:
            b = h
        if b / a < 1.01:
            break
    g, n, reps = shell(a)
    if reps.sum() < 1:
        raise ValueError("the lattice shell is empty; widen the distance range")
    # The shell holds a few more points than asked for; a fixed shuffle makes the first
    # n_target of them (the ones candidates use) uniform over the shell, not cut at one side.
    order = rng.permutation(int(reps.sum()))
    pts_out = np.repeat(g, reps, axis=0)[order]
    return Lattice(pts_out, np.repeat(n, reps, axis=0)[order], float(a))


def _frame_from_z(z: np.ndarray, roll: float) -> Rotation:
    z = z / np.linalg.norm(z)
    helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return Rotation.from_matrix(np.c_[x, y, z]) * Rotation.from_rotvec([0, 0, roll])


class LatticeTask:
    """Work items = lattice candidates; picklable, sets itself up lazily in each worker.

    Parameters
    ----------
    hand : str
        A built-in hand's name or a hand file's path (:func:`graspgmm.hands.get_hand`).
    obj : str
        Built-in object name or mesh path.
    scale : float
        Mesh scale to metres.
    n_candidates : int
        Number of candidates (work items); sizes the lattice.
    mu, contact_model, patch_radius : float, str, float
        Quality parameters (see :mod:`graspgmm.quality`).
    aim : {"center", "surface", "mixed"}
        Palm-normal rule.
    tilt_deg : float
        Standard deviation of the random tilt of the palm normal (degrees).
    min_distance, max_distance, density_gain : float
        Lattice parameters (see :func:`build_lattice`).
    max_penetration : float
        Candidates whose open hand penetrates deeper than this (m) are discarded. The default,
        0.1 mm, only forgives PyBullet's contact noise: training grasps must not penetrate
        (closing itself never does, it stops at first contact).
    approach : bool
        Not in the paper: before closing, move the open hand along its approach direction
        until it touches the object (backing off first when it starts in penetration), as
        GraspIt!'s own planner does. The stored pose is the pose after the approach.
    """

    def __init__(
        self,
        hand: str,
        obj: str,
        scale: float = 1.0,
        n_candidates: int = 5000,
        *,
        mu: float = quality.DEFAULT_MU,
        contact_model: str = quality.DEFAULT_CONTACT_MODEL,
        patch_radius: float = quality.DEFAULT_PATCH_RADIUS,
        aim: str = "center",
        tilt_deg: float = 10.0,
        min_distance: float = 0.005,
        max_distance: float = 0.09,
        density_gain: float = 2.0,
        max_penetration: float = 1e-4,
        approach: bool = False,
    ) -> None:
        if aim not in _AIMS:
            raise ValueError(f"aim must be one of {_AIMS}, got {aim!r}")
        if contact_model not in ("hard", "soft") or not (np.isfinite(mu) and mu >= 0):
            raise ValueError(f"bad contact model {contact_model!r} or friction {mu}")
        self.hand_name, self.obj_spec, self.scale = hand, str(obj), float(scale)
        self.n_candidates = int(n_candidates)
        self.mu, self.contact_model, self.patch_radius = (
            float(mu),
            contact_model,
            float(patch_radius),
        )
        self.aim, self.tilt = aim, float(np.radians(tilt_deg))
        self.lattice_args = dict(
            min_distance=float(min_distance),
            max_distance=float(max_distance),
            density_gain=float(density_gain),
        )
        self.max_penetration = float(max_penetration)
        self.approach = bool(approach)
        self.merge_radius = quality.MERGE_RADIUS[contact_model]
        self.hand = get_hand(hand)
        self.n_out, self.n_all = self.hand.n_out, len(self.hand.joints)
        self._obj: GraspObject | None = load_object(self.obj_spec, self.scale)  # fail early
        self._scene = None
        self._lattice: Lattice | None = None

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state.update(_obj=None, _scene=None, _lattice=None)
        return state

    def metadata(self) -> dict:
        """Run description stored in the dataset."""
        obj = self.object
        # A hand file's hand: the dataset names its file (to rebuild it) and its name.
        named = {} if self.hand.ref == self.hand.name else {"hand_name": self.hand.name}
        return {
            "hand": self.hand.ref,
            **named,
            "object": obj.name,
            "object_source": obj.source,
            "scale": self.scale,
            "object_center_of_mass": obj.center_of_mass.round(12).tolist(),
            "characteristic_radius": round(obj.characteristic_radius, 12),
            "mu": self.mu,
            "contact_model": self.contact_model,
            "patch_radius": self.patch_radius,
            "friction_edges": 8,
            "output_joints": list(self.hand.output_joints),
            "joint_names": list(self.hand.joint_names),
            "sampler": "lattice",
            "aim": self.aim,
            "tilt_deg": float(np.degrees(self.tilt)),
            "max_penetration": self.max_penetration,
            "contact_merge_radius": self.merge_radius,
            "approach": self.approach,
            **self.lattice_args,
        }

    @property
    def object(self) -> GraspObject:
        if self._obj is None:
            self._obj = load_object(self.obj_spec, self.scale)
        return self._obj

    @property
    def lattice(self) -> Lattice:
        if self._lattice is None:
            self._lattice = build_lattice(self.object, self.n_candidates, **self.lattice_args)
        return self._lattice

    @property
    def criteria(self) -> Criteria:
        """The judge's criteria: this task's contact model and thresholds."""
        return Criteria(
            mu=self.mu,
            contact_model=self.contact_model,
            patch_radius=self.patch_radius,
            merge_radius=self.merge_radius,
            max_penetration=self.max_penetration,
        )

    @property
    def scene(self):
        if self._scene is None:
            from graspgmm.sim.scene import Scene

            self._scene = Scene(self.hand, self.object)
        return self._scene

    def candidate(self, i: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Palm pose (7,) and output joints (n_out,) of candidate ``i``."""
        lat = self.lattice
        k = i % len(lat.points)
        pos = lat.points[k] + rng.uniform(-0.5, 0.5, 3) * lat.spacing
        use_surface = self.aim == "surface" or (self.aim == "mixed" and rng.random() < 0.5)
        z = -lat.surface_normals[k] if use_surface else self.object.center_of_mass - pos
        if np.linalg.norm(z) < 1e-9:
            z = -lat.surface_normals[k]
        rot = _frame_from_z(z, rng.uniform(0, 2 * np.pi))
        tilt_axis = rng.normal(size=2)
        tilt = Rotation.from_rotvec(
            np.r_[tilt_axis / np.linalg.norm(tilt_axis), 0] * rng.normal(0, self.tilt)
        )
        quat = (rot * tilt).as_quat()
        quat = quat if quat[3] >= 0 else -quat
        lo, hi = self.hand.output_limits()
        return np.r_[pos, quat], rng.uniform(lo, hi)

    def evaluate(self, i: int, rng: np.random.Generator) -> list[GraspRecord]:
        """Evaluate candidate ``i``: a list with its record when force-closure, else empty."""
        pose, outputs = self.candidate(i, rng)
        j = close_and_judge(
            self.scene,
            pose,
            self.hand.pregrasp_joints(outputs),
            self.criteria,
            approach=self.approach,
            reject_penetrating=True,
        )
        if j is None or len(j.points) < 2 or j.epsilon <= 0:
            return []
        return [
            GraspRecord(
                hand_pose=j.pose,
                joints=outputs,
                joint_angles=j.joint_angles,
                contact_points=j.points,
                contact_normals=j.normals,
                epsilon=j.epsilon,
                quality_q=quality.paper_quality_q(j.points, self.object.center_of_mass),
            )
        ]
