"""The core's plan-time geometry check (issue 7) against references it does not share code with:
PyBullet's own link frames for the forward kinematics, and PyBullet's closest-point distances
(the evaluator's ``Scene``) for the clearance."""

from __future__ import annotations

import copy

import numpy as np
import pybullet as pb
import pytest

import graspgmm
from graspgmm import geometry
from graspgmm.hands import get_hand
from graspgmm.objects import load_object
from graspgmm.sim.scene import Scene

IDENTITY = np.array([0.0, 0, 0, 0, 0, 0, 1])


def _random_model(hand_name: str, n_out: int, k: int = 6, seed: int = 0) -> graspgmm.GmmModel:
    """A small pose model (Euler angles) whose means lie 5-15 cm from the object origin."""
    rng = np.random.default_rng(seed)
    d = 6 + n_out
    means = rng.normal(size=(k, d))
    a = rng.normal(size=(k, d, d)) * 0.3
    covs = a @ a.transpose(0, 2, 1) + 0.2 * np.eye(d)
    mean = np.r_[np.zeros(3), np.zeros(3), np.full(n_out, 0.8)]
    scale = np.r_[np.full(3, 0.08), np.full(3, 1.0), np.full(n_out, 0.3)]
    return graspgmm.GmmModel(
        np.full(k, 1.0 / k),
        means,
        covs,
        list(range(6)),
        list(range(6, d)),
        mean,
        scale,
        "euler",
        {"hand": hand_name, "object": "cylinder", "training_size": 100},
    )


@pytest.fixture(scope="module")
def barrett_cylinder():
    hand, obj = get_hand("barrett"), load_object("cylinder")
    model = _random_model("barrett", hand.n_out).with_geometry(geometry.export_geometry(hand, obj))
    return hand, obj, model


def _pybullet_link_frames(scene: Scene, names: list[str]) -> np.ndarray:
    cid, hid = scene._cid, scene.hand_id
    index = {names[0]: -1}
    for k in range(pb.getNumJoints(hid, physicsClientId=cid)):
        index[pb.getJointInfo(hid, k, physicsClientId=cid)[12].decode()] = k
    inertial = pb.getDynamicsInfo(hid, -1, physicsClientId=cid)[3:5]
    out = []
    for n in names:
        if index[n] == -1:
            # PyBullet places a base by its inertial frame; back out the link frame.
            pos, orn = pb.getBasePositionAndOrientation(hid, physicsClientId=cid)
            pos, orn = pb.multiplyTransforms(pos, orn, *pb.invertTransform(*inertial))
        else:
            st = pb.getLinkState(hid, index[n], computeForwardKinematics=True, physicsClientId=cid)
            pos, orn = st[4], st[5]
        out.append(np.r_[pos, orn])
    return np.array(out)


def _same_pose(a: np.ndarray, b: np.ndarray, atol: float) -> bool:
    # q and -q are one rotation.
    return np.allclose(a[:3], b[:3], atol=atol) and (
        np.allclose(a[3:], b[3:], atol=atol) or np.allclose(a[3:], -b[3:], atol=atol)
    )


def test_core_forward_kinematics_matches_pybullet(barrett_cylinder):
    hand, obj, model = barrett_cylinder
    planner = graspgmm.Planner(model)
    names = planner.link_names
    lo, hi = hand.output_limits()
    rng = np.random.default_rng(1)
    with Scene(hand, obj) as scene:
        for _ in range(25):
            palm = np.r_[rng.uniform(-0.3, 0.3, 3), rng.normal(size=4)]
            palm[3:] /= np.linalg.norm(palm[3:])
            out = rng.uniform(lo, hi)
            scene.set_joints(hand.pregrasp_joints(out))
            scene.set_palm_pose(palm)
            ref = _pybullet_link_frames(scene, names)
            ours = planner.link_poses(palm, out)
            for n, a, b in zip(names, ours, ref, strict=True):
                # PyBullet computes link states in single precision.
                assert _same_pose(a, b, 1e-6), n


