"""graspgmm.poses against scipy's rotations (a reference we did not write)."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from graspgmm import poses

seeds = st.integers(min_value=0, max_value=2**32 - 1)


def _pose(rng: np.random.Generator) -> np.ndarray:
    return np.r_[rng.normal(size=3), Rotation.random(random_state=rng).as_quat()]


@given(seeds)
def test_products_and_rotations_match_scipy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a, b = (Rotation.random(random_state=rng) for _ in range(2))
    v = rng.normal(size=3)
    q = poses.quat_mul(a.as_quat(), b.as_quat())
    assert np.allclose((Rotation.from_quat(q) * (a * b).inv()).magnitude(), 0.0, atol=1e-12)
    assert np.allclose(poses.rotate(a.as_quat(), v), a.apply(v), atol=1e-12)
    assert np.isclose(poses.angle(a.as_quat(), b.as_quat()), (b * a.inv()).magnitude(), atol=1e-9)


@given(seeds)
def test_compose_and_relative_invert_each_other(seed: int) -> None:
    rng = np.random.default_rng(seed)
    frame, pose = _pose(rng), _pose(rng)
    world = poses.compose(frame, pose)
    r = Rotation.from_quat(frame[3:])
    assert np.allclose(world[:3], frame[:3] + r.apply(pose[:3]), atol=1e-12)
    back = poses.relative(frame, world)
    assert back[6] >= 0
    same = np.allclose(back[3:], pose[3:], atol=1e-12) or np.allclose(
        back[3:], -pose[3:], atol=1e-12
    )
    assert same and np.allclose(back[:3], pose[:3], atol=1e-12)
