"""The iCub generator's task: one IPOPT start per work item (:mod:`graspgmm.generation.nlp`),
kept when an independent check in PyBullet verifies it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from graspgmm.generation.multistart import initial_guess
from graspgmm.generation.nlp import (
    X_JOINTS,
    X_POSITION,
    X_QUATERNION,
    GraspNLP,
    NlpSettings,
    import_cyipopt,
)
from graspgmm.hands.icub import FINGERTIP_LINKS, OUTPUT_JOINTS, ICubHand
from graspgmm.superquadric import Superquadric


def parse_object(spec: str, mass: float = 0.1) -> Superquadric:
    """An object from the CLI: ``cylinder``, ``cuboid`` or ``sq:a1,a2,a3,eps1,eps2``.

    Raises
    ------
    ValueError
        Naming the accepted forms.
    """
    from graspgmm.superquadric import PRESETS

    if spec in PRESETS:
        return PRESETS[spec](mass=mass)
    if spec.startswith("sq:"):
        try:
            vals = [float(v) for v in spec[3:].split(",")]
        except ValueError:
            vals = []
        if len(vals) == 5:
            return Superquadric(*vals, mass=mass, name=spec)
    raise ValueError(
        f"unknown object {spec!r} for the iCub generator; use 'cylinder', 'cuboid' or "
        "'sq:a1,a2,a3,eps1,eps2' (half-sizes in metres, shape exponents in (0, 2])"
    )


@dataclass(frozen=True)
class CheckLimits:
    """The independent PyBullet check's thresholds.

    Attributes
    ----------
    max_penetration : float
        Deepest allowed hand-object penetration (m).
    max_fingertip_gap : float
        Largest allowed distance of each fingertip from the surface (m).
    max_finger_penetration : float
        Deepest allowed interpenetration of two finger links (m), by PyBullet's
        ``getClosestPoints`` between the hand's own links. Parent-child pairs are not
        asked (they share a joint), nor pairs with the palm: PyBullet collides the URDF's
        concave palm mesh as its convex hull, which covers the finger roots at ordinary
        joint angles.
    """

    max_penetration: float = 0.001
    max_fingertip_gap: float = 0.002
    max_finger_penetration: float = 0.001


class ICubOptimizationTask:
    """One IPOPT start per work item, kept when it passes the independent check.

    A task for :func:`graspgmm.generation.runner.run`: picklable, evaluates start ``i``
    with the generator the runner gives it.

    Parameters
    ----------
    obj_spec : str
        ``cylinder``, ``cuboid`` or ``sq:a1,a2,a3,eps1,eps2``.
    mass : float
        Object mass (kg).
    settings : NlpSettings, optional
    limits : CheckLimits, optional
    record_all : bool
        Return a record for every start, verified or not, with extras ``converged`` and
        ``verified`` (for benchmarks); by default only verified grasps are returned.
    """

    def __init__(
        self,
        obj_spec: str,
        mass: float = 0.1,
        settings: NlpSettings | None = None,
        limits: CheckLimits | None = None,
        record_all: bool = False,
    ) -> None:
        import_cyipopt()  # fail early, with the install hint
        self.obj_spec = obj_spec
        self.mass = float(mass)
        self.obj = parse_object(obj_spec, self.mass)
        self.settings = settings or NlpSettings()
        self.limits = limits or CheckLimits()
        self.record_all = bool(record_all)
        self.n_out, self.n_all = len(OUTPUT_JOINTS), 11
        self._hand = self._nlp = self._scene = self._grasp_obj = None

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state.update(_hand=None, _nlp=None, _scene=None, _grasp_obj=None)
        return state

    @property
    def hand(self) -> ICubHand:
        """The iCub hand (built on first use, per process)."""
        if self._hand is None:
            from graspgmm.hands.icub import shared_icub

            self._hand = shared_icub()
        return self._hand

    @property
    def nlp(self) -> GraspNLP:
        """The NLP (built on first use, per process)."""
        if self._nlp is None:
            self._nlp = GraspNLP(self.hand, self.obj, self.settings)
        return self._nlp

    @property
    def scene(self):
        """The shared PyBullet :class:`~graspgmm.sim.scene.Scene` with the object's mesh."""
        if self._scene is None:
            from graspgmm.objects import object_from_mesh
            from graspgmm.sim.scene import Scene

            self._grasp_obj = object_from_mesh(self.obj.mesh, self.obj.name, source="superquadric")
            self._scene = Scene(self.hand.hand, self._grasp_obj)
        return self._scene

    def metadata(self) -> dict:
        """Run description stored in the dataset."""
        return {
            "hand": "icub",
            "object": self.obj.name,
            "scale": 1.0,
            "object_source": "superquadric",
            "superquadric": self.obj.to_dict(),
            "object_center_of_mass": self.obj.center_of_mass.tolist(),
            "characteristic_radius": round(self.obj.characteristic_radius, 12),
            "mu": self.settings.mu,
            "contact_model": "hard",
            "friction_edges": 8,
            "output_joints": list(OUTPUT_JOINTS),
            "joint_names": list(self.hand.tree.joint_names),
            "sampler": "ipopt-multistart",
            "nlp": self.settings.to_dict(),
            "check": asdict(self.limits),
        }

    def verify(self, x: np.ndarray) -> dict:
        """The independent check of a solution in PyBullet with the real link meshes.

        Parameters
        ----------
        x : ndarray, shape (n_vars,)
            NLP variables.

        Returns
        -------
        dict
            ``ok`` (bool), ``penetration`` (m, >= 0), ``fingertip_gaps`` (3,) m,
            ``finger_penetration`` (m, >= 0, deepest finger-finger interpenetration),
            ``points`` and ``normals`` (3, 3; normals into the object), ``epsilon``, ``pose``
            (7,) and ``joint_angles`` (11,).
        """
        from graspgmm import quality

        scene = self.scene
        hand, obj = self.hand, self.obj
        q = x[X_QUATERNION] / np.linalg.norm(x[X_QUATERNION])
        pose = np.concatenate([x[X_POSITION], q if q[3] >= 0 else -q])
        theta = np.clip(x[X_JOINTS], hand.lower, hand.upper)
        joints = hand.full_joints(theta)
        scene.set_palm_pose(pose)
        scene.set_joints(joints)
        # The superquadric is convex, so distances to the scene's convex-hull body are exact
        # signed distances to the object (the concave triangle mesh reports per triangle).
        # Scene adds PyBullet's collision margins back, so these are geometric distances.
        dist = scene.link_distances(margin=0.01, hull=True)
        penetration = max(0.0, -min(dist.values())) if dist else 0.0
        link_index = scene.link_indices
        points, gaps = [], []
        for link in FINGERTIP_LINKS:
            cps = scene.closest_points(0.01, hull=True, link=link_index[link])
            if not cps:
                gaps.append(np.inf)
                points.append(np.full(3, np.nan))
                continue
            best = min(cps, key=lambda c: c[3])
            gaps.append(abs(best[3]))
            points.append(best[1])
        points = np.array(points)
        gaps = np.array(gaps)
        # finger-finger interpenetration (not parent-child, not with the palm's hull)
        palm = scene.base_link
        own = [d for pair, d in scene.self_distances(0.002).items() if palm not in pair]
        finger_pen = max(0.0, -min(own)) if own else 0.0
        ok_geom = (
            penetration <= self.limits.max_penetration
            and np.all(gaps <= self.limits.max_fingertip_gap)
            and finger_pen <= self.limits.max_finger_penetration
        )
        eps = 0.0
        normals = np.full((3, 3), np.nan)
        if np.all(np.isfinite(points)):
            normals = -obj.normals(points)
            eps = quality.ferrari_canny_l1(
                points,
                normals,
                obj.center_of_mass,
                obj.characteristic_radius,
                mu=self.settings.mu,
                contact_model="hard",
            )
        return {
            "ok": bool(ok_geom and eps > 0.0),
            "penetration": penetration,
            "fingertip_gaps": gaps,
            "finger_penetration": finger_pen,
            "points": points,
            "normals": normals,
            "epsilon": eps,
            "pose": pose,
            "joint_angles": joints,
            "theta": theta,
        }

    def evaluate(self, i: int, rng: np.random.Generator) -> list:
        """Solve start ``i`` and return its record when it converges and passes the check."""
        from graspgmm import quality
        from graspgmm.dataset import GraspRecord

        x0 = initial_guess(self.hand, self.obj, rng, self.settings)
        res = self.nlp.solve(x0)
        check = self.verify(res["x"]) if res["converged"] else None
        verified = bool(check is not None and check["ok"])
        if not (verified or self.record_all):
            return []
        if check is None:
            check = self.verify(res["x"])
        pts = check["points"]
        finite = np.all(np.isfinite(pts))
        extras = {
            "solve_time": res["solve_time"],
            "solve_cpu_time": res["solve_cpu_time"],
            "iterations": float(res["iterations"]),
            "objective": res["objective"],
            "ipopt_status": float(res["status"]),
            "penetration": check["penetration"],
            "finger_penetration": check["finger_penetration"],
            # a fingertip beyond the 1 cm query range is recorded at that range
            "max_fingertip_gap": float(min(np.max(check["fingertip_gaps"]), 0.01)),
        }
        if self.record_all:
            extras.update(converged=float(res["converged"]), verified=float(verified))
        return [
            GraspRecord(
                hand_pose=check["pose"],
                joints=check["theta"],
                joint_angles=check["joint_angles"],
                contact_points=pts if finite else np.zeros((0, 3)),
                contact_normals=check["normals"] if finite else np.zeros((0, 3)),
                epsilon=check["epsilon"],
                # 0 for record_all records without three contacts (flagged verified = 0)
                quality_q=quality.paper_quality_q(pts, self.obj.center_of_mass) if finite else 0.0,
                extras=extras,
            )
        ]
