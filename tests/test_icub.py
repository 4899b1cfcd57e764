"""The iCub hand: project FK against PyBullet, Jacobians against finite differences."""

import numpy as np
import pybullet as pb
import pytest

from graspgmm.hands.icub import OUTPUT_JOINTS, ICubHand
from graspgmm.hands.kinematics import KinematicTree, UrdfParseError


@pytest.fixture(scope="module")
def hand():
    return ICubHand()


def test_fk_matches_pybullet_link_poses(hand):
    cid = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(hand.pybullet_urdf), useFixedBase=True, physicsClientId=cid)
        n = pb.getNumJoints(body, physicsClientId=cid)
        joint = {pb.getJointInfo(body, i, physicsClientId=cid)[1].decode(): i for i in range(n)}
        link = {pb.getJointInfo(body, i, physicsClientId=cid)[12].decode(): i for i in range(n)}
        rng = np.random.default_rng(0)
        lo, hi = hand.tree.limits()
        for _ in range(5):
            q = rng.uniform(lo, hi)
            for name, v in zip(hand.tree.joint_names, q, strict=True):
                pb.resetJointState(body, joint[name], v, physicsClientId=cid)
            tf = hand.tree.link_transforms(q)
            for name, li in link.items():
                st = pb.getLinkState(body, li, computeForwardKinematics=True, physicsClientId=cid)
                mine = tf[hand.tree.link_index[name]]
                np.testing.assert_allclose(
                    st[4], mine[:3, 3], rtol=0, atol=1e-6
                )  # PyBullet stores float32
                r = np.array(pb.getMatrixFromQuaternion(st[5])).reshape(3, 3)
                np.testing.assert_allclose(r, mine[:3, :3], rtol=0, atol=1e-5)
    finally:
        pb.disconnect(cid)


def test_point_jacobian_matches_finite_differences(hand):
    rng = np.random.default_rng(1)
    lo, hi = hand.tree.limits()
    q = rng.uniform(lo, hi)
    pts = rng.normal(size=(4, 3)) * 0.01
    for link in ("l_hand_thumb_fingertip_link", "l_hand_index_fingertip_link"):
        _, jac = hand.tree.point_jacobians(q[None], link, pts)
        h = 1e-6
        for k in range(len(q)):
            dq = np.zeros_like(q)
            dq[k] = h
            xp, _ = hand.tree.point_jacobians((q + dq)[None], link, pts)
            xm, _ = hand.tree.point_jacobians((q - dq)[None], link, pts)
            np.testing.assert_allclose(jac[0, :, :, k], (xp - xm)[0] / (2 * h), atol=1e-8)


def test_limits_and_couplings(hand):
    assert hand.n_out == 8
    assert hand.output_joints == OUTPUT_JOINTS
    # thumb rotation is the only joint with a negative range in the URDF
    np.testing.assert_allclose(hand.lower[0], -1.2217304763960306)
    np.testing.assert_allclose(hand.upper[1:3], [1.4835298641951802, 0.9599310885968813])
    theta = (hand.lower + hand.upper) / 2
    full = hand.full_joints(theta)
    names = hand.tree.joint_names
    for name, value in hand.hand.pregrasp.items():
        assert full[names.index(name)] == value
    for k, name in enumerate(OUTPUT_JOINTS):
        assert full[names.index(name)] == theta[k]
    # pinky motor at its 200.3 deg limit = proximal + distal upper limits
    pinky = (
        full[names.index("l_hand_pinky_proximal_joint")]
        + full[names.index("l_hand_pinky_distal_joint")]
    )
    np.testing.assert_allclose(np.degrees(pinky), 200.3, atol=1e-6)
    with pytest.raises(ValueError, match="8 joints"):
        hand.full_joints(np.zeros(7))
    # the generic Hand agrees
    assert hand.hand.name == "icub"
    np.testing.assert_allclose(hand.hand.pregrasp_joints(theta), full)


def test_pads_on_fingertip_hulls(hand):
    for pad in hand.pads:
        hull = hand.link_hulls[pad.link]
        # the pad point is on the hull (a support vertex)
        assert np.min(np.linalg.norm(hull.vertices - pad.point, axis=1)) < 1e-12
        assert np.isclose(np.linalg.norm(pad.normal), 1.0)


def test_bad_urdf_is_reported(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text(
        "<robot><link name='a'/><joint name='j' type='revolute'>"
        "<parent link='a'/><child link='b'/></joint></robot>"
    )
    with pytest.raises(UrdfParseError):
        KinematicTree.from_urdf(bad)
