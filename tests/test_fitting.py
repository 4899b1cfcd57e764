"""Model learning: features and continuity, normalization, EM export, K rules, bad input, CLI."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import multivariate_normal

import graspgmm
from graspgmm.cli import main
from graspgmm.dataset import FORMAT_VERSION, GraspDataset, GraspRecord
from graspgmm.errors import FittingError
from graspgmm.fitting.em import SweepResult, choose_k, max_components, sweep
from graspgmm.fitting.export import FitResult, fit_dataset
from graspgmm.fitting.features import Normalization, feature_matrix, near_cut_fraction

IDENTITY = np.array([0.0, 0, 0, 0, 0, 0, 1])


def synthetic_grasps(n: int, seed: int = 0, hand: str = "barrett") -> GraspDataset:
    """Barrett-like grasps whose spread is a function of the pose.

    Palms on a 8-10 cm shell around the object, approach axis (palm z) towards the centre, a
    random roll about it, and the spread ``1.5 + 0.8 cos(roll)`` (+ 0.03 rad noise): a model
    that learned the joint distribution predicts the spread from the pose.
    """
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    pos = d * rng.uniform(0.08, 0.10, (n, 1))
    z = -d
    a = np.where(np.abs(z[:, [0]]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    a = a - np.sum(a * z, axis=1, keepdims=True) * z
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = np.cross(z, a)
    roll = rng.uniform(-np.pi, np.pi, n)
    x = a * np.cos(roll)[:, None] + b * np.sin(roll)[:, None]
    y = np.cross(z, x)
    quat = Rotation.from_matrix(np.stack([x, y, z], axis=2)).as_quat()  # x, y, z, w
    spread = 1.5 + 0.8 * np.cos(roll) + rng.normal(0, 0.03, n)
    recs = [
        GraspRecord(
            hand_pose=np.r_[pos[i], quat[i]],
            joints=spread[i : i + 1],
            joint_angles=np.r_[spread[i], np.zeros(7)],
            contact_points=np.zeros((3, 3)),
            contact_normals=np.tile([0.0, 0, 1], (3, 1)),
            epsilon=0.1,
            quality_q=0.01,
        )
        for i in range(n)
    ]
    meta = {
        "format_version": FORMAT_VERSION,
        "hand": hand,
        "object": "sphere",
        "scale": 1.0,
        "seed": seed,
        "output_joints": ["bh_f1_spread"],
    }
    return GraspDataset.from_records(recs, meta, 1, 8)


@pytest.fixture(scope="module")
def grasps() -> GraspDataset:
    return synthetic_grasps(600)


@pytest.fixture(scope="module")
def fitted(grasps) -> FitResult:
    return fit_dataset(grasps, components="auto", k_range=(4, 24), k_step=10, seed=1)


# ---------------------------------------------------------------- features and continuity


@pytest.mark.parametrize("encoding", graspgmm.ENCODINGS)
def test_quaternion_sign_never_reaches_the_features(encoding):
    rng = np.random.default_rng(0)
    q = rng.normal(size=(500, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    pose = np.hstack([rng.normal(size=(500, 3)), q])
    flipped = pose.copy()
    flipped[:, 3:] *= -1
    j = rng.normal(size=(500, 1))
    a = feature_matrix(pose, j, encoding)
    assert np.array_equal(a, feature_matrix(flipped, j, encoding))
    assert a.shape == (500, 3 + graspgmm.encoding_dim(encoding) + 1)


def test_rot6_is_continuous_where_the_paper_encodings_jump():
    # A full turn about z, through the euler yaw wrap and the axis-angle flip at pi.
    ang = np.linspace(0.0, 2 * np.pi, 721)
    quat = Rotation.from_euler("z", ang[:, None]).as_quat()
    pose = np.hstack([np.zeros((len(ang), 3)), quat])
    steps = {}
    for enc in graspgmm.ENCODINGS:
        f = feature_matrix(pose, np.zeros((len(ang), 1)), enc)
        steps[enc] = np.abs(np.diff(f, axis=0)).max()
    assert steps["rot6"] < 0.01  # 0.5 degree steps move the columns by < 0.01
    assert steps["euler"] > 6.0  # yaw wraps by 2 pi
    assert steps["axis_angle"] > 1.5  # the axis flips sign at pi
    assert near_cut_fraction(quat, "rot6") == 0.0
    assert near_cut_fraction(quat, "euler") > 0.05


def test_normalization_is_zero_mean_unit_variance_and_guards_constant_dims():
    rng = np.random.default_rng(3)
    x = rng.normal([1.0, -2.0, 5.0], [0.01, 3.0, 1.0], size=(200, 3))
    x[:, 2] = 5.0  # a joint that never moves
    norm = Normalization.fit(x)
    z = norm.apply(x)
    np.testing.assert_allclose(z.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(z[:, :2].std(axis=0), 1.0, rtol=1e-12)
    assert norm.scale[2] == 1.0 and np.all(z[:, 2] == 0.0)
    np.testing.assert_allclose(norm.invert(z), x, rtol=1e-12, atol=1e-12)


# ---------------------------------------------------------------- export


def test_exported_model_is_sklearns_mixture_in_physical_units(fitted):
    model, gmm, norm = fitted.model, fitted.gmm, fitted.normalization
    x = fitted.features
    # The model's physical parameters are sklearn's normalized ones mapped back ...
    phys_means = model.means * model.scale + model.mean
    np.testing.assert_allclose(phys_means, norm.invert(gmm.means_), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(model.priors, gmm.weights_, rtol=1e-12)
    # ... and the density they define in physical units is sklearn's, up to the Jacobian.
    phys_covs = model.covariances * np.outer(model.scale, model.scale)
    dens = sum(
        p * multivariate_normal(m, c).pdf(x[:50])
        for p, m, c in zip(model.priors, phys_means, phys_covs, strict=True)
    )
    expect = gmm.score_samples(norm.apply(x[:50])) - np.log(model.scale).sum()
    np.testing.assert_allclose(np.log(dens), expect, rtol=1e-9)
    md = model.metadata
    assert md["training_size"] == 600 and md["n_components"] == fitted.k
    assert md["hand"] == "barrett" and md["object"] == "sphere" and md["encoding"] == "rot6"
    assert md["bic"] == pytest.approx(gmm.bic(norm.apply(x)))
    assert md["cv_log_likelihood"] == pytest.approx(fitted.cv_ll.mean())
    assert model.orientation_encoding == "rot6"
    assert model.query_dims == list(range(9)) and model.output_dims == [9]


def test_planner_keeps_a_training_grasp_and_its_joints(fitted, grasps):
    # Training grasps as queries: GMR at the grasp's own pose (no projection) predicts its
    # spread far better than the mean does, and the planned pose is the query itself.
    hp, spread = grasps.hand_pose[:200], grasps.joints[:200, 0]
    free = graspgmm.Planner(fitted.model, sigma=1e9).plan_batch(hp, IDENTITY)
    assert not free.projected.any()
    np.testing.assert_allclose(free.hand_pose[:, :3], hp[:, :3], atol=1e-9)
    err = np.abs(free.joints[:, 0] - spread)
    base = np.abs(spread.mean() - spread)
    assert np.median(err) < 0.25 * np.median(base)
    assert np.median(err) < 0.15  # rad, against a 0.8 rad amplitude
    # With the paper's sigma = 1 most are projected, and the spread still beats the mean.
    paper = graspgmm.Planner(fitted.model, sigma=1.0).plan_batch(hp, IDENTITY)
    assert np.median(np.abs(paper.joints[:, 0] - spread)) < 0.5 * np.median(base)


def test_same_seed_same_model_file_other_seed_other_model(grasps):
    kw = dict(components=6, seed=4)
    a = fit_dataset(grasps, **kw).model.to_json()
    b = fit_dataset(grasps, **kw).model.to_json()
    assert a == b
    c = fit_dataset(grasps, components=6, seed=5).model.to_json()
    assert json.loads(c)["means"] != json.loads(a)["means"]


@pytest.mark.slow
def test_sweep_does_not_depend_on_workers(grasps):
    kw = dict(components="auto", k_range=(3, 9), k_step=3, seed=2)
    one = fit_dataset(grasps, workers=1, **kw)
    two = fit_dataset(grasps, workers=2, **kw)
    assert one.model.to_json() == two.model.to_json()
    assert np.array_equal(one.sweep.cv_ll, two.sweep.cv_ll)


# ---------------------------------------------------------------- choosing K


def known_mixture(n: int, seed: int) -> np.ndarray:
    """N points from 4 well-separated, anisotropic Gaussians in 4-D."""
    rng = np.random.default_rng(seed)
    centres = 6.0 * np.eye(4)
    lab = rng.integers(0, 4, n)
    a = rng.normal(size=(4, 4, 4)) * 0.5 + np.eye(4)
    return centres[lab] + np.einsum("nij,nj->ni", a[lab], rng.normal(size=(n, 4)))


def test_cv_rules_recover_a_known_number_of_components():
    z = Normalization.fit(known_mixture(800, 7)).apply(known_mixture(800, 7))
    res = sweep(z, range(1, 11), seed=0, progress=False)
    assert choose_k(res, "cv") == 4
    # "auto" errs upwards by design (one standard error of slack past the best CV score):
    # splitting a true cluster costs little held-out likelihood, and planning likes more K.
    assert 4 <= choose_k(res, "auto") <= 8
    assert choose_k(res, "bic") == 4
    assert res.cv_mean[res.index(4)] > res.cv_mean[res.index(3)] + 0.5


def test_every_k_of_the_sweep_exports_for_choosing_k_by_success(fitted):
    # The hook for issue 6: score each K's model, then pick K by the scores.
    assert fitted.model_for(fitted.k, fitted.rule).to_json() == fitted.model.to_json()
    ks = fitted.sweep.ks.tolist()
    assert ks == [4, 14, 24]
    models = {k: fitted.model_for(k) for k in ks}
    assert [m.n_components for m in models.values()] == ks
    assert models[14].metadata["k_rule"] == "sweep"
    scores = {k: -abs(m.n_components - 14) for k, m in models.items()}  # stand-in success
    assert choose_k(fitted.sweep, "scores", scores=scores) == 14


def test_auto_rule_takes_the_largest_k_within_one_standard_error():
    res = SweepResult(
        ks=np.array([5, 10, 15, 20]),
        bic=np.array([3.0, 1.0, 2.0, 4.0]),
        train_ll=np.zeros(4),
        cv_ll=np.array([[-3.0, -3.2], [-2.0, -2.2], [-2.1, -2.2], [-2.6, -2.8]]),
        n_samples=100,
        n_dims=3,
        n_not_converged=0,
        seconds=0.0,
    )
    # best mean -2.1 at K = 10 with sem 0.1: K = 15 (-2.15) is within, K = 20 is not
    assert choose_k(res, "cv") == 10
    assert choose_k(res, "auto") == 15
    assert choose_k(res, "bic") == 10
    assert choose_k(res, "scores", scores={5: 0.2, 20: 0.7, 15: 0.7}) == 15
    with pytest.raises(FittingError, match="not in the sweep"):
        choose_k(res, "scores", scores={7: 1.0})
    with pytest.raises(FittingError, match="unknown rule"):
        choose_k(res, "aic")


# ---------------------------------------------------------------- bad input


def test_empty_and_tiny_datasets_are_refused(grasps):
    empty = GraspDataset.from_records([], grasps.metadata, 1, 8)
    with pytest.raises(FittingError, match="empty"):
        fit_dataset(empty)
    tiny = synthetic_grasps(40)  # a single 10-D full Gaussian has 65 parameters
    with pytest.raises(FittingError, match=r"too small.*65 parameters"):
        fit_dataset(tiny, components=1)


def test_rows_with_nan_are_refused():
    pose = np.tile(IDENTITY, (10, 1))
    j = np.zeros((10, 1))
    pose[3, 0] = np.nan
    j[7, 0] = np.inf
    with pytest.raises(FittingError, match=r"2 rows contain NaN or infinity \(rows 3, 7\)"):
        feature_matrix(pose, j)


def test_other_hand_unknown_encoding_and_unsupported_k_are_refused(grasps):
    with pytest.raises(FittingError, match="hand 'barrett', not the requested 'icub'"):
        fit_dataset(grasps, hand="icub", components=3)
    with pytest.raises(FittingError, match="unknown orientation encoding 'quat'"):
        fit_dataset(grasps, encoding="quat", components=3)
    limit = max_components(600)
    assert limit == 160  # 480 training points per fold / 3
    with pytest.raises(FittingError, match="K = 161 is more than 600 grasps support"):
        fit_dataset(grasps, components=161)
    with pytest.raises(FittingError, match="starts at 200"):
        fit_dataset(grasps, k_range=(200, 300))
    with pytest.raises(FittingError, match="--components must be"):
        fit_dataset(grasps, components="many")
    with pytest.raises(FittingError, match=">= 1"):
        fit_dataset(grasps, components=0)


# ---------------------------------------------------------------- CLI and plots


def test_cli_fit_end_to_end(tmp_path, grasps, capsys):
    data = tmp_path / "g.npz"
    grasps.save(data)
    out = tmp_path / "m.json"
    plots = tmp_path / "plots"
    argv = ["fit", str(data), "--out", str(out), "--k-range", "3:12", "--k-step", "3"]
    argv += ["--components", "auto"]  # the default rule, success, needs the simulator
    rc = main([*argv, "--plots", str(plots), "--hand", "barrett", "--no-progress"])
    assert rc == 0
    model = graspgmm.GmmModel.load(out)
    md = model.metadata
    assert md["dataset_sha256"] == hashlib.sha256(data.read_bytes()).hexdigest()
    assert md["k_sweep"]["ks"] == [3, 6, 9, 12] and md["k_rule"] == "auto"
    assert md["n_components"] == model.n_components
    assert f"K = {model.n_components} (auto)" in capsys.readouterr().out
    for name in ("k_sweep.png", "slice_xy.png"):
        png = (plots / name).read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and 10_000 < len(png) < 200_000
    graspgmm.Planner.load(out).plan(grasps.hand_pose[0], IDENTITY)
    # the same command again writes the same file
    first = out.read_bytes()
    assert main([*argv, "--no-progress"]) == 0
    assert out.read_bytes() == first


def test_cli_fit_on_the_strongest_grasps_writes_the_training_set(tmp_path, grasps):
    import dataclasses

    from graspgmm.evaluation.evaluate import find_dataset

    data = tmp_path / "g.npz"
    eps = np.linspace(0.001, 0.2, len(grasps))
    dataclasses.replace(grasps, epsilon=eps).save(data)
    out = tmp_path / "m.json"
    argv = ["fit", str(data), "--out", str(out), "--components", "6", "--no-progress"]
    assert main([*argv, "--min-quality-quantile", "0.5"]) == 0
    train = tmp_path / "m.train.npz"
    kept = GraspDataset.load(train)
    assert len(kept) == len(grasps) // 2 and kept.epsilon.min() >= np.quantile(eps, 0.5)
    md = graspgmm.GmmModel.load(out).metadata
    assert md["dataset_sha256"] == hashlib.sha256(train.read_bytes()).hexdigest()
    # `graspgmm evaluate` finds the training set next to the model, not the source.
    assert find_dataset(out, md) == train
    assert main([*argv, "--min-quality-quantile", "1.5"]) == 2


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--hand", "icub"], "not the requested 'icub'"),
        (["--components", "5000"], "K = 5000 is more than"),
        (["--components", "lots"], "--components must be"),
    ],
)
def test_cli_bad_input_exits_2_with_one_line(tmp_path, grasps, capsys, extra, message):
    data = tmp_path / "g.npz"
    grasps.save(data)
    rc = main(["fit", str(data), "--out", str(tmp_path / "m.json"), "--no-progress", *extra])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert err.startswith("graspgmm fit: error:") and message in err and "\n" not in err
    assert not (tmp_path / "m.json").exists()


def test_cli_refuses_a_file_with_nan_and_a_missing_file(tmp_path, grasps, capsys):
    data = tmp_path / "nan.npz"
    grasps.save(data)
    with np.load(data, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["hand_pose"][5, 1] = np.nan
    np.savez(data, **arrays)
    assert main(["fit", str(data), "--out", str(tmp_path / "m.json")]) == 2
    assert "non-finite" in capsys.readouterr().err
    assert main(["fit", str(tmp_path / "none.npz"), "--out", str(tmp_path / "m.json")]) == 2
    assert "no dataset file" in capsys.readouterr().err


@pytest.mark.slow
def test_generated_dataset_fits_and_plans(tmp_path):
    # The real pipeline: Barrett lattice grasps on the cylinder -> graspgmm fit -> the planner.
    data, out = tmp_path / "cyl.npz", tmp_path / "cyl.json"
    gen = ["generate", "--hand", "barrett", "--object", "cylinder", "--candidates", "400"]
    assert main([*gen, "--out", str(data), "--workers", "1", "--no-progress"]) == 0
    ds = GraspDataset.load(data)
    argv = ["fit", str(data), "--out", str(out), "--k-range", "4:12", "--components", "auto"]
    assert main([*argv, "--no-progress"]) == 0
    model = graspgmm.GmmModel.load(out)
    assert model.metadata["training_size"] == len(ds) and model.metadata["object"] == "cylinder"
    batch = graspgmm.Planner(model).plan_batch(ds.hand_pose, IDENTITY)
    assert np.isfinite(batch.joints).all() and np.isfinite(batch.hand_pose).all()
    # Projection pulls a pose towards the data: planned palms stay near the cylinder (r 3.5 cm,
    # 15 cm tall; training palms are at most 9 cm from its surface).
    r = np.hypot(batch.hand_pose[:, 0], batch.hand_pose[:, 1])
    assert np.all(r < 0.035 + 0.09) and np.all(np.abs(batch.hand_pose[:, 2]) < 0.075 + 0.09)
