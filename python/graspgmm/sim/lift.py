"""The lift test: the grasped object becomes a free body and the hand lifts it."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from graspgmm.scenario import DEFAULT_LIFT_MASS

if TYPE_CHECKING:  # the scene imports PyBullet, which prints a banner on import
    from graspgmm.sim.scene import Scene

DEFAULT_LIFT_SQUEEZE = 0.05
#: A prismatic finger's squeeze (m): about what 0.05 rad gives at a 10 cm finger.
DEFAULT_LIFT_SQUEEZE_DISTANCE = 0.005
#: Contact stiffness (N/m) and damping (N s/m) of every hand link and the lift test's free
#: object: compliant fingertip pads (docs/evaluation.md, lift test).
DEFAULT_LIFT_CONTACT_STIFFNESS = 3e4
DEFAULT_LIFT_CONTACT_DAMPING = 300.0


def _eroded(hull, d: float):
    """The convex ``hull`` offset inwards by ``d`` (m): its face planes moved in by ``d``
    and intersected; the hull itself when it is too thin for that."""
    import trimesh
    from scipy.spatial import HalfspaceIntersection

    if d <= 0:
        return hull
    n = np.asarray(hull.face_normals, dtype=float)
    b = -np.einsum("ij,ij->i", n, hull.triangles[:, 0]) + d
    c = np.asarray(hull.vertices, dtype=float).mean(axis=0)
    if not np.all(n @ c + b < -1e-6):
        return hull
    try:
        hs = HalfspaceIntersection(np.c_[n, b], c)
    except Exception:  # qhull: degenerate input
        return hull
    return trimesh.convex.convex_hull(hs.intersections)


#: Largest distance (m) of the object's hull vertices outside the free body's hull in the lift
#: test. Bullet's support mapping visits every vertex of a hull, so a fine mesh's hull makes
#: each step slow; 0.1 mm keeps a tenth of the vertices, well inside the links' 1 mm margin.
LIFT_HULL_TOLERANCE = 1e-4


def free_object_hulls(
    obj, erode: float | None, threshold: float = 0.05, max_hulls: int = 32
) -> list:
    """The convex pieces of ``obj`` as a free body: its convex hull, or its
    convex decomposition when it is concave (``graspgmm.objects.convex_decomposition``).

    Parameters
    ----------
    obj : graspgmm.objects.GraspObject
    erode : float or None
        Shrink every hull inwards by this much (m), so that fingers padded by ``erode`` start
        at geometric contact rather than inside; None keeps the hulls.
    threshold, max_hulls : float, int
        CoACD parameters of a concave object's decomposition
        (``graspgmm.objects.convex_decomposition``'s defaults).

    Returns
    -------
    list of trimesh.Trimesh
        In the object frame.
    """
    from graspgmm.objects import convex_decomposition
    from graspgmm.sim.scene import coarse_hull

    mesh = obj.mesh
    convex = mesh.volume >= 0.99 * mesh.convex_hull.volume
    hulls = (
        [coarse_hull(mesh.convex_hull, LIFT_HULL_TOLERANCE)]
        if convex
        else convex_decomposition(obj, threshold=threshold, max_hulls=max_hulls)
    )
    if erode is not None:
        hulls = [_eroded(h, erode) for h in hulls]
        if convex:
            # Moving the planes in splits every vertex where more than three facets meet:
            # coarsen once more.
            hulls = [coarse_hull(h, LIFT_HULL_TOLERANCE) for h in hulls]
    return hulls


def free_object_body(
    obj,
    cid: int,
    mass: float,
    erode: float | None,
    threshold: float = 0.05,
    max_hulls: int = 32,
    *,
    hulls: list | None = None,
) -> tuple[int, np.ndarray]:
    """``obj`` as a free body of ``mass`` (kg) in a PyBullet client.

    Its collision shape is :func:`free_object_hulls` as one compound, about its centre of mass.

    Parameters
    ----------
    obj : graspgmm.objects.GraspObject
    cid : int
        The PyBullet client.
    mass : float
    erode : float or None
        As in :func:`free_object_hulls`; the body's collision margin is also removed (None
        keeps PyBullet's default margin).
    threshold, max_hulls : float, int
        As in :func:`free_object_hulls`.
    hulls : list of trimesh.Trimesh, optional
        :func:`free_object_hulls` computed before (then ``threshold`` and ``max_hulls`` are
        not used).

    Returns
    -------
    body : int
        The PyBullet body id.
    com : ndarray, shape (3,)
        The centre of mass (object frame), the body's base position.
    """
    import tempfile

    import pybullet as pb
    import trimesh

    if hulls is None:
        hulls = free_object_hulls(obj, erode, threshold, max_hulls)
    com = np.asarray(obj.center_of_mass, dtype=float)
    # PyBullet's compound shapes take mesh files, not vertex lists; it reads them at once.
    with tempfile.TemporaryDirectory(prefix="graspgmm-lift-") as tmp:
        files = []
        for k, h in enumerate(hulls):
            f = Path(tmp) / f"hull{k}.obj"
            trimesh.Trimesh(h.vertices, h.faces).export(f)
            files.append(str(f))
        col = pb.createCollisionShapeArray(
            [pb.GEOM_MESH] * len(files),
            fileNames=files,
            meshScales=[[1, 1, 1]] * len(files),
            collisionFramePositions=[(-com).tolist()] * len(files),
            physicsClientId=cid,
        )
    body = pb.createMultiBody(mass, col, -1, basePosition=com.tolist(), physicsClientId=cid)
    if erode is not None:
        # A base's margin can be removed (a multibody link's cannot); the hulls are eroded.
        pb.changeDynamics(body, -1, collisionMargin=0.0, physicsClientId=cid)
    return body, com


class LiftTest:
    """A physical lift test of the scene's grasp (not in the paper).

    The object becomes a free rigid body (its convex hull when the mesh is convex to 1%, else
    its CoACD decomposition), the fingers squeeze it without gravity, then gravity acts along
    +x, -x, +y, -y, +z, -z in turn with the hand's base fixed. The grasp holds when after every
    phase the object is within ``max_shift`` and ``max_angle_deg`` of its settled pose. Each
    test builds a fresh world (:meth:`present`): Bullet's solver order depends on earlier
    steps, so in a shared world a grasp's verdict would depend on the tests run before it.
    The measurements behind the defaults: docs/evaluation.md (lift test).

    Parameters
    ----------
    scene : Scene
        The kinematic scene whose hand pose the test copies; it is not changed.
    spec : ExecutorSpec
        Gives the friction ``mu`` and the contact model.
    mass : float
        Object mass (kg).
    squeeze : float
        Closing revolute joints are driven this far (rad) past their closed angle, in their
        closing direction; spread joints hold.
    max_shift, max_angle_deg : float
        Largest motion (m, degrees) of the object in any gravity phase that still holds.
    seconds, dt : float
        Duration of each gravity phase and the step (s). 1 kHz with 100 solver iterations:
        mesh-on-mesh grasps drift at PyBullet's 240 Hz. Not ``numSubSteps``, which would
        multiply every motor's torque bound by the number of substeps.
    max_torque, max_velocity : float
        Motor bounds of each revolute finger joint (N m, also capped by the URDF's effort;
        rad/s).
    squeeze_distance, max_force, max_linear_velocity : float
        The same for prismatic finger joints (a parallel-jaw gripper): m past the closed
        position, N (also capped by the URDF's effort), m/s. A hand file's ``[lift]`` force and
        torque replace both caps (:class:`~graspgmm.hands.HandDefaults`).
    settle : float
        Squeeze time without gravity (s) before the phases.
    link_inertia : float
        Least principal moment of inertia of every hand link (kg m², a geared finger's
        reflected motor inertia); joint damping is removed. With the iCub URDF's tiny
        inertias the contact solver does not converge.
    spinning_friction, rolling_friction : float
        Torsional (N m per N, at least ``2/3 mu a`` with soft contacts) and rolling (m)
        friction of the object and the hand's links.
    contact_stiffness, contact_damping : float or None, float
        Compliant contacts (N/m, N s/m) of the hand's links and the object, like a
        fingertip's pad; None keeps PyBullet's rigid contacts.

    Notes
    -----
    PyBullet pads the hand's mesh links by a 1 mm margin that a multibody's links cannot
    drop, so the free body has no margin and its hulls are eroded by the largest link
    margin: it starts touching the fingers, not inside them.
    """

    def __init__(
        self,
        scene: Scene,
        spec,
        *,
        mass: float = DEFAULT_LIFT_MASS,
        squeeze: float = DEFAULT_LIFT_SQUEEZE,
        max_shift: float = 0.02,
        max_angle_deg: float = 10.0,
        seconds: float = 1.0,
        dt: float = 1e-3,
        max_torque: float = 1.0,
        max_velocity: float = 0.2,
        squeeze_distance: float = DEFAULT_LIFT_SQUEEZE_DISTANCE,
        max_force: float = 20.0,
        max_linear_velocity: float = 0.05,
        settle: float = 0.5,
        link_inertia: float = 1e-3,
        spinning_friction: float = 0.01,
        rolling_friction: float = 0.001,
        contact_stiffness: float | None = DEFAULT_LIFT_CONTACT_STIFFNESS,
        contact_damping: float = DEFAULT_LIFT_CONTACT_DAMPING,
    ) -> None:
        import pybullet as pb

        self.pb, self.scene = pb, scene
        self.mass, self.squeeze = float(mass), float(squeeze)
        self.max_shift, self.max_angle = float(max_shift), float(max_angle_deg)
        self.steps, self.dt = round(seconds / dt), float(dt)
        self.settle_steps, self.max_velocity = round(settle / dt), float(max_velocity)
        self.link_inertia, self.max_torque = float(link_inertia), float(max_torque)
        self.squeeze_distance, self.max_force = float(squeeze_distance), float(max_force)
        self.max_linear_velocity = float(max_linear_velocity)
        margins = scene.margins()
        self.erode = max(v for k, v in margins.items() if k not in ("object", "hull"))
        self.hulls = free_object_hulls(scene.obj, self.erode)
        self.com = np.asarray(scene.obj.center_of_mass, dtype=float)
        spin = float(spinning_friction)
        if spec.contact_model == "soft":
            spin = max(spin, (2.0 / 3.0) * spec.mu * spec.patch_radius)
        self.friction = {
            "lateralFriction": spec.mu,
            "spinningFriction": spin,
            "rollingFriction": float(rolling_friction),
        }
        if contact_stiffness is not None:  # None: PyBullet's rigid contacts
            self.friction["contactStiffness"] = float(contact_stiffness)
            self.friction["contactDamping"] = float(contact_damping)
        hand = scene.hand
        # Each closing joint squeezes the way its first closing stage moves it: +1 towards the
        # upper limit, -1 towards the lower; 0 holds (spread joints).
        direction: dict[str, float] = {}
        for f in hand.fingers:
            for st in f.stages:
                for n, r in st.rates.items():
                    direction.setdefault(n, float(np.sign(r)))
        self.direction = np.array([direction.get(n, 0.0) for n in hand.joint_names])
        self.closing = self.direction != 0
        # Every world loads the scene's URDF: the same joint indices.
        self.joint_indices = scene.joint_indices
        self.cid = pb.connect(pb.DIRECT)
        try:
            self._build()
        except Exception:
            pb.disconnect(self.cid)
            raise
        self.effort = np.array(
            [
                pb.getJointInfo(self.hand_id, j, physicsClientId=self.cid)[10]
                for j in self.joint_indices
            ]
        )
        prismatic = np.array(
            [
                pb.getJointInfo(self.hand_id, j, physicsClientId=self.cid)[2] == pb.JOINT_PRISMATIC
                for j in self.joint_indices
            ]
        )
        # Revolute joints: torque (N m), prismatic ones: force (N), each capped by its bound.
        cap = np.where(prismatic, self.max_force, self.max_torque)
        self.effort[self.effort <= 0] = cap[self.effort <= 0]
        self.effort = np.minimum(self.effort, cap)
        # A hand file's [lift] force / torque is the hand's rated grip: it replaces the URDF's.
        rated = hand.defaults
        if rated.lift_force is not None:
            self.effort[prismatic] = rated.lift_force
        if rated.lift_torque is not None:
            self.effort[~prismatic] = rated.lift_torque
        self.squeeze_by_joint = np.where(prismatic, self.squeeze_distance, self.squeeze)
        self.velocity_by_joint = np.where(prismatic, self.max_linear_velocity, self.max_velocity)

    def _build(self) -> None:
        """The test's world from scratch: the hand (base fixed) and the free object at rest."""
        pb, cid = self.pb, self.cid
        pb.resetSimulation(physicsClientId=cid)
        # Mesh-on-mesh grasps drift at PyBullet's default 240 Hz; 1 kHz with more solver
        # iterations holds most training grasps (see docs/evaluation.md).
        pb.setPhysicsEngineParameter(
            fixedTimeStep=self.dt, numSolverIterations=100, physicsClientId=cid
        )
        pb.setGravity(0, 0, 0, physicsClientId=cid)
        hand = self.scene.hand
        self.hand_id = pb.loadURDF(str(hand.urdf_path), useFixedBase=True, physicsClientId=cid)
        self.body, _ = free_object_body(
            self.scene.obj, cid, self.mass, self.erode, hulls=self.hulls
        )
        pb.changeDynamics(self.body, -1, **self.friction, physicsClientId=cid)
        for li in [-1, *range(pb.getNumJoints(self.hand_id, physicsClientId=cid))]:
            pb.changeDynamics(self.hand_id, li, **self.friction, physicsClientId=cid)
            if li >= 0:
                inertia = pb.getDynamicsInfo(self.hand_id, li, physicsClientId=cid)[2]
                pb.changeDynamics(
                    self.hand_id,
                    li,
                    jointDamping=0.0,
                    localInertiaDiagonal=np.maximum(inertia, self.link_inertia).tolist(),
                    physicsClientId=cid,
                )

    def close(self) -> None:
        """Disconnect the test's PyBullet client."""
        if self.cid is not None:
            self.pb.disconnect(self.cid)
            self.cid = None

    def run(self, q: np.ndarray, record: list | None = None) -> bool:
        """Lift test of the hand as placed in the scene now, with closed joints ``q``
        (n_all,); ``record`` as in :meth:`gravity_phases`."""
        pb, cid = self.pb, self.cid
        hand = self.scene.hand
        squeezed = np.clip(q + self.direction * self.squeeze_by_joint, hand.lower, hand.upper)
        target = np.where(self.closing, squeezed, q)
        self.present(q)
        for j, tq, fe, vmax in zip(
            self.joint_indices, target, self.effort, self.velocity_by_joint, strict=True
        ):
            pb.setJointMotorControl2(
                self.hand_id,
                j,
                pb.POSITION_CONTROL,
                targetPosition=float(tq),
                force=float(fe),
                maxVelocity=float(vmax),
                physicsClientId=cid,
            )
        # Squeeze without gravity first: the object settles into the closed hand; the motion
        # under gravity is measured from that settled pose.
        for _ in range(self.settle_steps):
            pb.stepSimulation(physicsClientId=cid)
        return self.gravity_phases(lambda: pb.stepSimulation(physicsClientId=cid), record)

    def present(self, q: np.ndarray) -> None:
        """A fresh world (:meth:`_build`) with the hand where the scene's hand is, at joints
        ``q``, and the free object where the scene's object is, at rest."""
        pb, cid, sc = self.pb, self.cid, self.scene
        self._build()
        pos, orn = pb.getBasePositionAndOrientation(sc.hand_id, physicsClientId=sc.client)
        pb.resetBasePositionAndOrientation(self.hand_id, pos, orn, physicsClientId=cid)
        for j, v in zip(self.joint_indices, q, strict=True):
            pb.resetJointState(self.hand_id, j, float(v), physicsClientId=cid)

    def gravity_phases(self, step, record: list | None = None) -> bool:
        """Gravity along ±x, ±y, ±z for ``seconds`` each, from the object's pose now; whether
        it stayed within ``max_shift`` and ``max_angle_deg`` of that pose throughout.

        ``step()`` advances the simulation one ``dt``; ``record`` (if given) gets each phase's
        ``[shift mm, angle deg]``.
        """
        pb, cid = self.pb, self.cid
        pos0, orn0 = pb.getBasePositionAndOrientation(self.body, physicsClientId=cid)
        r0 = Rotation.from_quat(orn0)
        for axis in range(6):
            g = np.zeros(3)
            g[axis // 2] = 9.81 * (1 if axis % 2 == 0 else -1)
            pb.setGravity(*g.tolist(), physicsClientId=cid)
            for _ in range(self.steps):
                step()
            pos, orn = pb.getBasePositionAndOrientation(self.body, physicsClientId=cid)
            shift = np.linalg.norm(np.subtract(pos, pos0))
            angle = np.degrees((Rotation.from_quat(orn) * r0.inv()).magnitude())
            if record is not None:
                record.append([round(1e3 * float(shift), 1), round(float(angle), 1)])
            if not (shift < self.max_shift and angle < self.max_angle):
                return False
        return True
