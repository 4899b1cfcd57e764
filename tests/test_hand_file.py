"""Hand files: the built-in hands as files, the checks on load, a parallel-jaw gripper closing,
and a hand the package does not ship, from its file to a checked plan."""

from __future__ import annotations

import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pybullet")

from graspgmm.hands import (
    BUILTIN_HANDS,
    HandError,
    HandFileError,
    get_hand,
    is_hand_file,
)
from graspgmm.hands.barrett import DISTAL_RATIO
from graspgmm.hands.file import builtin_hand_file, read_hand_file


def _pr2_fields() -> dict:
    """The built-in PR2 hand file's fields, with its URDF as an absolute path."""
    d = read_hand_file(builtin_hand_file("pr2"))
    import pybullet_data

    d["urdf"] = str(Path(pybullet_data.getDataPath()) / "pr2_gripper.urdf")
    return d


def _write(tmp_path: Path, fields: dict, name: str = "hand.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(fields))
    return path


# ---------------------------------------------------------------- the built-in hands


@pytest.mark.parametrize("name", BUILTIN_HANDS)
def test_builtin_hands_are_files_named_by_their_name(name):
    hand = get_hand(name)
    assert hand.ref == name and hand.name == name
    assert not is_hand_file(name) and builtin_hand_file(name).is_file()
    # The URDF the package reads is the rewritten copy, with every collision mesh present.
    for mesh in ET.parse(hand.urdf_path).getroot().iter("mesh"):
        if mesh.get("filename", "").endswith((".stl", ".obj", ".STL", ".dae")):
            assert Path(mesh.get("filename")).is_absolute()


def test_barrett_file_keeps_the_torque_switch_and_the_manual_limits():
    hand = get_hand("barrett")
    first = hand.fingers[0].stages[0]
    assert first.rates["bh_f1_dist"] == DISTAL_RATIO
    assert hand.upper[hand.joint_index("bh_f1_prox")] == np.radians(140.0)
    assert hand.upper[hand.joint_index("bh_f1_dist")] == np.radians(48.0)
    assert hand.couplings == {"bh_f2_spread": ("bh_f1_spread", 1.0)}
    assert hand.defaults.lift_prune_queries == 600 and hand.defaults.sampler == "lattice"


def test_icub_file_tip_points_are_the_pads_of_the_hulls():
    pytest.importorskip("icub_models")
    from graspgmm.hands.icub import FINGERTIP_LINKS, OUTPUT_JOINTS, shared_icub

    icub = shared_icub()
    hand = get_hand("icub")
    assert hand.output_joints == OUTPUT_JOINTS and hand.defaults.sampler == "optimization"
    tips = {f.tip_link: f.tip_point for f in hand.fingers}
    for link in FINGERTIP_LINKS:
        # Written in the file from the hull's support vertex; equal to the last bit.
        assert tuple(icub.support_pad(link).point.tolist()) == tips[link]


def test_panda_is_cut_from_the_arm_and_its_second_finger_mimics_the_first():
    hand = get_hand("panda")
    links = [e.get("name") for e in ET.parse(hand.urdf_path).getroot().findall("link")]
    assert links[0] == "panda_hand" and not any(n.startswith("panda_link") for n in links)
    assert hand.joint_names == ("panda_finger_joint1", "panda_finger_joint2")
    assert hand.couplings == {"panda_finger_joint2": ("panda_finger_joint1", 1.0)}
    np.testing.assert_array_equal(hand.pregrasp_joints([0.03]), [0.03, 0.03])


def test_json_and_toml_give_the_same_hand(tmp_path):
    path = _write(tmp_path, _pr2_fields())
    a, b = get_hand(path), get_hand("pr2")
    assert a.ref == str(path.resolve()) and b.ref == "pr2"
    assert a.joints == b.joints and a.fingers == b.fingers and a.couplings == b.couplings
    np.testing.assert_array_equal(a.palm_offset, b.palm_offset)


# ---------------------------------------------------------------- the checks on load


def _broken(fields: dict, edit) -> dict:
    fields = json.loads(json.dumps(fields))
    edit(fields)
    return fields


BROKEN = {
    "unknown key": (lambda d: d.update(palm_frame=[0, 0, 0]), "unknown keys ['palm_frame']"),
    "format": (lambda d: d.update(format=2), "format: must be 1"),
    "urdf missing": (lambda d: d.update(urdf="no/such.urdf"), "urdf: no file at"),
    "output joint": (
        lambda d: d.update(output_joints=["left_finger_joint"]),
        "output_joints[0]: the URDF has no movable joint 'left_finger_joint'",
    ),
    "finger link": (
        lambda d: d["fingers"][1].update(links=["right_gripper", "right_pad"]),
        "fingers[1].links[1]: the URDF has no link 'right_pad'",
    ),
    "root link": (lambda d: d.update(root_link="wrist"), "root_link: the URDF has no link"),
    "quaternion": (
        lambda d: d.update(palm_rotation=[0.0, 0.0, 0.0, 2.0]),
        "palm_rotation: the quaternion (x, y, z, w) has norm 2, not 1: it is not a rotation",
    ),
    "reflection": (
        lambda d: d.update(palm_rotation=[[0, 0, 1], [1, 0, 0], [0, -1, 0]]),
        "palm_rotation: the matrix is not a rotation",
    ),
    "rate sign": (
        lambda d: d["fingers"][0]["stages"][0]["rates"].update(left_gripper_joint=1.0),
        "finger 'left': its first closing stage moves the finger away from the approach axis",
    ),
    "zero rate": (
        lambda d: d["fingers"][0]["stages"][0]["rates"].update(left_gripper_joint=0.0),
        "nonzero finite rates",
    ),
    "pregrasp": (
        lambda d: d.update(pregrasp={"right_gripper_joint": 1.0}),
        "pregrasp.right_gripper_joint: 1.0 is outside the joint's limits",
    ),
    "coupling leader": (
        lambda d: d["couplings"].update(right_gripper_joint={"leader": "thumb"}),
        "couplings.right_gripper_joint.leader: the URDF has no movable joint 'thumb'",
    ),
    "contact model": (lambda d: d.update(contact={"model": "sticky"}), "contact model must be"),
    "lift force": (lambda d: d.update(lift={"force": -5.0}), "lift.force: must be positive"),
    "lift torque": (lambda d: d.update(lift={"torque": "strong"}), "lift.torque: must be a finite"),
}


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_a_broken_hand_file_names_its_field(tmp_path, case):
    edit, message = BROKEN[case]
    path = _write(tmp_path, _broken(_pr2_fields(), edit))
    with pytest.raises(HandFileError) as err:
        get_hand(path)
    assert message in str(err.value) and str(path.resolve()) in str(err.value)
    assert isinstance(err.value, ValueError)


def test_a_prismatic_rate_of_the_wrong_sign_is_refused(tmp_path):
    d = read_hand_file(builtin_hand_file("panda"))
    import pybullet_data

    d["urdf"] = str(Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf")
    d["fingers"][1]["stages"][0]["rates"]["panda_finger_joint2"] = 1.0
    with pytest.raises(HandFileError, match=r"finger 'right'.*wrong sign"):
        get_hand(_write(tmp_path, d))


def test_missing_meshes_and_bad_syntax_are_refused(tmp_path):
    import pybullet_data

    # The URDF alone, without the finger meshes it names beside it.
    urdf = tmp_path / "pr2_gripper.urdf"
    urdf.write_text((Path(pybullet_data.getDataPath()) / "pr2_gripper.urdf").read_text())
    d = _pr2_fields()
    d["urdf"] = "pr2_gripper.urdf"  # relative: from the hand file's folder
    with pytest.raises(HandFileError, match=r"urdf: collision meshes not found: \[.*l_finger"):
        get_hand(_write(tmp_path, d))
    bad = tmp_path / "bad.toml"
    bad.write_text('format = 1\nname = "x\n')
    with pytest.raises(HandFileError, match="not valid toml"):
        get_hand(bad)
    with pytest.raises(HandFileError, match="not found"):
        get_hand(tmp_path / "absent.toml")
    with pytest.raises(HandError, match="unknown hand 'shadow'"):
        get_hand("shadow")


def test_cli_refuses_a_bad_hand_file_in_one_line(tmp_path):
    path = _write(tmp_path, _broken(_pr2_fields(), BROKEN["rate sign"][0]))
    out = tmp_path / "d.npz"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "graspgmm",
            "generate",
            "--hand",
            str(path),
            "--object",
            "ashtray",
            "--candidates",
            "10",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and not out.exists()
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and "pybullet build" not in ln]
    assert "wrong sign" in lines[-1] and "Traceback" not in r.stderr


# ---------------------------------------------------------------- closing a parallel-jaw gripper


def test_panda_fingers_slide_shut_onto_the_cuboid_and_lift_it():
    from scipy.spatial.transform import Rotation

    from graspgmm.objects import load_object
    from graspgmm.scenario import ExecutorSpec
    from graspgmm.sim.lift import LiftTest
    from graspgmm.sim.scene import Scene

    hand = get_hand("panda")
    obj = load_object("cuboid", 1.0)
    lo, hi = obj.mesh.bounds
    scene = Scene(hand, obj)
    try:
        # Palm above the top face, pointing down; the fingers open along x, across the 6 cm
        # side: each must slide inwards from 4 cm until it touches that side.
        rot = np.c_[[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]
        centre = 0.5 * (lo + hi)
        pose = np.r_[centre[0], centre[1], hi[2] + 0.03, Rotation.from_matrix(rot).as_quat()]
        clearance = scene.place(pose, hand.pregrasp_joints([0.04]))
        assert clearance > 0
        q = scene.close_fingers()
        c = scene.contacts(merge_radius=0.005)
        # The lift test squeezes the prismatic fingers inwards (their closing direction) with
        # the hand file's 70 N, not the URDF's 20 N: the 0.3 kg cuboid is held; 20 kg (196 N
        # against two 70 N fingers with mu = 1) falls out.
        spec = ExecutorSpec("panda", "cuboid", 1.0, 1.0, "soft", 0.005, 0.005, 1e-3)
        lift = LiftTest(scene, spec)
        assert np.array_equal(lift.direction, [-1.0, -1.0])
        assert np.array_equal(lift.effort, [70.0, 70.0])
        held = lift.run(q)
        lift.close()
        heavy = LiftTest(scene, spec, mass=20.0)
        dropped = not heavy.run(q)
        heavy.close()
    finally:
        scene.close()
    assert held and dropped
    half_width = 0.5 * (hi[0] - lo[0])
    assert np.all(q > 0.0) and np.all(q < 0.04)
    # The pads meet the faces at x = +-half_width: two contacts, opposite normals.
    assert len(c) >= 2
    np.testing.assert_allclose(np.sort(np.abs(c.points[:, 0] - centre[0])), half_width, atol=2e-3)
    assert np.min(c.normals @ c.normals.T) < -0.99


def test_lift_squeeze_comes_from_the_hand_file_else_the_capped_urdf_effort():
    from graspgmm.objects import load_object
    from graspgmm.pipeline import hand_lift_inputs
    from graspgmm.scenario import ExecutorSpec
    from graspgmm.sim.lift import LiftTest
    from graspgmm.sim.scene import Scene

    # The PR2's revolute jaws: its URDF says 1000, the test's 1 N m cap applies. The squeeze
    # enters the fit's and
    # the evaluations' manifests only for a hand that sets one.
    scene = Scene(get_hand("pr2"), load_object("cuboid", 1.0))
    try:
        lift = LiftTest(scene, ExecutorSpec("pr2", "cuboid", 1.0, 1.0, "soft", 0.005, 0.005, 1e-3))
        assert np.array_equal(lift.effort, [1.0, 1.0])
        lift.close()
    finally:
        scene.close()
    assert hand_lift_inputs("pr2") == {} and hand_lift_inputs("barrett") == {}
    assert hand_lift_inputs("panda") == {"lift": {"force": 70.0}}


# ---------------------------------------------------------------- a hand the package does not ship


def _two_finger_barrett(tmp_path: Path) -> Path:
    """The Barrett URDF without finger 3, and a JSON hand file for it (spread and two fingers)."""
    from importlib import resources

    src = Path(str(resources.files("graspgmm.hands") / "data" / "barrett_bh8_282.urdf"))
    robot = ET.parse(src).getroot()
    for e in list(robot):
        name = e.get("name", "")
        if e.tag in ("link", "joint") and "_f3_" in name:
            robot.remove(e)
    (tmp_path / "urdf").mkdir()
    (tmp_path / "urdf" / "two_finger.urdf").write_text(ET.tostring(robot, encoding="unicode"))
    fingers = []
    for f in ("f1", "f2"):
        fingers.append(
            {
                "name": f,
                "links": [f"bh_{f}_proximal", f"bh_{f}_distal"],
                "stages": [
                    {
                        "rates": {f"bh_{f}_prox": 1.0, f"bh_{f}_dist": 1.0 / 3.0},
                        "halt_links": [f"bh_{f}_distal"],
                    }
                ],
            }
        )
    fields = {
        "format": 1,
        "name": "two_finger",
        "urdf": "urdf/two_finger.urdf",
        "palm_link": "bh_palm",
        "output_joints": ["bh_f1_spread"],
        # Spread 90 deg: the fingers face each other. The output varies around it.
        "limits": {"bh_f1_spread": [1.2, 1.9], "bh_f2_spread": [1.2, 1.9]},
        "couplings": {"bh_f2_spread": {"leader": "bh_f1_spread", "ratio": 1.0}},
        "fingers": fingers,
        "contact": {"model": "soft", "friction": 1.0},
    }
    return _write(tmp_path, fields, "two_finger.json")


def test_a_new_hand_from_its_file_generates_fits_and_plans(tmp_path):
    """No Python code for the hand: its file goes to generate, fit and the checked planner."""
    import graspgmm
    from graspgmm.dataset import GraspDataset

    hand_file = _two_finger_barrett(tmp_path)
    data, model = tmp_path / "d.npz", tmp_path / "m.json"
    cli = [sys.executable, "-m", "graspgmm"]
    r = subprocess.run(
        [
            *cli,
            "generate",
            "--hand",
            str(hand_file),
            "--object",
            "cylinder",
            "--candidates",
            "400",
            "--out",
            str(data),
            "--no-progress",
            "--workers",
            "1",
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    ds = GraspDataset.load(data)
    assert ds.metadata["hand"] == str(hand_file.resolve())
    assert ds.metadata["hand_name"] == "two_finger" and ds.joint_angles.shape[1] == 6
    assert len(ds) >= 10
    r = subprocess.run(
        [
            *cli,
            "fit",
            str(data),
            "--out",
            str(model),
            "--components",
            "3",
            "--no-progress",
            "--hand",
            str(hand_file),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    planner = graspgmm.Planner.load(str(model))
    doc = json.loads(model.read_text())
    assert [f["name"] for f in doc["geometry"]["hand"]["fingertips"]] == ["f1", "f2"]
    assert len(doc["geometry"]["hand"]["links"]) == 7  # the palm, each finger knuckle + 2 links
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(20):
        d = rng.normal(size=3)
        pos = 0.12 * d / np.linalg.norm(d)
        q = rng.normal(size=4)
        g = planner.plan(np.r_[pos, q / np.linalg.norm(q)], np.r_[0.0, 0, 0, 0, 0, 0, 1])
        assert np.all(np.isfinite(g.hand_pose)) and np.all(np.isfinite(g.joints))
        lo, hi = 1.2, 1.9
        assert lo - 1e-9 <= g.joints[0] <= hi + 1e-9
        checked += bool(g.checked)
    assert checked == 20


def test_the_grippers_approach_by_default_and_the_flag_overrides_the_file():
    from graspgmm.generation.tasks import GenerationSpec, build_task

    assert build_task(GenerationSpec("panda", "ashtray"), 10).approach is True
    assert build_task(GenerationSpec("pr2", "ashtray", approach=False), 10).approach is False
    assert build_task(GenerationSpec("barrett", "ashtray"), 10).approach is False
    meta = build_task(GenerationSpec("pr2", "shoe"), 10).metadata()
    assert meta["hand"] == "pr2" and meta["approach"] is True and "hand_name" not in meta


def test_table_rows_of_the_grippers():
    from graspgmm.table.rows import GROUPS, ROWS, resolve_rows

    assert GROUPS["table"] == [n for n in ROWS if n.startswith(("icub_", "barrett_"))]
    assert len(GROUPS["panda"]) == len(GROUPS["pr2"]) == 7
    assert all(ROWS[n].hand in ("panda", "pr2") for n in GROUPS["grippers"])
    (row,) = resolve_rows("pr2_cylinder")
    assert row.hand == "pr2" and row.object == "cylinder" and row.paper is None


def test_table_rows_of_a_hand_file(tmp_path):
    from graspgmm.table.rows import TableError, resolve_rows

    path = str(_two_finger_barrett(tmp_path).resolve())
    (row,) = resolve_rows("two_finger_sphere", {"two_finger": path})
    assert row.hand == path and row.object == "sphere" and row.label == "two_finger/sphere"
    with pytest.raises(TableError, match="unknown row"):
        resolve_rows("two_finger_sphere")
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "graspgmm",
            "table",
            "--hand",
            str(tmp_path / "absent.json"),
            "--out",
            str(tmp_path / "t"),
            "--rows",
            "two_finger_sphere",
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "absent.json: not found" in r.stderr.splitlines()[-1]
