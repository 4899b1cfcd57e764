"""Per-component trust radii: the shell sampler, the growth rule, the model field and the
planner that projects onto them."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.distance import mahalanobis

import graspgmm
from graspgmm.cli import main
from graspgmm.errors import EvaluationError
from graspgmm.evaluation.evaluate import planned_success
from graspgmm.fitting.export import fit_dataset
from graspgmm.generation import run
from graspgmm.generation.lattice import LatticeTask
from graspgmm.outputs import sha256_file
from graspgmm.scenario import ExecutorSpec
from graspgmm.selection import subset_model
from graspgmm.sim.judge import Executor
from graspgmm.trust_radii import TRUST_LANDING_SEED, TRUST_SEED, shell_queries, trust_radii


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny Barrett/cylinder training set (seconds to generate) and a K = 6 model of it."""
    d = tmp_path_factory.mktemp("trust")
    data = d / "cyl.npz"
    ds = run(LatticeTask("barrett", "cylinder", 1.0, 300), 300, data, seed=1, workers=1)
    fit = fit_dataset(ds, components=6, seed=0, dataset_sha256=sha256_file(data))
    fit.model.save(d / "cyl.json")
    return graspgmm.GmmModel.load(d / "cyl.json"), data, ds


def _with_radii(model, radii):
    md = dict(model.metadata)
    md["component_sigma"] = list(radii)
    return subset_model(model, np.ones(model.n_components, dtype=bool), md)


