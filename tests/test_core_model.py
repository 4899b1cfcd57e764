"""The model type and its JSON file: construction, validation, round trips, bad input."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

import graspgmm
from graspgmm.synthetic import random_model


@pytest.fixture
def model() -> graspgmm.GmmModel:
    return random_model(np.random.default_rng(0), 4, 7, 1, "axis_angle")[0]


def test_parameters_read_back_as_arrays(model: graspgmm.GmmModel) -> None:
    assert model.priors.shape == (4,)
    assert model.means.shape == (4, 8)
    assert model.covariances.shape == (4, 8, 8)
    assert model.mean.shape == (8,) and model.scale.shape == (8,)
    assert model.query_dims == list(range(7)) and model.output_dims == [7]
    assert model.orientation_encoding == "axis_angle"
    assert model.metadata == {"hand": "synthetic", "object": "synthetic", "training_size": 100}
    assert model.n_components == 4 and model.n_dims == 8
    assert "K=4" in repr(model)


def test_save_load_is_exact(model: graspgmm.GmmModel, tmp_path) -> None:
    path = tmp_path / "model.json"
    model.save(path)
    back = graspgmm.GmmModel.load(path)
    assert back == model
    np.testing.assert_array_equal(back.covariances, model.covariances)
    assert graspgmm.GmmModel.from_json(model.to_json()) == model
    doc = json.loads(path.read_text())
    assert doc["schema_version"] == graspgmm.SCHEMA_VERSION == 2


def test_a_previous_format_is_refused_with_what_to_do(model: graspgmm.GmmModel, tmp_path) -> None:
    doc = json.loads(model.to_json())
    doc["schema_version"] = 1
    path = tmp_path / "old.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(graspgmm.ModelError, match=r"schema_version 1 .*refit the dataset"):
        graspgmm.GmmModel.load(path)


def test_metadata_extras_survive(tmp_path) -> None:
    rng = np.random.default_rng(1)
    m, _ = random_model(rng, 2, 6, 8, "euler")
    meta = {"hand": "icub", "training_size": 5, "bic": -12.5, "dataset_sha256": "ab" * 32}
    m2 = graspgmm.GmmModel(
        m.priors,
        m.means,
        m.covariances,
        m.query_dims,
        m.output_dims,
        m.mean,
        m.scale,
        "euler",
        meta,
    )
    m2.save(tmp_path / "m.json")
    assert graspgmm.GmmModel.load(tmp_path / "m.json").metadata == meta


def _args(model: graspgmm.GmmModel) -> dict:
    return {
        "priors": model.priors,
        "means": model.means,
        "covariances": model.covariances,
        "query_dims": model.query_dims,
        "output_dims": model.output_dims,
        "mean": model.mean,
        "scale": model.scale,
        "orientation_encoding": model.orientation_encoding,
    }


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda a: a.update(priors=a["priors"] * 2), "sum to"),
        (lambda a: a["means"].__setitem__((1, 2), np.nan), "means[1][2]"),
        (lambda a: a["covariances"].__setitem__((2, 0, 1), 9.0), "covariances[2]"),
        (lambda a: a["covariances"].__setitem__((0, 3, 3), -1.0), "covariances[0]"),
        (lambda a: a.update(covariances=a["covariances"][:, :7, :7]), "covariances"),
        (lambda a: a.update(means=a["means"][:3]), "means"),
        (lambda a: a.update(query_dims=[0, 1, 2]), "query_dims"),
        (lambda a: a.update(output_dims=[3]), "listed twice"),
        (lambda a: a.update(output_dims=[8]), "out of range"),
        (lambda a: a.update(query_dims=[-1, 0, 1, 2, 3, 4, 5]), "negative"),
        (lambda a: a["scale"].__setitem__(0, 0.0), "scale[0]"),
        (lambda a: a.update(orientation_encoding="quaternion"), "quaternion"),
        (lambda a: a.update(priors=np.zeros((0,))), "priors"),
        (lambda a: a.update(means="not an array"), "means"),
    ],
)
def test_invalid_models_raise_model_error(model, change, message) -> None:
    args = {k: (np.array(v) if isinstance(v, np.ndarray) else v) for k, v in _args(model).items()}
    change(args)
    with pytest.raises(graspgmm.ModelError, match=re.escape(message)):
        graspgmm.GmmModel(**args)


def test_model_errors_are_value_errors() -> None:
    for cls in (graspgmm.ModelError, graspgmm.QueryError, graspgmm.ConfigError):
        assert issubclass(cls, ValueError) and issubclass(cls, graspgmm.GraspGmmError)
    assert not issubclass(graspgmm.ConfigError, graspgmm.ModelError)


def test_corrupt_files(tmp_path, model) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{ this is not json")
    with pytest.raises(graspgmm.ModelError, match="malformed"):
        graspgmm.GmmModel.load(bad)
    doc = json.loads(model.to_json())
    doc["covariances"][0][0][0] = None  # what writers make of NaN
    bad.write_text(json.dumps(doc))
    with pytest.raises(graspgmm.ModelError, match=r"covariances\[0\]\[0\]\[0\]"):
        graspgmm.GmmModel.load(bad)
    doc = json.loads(model.to_json())
    doc["schema_version"] = 7
    bad.write_text(json.dumps(doc))
    with pytest.raises(graspgmm.ModelError, match="schema_version 7"):
        graspgmm.GmmModel.load(bad)
    doc = json.loads(model.to_json())
    doc["unexpected"] = 1
    bad.write_text(json.dumps(doc))
    with pytest.raises(graspgmm.ModelError, match="unexpected"):
        graspgmm.GmmModel.load(bad)
    bad.write_bytes(b"\xff\xfe\x00")
    with pytest.raises((graspgmm.ModelError, OSError)):
        graspgmm.GmmModel.load(bad)
    with pytest.raises(FileNotFoundError):
        graspgmm.GmmModel.load(tmp_path / "missing.json")
    with pytest.raises(FileNotFoundError):
        graspgmm.Planner.load(tmp_path / "missing.json")
