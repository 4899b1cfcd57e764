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
``max_torque`` (N m) as :class:`LiftTest` takes them; ``mu`` (friction of the hand and the
free object); ``body_margin`` (PyBullet collision margin of the free object, m);
``open_to_raw`` (open each finger until PyBullet's padded distance to the object is at least
``raw_gap`` m, default 0, before the squeeze); ``max_velocity`` (rad/s cap of the finger
motors); ``link_mass`` (kg, every hand link). Default: ``[{}]``, the evaluator's own
settings. Results are printed as JSON lines.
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


def open_to_raw(lt: ev.LiftTest, q: np.ndarray, gap: float) -> np.ndarray:
    """``q`` with each finger's closing joints opened (2 mrad steps) until PyBullet's raw,
    margin-padded distance from the finger's links to the free object is at least ``gap``."""
    pb, sc, cid, hand = lt.pb, lt.ex.scene, lt.cid, lt.ex.hand
    pb.setCollisionFilterGroupMask(lt.body, -1, 1, 1, physicsClientId=cid)
    pb.resetBasePositionAndOrientation(lt.body, lt.com.tolist(), [0, 0, 0, 1], physicsClientId=cid)
    q = q.copy()
    names = list(hand.joint_names)
    for f in hand.fingers:
        idx = [names.index(n) for st in f.stages for n in st.rates]
        links = [sc._link_index[n] for n in f.links]
        for _ in range(200):
            sc.set_joints(q)
            pts = [
                c[8]
                for li in links
                for c in pb.getClosestPoints(
                    sc.hand_id, lt.body, 0.01, linkIndexA=li, physicsClientId=cid
                )
            ]
            if min(pts, default=1.0) >= gap:
                break
            q[idx] = np.maximum(q[idx] - 0.002, hand.lower[idx])
    lt._park()
    sc.set_joints(q)
    return q


