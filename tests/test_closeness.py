"""Closeness measures of an evaluation: neighbour queries, continuity, variety and the
normalized hand motion, against scipy and hand-built cases."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from graspgmm.errors import EvaluationError
from graspgmm.evaluation.closeness import (
    continuity,
    distinct_grasps,
    grasp_clusters,
    neighbour_queries,
    normalized_motion,
)
from graspgmm.evaluation.queries import hand_motion


def _poses(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.c_[rng.normal(size=(n, 3)) * 0.2, Rotation.random(n, random_state=rng).as_quat()]


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31), st.floats(0.0, 0.1), st.floats(0.0, 90.0))
def test_a_neighbour_is_exactly_one_step_away(seed, step_m, step_deg):
    poses = _poses(16, seed)
    near = neighbour_queries(poses, seed, step_m, step_deg)
    dp, da = hand_motion(poses, near)
    np.testing.assert_allclose(dp, step_m, atol=1e-12)
    np.testing.assert_allclose(da, step_deg, atol=1e-5)
    # Neighbour i depends on (seed, i) alone: the first rows of a longer batch are the same.
    np.testing.assert_array_equal(neighbour_queries(poses[:5], seed, step_m, step_deg), near[:5])


def test_neighbour_steps_must_be_finite_and_non_negative():
    for step in ((-0.01, 5.0), (0.01, np.nan), (np.inf, 5.0)):
        with pytest.raises(EvaluationError, match="continuity step"):
            neighbour_queries(_poses(2, 0), 0, *step)


def test_continuity_of_known_jumps():
    a = _poses(20, 1)
    b = a.copy()
    b[:10, 0] += 0.03  # half the pairs jump 3 cm and switch their choice
    s = continuity(a, b, np.zeros(20), np.r_[np.ones(10), np.zeros(10)])
    assert s["switch_rate"] == 0.5 and s["pairs"] == 20
    assert s["position_median_m"] == pytest.approx(0.015)
    assert s["position_p95_m"] == pytest.approx(0.03)
    assert s["angle_p95_deg"] < 1e-5
    with pytest.raises(EvaluationError):
        continuity(a[:0], b[:0], [], [])


def test_distinct_grasps_counts_clusters_at_the_tolerance():
    p = _poses(1, 2)[0]
    same = np.tile(p, (5, 1))
    same[1, 3:] *= -1  # q and -q are one orientation
    same[2, 0] += 0.004  # within 5 mm
    same[3, 3:] = (Rotation.from_quat(p[3:]) * Rotation.from_euler("z", 4, degrees=True)).as_quat()
    assert distinct_grasps(same) == 1
    other = same.copy()
    other[:, 1] += np.arange(5) * 0.006  # 6 mm apart: every pose its own grasp
    assert distinct_grasps(other) == 5
    turned = np.tile(p, (3, 1))
    for i, deg in enumerate((0, 6, 12)):
        turned[i, 3:] = (
            Rotation.from_quat(p[3:]) * Rotation.from_euler("x", deg, degrees=True)
        ).as_quat()
    assert distinct_grasps(turned) == 3
    assert distinct_grasps(turned, tol_deg=7.0) == 2  # 0 leads 6; 12 is 12 from it
    assert distinct_grasps(np.empty((0, 7))) == 0


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**31))
def test_every_pose_is_near_its_leader_and_leaders_are_apart(seed):
    poses = _poses(60, seed)
    poses[:, :3] *= 0.05  # crowded, so that clusters form
    tol_m, tol_deg = 0.02, 30.0
    label = grasp_clusters(poses, tol_m, tol_deg)
    leaders = np.unique(label)
    assert (label[leaders] == leaders).all() and (label <= np.arange(60)).all()
    dp, da = hand_motion(poses, poses[label])
    assert (dp <= tol_m + 1e-12).all() and (da <= tol_deg + 1e-6).all()
    a, b = np.triu_indices(len(leaders), 1)
    dp, da = hand_motion(poses[leaders[a]], poses[leaders[b]])
    assert ((dp > tol_m) | (da > tol_deg)).all()
    assert distinct_grasps(poses, tol_m, tol_deg) == len(leaders) > 1


def test_normalized_motion_is_the_k_d_tree_distance():
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(3)
    mean, scale = rng.normal(size=7), rng.uniform(0.5, 2.0, size=7)

    def features(poses):
        return (np.asarray(poses) - mean) / scale

    train, query = _poses(50, 4), _poses(30, 5)
    dist, idx = cKDTree(features(train)).query(features(query))
    np.testing.assert_allclose(normalized_motion(features, query, train[idx]), dist, rtol=1e-12)
