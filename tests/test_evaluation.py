"""Evaluation harness: query sampler, execution (the generator's judge), baseline, noise,
determinism, worker independence, CLI output and errors."""

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import given
from hypothesis import strategies as st
from scipy import stats
from scipy.spatial.transform import Rotation

import graspgmm
from graspgmm.cli import build_parser, main
from graspgmm.dataset import GraspDataset
from graspgmm.errors import EvaluationError
from graspgmm.evaluation.baseline import NearestGraspBaseline
from graspgmm.evaluation.evaluate import evaluate
from graspgmm.evaluation.queries import (
    SurfaceDistance,
    hand_motion,
    perturb_hand_poses,
    sample_queries,
)
from graspgmm.evaluation.stats import rate_interval
from graspgmm.fitting.export import fit_dataset
from graspgmm.generation import run
from graspgmm.generation.lattice import LatticeTask
from graspgmm.objects import load_object
from graspgmm.outputs import sha256_file
from graspgmm.scenario import ExecutorSpec
from graspgmm.selection import success_scores
from graspgmm.sim.judge import Executor
from graspgmm.sim.lift import DEFAULT_LIFT_CONTACT_DAMPING, DEFAULT_LIFT_CONTACT_STIFFNESS, LiftTest

JSON_FIELDS = (
    "hand object queries components training_size success_rate force_closure_rate "
    "collision_free_rate feasible_rate lift_rate quality_train_mean quality_result_mean "
    "plan_time_us robust_success_rate baseline"
).split()
TIMING = ("mean", "var", "p50", "p99", "max")


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny Barrett/cylinder training set (freshly generated) and a K = 6 model of it."""
    d = tmp_path_factory.mktemp("ev")
    task = LatticeTask("barrett", "cylinder", 1.0, 300)
    ds = run(task, 300, d / "cyl.npz", seed=1, workers=1, progress=False)
    assert len(ds) > 60
    fit = fit_dataset(ds, components=6, seed=0, dataset_sha256=sha256_file(d / "cyl.npz"))
    fit.model.save(d / "cyl.json")
    return d / "cyl.json", d / "cyl.npz", ds, task


@pytest.fixture(scope="module")
def executor(trained):
    _, _, ds, _ = trained
    ex = Executor(ExecutorSpec.from_metadata(ds.metadata, 1e-3))
    yield ex
    ex.scene.close()


def _exact_distance(mesh, points):
    # Brute force over every triangle: the reference for SurfaceDistance.
    tri = np.asarray(mesh.triangles)
    out = []
    for p in points:
        cp = trimesh.triangles.closest_point(tri, np.repeat(p[None], len(tri), axis=0))
        out.append(np.linalg.norm(cp - p, axis=1).min())
    return np.array(out)


def test_query_distances_and_orientations():
    obj = load_object("cylinder")
    poses, target = sample_queries(obj, 2000, seed=3)
    assert poses.shape == (2000, 7)
    # Distances to the surface: uniform in [3, 50] cm, checked against brute force.
    exact = _exact_distance(obj.mesh, poses[:150, :3])
    np.testing.assert_allclose(exact, target[:150], atol=1e-4)
    assert np.all((exact > 0.03 - 1e-4) & (exact < 0.50 + 1e-4))
    assert stats.kstest(target, stats.uniform(0.03, 0.47).cdf).pvalue > 1e-3
    # Points lie outside the object.
    assert not np.any(obj.mesh.contains(poses[:300, :3]))
    # Orientations uniform on SO(3): the mean rotation matrix vanishes (sd of each entry's
    # mean is sqrt(1/3/2000) = 0.013), and the approach axis z covers the sphere evenly.
    mats = Rotation.from_quat(poses[:, 3:]).as_matrix()
    assert np.abs(mats.mean(axis=0)).max() < 0.06
    z = mats[:, :, 2]
    assert stats.kstest(z[:, 2], stats.uniform(-1, 2).cdf).pvalue > 1e-3
    # Reproducible, and query i does not depend on how many are drawn.
    again, _ = sample_queries(obj, 10, seed=3)
    np.testing.assert_allclose(again, poses[:10], atol=1e-12)
    other, _ = sample_queries(obj, 10, seed=4)
    assert not np.allclose(other, poses[:10])


def test_surface_distance_matches_brute_force_on_a_concave_mesh():
    obj = load_object("ashtray")
    rng = np.random.default_rng(0)
    pts = obj.center_of_mass + rng.normal(size=(60, 3)) * 0.1
    np.testing.assert_allclose(
        SurfaceDistance(obj.mesh)(pts), _exact_distance(obj.mesh, pts), atol=1e-9
    )


def test_stored_training_grasps_succeed_with_their_epsilon(trained, executor):
    _, _, ds, _ = trained
    for i in range(0, len(ds), max(1, len(ds) // 8)):
        res, q = executor.execute(ds.hand_pose[i], ds.joints[i])
        assert res["feasible"] and res["collision_free"] and res["force_closure"], (i, res)
        np.testing.assert_allclose(res["epsilon"], ds.epsilon[i], rtol=1e-6)
        np.testing.assert_allclose(q, ds.joint_angles[i], atol=1e-9)


def test_executor_judges_like_the_generator(trained):
    # With the generator's placement tolerance, a candidate is kept by the generator exactly
    # when the evaluator calls it collision-free and force-closure, with the same epsilon.
    _, _, ds, task = trained
    ex = Executor(ExecutorSpec.from_metadata(ds.metadata, task.max_penetration))
    kept = 0
    for i in range(40):
        recs = task.evaluate(i, np.random.default_rng([9, i]))
        pose, spread = task.candidate(i, np.random.default_rng([9, i]))
        res, _ = ex.execute(pose, spread)
        assert bool(recs) == (res["collision_free"] and res["force_closure"]), i
        if recs:
            kept += 1
            np.testing.assert_allclose(res["epsilon"], recs[0].epsilon, rtol=1e-9)
    ex.scene.close()
    assert kept > 3


def test_grasp_inside_the_object_fails_collision(trained, executor):
    _, _, ds, _ = trained
    pose = ds.hand_pose[0].copy()
    pose[:3] = executor.obj.center_of_mass  # palm at the centre of the cylinder
    res, _ = executor.execute(pose, ds.joints[0])
    assert not res["collision_free"] and res["clearance"] < -1e-3
    # Out-of-limit spread: infeasible, yet still executed (clipped) for the other criteria.
    lo, hi = executor.out_lo, executor.out_hi
    res2, _ = executor.execute(ds.hand_pose[0], hi + 0.3)
    assert not res2["feasible"]
    res3, _ = executor.execute(ds.hand_pose[0], lo)
    assert res3["feasible"]


def test_baseline_equals_brute_force(trained):
    model_path, _, ds, _ = trained
    model = graspgmm.GmmModel.load(model_path)
    base = NearestGraspBaseline(model, ds.hand_pose, ds.joints)
    obj = load_object("cylinder")
    q, _ = sample_queries(obj, 200, seed=8)
    got = base.query(q)
    f_train, f_query = base.features(ds.hand_pose), base.features(q)
    brute = np.argmin(((f_query[:, None, :] - f_train[None]) ** 2).sum(-1), axis=1)
    np.testing.assert_array_equal(got, brute)
    # Features: the model's own encoding and normalization.
    qd = model.query_dims
    enc = graspgmm.encode_orientation(ds.hand_pose[:3, 3:], model.orientation_encoding)
    raw = np.hstack([ds.hand_pose[:3, :3], enc])
    np.testing.assert_allclose(f_train[:3] * model.scale[qd] + model.mean[qd], raw, atol=1e-12)
    pose, joints = base.lookup(q[5])
    np.testing.assert_array_equal(pose, ds.hand_pose[got[5]])
    np.testing.assert_array_equal(joints, ds.joints[got[5]])
    assert base.nbytes > ds.hand_pose.nbytes


def test_object_noise_moves_the_hand_by_the_inverse_transform():
    rng = np.random.default_rng(1)
    poses = np.c_[rng.normal(size=(20, 3)), Rotation.random(20, random_state=rng).as_quat()]
    c = np.array([0.01, -0.02, 0.03])
    same = perturb_hand_poses(poses, np.zeros((20, 6)), c)
    dp, da = hand_motion(poses, same)
    assert dp.max() < 1e-12 and da.max() < 1e-5
    noise = np.c_[rng.normal(size=(20, 3)) * 0.01, rng.normal(size=(20, 3)) * 0.05]
    moved = perturb_hand_poses(poses, noise, c)
    # Putting the object at T and the hand at T * moved gives back the world pose.
    rot = Rotation.from_rotvec(noise[:, 3:])
    back = rot.apply(moved[:, :3] - c) + c + noise[:, :3]
    np.testing.assert_allclose(back, poses[:, :3], atol=1e-12)
    q = (rot * Rotation.from_quat(moved[:, 3:])).as_quat()
    _, ang = hand_motion(poses, np.c_[back, q])
    assert ang.max() < 1e-5


def _strip(summary):
    s = json.loads(json.dumps(summary))
    for part in (s, s["baseline"]):
        part.pop("plan_time_us")
    s.pop("plan_time_core_us")
    s["baseline"].pop("plan_time_core_us")
    s.pop("seconds")
    return s


@pytest.mark.slow
def test_deterministic_and_independent_of_workers(trained):
    model_path, data_path, _, _ = trained
    kw = dict(queries=12, seed=5, progress=False)
    a = evaluate(model_path, workers=1, **kw)
    b = evaluate(model_path, workers=1, **kw)
    c = evaluate(model_path, workers=2, dataset=data_path, **kw)
    assert _strip(a["summary"]) == _strip(b["summary"]) == _strip(c["summary"])
    for key in ("plan", "plan_robust", "baseline", "baseline_robust", "query_pose"):
        np.testing.assert_array_equal(a["per_query"][key], c["per_query"][key])
    d = evaluate(model_path, workers=1, queries=12, seed=6, progress=False)
    assert not np.array_equal(d["per_query"]["query_pose"], a["per_query"]["query_pose"])


@given(st.integers(1, 5000).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_rate_interval_is_the_wilson_score_interval(kn):
    # Wilson (1927): (p + z²/2n ± z sqrt(p(1-p)/n + z²/4n²)) / (1 + z²/n), z = Φ⁻¹(0.975).
    k, n = kn
    p, z = k / n, stats.norm.ppf(0.975)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    centre = p + z * z / (2 * n)
    lo, hi = rate_interval(k, n)
    wilson = np.array([centre - half, centre + half]) / (1 + z * z / n)
    np.testing.assert_allclose([lo, hi], wilson, rtol=1e-9, atol=1e-12)
    assert 0.0 <= lo <= p <= hi <= 1.0


def test_rate_interval_rejects_impossible_counts():
    assert rate_interval(0, 0) is None
    for k, n, conf in ((-1, 10, 0.95), (11, 10, 0.95), (5, 10, 1.0), (5, 10, 0.0)):
        with pytest.raises(EvaluationError):
            rate_interval(k, n, conf)


def test_the_summary_carries_the_intervals_of_its_rates(trained):
    model_path, *_ = trained
    s = evaluate(model_path, queries=4, lift_queries=2, workers=1, progress=False)["summary"]
    assert s["success_rate_ci95"] == rate_interval(round(4 * s["success_rate"]), 4)
    for part in (s, s["baseline"]):
        assert part["lift_rate_ci95"] == rate_interval(round(2 * part["lift_rate"]), 2)
    plain = evaluate(model_path, queries=2, workers=1, progress=False)["summary"]
    assert plain["lift_rate_ci95"] is None and plain["baseline"]["lift_rate_ci95"] is None


def test_cli_json_has_every_field_and_report(trained, capfd, tmp_path):
    model_path, _, ds, _ = trained
    argv = ["evaluate", str(model_path), "--queries", "6", "--workers", "1", "--json"]
    code = main([*argv, "--no-progress", "--out", str(tmp_path / "rep"), "--renders", "1"])
    out, _ = capfd.readouterr()
    assert code == 0
    assert len(out.strip().splitlines()) == 1  # exactly one JSON object, nothing else
    s = json.loads(out)
    for f in JSON_FIELDS:
        assert f in s, f
    assert s["hand"] == "barrett" and s["object"] == "cylinder" and s["queries"] == 6
    assert s["components"] == 6 and s["training_size"] == len(ds)
    assert s["lift_rate"] is None
    for part in (s["plan_time_us"], s["baseline"]["plan_time_us"]):
        assert set(TIMING) <= set(part) and all(part[k] > 0 for k in TIMING)
    for k in ("success_rate", "robust_success_rate"):
        assert 0 <= s[k] <= 1 and 0 <= s["baseline"][k] <= 1
    assert s["success_rate"] <= min(
        s["force_closure_rate"], s["collision_free_rate"], s["feasible_rate"]
    )
    assert s["quality_train_mean"] == pytest.approx(float(np.mean(ds.epsilon)))
    # The baseline replays training grasps: in a deterministic scene they all succeed.
    assert s["baseline"]["success_rate"] == 1.0
    # Closeness: motion in the normalized space, neighbour pairs, distinct grasps.
    for part in (s, s["baseline"]):
        assert part["hand_motion"]["normalized_median"] > 0
        c = part["continuity"]
        assert c["pairs"] == 6 and 0 <= c["switch_rate"] <= 1
        assert 0 <= c["position_median_m"] <= c["position_p95_m"]
        assert 1 <= part["variety"]["distinct_grasps"] <= 6
    assert s["continuity_step"] == {"position_m": 0.01, "angle_deg": 5.0}
    assert s["baseline"]["variety"]["distinct_grasps"] <= s["baseline"]["distinct_grasps"]
    rep = tmp_path / "rep"
    assert json.loads((rep / "results.json").read_text())["queries"] == 6
    assert len((rep / "results.csv").read_text().strip().splitlines()) == 7
    report = (rep / "report.md").read_text()
    assert "Table I" in report and "| distinct grasps (5 mm, 5°) |" in report
    assert (rep / "renders.png").stat().st_size > 1000


def test_bad_input_exits_2(trained, tmp_path, capfd):
    model_path, data_path, _, _ = trained
    assert main(["evaluate", str(tmp_path / "missing.json"), "--no-progress"]) == 2
    assert "does not exist" in capfd.readouterr().err
    # A model whose hand is unknown.
    model = graspgmm.GmmModel.load(model_path)
    md = dict(model.metadata, hand="robotiq-9000")
    bad = graspgmm.GmmModel(
        model.priors,
        model.means,
        model.covariances,
        model.query_dims,
        model.output_dims,
        model.mean,
        model.scale,
        model.orientation_encoding,
        md,
    )
    bad.save(tmp_path / "bad.json")
    code = main(["evaluate", str(tmp_path / "bad.json"), "--dataset", str(data_path)])
    assert code == 2 and "unknown hand" in capfd.readouterr().err
    # NaN noise: argparse rejects it with status 2; the API raises.
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", str(model_path), "--object-noise-pos", "nan"])
    assert exc.value.code == 2
    assert "finite" in capfd.readouterr().err
    with pytest.raises(EvaluationError, match="finite"):
        evaluate(model_path, queries=2, noise_rot_deg=float("nan"), progress=False)
    # A dataset that is not the model's training set.
    other = GraspDataset.load(data_path)
    other.epsilon = other.epsilon * 2
    other.save(tmp_path / "other.npz")
    code = main(["evaluate", str(model_path), "--dataset", str(tmp_path / "other.npz")])
    assert code == 2 and "not the training set" in capfd.readouterr().err
    # No dataset next to the model and none given.
    lone = tmp_path / "lone"
    lone.mkdir()
    (lone / "m.json").write_text(Path(model_path).read_text())
    assert main(["evaluate", str(lone / "m.json")]) == 2
    assert "--dataset" in capfd.readouterr().err


@pytest.mark.slow
def test_lift_holds_training_grasps_and_leaves_the_scene_intact(trained, executor):
    _, _, ds, _ = trained
    held = []
    for i in range(4):
        res, q = executor.execute(ds.hand_pose[i], ds.joints[i], lift=True)
        held.append(res["lift"])
        # The lift steps the dynamics; the kinematic judge afterwards must be unchanged.
        again, q2 = executor.execute(ds.hand_pose[i], ds.joints[i])
        np.testing.assert_allclose(again["epsilon"], ds.epsilon[i], rtol=1e-6)
        np.testing.assert_allclose(q2, q, atol=1e-9)
    assert max(held) == 1.0
    # The contacts are compliant (fingertip pads): on the free object and every hand link.
    pb, lt = executor.lift.pb, executor.lift
    for body, link in [(lt.body, -1), (lt.hand_id, -1), (lt.hand_id, 0)]:
        info = pb.getDynamicsInfo(body, link, physicsClientId=lt.cid)
        assert info[8:10] == pytest.approx(
            (DEFAULT_LIFT_CONTACT_DAMPING, DEFAULT_LIFT_CONTACT_STIFFNESS)
        )
    # Negative control: the same held grasp with an object of 10 kg (98 N, beyond what
    # fingers bounded at 1 N m can grip with mu = 1) falls out.
    i = held.index(1.0)
    heavy = LiftTest(executor.scene, executor.spec, mass=10.0)
    _, q = executor.execute(ds.hand_pose[i], ds.joints[i])
    assert not heavy.run(q)
    assert executor.lift.run(q)  # and the 0.3 kg object in the same scene is still held
    # No grasp at all (open hand 30 cm away): the object falls out.
    far = ds.hand_pose[0].copy()
    far[:3] += 0.3
    executor.scene.place(far, executor.hand.pregrasp_joints(ds.joints[0]))
    assert not executor.lift.run(executor.hand.pregrasp_joints(ds.joints[0]))
    # A failing grasp is not lifted: lift = 0.
    inside = ds.hand_pose[0].copy()
    inside[:3] = executor.obj.center_of_mass
    res, _ = executor.execute(inside, ds.joints[0], lift=True)
    assert res["lift"] == 0.0


def test_a_lift_verdict_does_not_depend_on_the_tests_before(trained, executor):
    # Each test builds its own world: the same grasp, before and after other lift tests and
    # in another executor, settles and moves the same, phase by phase.
    _, _, ds, _ = trained

    def phases(ex, i):
        _, q = ex.execute(ds.hand_pose[i], ds.joints[i])
        record: list = []
        ex.lift.run(q, record)
        return record

    first = phases(executor, 0)
    phases(executor, 1), phases(executor, 2)
    assert phases(executor, 0) == first and len(first) > 0
    other = Executor(executor.spec)
    assert phases(other, 0) == first
    other.lift.close()
    other.scene.close()


def test_success_scores_feed_choose_k(trained):
    from graspgmm.fitting.em import choose_k

    _, data_path, ds, _ = trained
    fit = fit_dataset(ds, components="cv", k_range=(2, 4), k_step=2, seed=0)
    scores = success_scores(fit, data_path, queries=4, seed=11, workers=1)
    assert set(scores) == {2, 4} and all(0 <= v <= 1 for v in scores.values())
    assert choose_k(fit.sweep, "scores", scores=scores) in (2, 4)


def test_icub_superquadric_object_is_rebuilt_from_the_metadata():
    from graspgmm.superquadric import cylinder

    sq = cylinder()
    meta = {"hand": "icub", "object": sq.name, "object_source": "superquadric"}
    meta.update(superquadric=sq.to_dict(), contact_model="hard", mu=1.0)
    ex = Executor(ExecutorSpec.from_metadata(meta, 1e-3))
    np.testing.assert_allclose(ex.obj.mesh.vertices, sq.mesh.vertices)
    assert ex.spec.contact_model == "hard" and ex.spec.merge_radius == 0.005
    # The generator verified its grasps against the convex shape: so does the evaluator.
    assert ex.scene.object_collision == "convex" and ex.scene.hull_slack > 0
    # The lift test's free body: the coarse hull, eroded, coarsened again (moving the planes in
    # splits vertices: 3,170 of them before), about 650 of the hull's 8,066 vertices.
    lt = ex.lift
    n_body = lt.pb.getMeshData(lt.body, -1, physicsClientId=lt.cid)[0]
    assert n_body < len(sq.mesh.convex_hull.vertices) / 8
    ex.scene.close()


def test_lift_body_hull_keeps_every_vertex_within_its_tolerance():
    from graspgmm.sim.lift import LIFT_HULL_TOLERANCE
    from graspgmm.sim.scene import coarse_hull
    from graspgmm.superquadric import cuboid

    hull = cuboid().mesh.convex_hull
    coarse = coarse_hull(hull, LIFT_HULL_TOLERANCE)
    # A subset of the vertices, far fewer, and no vertex farther outside any of its facet
    # planes than the tolerance (qhull's W option; the facets are checked by numpy here).
    assert len(coarse.vertices) < len(hull.vertices) / 5
    rows = {tuple(v) for v in np.asarray(hull.vertices)}
    assert all(tuple(v) in rows for v in np.asarray(coarse.vertices))
    n = coarse.face_normals
    b = np.einsum("ij,ij->i", n, coarse.triangles[:, 0])
    outside = (np.asarray(hull.vertices) @ n.T - b).max(axis=1)
    assert outside.max() <= LIFT_HULL_TOLERANCE * (1 + 1e-6)
    assert outside.max() > 0.2 * LIFT_HULL_TOLERANCE  # it did drop vertices near the surface
    flat = trimesh.Trimesh(np.eye(3), np.zeros((0, 3), dtype=int))
    assert coarse_hull(flat, 1e-4) is flat  # degenerate: qhull fails, the hull is kept


@pytest.mark.slow
def test_verified_icub_grasps_succeed_when_executed():
    # An IPOPT grasp that passed the generator's check (convex superquadric, one closest point
    # per fingertip, the superquadric's own normals) is executed from its own joints: the
    # fingers clutch to contact and the judge must find it force-closure and collision-free.
    # Start 23 puts its fingertips on the cuboid's rounded edges and a corner, where Bullet's
    # normals on the tessellated hull are 4-6 degrees off the surface's: judged with them, that
    # grasp was not force-closure (epsilon 0 against 0.013), so the judge uses the surface's.
    # How many of the 30 starts pass follows IPOPT's floating-point path, which numpy's SIMD
    # kernels move between releases and CPUs (22 on requirements/lock.txt, 21 with numpy 1.26).
    from graspgmm.generation.optimization import ICubOptimizationTask

    task = ICubOptimizationTask("cuboid")
    recs = [r for i in range(30) for r in task.evaluate(i, np.random.default_rng([0, i]))]
    assert 18 <= len(recs) <= 26
    ex = Executor(ExecutorSpec.from_metadata(task.metadata(), 1e-3))
    for r in recs:
        res, _ = ex.execute(r.hand_pose, r.joints)
        assert res["feasible"] and res["collision_free"] and res["force_closure"], res
    ex.scene.close()


def test_validation_keeps_the_grasps_that_pass_and_the_lookup_uses_only_them(trained, tmp_path):
    from graspgmm.evaluation.report import write_report
    from graspgmm.evaluation.validation import validate_grasps

    model_path, _, ds, _ = trained
    # The model of the whole set, judged against 15 of its grasps: 15 lift tests, not 100.
    sub = GraspDataset.from_records(
        ds.records()[:15], ds.metadata, ds.joints.shape[1], ds.joint_angles.shape[1]
    )
    sub.save(tmp_path / "sub.npz")
    spec = ExecutorSpec.from_metadata(ds.metadata, 1e-3)
    with pytest.raises(EvaluationError, match="draws"):
        validate_grasps(spec, ds.hand_pose, ds.joints, noise_pos=0, noise_rot_deg=0, draws=0)

    res = evaluate(
        None, model=graspgmm.GmmModel.load(model_path), dataset=tmp_path / "sub.npz",
        queries=6, lift_queries=2, workers=1, progress=False, validated_baseline=True,
    )  # fmt: skip
    v = res["summary"]["validated_baseline"]
    assert v["of"] == 15 and 0 < v["validated"] <= 15 and v["validation_executions"] == 60
    assert v["validated"] == round(15 * v["validated_rate"])
    assert v["validated_rate"] <= min(v["validation_lift_rate"], v["validation_robust_rate"])
    assert v["success_rate"] == 1.0 and v["lift_rate"] == 1.0  # only grasps that held
    assert v["continuity"]["pairs"] == 6 and v["plan_time_core_us"]["p50"] > 0
    assert 0 <= v["robust_success_rate"] <= 1 and v["variety"]["distinct_grasps"] >= 1
    write_report(res, tmp_path / "rep", renders=0)
    assert "| nearest validated grasp | |" in (tmp_path / "rep" / "report.md").read_text()
    args = build_parser().parse_args(["evaluate", "m.json", "--validated-baseline"])
    assert args.validated_baseline is True
