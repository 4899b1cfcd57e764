"""Replay stored training grasps through the evaluator's lift test, phase by phase.

A training grasp was verified by its generator, so when replayed training grasps fail the lift
test, the test or the simulated hand is at fault, not the planner. For ``n`` training grasps
spread over the dataset, each grasp is executed as ``graspgmm evaluate`` executes it (place,
close, judge); the passing ones run :class:`graspgmm.evaluation.LiftTest`'s protocol with
diagnostics: contacts and PyBullet's raw (margin-padded) distance at the start, the object's
drift during the gravity-free squeeze, its contacts and total normal force once settled, and
shift / rotation after each gravity phase.

    python benches/lift_replay.py DATA [--grasps 8] [--variants JSON]

``--variants`` is a JSON list of dicts, one run each: ``mass`` (kg), ``squeeze`` (rad),
``max_torque`` (N m), ``seconds``, ``dt`` as :class:`LiftTest` takes them, and the options
of :class:`ReplayLift` (``shrink``, ``joint_damping``, ``start_gap``, ``max_velocity``,
``settle``, ``position_gain``, ``grip_torque``, ``solver_iterations``); ``mu`` (friction of
the hand and the free object); ``body_margin`` (PyBullet collision margin of the free
object, m); ``link_mass`` (kg, every hand link); ``link_inertia`` (kg m², every hand link's
principal moments); ``spinning_friction``, ``rolling_friction`` (PyBullet's, hand and
object); ``open_finger`` (index of a finger whose closing joints are opened to their lower
limits before the test: a negative control).
``"evaluator": true`` runs :class:`graspgmm.evaluation.LiftTest` itself (with
:data:`EVALUATOR_KEYS`, no diagnostics); with any of :data:`TRIAL_KEYS` (``grip``,
``grip_velocity``, ``grip_stiffness``, ``grip_damping``, ``grip_ramp``, ``settle_hold``,
``sub_steps``, ``decomposition_threshold``, ``max_hulls``: see :class:`TrialLift`) or
``"diag": true`` (per-phase contacts and normal force, :class:`DiagLift`) it runs the
evaluator's test through :class:`TrialLift`, which at its defaults is the same protocol.
With either kind of variant, ``engine`` (a dict of ``pybullet.setPhysicsEngineParameter``
options, e.g. ``{"numSubSteps": 4}``) and ``dynamics`` (a dict of ``pybullet.changeDynamics``
options for every hand link and the free object, e.g. ``{"contactStiffness": 3e4,
"contactDamping": 300}``) are applied after the test is built. Default: ``[{}]``, the
evaluator's settings before the lift-test fix of 12 Dec (PyBullet's margins, the URDF's
damping, 0.1 rad squeeze). Each variant runs in a fresh scene. Results are printed as JSON
lines. The measurements: docs/evaluation.md (lift test).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from graspgmm import evaluation as ev
from graspgmm.dataset import GraspDataset

#: Variant keys passed to :class:`graspgmm.evaluation.LiftTest` with ``"evaluator": true``.
EVALUATOR_KEYS = (
    "mass",
    "squeeze",
    "max_torque",
    "max_velocity",
    "settle",
    "link_inertia",
    "spinning_friction",
    "rolling_friction",
    "seconds",
    "dt",
    "contact_stiffness",
    "contact_damping",
)

#: Variant keys of :class:`TrialLift`: experiments on top of the evaluator's LiftTest.
TRIAL_KEYS = (
    "grip",
    "grip_velocity",
    "grip_stiffness",
    "grip_damping",
    "grip_ramp",
    "settle_hold",
    "sub_steps",
    "decomposition_threshold",
    "max_hulls",
)

#: Variant keys passed to :class:`graspgmm.evaluation.LiftTest` as they are.
LIFT_KEYS = (
    "mass",
    "squeeze",
    "max_torque",
    "start_gap",
    "max_velocity",
    "settle",
    "solver_iterations",
    "dt",
    "seconds",
    "shrink",
    "joint_damping",
    "position_gain",
    "grip_torque",
)


class TrialLift(ev.LiftTest):
    """The evaluator's :class:`graspgmm.evaluation.LiftTest` with the experiments of 12 Dec
    (docs/evaluation.md, lift test); at the defaults it runs exactly the evaluator's test.

    ``grip``: ``"position"`` (the evaluator's), ``"stall"`` (closing joints velocity-controlled
    at ``grip_velocity`` rad/s with force = the torque bound: a motor at stall torque) or
    ``"spring"`` (closing joints torque-controlled as a bounded joint spring,
    ``grip_stiffness (target - q) - grip_damping q'``, the target moving from the closed angle
    to ``squeeze`` rad past it over ``grip_ramp`` s). ``settle_hold`` (s): the object is fixed
    in place by a constraint for this long before the gravity-free ``settle``.
    ``sub_steps``: PyBullet's ``numSubSteps``, with every motor's force divided by it, since
    PyBullet bounds a motor's impulse by ``force * fixedTimeStep`` in *each* substep (with
    force = the bound, N substeps multiply the torque bound by N).
    ``decomposition_threshold``, ``max_hulls``: CoACD parameters of a concave object's
    free body.
    """

    def __init__(
        self,
        executor: ev.Executor,
        *,
        grip: str = "position",
        grip_velocity: float = 0.05,
        grip_stiffness: float = 20.0,
        grip_damping: float = 0.1,
        grip_ramp: float = 0.25,
        settle_hold: float = 0.0,
        sub_steps: int = 1,
        decomposition_threshold: float | None = None,
        max_hulls: int = 32,
        variant: dict | None = None,
        **kw,
    ) -> None:
        # Read by _build, which the base class calls before returning.
        self.sub_steps = int(sub_steps)
        self.variant = variant or {}
        super().__init__(executor, **kw)
        if grip not in ("position", "stall", "spring"):
            raise ValueError(f"grip must be 'position', 'stall' or 'spring', not {grip!r}")
        self.grip, self.grip_velocity = grip, float(grip_velocity)
        self.grip_stiffness, self.grip_damping = float(grip_stiffness), float(grip_damping)
        self.grip_ramp, self.settle_hold = float(grip_ramp), float(settle_hold)
        self.motor_force = self.effort / self.sub_steps
        if decomposition_threshold is not None:  # the free body of every later test
            self.hulls = ev.free_object_hulls(
                executor, self.erode, decomposition_threshold, max_hulls
            )

    def _build(self) -> None:
        # Every test's world is new: the trial's engine options and the variant's dynamics
        # go into each.
        super()._build()
        if self.sub_steps > 1:
            self.pb.setPhysicsEngineParameter(numSubSteps=self.sub_steps, physicsClientId=self.cid)
        apply_variant(self.pb, self.cid, self.hand_id, self.body, self.variant)

    def run(self, q: np.ndarray) -> bool:
        pb, cid = self.pb, self.cid
        hand = self.ex.hand
        target = np.where(self.closing, np.minimum(q + self.squeeze, hand.upper), q)
        self.present(q)
        spring = self.grip == "spring"
        for j, tq, fe, c in zip(self._jidx, target, self.motor_force, self.closing, strict=True):
            if c and self.grip != "position":
                pb.setJointMotorControl2(
                    self.hand_id,
                    j,
                    pb.VELOCITY_CONTROL,
                    targetVelocity=0.0 if spring else self.grip_velocity,
                    force=0.0 if spring else float(fe),
                    physicsClientId=cid,
                )
            else:
                pb.setJointMotorControl2(
                    self.hand_id,
                    j,
                    pb.POSITION_CONTROL,
                    targetPosition=float(tq),
                    force=float(fe),
                    maxVelocity=self.max_velocity,
                    physicsClientId=cid,
                )
        cj = [j for j, c in zip(self._jidx, self.closing, strict=True) if c]
        q0, tq, fe = q[self.closing], target[self.closing], self.effort[self.closing]
        ramp = max(1, round(self.grip_ramp / self.dt))
        k = [0]

        def step() -> None:
            if spring:
                s = min(1.0, k[0] / ramp)
                st = pb.getJointStates(self.hand_id, cj, physicsClientId=cid)
                qq, qd = np.array([x[0] for x in st]), np.array([x[1] for x in st])
                tau = self.grip_stiffness * (q0 + s * (tq - q0) - qq) - self.grip_damping * qd
                pb.setJointMotorControlArray(
                    self.hand_id,
                    cj,
                    pb.TORQUE_CONTROL,
                    forces=np.clip(tau, -fe, fe).tolist(),
                    physicsClientId=cid,
                )
                k[0] += 1
            pb.stepSimulation(physicsClientId=cid)

        hold = round(self.settle_hold / self.dt)
        fix = None
        if hold > 0:
            fix = pb.createConstraint(
                self.body,
                -1,
                -1,
                -1,
                pb.JOINT_FIXED,
                [0, 0, 0],
                [0, 0, 0],
                self.com.tolist(),
                physicsClientId=cid,
            )
        for i in range(hold + self.settle_steps):
            if i == hold and fix is not None:
                pb.removeConstraint(fix, physicsClientId=cid)
            step()
        return self.gravity_phases(step)


class DiagLift(TrialLift):
    """:class:`TrialLift` (at its defaults the evaluator's LiftTest) with diagnostics in
    ``detail``: contacts and PyBullet's padded distance at the start (its collision query can
    change a chaotic outcome), the settled contacts and total normal force, and after each
    gravity phase its shift / rotation, the links in contact and their total normal force (N).
    """

    detail: dict

    def _contacts(self) -> tuple[list[str], float]:
        pb, sc = self.pb, self.ex.scene
        cps = pb.getContactPoints(self.hand_id, self.body, physicsClientId=self.cid)
        links = sorted({sc._link_name.get(c[3], str(c[3])) for c in cps})
        return links, round(sum(c[9] for c in cps), 2)

    def present(self, q: np.ndarray) -> None:
        super().present(q)
        pb = self.pb
        pb.performCollisionDetection(physicsClientId=self.cid)
        cps = pb.getContactPoints(self.hand_id, self.body, physicsClientId=self.cid)
        self._start = {
            "contacts_start": len(cps),
            "raw_distance_start_mm": round(1e3 * min([c[8] for c in cps], default=np.nan), 2),
        }

    def gravity_phases(self, step, record: list | None = None) -> bool:
        d = self.detail = dict(self._start)
        pos0, _ = self.pb.getBasePositionAndOrientation(self.body, physicsClientId=self.cid)
        d["squeeze_drift_mm"] = round(1e3 * float(np.linalg.norm(np.subtract(pos0, self.com))), 1)
        d["settled_contacts"], d["settled_normal_force_n"] = self._contacts()
        d["phases"] = phases = []
        count = [0]

        def diag_step() -> None:
            step()
            count[0] += 1
            if count[0] % self.steps == 0:
                links, force = self._contacts()
                phases.append({"links": len(links), "force_n": force, "in_contact": links})

        rec: list = []
        ok = super().gravity_phases(diag_step, rec)
        for ph, r in zip(phases, rec, strict=False):
            ph["mm_deg"] = r
        return ok


class ReplayLift:
    """The lift test of 12 Dec with the experimental options of this bench. It runs in the
    kinematic scene's own PyBullet world, as the evaluator's did until 18 Dec (since then
    :class:`graspgmm.evaluation.LiftTest` builds a fresh world per test, so that a verdict does
    not depend on the tests run before it).

    With every option at its default this is the evaluator's protocol (PyBullet's collision
    margins, the URDF's joint damping, 0.5 s squeeze, position targets ``squeeze`` rad past
    contact at ``max_torque``). Options: ``shrink`` (``"auto"``: the free body's margin set
    to 0 and its hulls eroded by the hand links' largest margin, so that padded contact is
    true contact; a float: eroded by that, m); ``joint_damping`` (N m s/rad for every hand
    joint); ``start_gap`` (open each finger in 1 mrad steps until PyBullet's padded distance
    to the free body is at least this, m); ``max_velocity`` (rad/s cap of the finger
    motors); ``settle`` (s, gravity-free squeeze); ``position_gain`` (PyBullet's
    ``positionGain``); ``grip_torque`` (N m: closing joints torque-controlled at this
    constant torque instead of position-controlled); ``solver_iterations``.
    """

    def __init__(
        self,
        executor: ev.Executor,
        *,
        mass: float = ev.DEFAULT_LIFT_MASS,
        squeeze: float = 0.1,  # the evaluator's before 12 Dec
        max_shift: float = 0.02,
        max_angle_deg: float = 10.0,
        seconds: float = 1.0,
        dt: float = 1e-3,
        max_torque: float = 1.0,
        start_gap: float | None = None,
        max_velocity: float | None = None,
        settle: float = 0.5,
        solver_iterations: int = 100,
        shrink: float | str | None = None,
        joint_damping: float | None = None,
        position_gain: float | None = None,
        grip_torque: float | None = None,
    ) -> None:
        import pybullet as pb

        self.pb, self.ex = pb, executor
        self.mass, self.squeeze = float(mass), float(squeeze)
        self.max_shift, self.max_angle = float(max_shift), float(max_angle_deg)
        self.steps, self.dt = round(seconds / dt), float(dt)
        self.settle_steps = round(settle / dt)
        self.start_gap = None if start_gap is None else float(start_gap)
        self.max_velocity = None if max_velocity is None else float(max_velocity)
        self.position_gain = None if position_gain is None else float(position_gain)
        self.grip_torque = None if grip_torque is None else float(grip_torque)
        sc, cid = executor.scene, executor.scene._cid
        self.cid = cid
        margins = executor.scene.margins()
        link_margin = max(v for k, v in margins.items() if k not in ("object", "hull"))
        self.shrink = None if shrink is None else link_margin if shrink == "auto" else float(shrink)
        self.body, self.com = ev.free_object_body(executor, self.mass, self.shrink)
        spec = executor.spec
        spin = (2.0 / 3.0) * spec.mu * spec.patch_radius if spec.contact_model == "soft" else 0
        pb.changeDynamics(
            self.body, -1, lateralFriction=spec.mu, spinningFriction=spin, physicsClientId=cid
        )
        for li in [-1, *range(pb.getNumJoints(sc.hand_id, physicsClientId=cid))]:
            pb.changeDynamics(
                sc.hand_id, li, lateralFriction=spec.mu, spinningFriction=spin, physicsClientId=cid
            )
            if joint_damping is not None and li >= 0:
                # PyBullet integrates joint damping explicitly: the iCub URDF's 1 N m s/rad on
                # links of ~1e-6 kg m^2 is unstable at any usable time step (the joints swing
                # between their torque bounds even with nothing to touch).
                pb.changeDynamics(
                    sc.hand_id, li, jointDamping=float(joint_damping), physicsClientId=cid
                )
        self._park()
        hand = executor.hand
        closing = {n for f in hand.fingers for st in f.stages for n in st.rates}
        self.closing = np.array([n in closing for n in hand.joint_names])
        names = list(hand.joint_names)
        self._fingers = [
            (
                np.array(sorted({names.index(n) for st in f.stages for n in st.rates})),
                [sc._link_index[n] for n in f.links],
            )
            for f in hand.fingers
        ]
        self.effort = np.array(
            [pb.getJointInfo(sc.hand_id, j, physicsClientId=cid)[10] for j in sc._jidx]
        )
        self.effort[self.effort <= 0] = max_torque
        self.effort = np.minimum(self.effort, max_torque)
        # Mesh-on-mesh grasps drift at PyBullet's default 240 Hz; 1 kHz with more solver
        # iterations holds most training grasps (see docs/evaluation.md).
        pb.setPhysicsEngineParameter(
            fixedTimeStep=self.dt, numSolverIterations=int(solver_iterations), physicsClientId=cid
        )

    def _park(self) -> None:
        # Out of the way and out of every collision while the kinematic scene runs.
        pb = self.pb
        pb.setCollisionFilterGroupMask(self.body, -1, 0, 0, physicsClientId=self.cid)
        pb.resetBasePositionAndOrientation(
            self.body, [0, 0, 100.0], [0, 0, 0, 1], physicsClientId=self.cid
        )
        pb.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0], physicsClientId=self.cid)

    def present(self, q: np.ndarray) -> None:
        """The free object where the scene's object is, and the only one the hand touches."""
        pb, cid, sc = self.pb, self.cid, self.ex.scene
        pb.setCollisionFilterGroupMask(sc.object_id, -1, 0, 0, physicsClientId=cid)
        pb.setCollisionFilterGroupMask(self.body, -1, 1, 1, physicsClientId=cid)
        sc.set_joints(q)
        pb.resetBasePositionAndOrientation(
            self.body, self.com.tolist(), [0, 0, 0, 1], physicsClientId=cid
        )
        pb.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0], physicsClientId=cid)

    def release(self, q: np.ndarray) -> None:
        """Back to the kinematic scene: no gravity, motors off, the scene's object collidable,
        the free object parked, the hand at joints ``q``."""
        pb, cid, sc = self.pb, self.cid, self.ex.scene
        pb.setGravity(0, 0, 0, physicsClientId=cid)
        pb.setJointMotorControlArray(
            sc.hand_id,
            sc._jidx,
            pb.VELOCITY_CONTROL,
            targetVelocities=[0.0] * len(sc._jidx),
            forces=[0.0] * len(sc._jidx),
            physicsClientId=cid,
        )
        pb.setCollisionFilterGroupMask(sc.object_id, -1, 1, 1, physicsClientId=cid)
        self._park()
        sc.set_joints(q)

    # The evaluator's phases and criteria (they read pb, cid, body, steps and the bounds).
    gravity_phases = ev.LiftTest.gravity_phases

    def _raw_distance(self, links: list[int]) -> float:
        # PyBullet's own (margin-padded) distance from these links to the free body.
        pb, sc = self.pb, self.ex.scene
        return min(
            (
                c[8]
                for li in links
                for c in pb.getClosestPoints(
                    sc.hand_id, self.body, 0.01, linkIndexA=li, physicsClientId=self.cid
                )
            ),
            default=0.01,
        )

    def _open_to_gap(self, q: np.ndarray) -> np.ndarray:
        """``q`` with each finger's closing joints opened in 1 mrad steps until PyBullet's
        padded distance from the finger's links to the free body is at least ``start_gap``."""
        sc, lower = self.ex.scene, self.ex.hand.lower
        q = q.copy()
        for idx, links in self._fingers:
            for _ in range(500):
                sc.set_joints(q)
                if self._raw_distance(links) >= self.start_gap:
                    break
                q[idx] = np.maximum(q[idx] - 1e-3, lower[idx])
        sc.set_joints(q)
        return q

    def run(self, q: np.ndarray, detail: dict | None = None) -> bool:
        """Lift test of the hand as placed now, with closed joints ``q`` (n_all,).

        ``detail``, when given, is filled with diagnostics (see ``benches/lift_replay.py``).
        """
        pb, cid, sc = self.pb, self.cid, self.ex.scene
        hand = self.ex.hand
        self.present(q)
        ok = True
        try:
            q1 = q if self.start_gap is None else self._open_to_gap(q)
            target = np.where(self.closing, np.minimum(q1 + self.squeeze, hand.upper), q1)
            extra = {} if self.max_velocity is None else {"maxVelocity": self.max_velocity}
            if self.position_gain is not None:
                extra["positionGain"] = self.position_gain
            for j, tq, fe in zip(sc._jidx, target, self.effort, strict=True):
                pb.setJointMotorControl2(
                    sc.hand_id,
                    j,
                    pb.POSITION_CONTROL,
                    targetPosition=float(tq),
                    force=float(fe),
                    physicsClientId=cid,
                    **extra,
                )
            cj = [j for j, c in zip(sc._jidx, self.closing, strict=True) if c]
            if self.grip_torque is not None:
                pb.setJointMotorControlArray(
                    sc.hand_id,
                    cj,
                    pb.VELOCITY_CONTROL,
                    targetVelocities=[0.0] * len(cj),
                    forces=[0.0] * len(cj),
                    physicsClientId=cid,
                )

            def step() -> None:
                if self.grip_torque is not None:
                    pb.setJointMotorControlArray(
                        sc.hand_id,
                        cj,
                        pb.TORQUE_CONTROL,
                        forces=[self.grip_torque] * len(cj),
                        physicsClientId=cid,
                    )
                pb.stepSimulation(physicsClientId=cid)

            if detail is not None:
                pb.performCollisionDetection(physicsClientId=cid)
                cps = pb.getContactPoints(sc.hand_id, self.body, physicsClientId=cid)
                detail["opened_rad"] = round(float(np.max(q - q1)), 4)
                detail["contacts_start"] = len(cps)
                detail["raw_distance_start_mm"] = round(
                    1e3 * min([c[8] for c in cps], default=np.nan), 2
                )
            # Squeeze without gravity first: the object settles into the closed hand; the
            # motion under gravity is measured from that settled pose.
            pb.setGravity(0, 0, 0, physicsClientId=cid)
            for _ in range(self.settle_steps):
                step()
            pos0, orn0 = pb.getBasePositionAndOrientation(self.body, physicsClientId=cid)
            r0 = Rotation.from_quat(orn0)
            if detail is not None:
                cps = pb.getContactPoints(sc.hand_id, self.body, physicsClientId=cid)
                detail["squeeze_drift_mm"] = round(
                    1e3 * float(np.linalg.norm(np.subtract(pos0, self.com))), 1
                )
                detail["squeeze_turn_deg"] = round(float(np.degrees(r0.magnitude())), 1)
                detail["settled_contacts"] = sorted(
                    {sc._link_name.get(c[3], str(c[3])) for c in cps}
                )
                detail["settled_normal_force_n"] = round(sum(c[9] for c in cps), 2)
                detail["phases_mm_deg"] = []
            record = detail["phases_mm_deg"] if detail is not None else None
            ok = self.gravity_phases(step, record)
        finally:
            self.release(q)
        if detail is not None:
            detail["held"] = ok
        return ok


