"""Pickling, copying and the conventions of the bindings: the exceptions and classes live in
``graspgmm`` and pickle (so they cross a ``multiprocessing`` pool), models and planners pickle
through the model's JSON and plan bit for bit as the originals, and planner settings of the wrong
type or out of range raise ``ConfigError`` stating the whole range."""

from __future__ import annotations

import copy
import multiprocessing
import pickle

import numpy as np
import pytest

import graspgmm
from graspgmm import geometry
from graspgmm.hands import get_hand
from graspgmm.objects import load_object

IDENTITY = np.array([0.0, 0, 0, 0, 0, 0, 1])
PROTOCOLS = range(2, pickle.HIGHEST_PROTOCOL + 1)
ERRORS = (graspgmm.GraspGmmError, graspgmm.ModelError, graspgmm.QueryError, graspgmm.ConfigError)
CLASSES = (graspgmm.GmmModel, graspgmm.Planner, graspgmm.Grasp, graspgmm.GraspBatch)

# The settings of a planner with every fallback on, as pickling must carry them.
SETTINGS = {
    "sigma": 0.8,
    "max_attempts": 3,
    "max_penetration": 4e-4,
    "clearance_horizon": 6e-3,
    "backoff_steps": 1,
    "backoff_margin": 1.5e-3,
    "max_narrow_phase": 40,
}
GRASP_FIELDS = (
    "hand_pose joints joints_cov projected nearest_component mahalanobis membership checked "
    "collision_free clearance attempts checks component backoff narrow_phase budget_exhausted "
    "fingertip_distances"
).split()


def _barrett_model() -> graspgmm.GmmModel:
    """A small Barrett pose model (Euler angles, means 5-15 cm from the cylinder)."""
    rng = np.random.default_rng(0)
    k, n_out = 6, get_hand("barrett").n_out
    d = 6 + n_out
    a = rng.normal(size=(k, d, d)) * 0.3
    return graspgmm.GmmModel(
        np.full(k, 1.0 / k),
        rng.normal(size=(k, d)),
        a @ a.transpose(0, 2, 1) + 0.2 * np.eye(d),
        list(range(6)),
        list(range(6, d)),
        np.r_[np.zeros(6), np.full(n_out, 0.8)],
        np.r_[np.full(3, 0.08), np.ones(3), np.full(n_out, 0.3)],
        "euler",
        {"hand": "barrett", "object": "cylinder", "training_size": 100},
    )


@pytest.fixture(scope="module")
def plain_model() -> graspgmm.GmmModel:
    return _barrett_model()


@pytest.fixture(scope="module")
def geometry_model(plain_model) -> graspgmm.GmmModel:
    geom = geometry.export_geometry(get_hand("barrett"), load_object("cylinder"))
    return plain_model.with_geometry(geom)


def _poses(n: int, seed: int) -> np.ndarray:
    """Hand poses within 10 cm of the object, random orientations: (n, 7)."""
    rng = np.random.default_rng(seed)
    poses = np.c_[rng.normal(scale=0.1, size=(n, 3)), rng.normal(size=(n, 4))]
    poses[:, 3:] /= np.linalg.norm(poses[:, 3:], axis=1, keepdims=True)
    return poses


def _assert_same_grasp(a, b) -> None:
    """Every field of two Grasps or two GraspBatches is the same, bit for bit (NaN included)."""
    assert type(a) is type(b)
    for name in GRASP_FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape, name
            assert x.tobytes() == y.tobytes(), name
        else:
            assert type(x) is type(y), name
            assert x == y or (x != x and y != y), name  # NaN clearance when unchecked


def _round_trips(obj):
    """``obj`` through every pickle protocol, copy.copy and copy.deepcopy."""
    out = [pickle.loads(pickle.dumps(obj, protocol=p)) for p in PROTOCOLS]
    return [*out, copy.copy(obj), copy.deepcopy(obj)]


# --- exceptions ----------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", ERRORS)
def test_exceptions_live_in_graspgmm_and_pickle(cls) -> None:
    assert cls.__module__ == "graspgmm" and getattr(graspgmm, cls.__name__) is cls
    assert issubclass(cls, ValueError) and issubclass(cls, graspgmm.GraspGmmError)
    assert cls.__doc__ and "Raised" in cls.__doc__
    for p in PROTOCOLS:
        back = pickle.loads(pickle.dumps(cls("`hand_pose` is bad"), protocol=p))
        assert type(back) is cls and str(back) == "`hand_pose` is bad"