def test_core_clearance_matches_pybullet_distances(barrett_cylinder):
    hand, obj, model = barrett_cylinder
    planner = graspgmm.Planner(model, clearance_horizon=0.02)
    lo, hi = hand.output_limits()
    rng = np.random.default_rng(2)
    diffs, agree, n = [], 0, 0
    with Scene(hand, obj, query_margin=0.03) as scene:
        # Palms 0-12 cm from the cylinder's axis, approach towards it, random roll.
        while n < 150:
            u = rng.normal(size=3)
            u /= np.linalg.norm(u)
            pos = obj.center_of_mass + u * rng.uniform(0.0, 0.12)
            z = -u
            x = np.cross(z, rng.normal(size=3))
            x /= np.linalg.norm(x)
            rot = np.c_[x, np.cross(z, x), z]
            from scipy.spatial.transform import Rotation

            palm = np.r_[pos, Rotation.from_matrix(rot).as_quat()]
            out = rng.uniform(lo, hi)
            ours, tips = planner.check_placement(palm, out)
            ref = scene.place(palm, hand.pregrasp_joints(out), margin=0.03)
            n += 1
            agree += (ours >= -1e-3) == (ref >= -1e-3)
            if 0.0 <= ref < 0.02 and 0.0 <= ours < 0.02:
                diffs.append(ours - ref)
            assert tips.shape == (3,)
    diffs = np.asarray(diffs)
    assert len(diffs) > 20
    # The link hulls circumscribe the primitives (the palm cylinder as a 32-gon), so the core's
    # clearance errs low: measured 0-0.7 mm below PyBullet's, median 0.3 mm.
    assert diffs.max() < 1e-4 and diffs.min() > -1e-3, (diffs.min(), diffs.max())
    assert np.median(-diffs) < 5e-4
    assert agree / n > 0.97


def test_batch_returns_the_check_fields_of_single_plans(barrett_cylinder):
    _, _, model = barrett_cylinder
    planner = graspgmm.Planner(model, max_attempts=3, backoff_steps=1)
    rng = np.random.default_rng(3)
    poses = np.c_[rng.normal(scale=0.1, size=(300, 3)), rng.normal(size=(300, 4))]
    poses[:, 3:] /= np.linalg.norm(poses[:, 3:], axis=1, keepdims=True)
    batch = planner.plan_batch(poses, IDENTITY)
    assert batch.checked and batch.fingertip_distances.shape == (300, 3)
    for i in range(0, 300, 7):
        g = planner.plan(poses[i], IDENTITY)
        assert g.checked
        assert g.collision_free == bool(batch.collision_free[i])
        assert g.attempts == batch.attempts[i] and g.checks == batch.checks[i]
        assert g.narrow_phase == batch.narrow_phase[i] > 0
        assert g.budget_exhausted == bool(batch.budget_exhausted[i])
        np.testing.assert_allclose(g.clearance, batch.clearance[i], atol=1e-12)
        np.testing.assert_allclose(g.hand_pose, batch.hand_pose[i], atol=1e-12)
        np.testing.assert_allclose(g.fingertip_distances, batch.fingertip_distances[i], atol=1e-12)
        assert 1 <= g.attempts <= 3 and g.checks <= 6
    assert 0 < batch.collision_free.mean() < 1  # both outcomes exercised


def test_unchecked_planner_and_model_without_geometry():
    model = _random_model("barrett", 1)
    planner = graspgmm.Planner(model)
    assert not planner.checks_geometry and planner.link_names == []
    g = planner.plan(np.r_[0.1, 0, 0, 0, 0, 0, 1], IDENTITY)
    assert not g.checked and g.collision_free is None and np.isnan(g.clearance)
    assert g.attempts == 1 and g.fingertip_distances.shape == (0,)
    with pytest.raises(graspgmm.QueryError, match="no geometry"):
        planner.check_placement(IDENTITY, [0.5])
    b = planner.plan_batch(np.tile(np.r_[0.1, 0, 0, 0, 0, 0, 1], (4, 1)), IDENTITY)
    assert not b.checked and np.isnan(b.clearance).all() and b.fingertip_distances.shape == (4, 0)