@given(
    component=st.integers(0, 5),
    radius=st.floats(0.05, 5.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_shell_queries_lie_at_the_radius(trained, component, radius, seed) -> None:
    model = trained[0]
    qd = list(model.query_dims)
    x = shell_queries(model, component, radius, 5, seed)
    z = (x - model.mean[qd]) / model.scale[qd]
    inv = np.linalg.inv(model.covariances[component][np.ix_(qd, qd)])
    mu = model.means[component, qd]
    for zi in z:
        assert mahalanobis(zi, mu, inv) == pytest.approx(radius, rel=1e-9)
    # The core's distances agree, and the same seed gives the same directions at any radius.
    planner = graspgmm.Planner(model, check_geometry=False)
    assert planner.mahalanobis(x[0])[component] == pytest.approx(radius, rel=1e-9)
    twice = shell_queries(model, component, 2 * radius, 5, seed)
    np.testing.assert_allclose(
        (twice - model.mean[qd]) / model.scale[qd] - mu, 2 * (z - mu), rtol=1e-9, atol=1e-12
    )


def test_planner_projects_onto_each_components_radius(trained) -> None:
    model = trained[0]
    radii = [0.3, 1.5, 0.2, 2.0, 0.5, 1.0]
    trusted = _with_radii(model, radii)
    planner = graspgmm.Planner(trusted, check_geometry=False)
    assert planner.trust_radii and planner.radii.tolist() == radii
    # An explicit sigma plans with that sigma alone, unless trust radii are asked for too.
    one = graspgmm.Planner(trusted, sigma=0.4, check_geometry=False)
    assert not one.trust_radii and one.radii.tolist() == [0.4] * 6
    assert graspgmm.Planner(trusted, sigma=0.4, trust_radii=True, check_geometry=False).trust_radii
    assert not graspgmm.Planner(model, check_geometry=False).trust_radii
    rng = np.random.default_rng(5)
    qd = list(model.query_dims)
    for _ in range(50):
        q = model.mean[qd] + model.scale[qd] * rng.normal(0, 3, len(qd))
        d = planner.mahalanobis(q)
        b = int(np.argmin(d / radii))
        q_star, _, _, projected, nearest, dist, _ = planner.plan_query(q)
        assert nearest == b and projected == (d[b] > radii[b]) and dist == pytest.approx(d[b])
        if projected:
            assert planner.mahalanobis(q_star)[b] == pytest.approx(radii[b], rel=1e-9)
        else:
            np.testing.assert_array_equal(q_star, q)
    back = pickle.loads(pickle.dumps(planner))
    assert back.trust_radii and back.radii.tolist() == radii
    assert not pickle.loads(pickle.dumps(one)).trust_radii


def test_radii_follow_their_components_and_must_be_one_per_component(trained) -> None:
    model = trained[0]
    trusted = _with_radii(model, [0.3, 1.5, 0.2, 2.0, 0.5, 1.0])
    keep = np.array([True, False, True, True, False, True])
    assert subset_model(trusted, keep).metadata["component_sigma"] == [0.3, 0.2, 2.0, 1.0]
    with pytest.raises(graspgmm.ModelError, match="component_sigma"):
        _with_radii(model, [0.3, 1.5])
    with pytest.raises(graspgmm.ModelError, match=r"component_sigma\[2\]"):
        _with_radii(model, [0.3, 1.5, -1.0, 2.0, 0.5, 1.0])


def test_radii_grow_while_the_shell_grasps_pass(trained) -> None:
    model, data, ds = trained
    grid = (1.5, 2.5)
    grown, record = trust_radii(model, data, samples=4, radii=grid, min_success=0.5, lift=False)
    radii = np.array(grown.metadata["component_sigma"])
    assert grown.metadata["trust_radii"] == record and record["sigma"] == 1.0
    assert "component_sigma" not in model.metadata
    # The rule, replayed from the record: a component takes each radius it passes, in order,
    # and is not tested again once it fails.
    expect, growing = np.ones(6), np.ones(6, dtype=bool)
    for rd in record["rounds"]:
        assert rd["tested"] == np.flatnonzero(growing).tolist()
        passed = np.array(rd["success"]) >= 0.5
        expect[np.array(rd["tested"])[passed]] = rd["radius"]
        growing[np.array(rd["tested"])[~passed]] = False
    np.testing.assert_array_equal(radii, expect)
    # The first round's shares, from grasps executed one by one by an executor of our own.
    ex = Executor(ExecutorSpec.from_metadata(ds.metadata, 1e-3))
    planner = graspgmm.Planner(model, sigma=1e3, check_geometry=False)
    enc = model.orientation_encoding
    for c, share in zip(record["rounds"][0]["tested"], record["rounds"][0]["success"], strict=True):
        ok = []
        for q in shell_queries(model, c, grid[0], 4, TRUST_SEED):
            pose = np.r_[q[:3], graspgmm.decode_orientation(q[None, 3:], enc)[0]]
            res, _ = ex.execute(pose, planner.plan_query(q)[1])
            ok.append(res["feasible"] and res["collision_free"] and res["force_closure"])
        assert np.mean(ok) == share


def test_landings_step_radii_back_down_the_grid(trained) -> None:
    model, data, _ = trained
    grid = (1.5, 2.5, 4.0)
    kw = dict(samples=2, radii=grid, min_success=0.5, lift=False)
    grown, rec = trust_radii(model, data, **kw)
    shrunk, record = trust_radii(model, data, **kw, landing_queries=12)
    assert record["rounds"] == rec["rounds"] and record["landing_queries"] == 12
    before = np.array(grown.metadata["component_sigma"])
    after = np.array(shrunk.metadata["component_sigma"])
    steps = [1.0, *grid]
    # Each round steps every listed component one grid value down, never below the start.
    expect = before.copy()
    for rd in record["landings"]:
        for c in rd["stepped_back"]:
            assert expect[c] > 1.0
            expect[c] = steps[steps.index(expect[c]) - 1]
    np.testing.assert_array_equal(after, expect)
    assert any(rd["stepped_back"] for rd in record["landings"])  # the data exercise the rule
    assert len(record["landings"]) == 3 or record["landings"][-1]["stepped_back"] == []
    # The first round judged the grown radii: its success is the light evaluation's.
    first = planned_success(
        model=grown, dataset=data, queries=12, seed=TRUST_LANDING_SEED, progress=False
    )
    assert record["landings"][0]["success"] == first["summary"]["success_rate"]


def test_bad_options_are_errors(trained) -> None:
    model, data, _ = trained
    for kw, what in [
        ({"samples": 0}, "samples"),
        ({"samples": True}, "samples"),
        ({"min_success": 0.0}, "min_success"),
        ({"min_success": 1.5}, "min_success"),
        ({"radii": (1.0, 0.5)}, "radii"),
        ({"radii": (0.5, float("nan"))}, "radii"),
        ({"landing_queries": -1}, "landing_queries"),
    ]:
        with pytest.raises(EvaluationError, match=what):
            trust_radii(model, data, **kw)


def test_fit_cli_stores_the_radii_and_evaluate_reports_them(trained, tmp_path) -> None:
    _, data, _ = trained
    out = tmp_path / "m.json"
    fit = ["fit", str(data), "--out", str(out), "--components", "6", "--no-progress"]
    with pytest.raises(SystemExit) as exc:
        main([*fit, "--trust-samples", "-1"])
    assert exc.value.code == 2
    assert main([*fit, "--trust-samples", "1", "--trust-min-success", "1"]) == 0
    model = graspgmm.GmmModel.load(out)
    assert len(model.metadata["component_sigma"]) == model.n_components
    assert model.metadata["trust_radii"]["samples"] == 1
    assert graspgmm.Planner(model).trust_radii
    ev = ["evaluate", str(out), "--dataset", str(data), "--queries", "5", "--workers", "1"]
    report = tmp_path / "ev"
    assert main([*ev, "--no-progress", "--out", str(report)]) == 0
    summary = json.loads((report / "results.json").read_text())
    assert summary["trust_radii"] == model.metadata["component_sigma"]
    assert "trust radii" in (report / "report.md").read_text()
    assert main([*ev, "--no-progress", "--out", str(report), "--sigma", "0.5"]) == 0
    assert json.loads((report / "results.json").read_text())["trust_radii"] is None