def apply_variant(pb, cid: int, hand_id: int, body: int, var: dict) -> None:
    """The variant's dynamics (``mu``, ``link_mass``, ``spinning_friction``,
    ``rolling_friction``, ``link_inertia``, ``engine``, ``dynamics``, ``body_margin``) on the
    hand ``hand_id`` and the free object ``body`` of PyBullet client ``cid``."""
    if "mu" in var:
        for li in [-1, *range(pb.getNumJoints(hand_id, physicsClientId=cid))]:
            pb.changeDynamics(hand_id, li, lateralFriction=var["mu"], physicsClientId=cid)
        pb.changeDynamics(body, -1, lateralFriction=var["mu"], physicsClientId=cid)
    if "link_mass" in var:  # every hand link (not the fixed base)
        for li in range(pb.getNumJoints(hand_id, physicsClientId=cid)):
            pb.changeDynamics(hand_id, li, mass=var["link_mass"], physicsClientId=cid)
    for key, arg in (
        ("spinning_friction", "spinningFriction"),
        ("rolling_friction", "rollingFriction"),
    ):
        if key in var:  # hand links and the free object
            for li in [-1, *range(pb.getNumJoints(hand_id, physicsClientId=cid))]:
                pb.changeDynamics(hand_id, li, **{arg: var[key]}, physicsClientId=cid)
            pb.changeDynamics(body, -1, **{arg: var[key]}, physicsClientId=cid)
    if "link_inertia" in var:  # every hand link: principal inertia (kg m^2), like armature
        for li in range(pb.getNumJoints(hand_id, physicsClientId=cid)):
            pb.changeDynamics(
                hand_id,
                li,
                localInertiaDiagonal=[var["link_inertia"]] * 3,
                physicsClientId=cid,
            )
    if "engine" in var:  # PyBullet setPhysicsEngineParameter options
        pb.setPhysicsEngineParameter(**var["engine"], physicsClientId=cid)
    if "dynamics" in var:  # PyBullet changeDynamics options, hand links and free object
        for li in [-1, *range(pb.getNumJoints(hand_id, physicsClientId=cid))]:
            pb.changeDynamics(hand_id, li, **var["dynamics"], physicsClientId=cid)
        pb.changeDynamics(body, -1, **var["dynamics"], physicsClientId=cid)
    if "body_margin" in var:
        pb.changeDynamics(body, -1, collisionMargin=var["body_margin"], physicsClientId=cid)


