"""graspgmm.CatalogPlanner: many objects' planners behind one name."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import graspgmm
from graspgmm.synthetic import random_model


def _planners(n: int, dout: int = 2) -> dict[str, graspgmm.Planner]:
    rng = np.random.default_rng(11)
    return {
        f"object{i}": graspgmm.Planner(random_model(rng, 6, 9, dout, "rot6")[0]) for i in range(n)
    }


def _poses(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    quat = Rotation.random(n, random_state=seed).as_quat()
    return np.c_[rng.normal(0, 0.3, (n, 3)), quat]


def test_plans_are_each_objects_own_planners() -> None:
    planners = _planners(4)
    catalog = graspgmm.CatalogPlanner(planners)
    assert catalog.names == list(planners) and len(catalog) == 4
    assert "object2" in catalog and "object9" not in catalog
    hands, objects = _poses(30, 1), _poses(30, 2)
    names = [f"object{i % 4}" for i in range(30)]
    batch = catalog.plan_batch(hands, names, objects)
    for i, (h, name, o) in enumerate(zip(hands, names, objects, strict=True)):
        own = planners[name].plan(h, o)
        got = catalog.plan(h, name, o)
        np.testing.assert_array_equal(got.hand_pose, own.hand_pose)
        np.testing.assert_array_equal(got.joints, own.joints)
        assert got.nearest_component == own.nearest_component
        np.testing.assert_array_equal(batch.hand_pose[i], own.hand_pose)
        np.testing.assert_array_equal(batch.joints[i], own.joints)


def test_load_reads_model_files_and_names_the_bad_one(tmp_path) -> None:
    paths = {}
    for name, planner in _planners(3).items():
        paths[name] = tmp_path / f"{name}.json"
        planner.model.save(paths[name])
    catalog = graspgmm.CatalogPlanner.load(paths)
    h, o = _poses(1, 3)[0], _poses(1, 4)[0]
    own = graspgmm.Planner.load(paths["object1"]).plan(h, o)
    np.testing.assert_array_equal(catalog.plan(h, "object1", o).hand_pose, own.hand_pose)
    with pytest.raises(OSError, match="`ghost`"):
        graspgmm.CatalogPlanner.load({**paths, "ghost": tmp_path / "none.json"})
    (tmp_path / "bad.json").write_text('{"schema_version": 1}')
    with pytest.raises(graspgmm.ModelError, match="`broken`"):
        graspgmm.CatalogPlanner.load({**paths, "broken": tmp_path / "bad.json"})


def test_bad_catalogues_and_queries_are_errors() -> None:
    planners = _planners(2)
    for bad, match in [
        ({}, "at least one"),
        ({"": planners["object0"]}, "empty"),
        ({"a": planners["object0"], "b": "planner"}, "not a Planner"),
        ({"a": planners["object0"], **{"b": _planners(1, dout=3)["object0"]}}, "one hand"),
    ]:
        with pytest.raises(graspgmm.ModelError, match=match):
            graspgmm.CatalogPlanner(bad)
    catalog = graspgmm.CatalogPlanner(planners)
    h = _poses(3, 5)
    with pytest.raises(graspgmm.QueryError, match="no object `cup`"):
        catalog.plan(h[0], "cup", h[1])
    with pytest.raises(graspgmm.QueryError, match="row 1: the catalogue has no object `cup`"):
        catalog.plan_batch(h, ["object0", "cup", "object1"], h[0])
    with pytest.raises(graspgmm.QueryError, match="`object1`"):
        catalog.plan(np.r_[h[0, :6], 3.0], "object1", h[1])
    with pytest.raises(graspgmm.QueryError):
        catalog.plan_batch(h, ["object0"], h[0])
    assert issubclass(graspgmm.QueryError, ValueError)
