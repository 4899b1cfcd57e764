"""The PyBullet scene: placement, penetration, closing, contacts, resets."""

import numpy as np
import pytest
import trimesh

from graspgmm import quality
from graspgmm.hands import barrett_hand
from graspgmm.objects import load_object, object_from_mesh
from graspgmm.quality import ferrari_canny_l1
from graspgmm.sim.judge import Criteria, close_and_judge
from graspgmm.sim.scene import Scene, SimulationError

DOWN = np.array([1.0, 0, 0, 0])


@pytest.fixture(scope="module")
def hand():
    return barrett_hand()


@pytest.fixture(scope="module")
def sphere_scene(hand):
    with Scene(hand, load_object("sphere")) as scene:
        yield scene


def test_palm_pose_round_trip(sphere_scene):
    pose = np.r_[0.01, -0.02, 0.3, 0.2, 0.3, -0.1, 0.927]
    pose[3:] /= np.linalg.norm(pose[3:])
    sphere_scene.set_palm_pose(pose)
    got = sphere_scene.palm_pose()
    np.testing.assert_allclose(got[:3], pose[:3], atol=1e-6)
    assert abs(np.dot(got[3:], pose[3:])) == pytest.approx(1.0, abs=1e-6)


def test_clearance_and_penetration(hand, sphere_scene):
    q0 = hand.pregrasp_joints([0.0])
    # Palm face 5 cm above the top of a 5 cm sphere (knuckles stick out 2.4 cm).
    assert sphere_scene.place(np.r_[0, 0, 0.10, DOWN], q0) >= sphere_scene.query_margin
    assert sphere_scene.place(np.r_[0, 0, 0.04, DOWN], q0) < -0.005
    # The whole palm inside a big box: no surface nearby, still detected as penetrating.
    with Scene(hand, object_from_mesh(trimesh.creation.box((0.8, 0.8, 0.8)), "big")) as s:
        assert s.place(np.r_[0, 0, 0, DOWN], q0) == -np.inf
        assert s.place(np.r_[0, 0, 1.0, DOWN], q0) > 0


def test_close_on_sphere_is_a_force_closure_grasp(hand, sphere_scene):
    obj = sphere_scene.obj
    sphere_scene.place(np.r_[0, 0, 0.085, DOWN], hand.pregrasp_joints([0.0]))
    q = sphere_scene.close_fingers()
    c = sphere_scene.contacts()
    assert {"bh_f1_distal", "bh_f2_distal", "bh_f3_distal"} <= set(c.links)
    # Contacts lie on the sphere, normals point to its centre, nothing penetrates.
    np.testing.assert_allclose(np.linalg.norm(c.points, axis=1), 0.05, atol=1.5e-3)
    assert np.all(np.einsum("ij,ij->i", c.normals, -c.points / 0.05) > 0.9)
    assert np.all(c.distances > -1e-4)
    assert ferrari_canny_l1(c.points, c.normals, obj.center_of_mass, obj.characteristic_radius) > 0
    # Reset between candidates without reloading: the same placement gives the same result.
    sphere_scene.place(np.r_[0, 0, 0.3, DOWN], hand.pregrasp_joints([1.0]))
    sphere_scene.close_fingers()
    sphere_scene.place(np.r_[0, 0, 0.085, DOWN], hand.pregrasp_joints([0.0]))
    np.testing.assert_array_equal(sphere_scene.close_fingers(), q)


def test_the_judge_closes_scores_and_rejects_as_asked(hand, sphere_scene):
    obj = sphere_scene.obj
    crit = Criteria(
        mu=quality.DEFAULT_MU,
        contact_model=quality.DEFAULT_CONTACT_MODEL,
        patch_radius=quality.DEFAULT_PATCH_RADIUS,
        merge_radius=0.005,
        max_penetration=1e-4,
    )
    q0 = hand.pregrasp_joints([0.0])
    pose = np.r_[0, 0, 0.085, DOWN]
    j = close_and_judge(sphere_scene, pose, q0, crit)
    c = sphere_scene.contacts(merge_radius=crit.merge_radius)
    np.testing.assert_array_equal(j.pose, pose)
    np.testing.assert_array_equal(j.points, c.points)
    np.testing.assert_array_equal(j.joint_angles, sphere_scene.joint_angles())
    assert j.clearance > 0
    assert j.epsilon == ferrari_canny_l1(
        c.points,
        c.normals,
        obj.center_of_mass,
        obj.characteristic_radius,
        mu=crit.mu,
        contact_model=crit.contact_model,
        patch_radius=crit.patch_radius,
    )
    assert j.epsilon > 0
    # A penetrating placement: judged (negative clearance) unless asked to reject it.
    deep = np.r_[0, 0, 0.04, DOWN]
    assert close_and_judge(sphere_scene, deep, q0, crit, reject_penetrating=True) is None
    assert close_and_judge(sphere_scene, deep, q0, crit).clearance < -0.005
    # The approach backs off to contact; the pose it closed at is reported.
    j = close_and_judge(sphere_scene, deep, q0, crit, approach=True)
    assert j.pose[2] > 0.05 and j.pose[6] >= 0 and j.clearance < -0.005