def epsilon_quarters(ds: GraspDataset, grasps: int, seed: int = 0) -> dict[str, np.ndarray]:
    """``grasps`` indices drawn at random from the lowest and then the highest quarter of ε."""
    order = np.argsort(ds.epsilon)
    q = len(order) // 4
    rng = np.random.default_rng(seed)
    low = rng.choice(order[:q], grasps, replace=False)
    return {"lowest quarter": low, "highest quarter": rng.choice(order[-q:], grasps, replace=False)}


def replay(data: Path, grasps: int, variants: list[dict], by_epsilon: bool = False) -> list[dict]:
    """One summary per variant and grasp group (the per-grasp lines are printed as they come).

    The group is ``grasps`` grasps spread evenly over the dataset, or with ``by_epsilon`` the
    two groups of :func:`epsilon_quarters`."""
    ds = GraspDataset.load(data)
    spec = ev.ExecutorSpec.from_metadata(ds.metadata, ev.DEFAULT_MAX_PENETRATION)
    if by_epsilon:
        groups = epsilon_quarters(ds, grasps)
    else:
        groups = {"even": np.linspace(0, len(ds) - 1, grasps).astype(int)}
    summaries = []
    for (group, idx), var in ((g, v) for g in groups.items() for v in variants):
        ex = ev.Executor(spec)  # fresh: the variants change the hand's dynamics
        if var.get("evaluator"):  # graspgmm.evaluation.LiftTest, itself when no trial keys
            trial = {k: var[k] for k in TRIAL_KEYS if k in var}
            cls = DiagLift if var.get("diag") else TrialLift
            evaluator = {k: var[k] for k in EVALUATOR_KEYS if k in var}
            # The variant's dynamics go into every test's world (TrialLift._build).
            lt = cls(ex, **evaluator, **trial, variant=var)
        else:
            lt = ReplayLift(ex, **{k: var[k] for k in LIFT_KEYS if k in var})
        if not var.get("evaluator"):  # the scene's own world: its hand, once
            apply_variant(lt.pb, lt.cid, ex.scene.hand_id, lt.body, var)
        held = tried = 0
        for i in idx:
            res, q = ex.execute(ds.hand_pose[i], ds.joints[i])
            line = {
                "variant": var,
                "grasp": int(i),
                "clearance_mm": round(1e3 * res["clearance"], 2),
            }
            if res["feasible"] and res["collision_free"] and res["force_closure"]:
                if "open_finger" in var:  # negative control: one finger opened fully
                    f = ex.hand.fingers[int(var["open_finger"])]
                    for n in {n for st in f.stages for n in st.rates}:
                        k = ex.hand.joint_index(n)
                        q[k] = ex.hand.lower[k]
                    ex.scene.set_joints(q)
                detail: dict = {}
                if var.get("evaluator"):
                    detail["held"] = bool(lt.run(q))
                    detail.update(getattr(lt, "detail", {}))
                else:
                    lt.run(q, detail)
                line.update(detail)
                tried += 1
                held += bool(line["held"])
            else:
                line["skipped"] = "fails the three criteria"
            print(json.dumps(line), flush=True)
        summaries.append({"variant": var, "held": held, "lift_tested": tried})
        if by_epsilon:
            eps = ds.epsilon[idx]
            summaries[-1].update(group=group, epsilon=[float(eps.min()), float(eps.max())])
        print(json.dumps(summaries[-1]), flush=True)
        if isinstance(lt, ev.LiftTest):
            lt.close()
        ex.scene.close()
    return summaries


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("data", type=Path, help="a training set (.npz)")
    p.add_argument("--grasps", type=int, default=8, help="training grasps to replay")
    p.add_argument("--variants", type=json.loads, default=[{}], help="JSON list of settings")
    p.add_argument(
        "--epsilon-quarters",
        action="store_true",
        help="replay --grasps grasps drawn (seed 0) from the lowest and from the highest "
        "quarter of epsilon instead of grasps spread over the dataset",
    )
    args = p.parse_args(argv)
    replay(args.data, args.grasps, args.variants, args.epsilon_quarters)
    return 0


if __name__ == "__main__":
    sys.exit(main())
