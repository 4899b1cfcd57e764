"""K by simulated grasp success: the light evaluation (``planned_success``), ``success_scores``
and ``graspgmm fit``'s default rule ``--components success``."""

from __future__ import annotations

import numpy as np
import pytest

import graspgmm
from graspgmm.cli import build_parser, main
from graspgmm.errors import EvaluationError
from graspgmm.evaluation.evaluate import evaluate, planned_success
from graspgmm.fitting.export import fit_dataset
from graspgmm.generation import run
from graspgmm.generation.lattice import LatticeTask
from graspgmm.outputs import sha256_file
from graspgmm.poses import mean_grasps
from graspgmm.scenario import ExecutorSpec
from graspgmm.selection import (
    DEFAULT_SUCCESS_K_STEP,
    DEFAULT_SUCCESS_QUERIES,
    LANDING_SEED,
    LIFT_SEED,
    SIGMA_GRID,
    SIGMA_K_CANDIDATES,
    SUCCESS_SEED,
    choose_k_and_sigma,
    choose_sigma,
    lift_min_hold_for,
    lift_rounds_for,
    prune_by_landing,
    prune_by_lift,
    rechoose_sigma,
    subset_model,
    success_scores,
    validate_components,
)
from graspgmm.sim.judge import EXEC_FIELDS, Executor

