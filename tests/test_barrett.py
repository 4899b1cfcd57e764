"""The Barrett BH8-282 model: URDF, limits, coupling and TorqueSwitch."""

import numpy as np
import pybullet as pb
import pytest
import trimesh

from graspgmm.hands import HandError, barrett_hand, get_hand
from graspgmm.hands.barrett import DISTAL_RATIO
from graspgmm.objects import object_from_mesh
from graspgmm.sim.scene import Scene

DOWN = np.array([1.0, 0, 0, 0])  # quaternion turning palm z to world -z


@pytest.fixture(scope="module")
def hand():
    return barrett_hand()


def test_urdf_loads_with_the_declared_joints_and_limits(hand):
    cid = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(hand.urdf_path), physicsClientId=cid)
        info = {}
        for j in range(pb.getNumJoints(body, physicsClientId=cid)):
            ji = pb.getJointInfo(body, j, physicsClientId=cid)
            info[ji[1].decode()] = (ji[8], ji[9])
    finally:
        pb.disconnect(cid)
    for j in hand.joints:
        assert info[j.name] == pytest.approx((j.lower, j.upper))
    assert hand.upper[hand.joint_index("bh_f1_spread")] == pytest.approx(np.pi)
    assert hand.upper[hand.joint_index("bh_f3_prox")] == pytest.approx(np.radians(140))
    assert hand.upper[hand.joint_index("bh_f3_dist")] == pytest.approx(np.radians(48))
    assert hand.output_joints == ("bh_f1_spread",)
    assert DISTAL_RATIO == pytest.approx(1 / 3)
    assert hand.link_names[0] == "bh_palm" and len(hand.link_names) == 10
    assert set(hand.contact_links) <= set(hand.link_names)


def test_pregrasp_couples_the_spread(hand):
    q = hand.pregrasp_joints([1.2])
    assert q[hand.joint_index("bh_f1_spread")] == q[hand.joint_index("bh_f2_spread")] == 1.2
    assert np.all(q[[hand.joint_index(n) for n in ("bh_f1_prox", "bh_f3_dist")]] == 0)
    with pytest.raises(HandError):
        hand.pregrasp_joints([4.0])
    with pytest.raises(HandError):
        hand.pregrasp_joints([np.nan])
    with pytest.raises(HandError):
        hand.pregrasp_joints([0.1, 0.2])
    with pytest.raises(HandError):
        get_hand("shadow")


def test_free_closing_reaches_the_limits(hand):
    # Nothing to touch: every finger closes fully, then the distal joint runs to its limit.
    far = object_from_mesh(trimesh.creation.box((0.02, 0.02, 0.02)), "far")
    with Scene(hand, far) as scene:
        scene.place(np.r_[0, 0, 1.0, DOWN], hand.pregrasp_joints([0.5]))
        q = scene.close_fingers()
    for f in ("f1", "f2", "f3"):
        assert q[hand.joint_index(f"bh_{f}_prox")] == pytest.approx(np.radians(140))
        assert q[hand.joint_index(f"bh_{f}_dist")] == pytest.approx(np.radians(48))


def test_distal_contact_stops_the_coupled_finger(hand):
    # A sphere between the fingertips: the distal links touch first and the finger keeps the
    # 1/3 coupling.
    ball = object_from_mesh(trimesh.creation.icosphere(3, 0.045), "ball")
    with Scene(hand, ball) as scene:
        scene.place(np.r_[0, 0, 0.085, DOWN], hand.pregrasp_joints([0.0]))
        q = scene.close_fingers()
        c = scene.contacts()
    for f in ("f1", "f2", "f3"):
        prox, dist = q[hand.joint_index(f"bh_{f}_prox")], q[hand.joint_index(f"bh_{f}_dist")]
        assert 0.2 < prox < np.radians(139)
        assert dist == pytest.approx(prox * DISTAL_RATIO, abs=1e-9)
        assert f"bh_{f}_distal" in set(c.links)


def test_torque_switch_distal_keeps_closing(hand):
    # A rod across F3's proximal link, out of reach of its distal link (which sweeps outside
    # the rod): the proximal stops on the rod, the clutch releases and the distal link closes
    # on alone, further than the 1/3 coupling would take it.
    rod = trimesh.creation.cylinder(radius=0.006, height=0.1)
    rod.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    h = 0.2
    rod.apply_translation([0, -0.0747, h - 0.036])  # palm +y (F3) is world -y when facing down
    with Scene(hand, object_from_mesh(rod, "rod")) as scene:
        assert scene.place(np.r_[0, 0, h, DOWN], hand.pregrasp_joints([0.0])) > 0
        q = scene.close_fingers()
        c = scene.contacts()
    prox, dist = q[hand.joint_index("bh_f3_prox")], q[hand.joint_index("bh_f3_dist")]
    assert np.radians(5) < prox < np.radians(70)
    assert dist > prox * DISTAL_RATIO + np.radians(5)
    assert "bh_f3_proximal" in set(c.links)
    assert np.all(c.distances > -1e-4)  # nothing pushed into the rod
    for f in ("f1", "f2"):  # F1 and F2 miss the rod and close fully
        assert q[hand.joint_index(f"bh_{f}_prox")] == pytest.approx(np.radians(140))


def test_urdf_kinematic_chain_matches_pybullet(hand):
    # The URDF is the one source of the kinematic chain for the Rust core: the project's
    # URDF reader and PyBullet must agree on every link frame.
    from graspgmm.hands.kinematics import KinematicTree

    tree = KinematicTree.from_urdf(hand.urdf_path)
    assert tuple(tree.joint_names) == hand.joint_names
    q = np.radians([30, 40, 10, 30, 50, 15, 60, 20])
    frames = tree.link_transforms(q)
    cid = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(hand.urdf_path), useFixedBase=True, physicsClientId=cid)
        for j in range(pb.getNumJoints(body, physicsClientId=cid)):
            info = pb.getJointInfo(body, j, physicsClientId=cid)
            if info[1].decode() in hand.joint_names:
                pb.resetJointState(
                    body, j, q[hand.joint_index(info[1].decode())], physicsClientId=cid
                )
        for j in range(pb.getNumJoints(body, physicsClientId=cid)):
            link = pb.getJointInfo(body, j, physicsClientId=cid)[12].decode()
            st = pb.getLinkState(body, j, computeForwardKinematics=True, physicsClientId=cid)
            np.testing.assert_allclose(frames[tree.link_index[link]][:3, 3], st[4], atol=1e-6)
            rot = np.array(pb.getMatrixFromQuaternion(st[5])).reshape(3, 3)
            np.testing.assert_allclose(frames[tree.link_index[link]][:3, :3], rot, atol=1e-6)
    finally:
        pb.disconnect(cid)
