"""The judge: place the open hand, close the fingers, collect contacts and score the grasp.

:func:`close_and_judge` is the one procedure; the generators keep a candidate by it and
:class:`Executor` judges a planner's grasp by it, so both apply the same criteria.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np

from graspgmm import quality
from graspgmm.parallel import in_process, map_unordered
from graspgmm.scenario import ExecutorSpec
from graspgmm.sim.lift import LiftTest

__all__ = [
    "EXEC_COLUMNS",
    "EXEC_FIELDS",
    "Criteria",
    "Executor",
    "Judgement",
    "close_and_judge",
    "execute_all",
    "passes_criteria",
]

_CHUNK = 25  # executions per worker task: small enough for a smooth bar, large for low overhead
#: Fields of one execution, in :meth:`Executor.execute_many`'s column order.
EXEC_FIELDS = (
    "feasible",
    "collision_free",
    "force_closure",
    "clearance",
    "epsilon",
    "contacts",
    "lift",
)


@dataclass(frozen=True)
class Criteria:
    """How a closed grasp is scored.

    Attributes
    ----------
    mu, contact_model, patch_radius : float, str, float
        Friction and contact model of the epsilon (see :mod:`graspgmm.quality`).
    merge_radius : float
        Contact points of one link closer than this (m) are one contact
        (see :meth:`Scene.contacts <graspgmm.sim.scene.Scene.contacts>`).
    max_penetration : float
        Penetration (m) of the open hand that still counts as collision-free; also the
        clearance query's margin.
    """

    mu: float
    contact_model: str
    patch_radius: float
    merge_radius: float
    max_penetration: float


@dataclass(frozen=True)
class Judgement:
    """What :func:`close_and_judge` measured.

    Attributes
    ----------
    pose : ndarray, shape (7,)
        Palm pose the fingers closed at (after the approach, when asked for; w >= 0 then).
    clearance : float
        Clearance of the placed open hand (m, negative: penetration depth), before any approach.
    joint_angles : ndarray, shape (n_all,)
        Joints after closing.
    points, normals : ndarray, shape (n_c, 3)
        Contacts after merging, and their normals into the object.
    epsilon : float
        Ferrari-Canny epsilon of the contacts; 0 with fewer than two.
    """

    pose: np.ndarray
    clearance: float
    joint_angles: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    epsilon: float


def close_and_judge(
    scene,
    pose: np.ndarray,
    pregrasp_joints: np.ndarray,
    criteria: Criteria,
    *,
    approach: bool = False,
    reject_penetrating: bool = False,
    surface=None,
) -> Judgement | None:
    """Place the open hand, close the fingers until contact, and score the contacts.

    Parameters
    ----------
    scene : graspgmm.sim.scene.Scene
    pose : ndarray, shape (7,)
        Palm pose in the object frame.
    pregrasp_joints : ndarray, shape (n_all,)
        The open hand's joints (:meth:`Hand.pregrasp_joints`).
    criteria : Criteria
    approach : bool
        Before closing, move the open hand along its approach direction until it touches the
        object (:meth:`Scene.approach`).
    reject_penetrating : bool
        Stop before closing when the open hand penetrates deeper than
        ``criteria.max_penetration``: a generator discards such a candidate unseen.
    surface : optional
        An object with ``normals(points)`` (outward, shape (n, 3)), e.g. a
        :class:`~graspgmm.superquadric.Superquadric`, whose exact normals replace
        Bullet's. Bullet's normal on a tessellated hull is off by up to several degrees at
        rounded edges, enough to flip a grasp whose contacts sit at the rim of their cones.

    Returns
    -------
    Judgement or None
        None when the grasp was stopped before closing: no free pose for the approach, or a
        penetrating placement with ``reject_penetrating``.
    """
    clearance = scene.place(pose, pregrasp_joints, margin=criteria.max_penetration)
    if approach:
        if scene.approach() is None:
            return None
        pose = scene.palm_pose()
        pose = pose if pose[6] >= 0 else np.r_[pose[:3], -pose[3:]]
    elif reject_penetrating and clearance < -criteria.max_penetration:
        return None
    q = scene.close_fingers()
    c = scene.contacts(merge_radius=criteria.merge_radius)
    normals = c.normals
    if surface is not None and len(c):
        normals = -surface.normals(c.points)
    eps = 0.0
    if len(c) >= 2:
        obj = scene.obj
        eps = quality.ferrari_canny_l1(
            c.points,
            normals,
            obj.center_of_mass,
            obj.characteristic_radius,
            mu=criteria.mu,
            contact_model=criteria.contact_model,
            patch_radius=criteria.patch_radius,
        )
    return Judgement(pose, float(clearance), q, c.points, normals, eps)


class Executor:
    """Executes grasps in the generator's PyBullet scene and judges them as generation does.

    Parameters
    ----------
    spec : ExecutorSpec
    """

    def __init__(self, spec: ExecutorSpec) -> None:
        from graspgmm.hands import get_hand
        from graspgmm.sim.scene import Scene

        self.spec = spec
        self.hand = get_hand(spec.hand)
        self.obj = spec.build_object()
        self.surface = spec.build_superquadric()
        # A superquadric's grasps were verified against its convex hull, one closest point per
        # link (the generator's verify); judge them the same way. It is exact there (the
        # superquadrics are convex) and 15-40 times faster than the concave-mesh queries.
        convex = spec.superquadric is not None
        self.scene = Scene(self.hand, self.obj, object_collision="convex" if convex else "mesh")
        self.out_lo, self.out_hi = self.hand.output_limits()
        self.criteria = Criteria(
            mu=spec.mu,
            contact_model=spec.contact_model,
            patch_radius=spec.patch_radius,
            merge_radius=spec.merge_radius,
            max_penetration=spec.max_penetration,
        )
        self._lift: LiftTest | None = None

    @property
    def lift(self) -> LiftTest:
        """The :class:`LiftTest` of this scene, built on first use."""
        if self._lift is None:
            self._lift = LiftTest(self.scene, self.spec, mass=self.spec.lift_mass)
        return self._lift

    def close(self) -> None:
        """Disconnect the physics clients of the scene and the lift test."""
        if self._lift is not None:
            self._lift.close()
            self._lift = None
        self.scene.close()

    def execute(
        self, pose: np.ndarray, outputs: np.ndarray, lift: bool = False
    ) -> tuple[dict, np.ndarray]:
        """Place, close and judge one grasp.

        Parameters
        ----------
        pose : ndarray, shape (7,)
            Palm pose in the object frame.
        outputs : ndarray, shape (n_out,)
            Model-output joints.
        lift : bool
            Also run the :class:`LiftTest` when the grasp passes the three criteria
            (``lift`` is NaN when not run, 0 for a grasp failing the criteria).

        Returns
        -------
        result : dict
            The :data:`EXEC_FIELDS`.
        joint_angles : ndarray, shape (n_all,)
            Joints after closing.
        """
        pose = np.asarray(pose, dtype=float)
        outputs = np.asarray(outputs, dtype=float).reshape(-1)
        n_all = len(self.hand.joints)
        if not (np.all(np.isfinite(pose)) and np.all(np.isfinite(outputs))):
            res = dict.fromkeys(EXEC_FIELDS[:3], False)
            res.update(clearance=np.nan, epsilon=0.0, contacts=0, lift=0.0 if lift else np.nan)
            return res, np.full(n_all, np.nan)
        feasible = bool(
            np.all(outputs >= self.out_lo - 1e-9) and np.all(outputs <= self.out_hi + 1e-9)
        )
        q0 = self.hand.pregrasp_joints(np.clip(outputs, self.out_lo, self.out_hi))
        j = close_and_judge(self.scene, pose, q0, self.criteria, surface=self.surface)
        q, clearance, eps = j.joint_angles, j.clearance, j.epsilon
        feasible &= bool(
            np.all(q >= self.hand.lower - 1e-9) and np.all(q <= self.hand.upper + 1e-9)
        )
        res = {
            "feasible": feasible,
            "collision_free": bool(clearance >= -self.criteria.max_penetration),
            "force_closure": bool(eps > 0),
            "clearance": float(clearance),
            "epsilon": float(eps),
            "contacts": len(j.points),
            "lift": np.nan,
        }
        if lift:
            good = res["feasible"] and res["collision_free"] and res["force_closure"]
            res["lift"] = float(self.lift.run(q)) if good else 0.0
        return res, q

    def execute_many(
        self, poses: np.ndarray, outputs: np.ndarray, lift: np.ndarray | None = None
    ) -> np.ndarray:
        """:meth:`execute` over rows (``lift``: bool per row, default none).

        Returns
        -------
        ndarray, shape (N, len(EXEC_FIELDS) + n_all)
            The fields, then the joints after closing.
        """
        rows = []
        lift = np.zeros(len(poses), dtype=bool) if lift is None else lift
        for p, o, lf in zip(poses, outputs, lift, strict=True):
            r, q = self.execute(p, o, bool(lf))
            rows.append(np.r_[[float(r[k]) for k in EXEC_FIELDS], q])
        return np.array(rows, dtype=float).reshape(len(poses), -1)


def _run_chunk(executor: Executor, args: tuple) -> tuple[int, np.ndarray]:
    start, poses, outputs, lift = args
    return start, executor.execute_many(poses, outputs, lift)


def execute_all(
    spec: ExecutorSpec,
    poses: np.ndarray,
    outputs: np.ndarray,
    workers: int = 1,
    progress: bool = True,
    desc: str = "execute",
    executor: Executor | None = None,
    lift: np.ndarray | None = None,
) -> np.ndarray:
    """Execute N grasps in worker processes (one scene each); rows in input order.

    Returns
    -------
    ndarray, shape (N, 6 + n_all)
        See :meth:`Executor.execute_many`.
    """
    from tqdm import tqdm

    n = len(poses)
    lift = np.zeros(n, dtype=bool) if lift is None else np.asarray(lift, dtype=bool)
    chunks = [
        (a, poses[a : a + _CHUNK], outputs[a : a + _CHUNK], lift[a : a + _CHUNK])
        for a in range(0, n, _CHUNK)
    ]
    out: list[np.ndarray | None] = [None] * len(chunks)
    bar = tqdm(total=n, desc=desc, unit="grasp", disable=not progress, file=sys.stderr)
    try:
        if executor is not None and in_process(workers):
            for k, (_a, p, o, lf) in enumerate(chunks):
                out[k] = executor.execute_many(p, o, lf)
                bar.update(len(p))
        else:
            for a, rows in map_unordered(
                _run_chunk, chunks, workers=workers, setup=Executor, setup_arg=spec
            ):
                out[a // _CHUNK] = rows
                bar.update(len(rows))
    finally:
        bar.close()
    return np.concatenate(out, axis=0)


#: Column of each of the :data:`EXEC_FIELDS` in :func:`execute_all`'s rows.
EXEC_COLUMNS = {k: i for i, k in enumerate(EXEC_FIELDS)}


def passes_criteria(rows: np.ndarray) -> np.ndarray:
    """Rows of :func:`execute_all` that pass all three criteria.

    Parameters
    ----------
    rows : ndarray, shape (N, len(EXEC_FIELDS) + n_all)

    Returns
    -------
    ndarray, shape (N,), bool
    """
    c = EXEC_COLUMNS
    return (
        (rows[:, c["feasible"]] > 0)
        & (rows[:, c["collision_free"]] > 0)
        & (rows[:, c["force_closure"]] > 0)
    )


# Old names, until evaluation and selection import the public ones.