def test_a_raised_query_error_pickles(plain_model) -> None:
    planner = graspgmm.Planner(plain_model)
    with pytest.raises(graspgmm.QueryError) as info:
        planner.plan(np.r_[np.nan, 0, 0, 0, 0, 0, 1], IDENTITY)
    back = pickle.loads(pickle.dumps(info.value))
    assert type(back) is graspgmm.QueryError and str(back) == str(info.value)
    assert "hand_pose" in str(back)


def test_a_query_error_crosses_a_process_pool(geometry_model) -> None:
    planner = graspgmm.Planner(geometry_model, **SETTINGS)
    pose = _poses(1, 5)[0]
    # Spawn, not fork: the parent may already run rayon's threads (plan_batch).
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        # The bound method pickles the planner; the worker rebuilds it and plans there.
        remote = pool.apply(planner.plan, (pose, IDENTITY))
        bad = pose.copy()
        bad[3:] = [0.0, 0.0, 0.0, 2.0]
        with pytest.raises(graspgmm.QueryError, match="quaternion") as info:
            pool.apply(planner.plan, (bad, IDENTITY))
    assert type(info.value) is graspgmm.QueryError
    _assert_same_grasp(remote, planner.plan(pose, IDENTITY))
    assert remote.checked


# --- models, planners and results ----------------------------------------------------------------


@pytest.mark.parametrize("cls", CLASSES)
def test_classes_live_in_graspgmm(cls) -> None:
    assert cls.__module__ == "graspgmm" and getattr(graspgmm, cls.__name__) is cls


@pytest.mark.parametrize("with_geometry", [False, True])
def test_models_pickle_and_copy_exactly(plain_model, geometry_model, with_geometry) -> None:
    model = geometry_model if with_geometry else plain_model
    for back in _round_trips(model):
        assert type(back) is graspgmm.GmmModel and back == model
        assert back.to_json() == model.to_json()
        assert back.covariances.tobytes() == model.covariances.tobytes()
        assert (back.geometry is not None) == with_geometry


def test_model_pickle_is_its_json(plain_model) -> None:
    fn, args = plain_model.__reduce__()
    assert fn == graspgmm.GmmModel.from_json and args == (plain_model.to_json(),)


@pytest.mark.parametrize("with_geometry", [False, True])
@pytest.mark.parametrize("settings", [{}, SETTINGS], ids=["defaults", "fallbacks"])
def test_planners_round_trip_and_plan_bit_for_bit(
    plain_model, geometry_model, with_geometry, settings
) -> None:
    planner = graspgmm.Planner(geometry_model if with_geometry else plain_model, **settings)
    poses = _poses(200, 7)
    batch = planner.plan_batch(poses, IDENTITY)
    assert batch.checked == with_geometry
    if with_geometry and settings:
        assert 0 < batch.collision_free.mean() < 1 and batch.attempts.max() > 1
    singles = [planner.plan(p, IDENTITY) for p in poses[:20]]
    query = planner.plan_query(np.r_[0.05, -0.02, 0.03, 0.4, -0.2, 0.1])
    for back in _round_trips(planner):
        assert type(back) is graspgmm.Planner
        for name in ["sigma", "checks_geometry", *SETTINGS]:
            assert getattr(back, name) == getattr(planner, name), name
        assert back.model == planner.model
        _assert_same_grasp(back.plan_batch(poses, IDENTITY), batch)
        for p, g in zip(poses[:20], singles, strict=True):
            _assert_same_grasp(back.plan(p, IDENTITY), g)
        again = back.plan_query(np.r_[0.05, -0.02, 0.03, 0.4, -0.2, 0.1])
        for x, y in zip(again, query, strict=True):
            assert np.asarray(x).tobytes() == np.asarray(y).tobytes()


def test_planner_pickle_keeps_the_check_switched_off(geometry_model) -> None:
    planner = graspgmm.Planner(geometry_model, check_geometry=False)
    for back in _round_trips(planner):
        assert not back.checks_geometry and back.model.geometry is not None
        assert not back.plan(_poses(1, 3)[0], IDENTITY).checked


def test_planner_pickle_resolves_the_model_sigma(plain_model) -> None:
    doc = plain_model.metadata | {"planner_sigma": 1.7}
    args = {k: getattr(plain_model, k) for k in ("priors", "means", "covariances", "mean")}
    model = graspgmm.GmmModel(
        args["priors"],
        args["means"],
        args["covariances"],
        plain_model.query_dims,
        plain_model.output_dims,
        args["mean"],
        plain_model.scale,
        "euler",
        doc,
    )
    planner = graspgmm.Planner(model, check_geometry=False)
    back = pickle.loads(pickle.dumps(planner))
    assert back.sigma == planner.sigma == 1.7


