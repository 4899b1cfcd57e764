"""Finite but extreme inputs through the Python API: every answer is finite, or the call raises
a QueryError; a NaN answer, or a grasp reported collision-free with a NaN clearance, never."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import graspgmm
from graspgmm.synthetic import random_model

# Magnitudes from subnormal to the largest double, both signs, and ordinary values.
extreme = st.one_of(
    st.floats(-1.0, 1.0),
    st.floats(min_value=1e300, max_value=1.7e308).flatmap(lambda x: st.sampled_from([x, -x])),
    st.sampled_from([5e-324, -5e-324, 1e-310, 1e6, -1e6, 1.0000001e6, 1e200, -1e200]),
)


def _planner() -> graspgmm.Planner:
    dq = 3 + graspgmm.encoding_dim("axis_angle")
    model, _ = random_model(np.random.default_rng(11), 5, dq, 2, "axis_angle")
    return graspgmm.Planner(model)


PLANNER = _planner()
DQ = 3 + graspgmm.encoding_dim("axis_angle")
XYZ = st.lists(extreme, min_size=3, max_size=3)


@settings(max_examples=300, deadline=None)
@given(hand=XYZ, obj=XYZ)
def test_extreme_positions_plan_finite_or_raise(hand, obj):
    h = np.r_[hand, 0.0, 0.0, 0.0, 1.0]
    o = np.r_[obj, 0.0, 0.0, 0.0, 1.0]
    try:
        g = PLANNER.plan(h, o)
    except graspgmm.QueryError:
        # Refused only for a position or hand-object offset beyond the documented 1e6 m.
        with np.errstate(over="ignore"):
            offset = np.abs(np.subtract(hand, obj)).max()
        assert max(np.abs(hand).max(), np.abs(obj).max(), offset) > 1e6
        return
    assert np.all(np.isfinite(g.hand_pose)) and np.all(np.isfinite(g.joints))
    assert np.isfinite(g.mahalanobis) and np.isfinite(g.membership)
    assert max(np.abs(hand).max(), np.abs(obj).max()) <= 1e6


@settings(max_examples=300, deadline=None)
@given(q=st.lists(extreme, min_size=DQ, max_size=DQ))
def test_extreme_plain_queries_plan_finite_or_raise(q):
    try:
        plan = PLANNER.plan_query(np.array(q))
    except graspgmm.QueryError:
        return
    # (query, joints, joints_cov, projected, component, distance, membership)
    for part in (plan[0], plan[1], plan[2], plan[5], plan[6]):
        assert np.all(np.isfinite(part)), plan


@pytest.mark.parametrize("x", [1e308, -1e308, 1e200, 2e6])
def test_the_issues_far_poses_are_refused(x):
    hand = np.array([x, 0, 0, 1.0, 0, 0, 0])
    obj = np.array([-x, 0, 0, 0, 0, 0, 1.0])
    with pytest.raises(graspgmm.QueryError, match="beyond"):
        PLANNER.plan(hand, obj)
    with pytest.raises(graspgmm.QueryError):
        PLANNER.plan_query(np.full(DQ, x))
