"""The core's nearest stored grasp lookup against scipy's k-d tree, frames, and bad input."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

import graspgmm
from graspgmm.evaluation.baseline import NearestGraspBaseline
from graspgmm.synthetic import random_model


def _set(seed: int, n: int, encoding: str = "rot6"):
    rng = np.random.default_rng(seed)
    dq = 3 + graspgmm.encoding_dim(encoding)
    model = random_model(rng, 3, dq, 2, encoding)[0]
    poses = np.c_[rng.normal(size=(n, 3)) * 0.2, Rotation.random(n, random_state=rng).as_quat()]
    joints = rng.uniform(0, 1, (n, 2))
    return model, poses, joints, rng


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**31), st.sampled_from(["rot6", "axis_angle", "euler"]))
def test_the_core_finds_scipys_nearest(seed, encoding):
    model, poses, joints, rng = _set(seed, 53, encoding)
    base = NearestGraspBaseline(model, poses, joints)
    queries = np.c_[
        rng.normal(size=(40, 3)) * 0.25, Rotation.random(40, random_state=rng).as_quat()
    ]
    dist, idx = cKDTree(base.features(poses)).query(base.features(queries))
    got, got_dist, got_pose = base.core.query(queries, [0, 0, 0, 0, 0, 0, 1])
    np.testing.assert_array_equal(got, idx)
    np.testing.assert_allclose(got_dist, dist, rtol=1e-9, atol=1e-12)
    # Returned poses are the stored ones (object at the origin), canonical qw >= 0.
    stored = poses[idx] * np.where(poses[idx, 6:7] < 0, [1, 1, 1, -1, -1, -1, -1], 1)
    np.testing.assert_allclose(got_pose, stored, atol=1e-15)


def test_the_lookup_works_in_the_objects_frame():
    model, poses, joints, _ = _set(1, 30)
    near = graspgmm.NearestGrasps(model, poses, joints)
    obj_rot = Rotation.from_rotvec([0.3, -0.2, 1.1])
    obj = np.r_[[0.4, -0.1, 0.2], obj_rot.as_quat()]
    hand_local = np.r_[[0.05, 0.02, 0.1], Rotation.from_rotvec([0.1, 0.5, 0.0]).as_quat()]
    hand_world = np.r_[
        obj_rot.apply(hand_local[:3]) + obj[:3],
        (obj_rot * Rotation.from_quat(hand_local[3:])).as_quat(),
    ]
    i_local, d_local, _, _ = near.lookup(hand_local, [0, 0, 0, 0, 0, 0, 1])
    i, d, pose, j = near.lookup(hand_world, obj)
    assert i == i_local and d == pytest.approx(d_local, abs=1e-12)
    np.testing.assert_array_equal(j, joints[i])
    # The stored grasp comes back placed on the moved object.
    want_p = obj_rot.apply(poses[i, :3]) + obj[:3]
    want_r = obj_rot * Rotation.from_quat(poses[i, 3:])
    np.testing.assert_allclose(pose[:3], want_p, atol=1e-12)
    assert (Rotation.from_quat(pose[3:]) * want_r.inv()).magnitude() < 1e-9
    assert len(near) == 30 and near.n_outputs == 2 and near.nbytes >= 30 * 7 * 8
    ns = near.time_lookups(np.tile(hand_world, (5, 1)), obj)
    assert ns.shape == (5,) and ns.dtype == np.int64 and (ns > 0).all()


def test_bad_sets_and_queries_raise_the_packages_errors():
    model, poses, joints, _ = _set(2, 10)
    for args, match in (
        ((poses[:, :6], joints), r"shape \(N, 7\)"),
        ((poses, joints[:, :1]), r"shape \(10, 2\)"),
        ((poses[:0], joints[:0]), r"N >= 1"),
    ):
        with pytest.raises(graspgmm.ModelError, match=match):
            graspgmm.NearestGrasps(model, *args)
    bad = joints.copy()
    bad[3, 1] = np.nan
    with pytest.raises(graspgmm.ModelError, match=r"joints\[3\]\[1\]"):
        graspgmm.NearestGrasps(model, poses, bad)
    skew = poses.copy()
    skew[4, 3:] *= 2
    with pytest.raises(graspgmm.ModelError, match=r"hand_poses\[4\]"):
        graspgmm.NearestGrasps(model, skew, joints)
    plain = random_model(np.random.default_rng(0), 2, 4, 2)[0]
    with pytest.raises(graspgmm.ModelError, match="pose model"):
        graspgmm.NearestGrasps(plain, poses, joints)
    near = graspgmm.NearestGrasps(model, poses, joints)
    with pytest.raises(graspgmm.QueryError, match="non-finite"):
        near.lookup([np.nan, 0, 0, 0, 0, 0, 1], [0, 0, 0, 0, 0, 0, 1])
    with pytest.raises(graspgmm.QueryError, match="row 1"):
        near.query([[0, 0, 0, 0, 0, 0, 1], [0, 0, 0, 0, 0, 0, 3]], [0, 0, 0, 0, 0, 0, 1])
    assert issubclass(graspgmm.QueryError, ValueError)