def test_geometry_round_trips_and_bad_geometry_names_the_field(barrett_cylinder, tmp_path):
    _, _, model = barrett_cylinder
    model.save(tmp_path / "m.json")
    back = graspgmm.GmmModel.load(tmp_path / "m.json")
    assert back == model and back.geometry is not None
    g = model.geometry
    g["hand"]["joints"][0]["value"] = {"output": 3}
    with pytest.raises(graspgmm.ModelError, match=r"geometry\.hand\.joints\[0\]\.value"):
        model.with_geometry(g)
    g = model.geometry
    g["object"]["hulls"][0] = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]
    with pytest.raises(graspgmm.ModelError, match="no volume"):
        model.with_geometry(g)
    g = model.geometry
    g["hand"]["name"] = "icub"
    with pytest.raises(graspgmm.ModelError, match="barrett"):
        model.with_geometry(g)
    g = model.geometry
    g["hand"]["root_in_palm"] = [0, 0, 0, 0, 0, 0, 2.0]
    with pytest.raises(graspgmm.ModelError, match="quaternion"):
        model.with_geometry(g)
    with pytest.raises(graspgmm.ModelError, match="geometry"):
        model.with_geometry({"hand": {}, "object": {}})
    with pytest.raises(graspgmm.GraspGmmError):
        graspgmm.Planner(model, max_attempts=0)
    with pytest.raises(graspgmm.GraspGmmError):
        graspgmm.Planner(model, backoff_steps=9)


def test_hulls_from_the_files_triangles_check_as_the_cores_own_hulls(barrett_cylinder):
    # The exporter's triangles (qhull's, through trimesh) skip the core's hull search on load;
    # the placements' clearances equal those of hulls the core builds from the same points.
    hand, obj, model = barrett_cylinder
    g = model.geometry
    assert all(g["object"]["triangles"]) and any(
        link.get("triangles") for link in g["hand"]["links"]
    )
    bare = copy.deepcopy(g)
    for entry in [bare["object"], *bare["hand"]["links"]]:
        entry.pop("triangles", None)
    given, built = graspgmm.Planner(model), graspgmm.Planner(model.with_geometry(bare))
    lo, hi = hand.output_limits()
    rng = np.random.default_rng(4)
    for _ in range(200):
        palm = np.r_[obj.center_of_mass + rng.uniform(-0.12, 0.12, 3), rng.normal(size=4)]
        palm[3:] /= np.linalg.norm(palm[3:])
        out = rng.uniform(lo, hi)
        (a, tips_a), (b, tips_b) = (
            given.check_placement(palm, out),
            built.check_placement(palm, out),
        )
        assert a == pytest.approx(b, abs=1e-12) and np.allclose(tips_a, tips_b, atol=1e-12)
    # A triangle turned over is refused, naming it.
    g = model.geometry
    t = g["object"]["triangles"][0]
    t[0] = [t[0][0], t[0][2], t[0][1]]
    with pytest.raises(graspgmm.ModelError, match=r"geometry\.object\.triangles\[0\]"):
        model.with_geometry(g)


def test_narrow_phase_budget_bounds_the_check_and_never_claims_free(barrett_cylinder):
    _, _, model = barrett_cylinder
    rng = np.random.default_rng(5)
    poses = np.c_[rng.normal(scale=0.1, size=(200, 3)), rng.normal(size=(200, 4))]
    poses[:, 3:] /= np.linalg.norm(poses[:, 3:], axis=1, keepdims=True)
    full = graspgmm.Planner(model, max_attempts=4, max_narrow_phase=2**20)
    tight = graspgmm.Planner(model, max_attempts=4, max_narrow_phase=3)
    assert tight.max_narrow_phase == 3
    spent = 0
    for pose in poses:
        g_full, g = full.plan(pose, IDENTITY), tight.plan(pose, IDENTITY)
        assert not g_full.budget_exhausted and g_full.narrow_phase > 0
        if g.budget_exhausted:
            spent += 1
            assert g.collision_free is False
        else:
            np.testing.assert_array_equal(g.hand_pose, g_full.hand_pose)
            assert g.collision_free == g_full.collision_free
            assert g.narrow_phase == g_full.narrow_phase
    assert 0 < spent < len(poses)
    with pytest.raises(graspgmm.ConfigError, match="max_narrow_phase"):
        graspgmm.Planner(model, max_narrow_phase=0)