def lift_detail(lt: ev.LiftTest, q: np.ndarray, max_velocity: float | None = None) -> dict:
    """:meth:`LiftTest.run` with diagnostics (the same protocol and pass rule)."""
    pb, cid, sc, hand = lt.pb, lt.cid, lt.ex.scene, lt.ex.hand
    target = np.where(lt.closing, np.minimum(q + lt.squeeze, hand.upper), q)
    pb.setCollisionFilterGroupMask(sc.object_id, -1, 0, 0, physicsClientId=cid)
    pb.setCollisionFilterGroupMask(lt.body, -1, 1, 1, physicsClientId=cid)
    sc.set_joints(q)
    pb.resetBasePositionAndOrientation(lt.body, lt.com.tolist(), [0, 0, 0, 1], physicsClientId=cid)
    pb.resetBaseVelocity(lt.body, [0, 0, 0], [0, 0, 0], physicsClientId=cid)
    for j, tq, fe in zip(sc._jidx, target, lt.effort, strict=True):
        extra = {} if max_velocity is None else {"maxVelocity": float(max_velocity)}
        pb.setJointMotorControl2(
            sc.hand_id,
            j,
            pb.POSITION_CONTROL,
            targetPosition=float(tq),
            force=float(fe),
            physicsClientId=cid,
            **extra,
        )
    out: dict = {}
    try:
        pb.performCollisionDetection(physicsClientId=cid)
        cps = pb.getContactPoints(sc.hand_id, lt.body, physicsClientId=cid)
        out["contacts_start"] = len(cps)
        out["raw_distance_start_mm"] = round(1e3 * min([c[8] for c in cps], default=np.nan), 2)
        pb.setGravity(0, 0, 0, physicsClientId=cid)
        for _ in range(lt.steps // 2):
            pb.stepSimulation(physicsClientId=cid)
        pos0, orn0 = pb.getBasePositionAndOrientation(lt.body, physicsClientId=cid)
        out["squeeze_drift_mm"] = round(1e3 * float(np.linalg.norm(np.subtract(pos0, lt.com))), 1)
        out["squeeze_turn_deg"] = round(float(np.degrees(Rotation.from_quat(orn0).magnitude())), 1)
        cps = pb.getContactPoints(sc.hand_id, lt.body, physicsClientId=cid)
        out["settled_contacts"] = sorted({sc._link_name.get(c[3], str(c[3])) for c in cps})
        out["settled_normal_force_n"] = round(sum(c[9] for c in cps), 2)
        r0 = Rotation.from_quat(orn0)
        phases = []
        held = True
        for axis in range(6):
            g = np.zeros(3)
            g[axis // 2] = 9.81 * (1 if axis % 2 == 0 else -1)
            pb.setGravity(*g.tolist(), physicsClientId=cid)
            for _ in range(lt.steps):
                pb.stepSimulation(physicsClientId=cid)
            pos, orn = pb.getBasePositionAndOrientation(lt.body, physicsClientId=cid)
            shift = float(np.linalg.norm(np.subtract(pos, pos0)))
            angle = float(np.degrees((Rotation.from_quat(orn) * r0.inv()).magnitude()))
            phases.append([round(1e3 * shift, 1), round(angle, 1)])
            if not (shift < lt.max_shift and angle < lt.max_angle):
                held = False
                break
        out["phases_mm_deg"] = phases
        out["held"] = held
    finally:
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
        lt._park()
        sc.set_joints(q)
    return out


def replay(data: Path, grasps: int, variants: list[dict]) -> list[dict]:
    """One summary per variant (the per-grasp lines are printed as they come)."""
    ds = GraspDataset.load(data)
    spec = ev.ExecutorSpec.from_metadata(ds.metadata, ev.DEFAULT_MAX_PENETRATION)
    ex = ev.Executor(spec)
    idx = np.linspace(0, len(ds) - 1, grasps).astype(int)
    pb = None
    summaries = []
    for var in variants:
        lt = ev.LiftTest(
            ex,
            mass=var.get("mass", ev.DEFAULT_LIFT_MASS),
            squeeze=var.get("squeeze", ev.DEFAULT_LIFT_SQUEEZE),
            max_torque=var.get("max_torque", 1.0),
        )
        pb, cid = lt.pb, lt.cid
        if "mu" in var:
            for li in [-1, *range(pb.getNumJoints(ex.scene.hand_id, physicsClientId=cid))]:
                pb.changeDynamics(
                    ex.scene.hand_id, li, lateralFriction=var["mu"], physicsClientId=cid
                )
            pb.changeDynamics(lt.body, -1, lateralFriction=var["mu"], physicsClientId=cid)
        if "link_mass" in var:  # every hand link (not the fixed base)
            for li in range(pb.getNumJoints(ex.scene.hand_id, physicsClientId=cid)):
                pb.changeDynamics(ex.scene.hand_id, li, mass=var["link_mass"], physicsClientId=cid)
        if "body_margin" in var:
            pb.changeDynamics(lt.body, -1, collisionMargin=var["body_margin"], physicsClientId=cid)
        held = tried = 0
        for i in idx:
            res, q = ex.execute(ds.hand_pose[i], ds.joints[i])
            line = {
                "variant": var,
                "grasp": int(i),
                "clearance_mm": round(1e3 * res["clearance"], 2),
            }
            if res["feasible"] and res["collision_free"] and res["force_closure"]:
                if var.get("open_to_raw"):
                    q = open_to_raw(lt, q, float(var.get("raw_gap", 0.0)))
                line.update(lift_detail(lt, q, var.get("max_velocity")))
                tried += 1
                held += bool(line["held"])
            else:
                line["skipped"] = "fails the three criteria"
            print(json.dumps(line), flush=True)
        summaries.append({"variant": var, "held": held, "lift_tested": tried})
        print(json.dumps(summaries[-1]), flush=True)
        pb.removeBody(lt.body, physicsClientId=cid)
        ex._lift = None
    ex.scene.close()
    return summaries


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("data", type=Path, help="a training set (.npz)")
    p.add_argument("--grasps", type=int, default=8, help="training grasps to replay")
    p.add_argument("--variants", type=json.loads, default=[{}], help="JSON list of settings")
    args = p.parse_args(argv)
    replay(args.data, args.grasps, args.variants)
    return 0


if __name__ == "__main__":
    sys.exit(main())