@pytest.mark.parametrize("with_geometry", [False, True])
def test_results_pickle_and_copy_exactly(plain_model, geometry_model, with_geometry) -> None:
    planner = graspgmm.Planner(geometry_model if with_geometry else plain_model, **SETTINGS)
    poses = _poses(50, 11)
    batch = planner.plan_batch(poses, IDENTITY)
    grasp = planner.plan(poses[0], IDENTITY)
    for back in _round_trips(batch):
        _assert_same_grasp(back, batch)
        assert len(back) == 50
    for back in _round_trips(grasp):
        _assert_same_grasp(back, grasp)
    empty = planner.plan_batch(np.zeros((0, 7)), IDENTITY)
    _assert_same_grasp(pickle.loads(pickle.dumps(empty)), empty)


def test_inconsistent_pickled_results_are_refused(plain_model) -> None:
    planner = graspgmm.Planner(plain_model)
    fn, args = planner.plan(IDENTITY, IDENTITY).__reduce__()
    bad = list(args)
    bad[2] = bad[2][:-1]  # joints_cov no longer n x n
    with pytest.raises(graspgmm.GraspGmmError, match="covariance"):
        fn(*bad)
    fn, (shape, floats, bools, ints) = planner.plan_batch(_poses(3, 1), IDENTITY).__reduce__()
    with pytest.raises(graspgmm.GraspGmmError, match="hand_pose"):
        fn(shape, (floats[0][:-1], *floats[1:]), bools, ints)
    with pytest.raises(graspgmm.GraspGmmError, match="rows"):
        fn((4, *shape[1:]), floats, bools, ints)


# --- planner settings ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("setting", "value", "message"),
    [
        ("max_attempts", 0, "from 1 to 16, got 0"),
        ("max_attempts", 17, "from 1 to 16, got 17"),
        ("max_attempts", -1, "from 1 to 16, got -1"),
        ("max_attempts", 2**70, f"from 1 to 16, got {2**70}"),
        ("max_attempts", 2.0, "from 1 to 16, got 2.0"),
        ("max_attempts", True, "from 1 to 16, got True"),
        ("max_attempts", "4", "from 1 to 16, got '4'"),
        ("backoff_steps", -1, "from 0 to 8, got -1"),
        ("backoff_steps", 9, "from 0 to 8, got 9"),
        ("backoff_steps", -(2**64), f"from 0 to 8, got {-(2**64)}"),
        ("max_narrow_phase", 0, "from 1 to 1048576, got 0"),
        ("max_narrow_phase", 2**20 + 1, f"from 1 to 1048576, got {2**20 + 1}"),
        ("sigma", -1.0, "sigma"),
        ("sigma", float("nan"), "sigma"),
        ("sigma", "one", "`sigma` must be a number, got 'one'"),
        ("max_penetration", -1e-3, "max_penetration"),
        ("clearance_horizon", float("inf"), "clearance_horizon"),
        ("backoff_margin", None, "`backoff_margin` must be a number, got None"),
    ],
)
def test_bad_settings_raise_config_error_with_the_range(
    plain_model, tmp_path, setting, value, message
) -> None:
    path = tmp_path / "m.json"
    plain_model.save(path)
    for make in (graspgmm.Planner, graspgmm.Planner.load):
        with pytest.raises(graspgmm.ConfigError, match=message.replace("(", r"\(")) as info:
            make(plain_model if make is graspgmm.Planner else path, **{setting: value})
        assert not isinstance(info.value, graspgmm.ModelError), "the model is fine"
        assert setting in str(info.value)


def test_integer_settings_accept_numpy_integers_and_both_ends(plain_model) -> None:
    for v in (1, 16, np.int64(3), np.uint8(2)):
        assert graspgmm.Planner(plain_model, max_attempts=v).max_attempts == int(v)
    for v in (0, 8, np.int32(5)):
        assert graspgmm.Planner(plain_model, backoff_steps=v).backoff_steps == int(v)


def test_dimension_lists_refuse_non_indices_as_model_errors(plain_model) -> None:
    m = plain_model
    base = (m.priors, m.means, m.covariances)
    tail = (m.mean, m.scale, "euler")
    for dims, message in (
        ([2**70, 1, 2, 3, 4, 5], "not an integer index"),
        ([0.0, 1, 2, 3, 4, 5], "not an integer index: 0.0"),
        ([-1, 1, 2, 3, 4, 5], "negative index -1"),
    ):
        with pytest.raises(graspgmm.ModelError, match=message):
            graspgmm.GmmModel(*base, dims, m.output_dims, *tail)