def test_closing_does_not_jump_through_thin_parts(hand):
    # A 4 mm plate under F3's fingertip: the finger must stop on it, not pass it.
    plate = trimesh.creation.box((0.1, 0.1, 0.004))
    plate.apply_translation([0, -0.12, -0.03])
    with Scene(hand, object_from_mesh(plate, "plate")) as scene:
        # F3 (palm +y) points to world -y with the palm facing down; its open fingertip
        # hangs about 3 cm below the palm, 16 cm out.
        pose = np.r_[0, 0.0, 0.03, DOWN]
        assert scene.place(pose, hand.pregrasp_joints([0.0])) > 0
        q = scene.close_fingers()
        assert q[hand.joint_index("bh_f3_prox")] < np.radians(139)
        c = scene.contacts()
        assert np.any(np.char.startswith(c.links, "bh_f3"))
        assert scene.clearance() > -1e-4


def test_approach_moves_to_contact_and_backs_off_from_penetration(hand, sphere_scene):
    q0 = hand.pregrasp_joints([0.0])
    # Palm 15 cm above the sphere top, facing it: the approach stops at first contact.
    sphere_scene.place(np.r_[0, 0, 0.20, DOWN], q0)
    t = sphere_scene.approach(max_travel=0.2)
    assert 0.05 < t < 0.2
    assert 0 <= sphere_scene.clearance() <= 2 * sphere_scene.contact_tolerance
    np.testing.assert_allclose(sphere_scene.palm_pose()[:3], [0, 0, 0.20 - t], atol=1e-9)
    # Starting 1 cm deep, it backs off to the nearest free pose.
    sphere_scene.place(np.r_[0, 0, 0.04, DOWN], q0)
    back = sphere_scene.approach()
    assert back is not None and -0.03 < back < 0
    assert 0 <= sphere_scene.clearance() <= 2 * sphere_scene.contact_tolerance
    # Too deep to back out within max_retreat: None.
    sphere_scene.place(np.r_[0, 0, 0.0, DOWN], q0)
    assert sphere_scene.approach(max_retreat=0.01) is None


@pytest.mark.parametrize(
    "pose, joints, match",
    [
        (np.r_[0, 0, 0.1, 0, 0, 0, 2.0], None, "unit norm"),
        (np.r_[0, 0, np.nan, DOWN], None, "finite"),
        (np.zeros(6), None, "7-vector"),
        (np.r_[0, 0, 0.1, DOWN], np.zeros(3), "expects 8 joints"),
        (np.r_[0, 0, 0.1, DOWN], np.full(8, 9.0), "outside the limits"),
    ],
)
def test_bad_placement_input(hand, sphere_scene, pose, joints, match):
    q = hand.pregrasp_joints([0.0]) if joints is None else joints
    with pytest.raises((SimulationError, ValueError), match=match):
        sphere_scene.place(pose, q)


@pytest.mark.slow
def test_convex_decomposition_scene_closes_like_the_mesh(hand, tmp_path):
    obj = load_object("cuboid")
    pose = np.r_[0, 0, 0.16, DOWN]
    out = {}
    for mode in ("mesh", "decomposition"):
        with Scene(hand, obj, object_collision=mode, decomposition_cache=str(tmp_path)) as s:
            assert s.place(pose, hand.pregrasp_joints([0.0])) > 0
            out[mode] = s.close_fingers()
    # A box decomposes into (nearly) itself: the fingers stop at nearly the same angles.
    np.testing.assert_allclose(out["mesh"], out["decomposition"], atol=np.radians(3))
    assert list(tmp_path.glob("*.npz"))