#: The planner's summary fields, which the light path shares with evaluate().
PLAN_FIELDS = (
    "hand object queries components training_size encoding sigma trust_radii seed success_rate "
    "force_closure_rate collision_free_rate feasible_rate projected_rate quality_train_mean "
    "quality_result_mean check_geometry max_attempts backoff_steps planner_collision_free_rate "
    "fallback_rate max_penetration_m query_distance_m dataset"
).split()
PLAN_ARRAYS = (
    "query_pose query_distance plan_pose plan_joints projected mahalanobis plan_clearance "
    "plan_attempts plan_component plan"
).split()


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny Barrett/cylinder training set (generated in seconds) and a K = 6 model of it."""
    d = tmp_path_factory.mktemp("fs")
    ds = run(
        LatticeTask("barrett", "cylinder", 1.0, 300),
        300,
        d / "cyl.npz",
        seed=1,
        workers=1,
        progress=False,
    )
    assert len(ds) > 60
    fit = fit_dataset(ds, components=6, seed=0, dataset_sha256=sha256_file(d / "cyl.npz"))
    fit.model.save(d / "cyl.json")
    return d / "cyl.json", d / "cyl.npz", ds


@pytest.mark.parametrize("check", [True, False])
def test_light_path_equals_the_full_evaluation(trained, check) -> None:
    model, _, _ = trained
    kw = dict(queries=12, seed=5, progress=False, check_geometry=check)
    full = evaluate(model, workers=1, **kw)
    light = planned_success(model, **kw)
    assert light["summary"]["success_rate"] == full["summary"]["success_rate"]
    for f in PLAN_FIELDS:
        assert light["summary"][f] == full["summary"][f], f
    for a in PLAN_ARRAYS:
        np.testing.assert_array_equal(light["per_query"][a], full["per_query"][a], err_msg=a)
    assert light["summary"]["check_geometry"] is check
    assert light["summary"]["seconds"]["executions"] == 12  # a quarter of evaluate's or less
    assert full["summary"]["seconds"]["executions"] > 3 * 12


def test_success_scores_are_the_light_path_of_each_k(trained) -> None:
    _, data, ds = trained
    fit = fit_dataset(ds, components="cv", k_range=(2, 6), k_step=4, seed=0)
    scores = success_scores(fit, data, queries=10, seed=3)
    assert sorted(scores) == [2, 6]
    for k in (2, 6):  # one pool over every K gives what separate runs give
        alone = planned_success(model=fit.model_for(k), dataset=data, queries=10, seed=3)
        assert scores[k] == alone["summary"]["success_rate"]
    # The default seed is not the evaluation's 0 (K must not be chosen on its queries).
    assert SUCCESS_SEED != 0
    assert success_scores(fit, data, ks=[6], queries=10) == {
        6: planned_success(model=fit.model_for(6), dataset=data, queries=10, seed=SUCCESS_SEED)[
            "summary"
        ]["success_rate"]
    }


def test_bad_inputs_to_the_light_path(trained) -> None:
    model, data, ds = trained
    fit = fit_dataset(ds, components="cv", k_range=(2, 4), k_step=2, seed=0)
    with pytest.raises(EvaluationError, match=r"unknown option.*noise_pos"):
        success_scores(fit, data, noise_pos=0.01)
    with pytest.raises(EvaluationError, match="no K"):
        success_scores(fit, data, ks=[])
    with pytest.raises(EvaluationError, match=r"K = \[3\] not fitted"):
        success_scores(fit, data, ks=[2, 3])
    with pytest.raises(EvaluationError, match="queries must be a positive integer"):
        success_scores(fit, data, queries=0)
    with pytest.raises(EvaluationError, match="seed must be"):
        planned_success(model, seed=-1)
    with pytest.raises(EvaluationError, match="sigma"):
        planned_success(model, sigma=float("nan"))
    with pytest.raises(EvaluationError, match="no model"):
        planned_success()
    with pytest.raises(EvaluationError, match="does not exist"):
        planned_success(data.with_name("missing.json"))
    with pytest.raises(EvaluationError, match="needs its dataset"):
        planned_success(model=fit.model)
    with pytest.raises(EvaluationError, match="max_attempts"):
        planned_success(model, max_attempts=0)


def test_success_is_the_default_rule() -> None:
    args = build_parser().parse_args(["fit", "d.npz", "--out", "m.json"])
    assert args.components == "success"
    assert args.success_queries == DEFAULT_SUCCESS_QUERIES and args.k_step is None
    assert build_parser().parse_args(["fit", "d.npz", "--out", "m", "--components", "7"])
    for rule in ("auto", "cv", "bic", "40"):
        parsed = build_parser().parse_args(["fit", "d.npz", "--out", "m", "--components", rule])
        assert parsed.components == rule


def test_fit_chooses_k_by_success_by_default(trained, tmp_path, capsys) -> None:
    _, data, _ = trained
    out = tmp_path / "m.json"
    argv = ["fit", str(data), "--out", str(out), "--k-range", "2:14", "--success-queries", "8"]
    argv += ["--landing-queries", "12", "--lift-prune-queries", "6", "--lift-min-hold", "0.6"]
    assert main([*argv, "--no-progress"]) == 0
    model = graspgmm.GmmModel.load(out)
    md = model.metadata
    assert md["k_rule"] == "success"
    ks = [*range(2, 15, DEFAULT_SUCCESS_K_STEP), 14]  # the success rule's coarser default step
    assert md["k_sweep"]["ks"] == ks and md["k_success"]["ks"] == ks
    assert md["k_success"]["seed"] == SUCCESS_SEED and md["k_success"]["queries"] == 8
    assert md["k_success"]["k_likelihood"] >= 2
    scores = dict(zip(md["k_success"]["ks"], md["k_success"]["success"], strict=True))
    fitted = md["components_validated"]["fitted"]
    # K and sigma together: sigma was chosen for the best K at sigma = 1 and the runners-up,
    # and the chosen K is the candidate with the best success at its best sigma.
    cands = md["k_sigma"]
    assert len(cands) == min(SIGMA_K_CANDIDATES, len(ks))
    assert cands[0]["k"] == max(sorted(scores), key=lambda k: scores[k])
    assert [c["k"] for c in cands] == sorted(scores, key=lambda k: (-scores[k], k))[: len(cands)]
    best = max(max(c["success"]) for c in cands)
    assert fitted == next(c["k"] for c in cands if max(c["success"]) == best)
    kept = md["components_validated"]["succeeded"] or fitted  # none succeeded: all kept
    landing = md["components_landing"]
    assert landing["queries"] == 12 and landing["seed"] == LANDING_SEED
    assert landing["rounds"][0]["components"] == kept
    dropped = sum(len(r["dropped"]) for r in landing["rounds"])
    lifted = md["components_lift"]
    assert lifted["queries"] == 6 and lifted["seed"] == LIFT_SEED
    assert lifted["min_success"] == 0.6  # --lift-min-hold, not the Barrett hand's 0.5
    assert lifted["judge"] == "lift" and lifted["rounds"][0]["components"] == kept - dropped
    dropped += len(lifted["rounds"][0]["dropped"])
    assert model.n_components == kept - dropped <= fitted
    # sigma by success at that K, carried by the model and used by its planner by default;
    # scored again on what is left when the prunings dropped components.
    sigma = md["planner_sigma"]
    ss = md["sigma_success"]
    again = md.get("sigma_pruned")
    assert (again is not None) == (dropped > 0)
    first = again["from"] if again else sigma
    assert ss["sigmas"] == sorted(SIGMA_GRID, reverse=True) and first in ss["sigmas"]
    assert ss == {k: v for k, v in next(c for c in cands if c["k"] == fitted).items() if k != "k"}
    assert ss["success"][ss["sigmas"].index(first)] == max(ss["success"])
    if again:
        assert again["components"] == model.n_components and again["planner_sigma"] == sigma
        assert again["sigmas"] == sorted(SIGMA_GRID, reverse=True)
        scores_again = dict(zip(again["sigmas"], again["success"], strict=True))
        assert scores_again[sigma] == max(again["success"])
        assert sigma == first or scores_again[sigma] > scores_again[first]
    assert graspgmm.Planner(model).sigma == sigma
    assert graspgmm.Planner(model, sigma=1.0).sigma == 1.0
    printed = capsys.readouterr().out
    assert "pybullet" not in printed  # PyBullet's banner goes to stderr
    assert "sigma  success" in printed and "lift     components" in printed
    rows = [r.split() for r in printed.splitlines() if r[:1].isdigit()]
    assert [int(r[0]) for r in rows] == ks
    chosen = next(r for r in rows if "<-" in r)
    assert int(chosen[0]) == fitted and int(chosen[2]) == md["components_validated"]["succeeded"]
    # The rule's result is reproducible, and an explicit K still skips the sweep.
    again = tmp_path / "again.json"
    argv2 = [*argv[:2], "--out", str(again), *argv[4:]]
    assert main([*argv2, "--no-progress"]) == 0
    assert again.read_bytes() == out.read_bytes()
    assert main(["fit", str(data), "--out", str(again), "--components", "5", "--no-progress"]) == 0
    assert graspgmm.GmmModel.load(again).metadata["k_rule"] == "explicit"


def test_fit_cli_bad_inputs(trained, tmp_path, capsys) -> None:
    _, data, _ = trained
    out = str(tmp_path / "m.json")
    with pytest.raises(SystemExit) as exc:
        main(["fit", str(data), "--out", out, "--success-queries", "0"])
    assert exc.value.code == 2
    assert main(["fit", str(data), "--out", out, "--components", "many"]) == 2
    assert "success" in capsys.readouterr().err
    # A K range beyond what 100-odd grasps support: one line, exit 2.
    assert main(["fit", str(data), "--out", out, "--k-range", "900:990", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "more than" in err[0]


def test_components_whose_mean_grasp_fails_are_dropped(trained) -> None:
    _, data, ds = trained
    fit = fit_dataset(ds, components="cv", k_range=(1, 12), k_step=11, seed=0)
    # K = 1: the mean of the training set, de-normalized and decoded like the planner does.
    pose, _ = mean_grasps(fit.model_for(1))
    np.testing.assert_allclose(pose[0, :3], ds.hand_pose[:, :3].mean(axis=0), atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(pose[:, 3:], axis=1), 1.0)
    poses, outs = mean_grasps(fit.model_for(12))
    masks = validate_components(fit, data, ks=[12])
    full = fit.fits.gmms[12]
    keep = masks[12]
    assert keep.shape == (12,) and 0 < keep.sum() < 12  # both outcomes occur on this data
    # Each verdict is the simulator's own, one grasp at a time.
    ex = Executor(ExecutorSpec.from_metadata(ds.metadata, 0.001))
    for c in range(12):
        r, _ = ex.execute(poses[c], outs[c])
        assert (r["feasible"] and r["collision_free"] and r["force_closure"]) == keep[c]
    pruned = fit.model_for(12)
    assert pruned.n_components == keep.sum()
    np.testing.assert_allclose(pruned.priors.sum(), 1.0)
    np.testing.assert_allclose(pruned.means, full.means_[keep])
    assert pruned.metadata["components_validated"]["fitted"] == 12
    # validate=False: the paper's mixture, every component.
    success_scores(fit, data, ks=[12], queries=4, validate=False)
    assert fit.model_for(12).n_components == 12


def test_sigma_is_chosen_by_success_and_travels_with_the_model(trained) -> None:
    _, data, ds = trained
    fit = fit_dataset(ds, components="cv", k_range=(6, 6), k_step=1, seed=0)
    sigma, scores = choose_sigma(fit, data, 6, sigmas=(1.0, 0.3), queries=10, seed=3)
    assert sorted(scores) == [0.3, 1.0]
    for s in (0.3, 1.0):  # the light path at that sigma, on the same queries
        alone = planned_success(model=fit.model_for(6), dataset=data, sigma=s, queries=10, seed=3)
        assert scores[s] == alone["summary"]["success_rate"]
    best = max(scores.values())
    assert sigma == max(s for s in scores if scores[s] == best)  # ties keep the larger sigma
    model = fit.model_for(6)
    assert model.metadata["planner_sigma"] == sigma
    # evaluate() without sigma plans with the model's.
    light = planned_success(model=model, dataset=data, queries=4, seed=3)
    assert light["summary"]["sigma"] == sigma
    with pytest.raises(EvaluationError, match="sigmas"):
        choose_sigma(fit, data, 6, sigma=0.5)
    # K and σ together: every pair runs in one pool, each as choose_sigma at its K alone.
    fit2 = fit_dataset(ds, components="cv", k_range=(4, 6), k_step=2, seed=0)
    opts = dict(sigmas=(1.0, 0.3), queries=10, seed=3)
    k, sg, _ = choose_k_and_sigma(fit2, data, {4: 0.5, 6: 0.6}, top=2, **opts)
    tried = fit2.base_metadata["k_sigma"]
    assert [t["k"] for t in tried] == [6, 4] and fit2.base_metadata["planner_sigma"] == sg
    for t in tried:
        _, alone = choose_sigma(fit2, data, t["k"], **opts)
        assert t["success"] == [alone[x] for x in t["sigmas"]]
    assert k == max(tried, key=lambda t: max(t["success"]))["k"]
    # K scored at σ = 1 by success_scores: those runs are reused, with the same outcome.
    fit2.base_metadata.pop("planner_sigma")  # as fit_model_by_success: K at the default 1
    real = success_scores(fit2, data, queries=10, seed=3)
    choose_k_and_sigma(fit2, data, real, top=2, **opts)
    measured = fit2.base_metadata["k_sigma"]
    choose_k_and_sigma(fit2, data, real, top=2, scores_sigma=1.0, **opts)
    assert fit2.base_metadata["k_sigma"] == measured


def test_components_whose_planned_grasps_fail_are_pruned(trained) -> None:
    model_path, data, _ = trained
    model = graspgmm.GmmModel.load(model_path)
    light = planned_success(model=model, dataset=data, queries=30, seed=LANDING_SEED)
    pq = light["per_query"]
    comp, ok = pq["plan_component"], (pq["plan"][:, :3] > 0).all(axis=1)
    landed = np.bincount(comp, minlength=6)
    rate = np.bincount(comp, weights=ok, minlength=6) / np.maximum(landed, 1)
    expect = (landed >= 2) & (rate < 1.0)
    assert 0 < expect.sum() < 6  # both verdicts occur on this data
    pruned, record = prune_by_landing(
        model, data, queries=30, min_success=1.0, min_landings=2, rounds=1
    )
    assert record["rounds"] == [
        {
            "components": 6,
            "success": light["summary"]["success_rate"],
            "dropped": np.flatnonzero(expect).tolist(),
        }
    ]
    assert pruned.n_components == 6 - expect.sum()
    np.testing.assert_allclose(pruned.means, model.means[~expect])
    np.testing.assert_allclose(pruned.priors, model.priors[~expect] / model.priors[~expect].sum())
    assert pruned.metadata["components_landing"] == record
    assert pruned.metadata["n_components"] == pruned.n_components
    # Nothing is judged below the bar, or with no queries: the same mixture.
    same, rec = prune_by_landing(model, data, queries=30, min_success=0.0, rounds=2)
    assert len(rec["rounds"]) == 1 and rec["rounds"][0]["dropped"] == []
    np.testing.assert_array_equal(same.means, model.means)
    assert prune_by_landing(model, data, queries=0)[0].n_components == 6


def test_bad_inputs_to_the_landing_pruning(trained) -> None:
    model_path, data, _ = trained
    model = graspgmm.GmmModel.load(model_path)
    for kw, msg in (
        ({"queries": -1}, "queries"),
        ({"rounds": 1.5}, "rounds"),
        ({"min_success": 2.0}, "min_success"),
        ({"min_landings": True}, "min_landings"),
        ({"colour": 1}, "colour"),
    ):
        with pytest.raises(EvaluationError, match=msg):
            prune_by_landing(model, data, **kw)
    with pytest.raises(EvaluationError, match="at least one"):
        subset_model(model, np.zeros(6, dtype=bool))
    with pytest.raises(EvaluationError, match="at least one"):
        subset_model(model, np.ones(5, dtype=bool))


def test_components_whose_planned_grasps_drop_the_object_are_pruned(trained) -> None:
    model_path, data, _ = trained
    model = graspgmm.GmmModel.load(model_path)
    kw = dict(model=model, dataset=data, queries=10, seed=LIFT_SEED)
    plain, lifted = planned_success(**kw), planned_success(**kw, lift=True)
    # The lift tests leave every other result of the run as it was.
    for f in PLAN_FIELDS:
        assert lifted["summary"][f] == plain["summary"][f], f
    lift_col = list(EXEC_FIELDS).index("lift")
    others = np.delete(np.arange(plain["per_query"]["plan"].shape[1]), lift_col)
    np.testing.assert_array_equal(
        lifted["per_query"]["plan"][:, others], plain["per_query"]["plan"][:, others]
    )
    assert np.isnan(plain["per_query"]["plan"][:, lift_col]).all()
    assert plain["summary"]["lift_rate"] is None
    plan = lifted["per_query"]["plan"]
    held = plan[:, lift_col] > 0
    assert not held[~(plan[:, :3] > 0).all(axis=1)].any()  # a failed grasp never holds
    assert lifted["summary"]["lift_rate"] == held.mean()
    comp = lifted["per_query"]["plan_component"]
    landed = np.bincount(comp, minlength=6)
    rate = np.bincount(comp, weights=held, minlength=6) / np.maximum(landed, 1)
    expect = (landed >= 1) & (rate < 1.0)
    assert 0 < expect.sum() < 6  # both verdicts occur on this data
    pruned, record = prune_by_lift(model, data, 10, min_success=1.0, min_landings=1)
    assert record["judge"] == "lift" and record["seed"] == LIFT_SEED
    (rd,) = record["rounds"]
    good = (plan[:, :3] > 0).all(axis=1)
    assert {k: rd[k] for k in ("components", "success", "dropped", "lift_landings")} == {
        "components": 6,
        "success": lifted["summary"]["success_rate"],
        "dropped": np.flatnonzero(expect).tolist(),
        "lift_landings": int(good.sum()),
    }
    # Every component must hold all its landings: a failed execution settles it unheld, so
    # only the components whose landings all succeeded are tested, all of them.
    all_good = np.bincount(comp, weights=~good, minlength=6) == 0
    assert rd["lift_tests"] == int((good & all_good[comp]).sum())
    # At half the bar the verdicts are those of testing every landing, for fewer tests.
    half = (landed >= 1) & (np.bincount(comp, weights=held, minlength=6) < 0.5 * landed)
    _, rec_half = prune_by_lift(model, data, 10, min_success=0.5, min_landings=1, rounds=1)
    assert rec_half["rounds"][0]["dropped"] == np.flatnonzero(half).tolist()
    assert rec_half["rounds"][0]["lift_tests"] < good.sum()
    assert pruned.n_components == 6 - expect.sum()
    np.testing.assert_allclose(pruned.means, model.means[~expect])
    assert pruned.metadata["components_lift"] == record
    assert "components_lift" not in model.metadata
    assert prune_by_lift(model, data, 0)[0].n_components == 6
    with pytest.raises(EvaluationError, match="judge"):
        prune_by_landing(model, data, queries=5, judge="weight")
    with pytest.raises(EvaluationError, match="lift"):
        prune_by_landing(model, data, queries=5, lift=True)


def test_the_lift_bar_and_rounds_are_the_hands_unless_given(trained, monkeypatch) -> None:
    # The pruning itself is tested above; this checks which bar and rounds reach it.
    import graspgmm.selection as selection
    from graspgmm.selection import DEFAULT_LIFT_MIN_HOLD, DEFAULT_LIFT_ROUNDS

    model_path, data, _ = trained
    model = graspgmm.GmmModel.load(model_path)
    assert model.metadata["hand"] == "barrett"
    assert lift_min_hold_for("barrett") == DEFAULT_LIFT_MIN_HOLD == 0.5
    assert lift_min_hold_for("icub") == 0.75 and lift_min_hold_for("shadow") == 0.5
    bars = []
    monkeypatch.setattr(
        selection, "prune_by_landing", lambda m, d, **kw: bars.append(kw) or (m, {})
    )
    prune_by_lift(model, data, 4)
    prune_by_lift(model, data, 4, min_success=None)
    prune_by_lift(model, data, 4, min_success=0.9)
    icub = subset_model(model, np.ones(6, dtype=bool), {**model.metadata, "hand": "icub"})
    prune_by_lift(icub, data, 4)
    prune_by_lift(icub, data, 4, rounds=None)
    prune_by_lift(icub, data, 4, rounds=1)
    assert [kw["min_success"] for kw in bars] == [0.5, 0.5, 0.9, 0.75, 0.75, 0.75]
    assert [kw["rounds"] for kw in bars] == [1, 1, 1, 2, 2, 1]
    assert lift_rounds_for("barrett") == DEFAULT_LIFT_ROUNDS == 1
    assert lift_rounds_for("icub") == 2 and lift_rounds_for("shadow") == 1
    assert all(kw["judge"] == "lift" for kw in bars)
    for bad in ("1.5", "-0.1", "half"):
        with pytest.raises(SystemExit):
            build_parser().parse_args(["fit", "d.npz", "--out", "m", "--lift-min-hold", bad])
    assert build_parser().parse_args(["fit", "d", "--out", "m"]).lift_min_hold is None
    for bad in ("0", "-1", "two"):
        with pytest.raises(SystemExit):
            build_parser().parse_args(["fit", "d.npz", "--out", "m", "--lift-rounds", bad])
    assert build_parser().parse_args(["fit", "d", "--out", "m"]).lift_rounds is None


def test_sigma_is_chosen_again_on_the_pruned_model(trained) -> None:
    model_path, data, _ = trained
    model = graspgmm.GmmModel.load(model_path)
    kw = dict(queries=12, seed=3)

    def scored(m):
        return {
            s: planned_success(model=m, dataset=data, sigma=s, **kw)["summary"]["success_rate"]
            for s in (1.0, 0.5, 0.1)
        }

    # Two components left, as after the prunings; on this data sigma = 1 scores lowest.
    kept = subset_model(model, np.arange(6) >= 4)
    scores = scored(kept)
    assert scores[1.0] < scores[0.5] == scores[0.1]
    again, record = rechoose_sigma(kept, data, sigmas=(0.5, 0.1), **kw)
    # The model's own sigma (none: the paper's 1) is scored with the candidates; of the
    # best, the larger wins.
    assert record == {
        "components": 2,
        "from": 1.0,
        "sigmas": [1.0, 0.5, 0.1],
        "success": [scores[1.0], scores[0.5], scores[0.1]],
        "planner_sigma": 0.5,
    }
    assert again.metadata["planner_sigma"] == 0.5
    assert again.metadata["sigma_pruned"] == record
    np.testing.assert_array_equal(again.means, kept.means)
    assert "sigma_pruned" not in kept.metadata
    # A tie keeps the sigma the model came with, even against a larger one.
    tied = subset_model(model, np.isin(np.arange(6), [0, 2]))
    md = dict(tied.metadata, planner_sigma=0.1)
    tied = subset_model(tied, np.ones(2, dtype=bool), md)
    assert len(set(scored(tied).values())) == 1
    same, rec = rechoose_sigma(tied, data, sigmas=(1.0, 0.5), **kw)
    assert rec["from"] == 0.1 and rec["planner_sigma"] == 0.1
    assert same.metadata["planner_sigma"] == 0.1
    with pytest.raises(EvaluationError, match="sigmas"):
        rechoose_sigma(kept, data, sigma=0.5)
    with pytest.raises(EvaluationError, match="no sigma"):
        rechoose_sigma(kept, data, sigmas=())