def test_convex_scene_measures_a_convex_object_like_its_mesh(hand):
    from graspgmm.superquadric import cuboid

    obj = object_from_mesh(cuboid().mesh, "cuboid", source="superquadric")
    rng = np.random.default_rng(4)
    with Scene(hand, obj) as mesh, Scene(hand, obj, object_collision="convex") as convex:
        assert convex.object_collision == "convex"
        seen_contact = 0
        for _ in range(12):
            # Palm above the object, pointing at it, a few millimetres to a few centimetres
            # away; fingers half closed.
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            pose = np.r_[axis * rng.uniform(0.06, 0.1), _look_at(-axis)]
            q = hand.pregrasp_joints([rng.uniform(0, np.pi)])
            a, b = mesh.place(pose, q), convex.place(pose, q)
            # The same surface: the same distances, to PyBullet's GJK precision.
            assert abs(a - b) < 2e-4, (a, b)
            mesh.close_fingers()
            convex.close_fingers()
            c = convex.contacts()
            # One closest point per link against a convex shape.
            assert len(set(c.links)) == len(c.links)
            seen_contact += len(c) > 0
        assert seen_contact > 0
    torus = object_from_mesh(trimesh.creation.torus(0.05, 0.015), "torus")
    with pytest.raises(SimulationError, match="not convex"):
        Scene(hand, torus, object_collision="convex")
    with pytest.raises(SimulationError, match="'mesh', 'convex' or 'decomposition'"):
        Scene(hand, torus, object_collision="hull")


def test_convex_scene_bounds_its_distances_by_a_coarser_hull(hand):
    # The convex scene's hull body has a fraction of the object's vertices (Bullet's support
    # mapping visits them all); its distances, lowered by the slack, stay lower bounds within
    # the slack of the exact ones.
    import pybullet as pb

    from graspgmm.sim.scene import CONVEX_BOUND_TOLERANCE
    from graspgmm.superquadric import cylinder

    obj = object_from_mesh(cylinder().mesh, "cylinder", source="superquadric")
    rng = np.random.default_rng(11)
    with Scene(hand, obj) as mesh, Scene(hand, obj, object_collision="convex") as sc:
        assert mesh.hull_slack == 0.0
        assert 0.5 * CONVEX_BOUND_TOLERANCE < sc.hull_slack <= CONVEX_BOUND_TOLERANCE * 1.001
        n_hull = pb.getMeshData(sc.hull_id, -1, physicsClientId=sc._cid)[0]
        n_obj = pb.getMeshData(sc.object_id, -1, physicsClientId=sc._cid)[0]
        assert n_hull < n_obj / 5
        compared = 0
        for _ in range(10):
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            pose = np.r_[axis * rng.uniform(0.04, 0.08), _look_at(-axis)]
            sc.place(pose, hand.pregrasp_joints([rng.uniform(0, np.pi)]))
            bound = sc.link_distances(0.02, hull=True)
            for li, b in bound.items():
                exact = min(d for *_, d in sc.closest_points(0.03, link=li))
                # Bullet's GJK stops at a relative precision: up to about 1% of the distance
                # here (tens of micrometres at 2-4 mm), a few micrometres at contact.
                tol = 2e-6 + 0.02 * abs(exact)
                assert b - tol <= exact <= b + sc.hull_slack + tol, (li, b, exact)
                compared += 1
        assert compared > 10


def _look_at(z_dir: np.ndarray) -> np.ndarray:
    """A unit quaternion (x, y, z, w) whose frame's z axis is ``z_dir``."""
    from scipy.spatial.transform import Rotation

    x = np.cross(z_dir, [0.0, 0.0, 1.0] if abs(z_dir[2]) < 0.9 else [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    return Rotation.from_matrix(np.c_[x, np.cross(z_dir, x), z_dir]).as_quat()


# ------------------------------------------------------------ collision margins

_BOX_HAND_URDF = """<robot name="probe">
<link name="base"><inertial><mass value="0.1"/>
<inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
<collision><origin xyz="0 0 0.01"/><geometry><box size="0.02 0.02 0.02"/></geometry></collision>
</link>
<link name="tip"><inertial><mass value="0.1"/>
<inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
<collision><origin xyz="0 0 0.01"/><geometry><mesh filename="cube.obj"/></geometry></collision>
</link>
<joint name="j" type="revolute"><parent link="base"/><child link="tip"/>
<origin xyz="0.5 0 0"/><axis xyz="0 1 0"/>
<limit lower="0" upper="1" effort="1" velocity="1"/></joint>
</robot>"""


@pytest.fixture(scope="module")
def probe_hand(tmp_path_factory):
    """A two-link 'hand': a 2 cm box primitive (base) and a 2 cm convex-mesh cube (tip)."""
    from graspgmm.hands.base import ClosingStage, Finger, Hand, Joint

    d = tmp_path_factory.mktemp("probe")
    trimesh.creation.box((0.02, 0.02, 0.02)).export(d / "cube.obj")
    (d / "probe.urdf").write_text(_BOX_HAND_URDF)
    stage = ClosingStage(rates={"j": 1.0}, halt_links=("tip",))
    return Hand(
        name="probe",
        urdf_path=d / "probe.urdf",
        palm_link="base",
        palm_offset=np.array([0.0, 0, 0, 0, 0, 0, 1]),
        joints=(Joint("j", 0.0, 1.0),),
        output_joints=("j",),
        pregrasp={"j": 0.0},
        fingers=(Finger("f", ("tip",), (stage,)),),
        contact_links=("base", "tip"),
    )


_MARGIN_OBJECTS = {
    # flat-topped or with a vertex on the z axis, so the true gap below is exact
    "sphere": lambda: trimesh.creation.icosphere(3, 0.05),
    "cylinder": lambda: trimesh.creation.cylinder(0.03, 0.1, sections=64),
    "box": lambda: trimesh.creation.box((0.1, 0.08, 0.06)),
}


@pytest.mark.parametrize("name", sorted(_MARGIN_OBJECTS))
def test_distances_are_geometric_despite_collision_margins(probe_hand, name):
    """A box primitive and a convex-mesh link at known gaps: every distance is the true one.

    Without the correction PyBullet reads 1 mm short for the box (the triangle mesh's
    margin) and 2 mm short for the convex mesh (both margins).
    """
    mesh = _MARGIN_OBJECTS[name]()
    top = mesh.bounds[1][2]
    with Scene(probe_hand, object_from_mesh(mesh, name)) as scene:
        assert scene.margins()["tip"] == pytest.approx(0.001)
        assert scene.margins()["base"] == 0.0
        base, tip = scene._link_index["base"], scene._link_index["tip"]
        # (not exactly 0: coplanar faces in exact contact are degenerate for the points)
        for gap in (0.005, 5e-4, 1e-4, -5e-4, -0.002):
            # the box link above the top (the tip link 0.5 m away), then the other way round
            for x, link in ((0.0, base), (-0.5, tip)):
                scene.place(np.r_[x, 0, top + gap, 0, 0, 0, 1], np.zeros(1))
                for hull in (False, True):
                    d = scene.link_distances(hull=hull)[link]
                    assert d == pytest.approx(gap, abs=1e-5), (link, hull, gap)
                assert scene.clearance() == pytest.approx(gap, abs=1e-5)
                if 0 <= gap <= 2 * scene.contact_tolerance:
                    c = scene.contacts()
                    assert len(c) >= 1
                    assert c.distances.min() == pytest.approx(gap, abs=1e-5)
                    if name != "sphere":  # flat top: every contact point on it
                        np.testing.assert_allclose(c.distances, gap, atol=1e-5)
                        np.testing.assert_allclose(c.points[:, 2], top, atol=1e-5)


def test_approach_stops_at_a_true_contact(probe_hand):
    """The approach's stop test uses geometric distances: it halts within the tolerance."""
    mesh = trimesh.creation.box((0.1, 0.1, 0.1))
    with Scene(probe_hand, object_from_mesh(mesh, "box")) as scene:
        # palm z (the approach direction) points up; the box link starts 2 cm below the object
        scene.place(np.r_[0, 0, -0.05 - 0.02 - 0.02, 0, 0, 0, 1], np.zeros(1))
        travel = scene.approach()
        assert travel is not None
        gap = -0.05 - (scene.palm_pose()[2] + 0.02)
        assert 0.0 <= gap <= scene.contact_tolerance + 1e-6
        assert scene.clearance() == pytest.approx(gap, abs=1e-5)
