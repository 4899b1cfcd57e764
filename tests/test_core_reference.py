"""The planner against references nobody here wrote: the `gmr` package for conditioning, scipy for
Mahalanobis distances and rotations, and property tests for the paper's geometric invariants."""

from __future__ import annotations

import numpy as np
import pytest
from gmr import GMM
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from scipy.spatial.distance import mahalanobis
from scipy.spatial.transform import Rotation

import graspgmm
from graspgmm.synthetic import random_model

SHAPES = [(55, 7, 1, "axis_angle"), (40, 6, 8, "euler"), (12, 9, 2, "rot6"), (5, 4, 3, None)]


def _gmr_reference(params: dict, dq: int, q_star: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """GMR mean (eq. 14) and the paper's covariance Σ β_k² Σ̂_k (eq. 15) from gmr's conditional."""
    gmm = GMM(
        n_components=len(params["priors"]),
        priors=params["priors"],
        means=params["means"],
        covariances=params["covariances"],
    )
    cond = gmm.condition(np.arange(dq), q_star)
    mean = cond.priors @ cond.means
    cov = np.einsum("k,kij->ij", cond.priors**2, cond.covariances)
    return mean, cov


@pytest.mark.parametrize(("k", "dq", "dout", "encoding"), SHAPES)
def test_gmr_matches_gmr_package(k, dq, dout, encoding) -> None:
    rng = np.random.default_rng(k * 100 + dq)
    model, params = random_model(rng, k, dq, dout, encoding)
    planner = graspgmm.Planner(model)
    projected = 0
    for i in range(40):
        # Half the queries near a component mean (left in place), half anywhere (projected).
        if i % 2 == 0:
            q = params["means"][i % k, :dq] + 0.05 * rng.normal(size=dq)
        else:
            q = rng.normal(0.0, 4.0, dq)
        q_star, joints, cov, was_projected, _, _, _ = planner.plan_query(q)
        projected += was_projected
        mean_ref, cov_ref = _gmr_reference(params, dq, q_star)
        np.testing.assert_allclose(joints, mean_ref, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(cov, cov_ref, rtol=1e-9, atol=1e-12)
    assert 0 < projected < 40


@pytest.mark.parametrize(("k", "dq", "dout", "encoding"), SHAPES)
def test_mahalanobis_and_membership_match_scipy(k, dq, dout, encoding) -> None:
    rng = np.random.default_rng(7 + k)
    model, _ = random_model(rng, k, dq, dout, encoding)
    planner = graspgmm.Planner(model)
    means, covs = model.means[:, :dq], model.covariances[:, :dq, :dq]
    for _ in range(20):
        q = rng.normal(0.0, 2.0, dq)
        qn = (q - model.mean[:dq]) / model.scale[:dq]
        ref = np.array([mahalanobis(qn, means[c], np.linalg.inv(covs[c])) for c in range(k)])
        np.testing.assert_allclose(planner.mahalanobis(q), ref, rtol=1e-9)
        _, _, _, _, nearest, dist, membership = planner.plan_query(q)
        assert nearest == int(np.argmin(ref))
        assert dist == pytest.approx(ref.min(), rel=1e-9)
        assert membership == pytest.approx(np.exp(-0.5 * ref**2).sum(), rel=1e-9, abs=1e-300)


def _unit_quaternions(draw_vec: list[float]) -> np.ndarray:
    v = np.asarray(draw_vec, dtype=float)
    return v / np.linalg.norm(v)


quaternion = (
    st.lists(st.floats(-1.0, 1.0, allow_nan=False), min_size=4, max_size=4)
    .filter(lambda v: float(np.dot(v, v)) > 1e-2)
    .map(_unit_quaternions)
)
position = st.lists(st.floats(-0.5, 0.5, allow_nan=False), min_size=3, max_size=3).map(np.asarray)


@settings(max_examples=200, deadline=None)
@given(q=quaternion)
# Gimbal lock for Euler angles (pitch = π/2), found by a randomized run.
@example(q=_unit_quaternions([5.960464477539063e-08, 0.75, 0.0, 0.75]))
def test_encodings_round_trip_and_match_scipy(q) -> None:
    for enc in graspgmm.ENCODINGS:
        v = graspgmm.encode_orientation(q, enc)
        assert v.shape == (graspgmm.encoding_dim(enc),)
        back = graspgmm.decode_orientation(v, enc)
        # q and −q are the same rotation. Euler angles lose about half their digits at gimbal
        # lock (pitch = ±π/2, where the pitch is an arcsine of a number near 1).
        tol = 1e-7 if enc == "euler" else 1e-9
        assert min(np.abs(back - q).max(), np.abs(back + q).max()) < tol
    r = Rotation.from_quat(q)  # scipy also writes (x, y, z, w)
    np.testing.assert_allclose(
        graspgmm.encode_orientation(q, "rot6"), r.as_matrix()[:, :2].T.ravel(), atol=1e-12
    )
    rotvec = r.as_rotvec()
    angle = np.linalg.norm(rotvec)
    aa = graspgmm.encode_orientation(q, "axis_angle")
    assert aa[3] == pytest.approx(angle, abs=1e-9)
    assert np.linalg.norm(aa[:3]) == pytest.approx(1.0, abs=1e-12)
    # The axis is ambiguous at angle π, so compare rotations rather than vectors.
    np.testing.assert_allclose(
        Rotation.from_rotvec(aa[:3] * aa[3]).as_matrix(), r.as_matrix(), atol=1e-9
    )
    # Euler: roll, pitch, yaw with R = Rz Ry Rx is scipy's extrinsic "xyz".
    rpy = graspgmm.encode_orientation(q, "euler")
    np.testing.assert_allclose(
        Rotation.from_euler("xyz", rpy).as_matrix(), r.as_matrix(), atol=1e-7
    )


@settings(max_examples=100, deadline=None)
@given(v=st.lists(st.floats(-10, 10, allow_nan=False), min_size=6, max_size=6))
def test_any_vector_decodes_to_a_rotation(v) -> None:
    # Every vector is a rotation but rot6 columns that are zero or parallel: those name none.
    a, b = np.array(v[:3]), np.array(v[3:6])
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    rejection = np.linalg.norm(b / nb - a / na * np.dot(a / na, b / nb)) if na * nb > 0 else 0.0
    for enc in graspgmm.ENCODINGS:
        if enc == "rot6" and rejection <= 1e-6:
            continue  # at the threshold either answer is right; clear cases are tested below
        q = graspgmm.decode_orientation(v[: graspgmm.encoding_dim(enc)], enc)
        assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-12)
        assert q[3] >= 0.0


@pytest.mark.parametrize(
    "v", [[0.0] * 6, [1.0, 2.0, 3.0, 0.0, 0.0, 0.0], [1.0, 2.0, 3.0, -2.0, -4.0, -6.0]]
)
def test_degenerate_rot6_names_no_rotation(v) -> None:
    with pytest.raises(graspgmm.QueryError, match="rotation"):
        graspgmm.decode_orientation(np.array(v), "rot6")


def _pose(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    return np.concatenate([p, q])


def _compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ra, rb = Rotation.from_quat(a[3:]), Rotation.from_quat(b[3:])
    return np.concatenate([ra.apply(b[:3]) + a[:3], (ra * rb).as_quat()])


@pytest.fixture(scope="module", params=["axis_angle", "euler", "rot6"])
def pose_planner(request) -> graspgmm.Planner:
    model, _ = random_model(
        np.random.default_rng(3), 10, 3 + graspgmm.encoding_dim(request.param), 2, request.param
    )
    return graspgmm.Planner(model)


@settings(max_examples=60, deadline=None)
@given(hp=position, hq=quaternion, op=position, oq=quaternion, mp=position, mq=quaternion)
def test_rigid_motion_of_hand_and_object_moves_the_grasp(
    pose_planner, hp, hq, op, oq, mp, mq
) -> None:
    hand, obj, motion = _pose(hp, hq), _pose(op, oq), _pose(mp, mq)
    # The paper's encodings are discontinuous at some rotations (which is why rot6 exists):
    # rounding in the frame change can flip the encoding there, so skip those for them.
    rel = Rotation.from_quat(oq).inv() * Rotation.from_quat(hq)
    enc = pose_planner.model.orientation_encoding
    if enc == "axis_angle":
        assume(1e-6 < rel.magnitude() < np.pi - 1e-6)
    elif enc == "euler":
        rpy = rel.as_euler("xyz")
        assume(abs(np.cos(rpy[1])) > 1e-6 and np.all(np.pi - np.abs(rpy) > 1e-6))
    g1 = pose_planner.plan(hand, obj)
    g2 = pose_planner.plan(_compose(motion, hand), _compose(motion, obj))
    assert g1.projected == g2.projected
    assert g1.nearest_component == g2.nearest_component
    np.testing.assert_allclose(g2.joints, g1.joints, rtol=1e-6, atol=1e-9)
    expected = _compose(motion, g1.hand_pose)
    np.testing.assert_allclose(g2.hand_pose[:3], expected[:3], atol=1e-9)
    angle = (
        Rotation.from_quat(g2.hand_pose[3:]).inv() * Rotation.from_quat(expected[3:])
    ).magnitude()
    assert angle < 1e-6


@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 10_000), sigma=st.floats(0.3, 3.0), spread=st.floats(0.5, 20.0))
def test_projection_lands_on_sigma_boundary_on_the_segment(seed, sigma, spread) -> None:
    rng = np.random.default_rng(seed)
    model, _ = random_model(rng, 6, 5, 2)
    planner = graspgmm.Planner(model, sigma=sigma)
    q = rng.normal(0.0, spread, 5)
    q_star, _, _, projected, nearest, dist, _ = planner.plan_query(q)
    d_star = planner.mahalanobis(q_star)
    if projected:
        assert dist > sigma
        assert d_star[nearest] == pytest.approx(sigma, rel=1e-9)
        mu = model.means[nearest, :5] * model.scale[:5] + model.mean[:5]
        t = sigma / dist
        np.testing.assert_allclose(q_star, mu + t * (q - mu), rtol=1e-9, atol=1e-12)
    else:
        assert dist <= sigma
        np.testing.assert_array_equal(q_star, q)
    assert d_star.min() <= sigma * (1 + 1e-9)


def test_inside_query_is_not_moved() -> None:
    model, params = random_model(np.random.default_rng(5), 8, 7, 1, "axis_angle")
    planner = graspgmm.Planner(model)
    for c in range(8):
        q = params["means"][c, :7]
        q_star, _, _, projected, nearest, dist, _ = planner.plan_query(q)
        assert nearest == c
        assert not projected and dist < 1e-6
        np.testing.assert_array_equal(q_star, q)


def test_plan_batch_equals_single_plans() -> None:
    model, _ = random_model(np.random.default_rng(11), 20, 7, 1, "axis_angle")
    planner = graspgmm.Planner(model)
    rng = np.random.default_rng(12)
    n = 2500  # several parallel chunks
    hands = np.concatenate(
        [rng.normal(0, 0.3, (n, 3)), Rotation.random(n, random_state=1).as_quat()], axis=1
    )
    obj = np.array([0.1, -0.2, 0.05, *Rotation.from_euler("z", 0.3).as_quat()])
    batch = planner.plan_batch(hands, obj)
    assert len(batch) == n
    for i in range(0, n, 97):
        g = planner.plan(hands[i], obj)
        np.testing.assert_array_equal(batch.hand_pose[i], g.hand_pose)
        np.testing.assert_array_equal(batch.joints[i], g.joints)
        np.testing.assert_array_equal(batch.joints_cov[i], g.joints_cov)
        assert batch.projected[i] == g.projected
        assert batch.nearest_component[i] == g.nearest_component
        assert batch.mahalanobis[i] == g.mahalanobis and batch.membership[i] == g.membership
    per_row = planner.plan_batch(hands[:10], np.tile(obj, (10, 1)))
    np.testing.assert_array_equal(per_row.hand_pose, batch.hand_pose[:10])


def test_array_memory_order_does_not_change_results() -> None:
    """Fortran-ordered and strided inputs (e.g. ``x[:, [3, 4, 5]]``, ``x.T``) read row by row."""
    model, _ = random_model(np.random.default_rng(13), 8, 7, 1, "axis_angle")
    planner = graspgmm.Planner(model)
    rng = np.random.default_rng(14)
    n = 50
    hands = np.concatenate(
        [rng.normal(0, 0.3, (n, 3)), Rotation.random(n, random_state=2).as_quat()], axis=1
    )
    obj = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    fortran = np.asfortranarray(hands)
    assert not fortran.flags["C_CONTIGUOUS"]
    np.testing.assert_array_equal(
        planner.plan_batch(fortran, obj).hand_pose, planner.plan_batch(hands, obj).hand_pose
    )
    wide = rng.normal(size=(n, 9))
    rot6 = wide[:, [3, 4, 5, 6, 7, 8]]  # fancy column selection: Fortran order
    assert rot6.flags["F_CONTIGUOUS"] and not rot6.flags["C_CONTIGUOUS"]
    np.testing.assert_array_equal(
        graspgmm.decode_orientation(rot6, "rot6"),
        graspgmm.decode_orientation(np.ascontiguousarray(rot6), "rot6"),
    )
    q = Rotation.random(n, random_state=3).as_quat()
    np.testing.assert_array_equal(
        graspgmm.encode_orientation(q.T.copy().T, "rot6"), graspgmm.encode_orientation(q, "rot6")
    )


@pytest.mark.parametrize(
    ("hand", "obj", "message"),
    [
        ([0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0, 1], "length 6"),
        ([0, 0, np.nan, 0, 0, 0, 1], [0, 0, 0, 0, 0, 0, 1], "hand_pose"),
        ([0, 0, 0, 0, 0, 0, 1], [0, 0, 0, 0, 0, 0, 3.0], "norm 3"),
        ([0, 0, 0, 0, 0, 0, 1], "abc", "object_pose"),
        ([[0, 0, 0, 0, 0, 0, 1]], [0, 0, 0, 0, 0, 0, 1], "shape (7,)"),
    ],
)
def test_bad_queries_raise_query_error(pose_planner, hand, obj, message) -> None:
    with pytest.raises(graspgmm.QueryError, match=message.replace("(", r"\(").replace(")", r"\)")):
        pose_planner.plan(hand, obj)


def test_bad_batches_and_plain_models() -> None:
    model, _ = random_model(np.random.default_rng(2), 3, 7, 1, "axis_angle")
    planner = graspgmm.Planner(model)
    hands = np.tile([0, 0, 0, 0, 0, 0, 1.0], (5, 1))
    hands[3, 4] = np.inf
    with pytest.raises(graspgmm.QueryError, match="row 3"):
        planner.plan_batch(hands, [0, 0, 0, 0, 0, 0, 1])
    with pytest.raises(graspgmm.QueryError, match=r"\(N, 7\)"):
        planner.plan_batch(np.zeros((5, 6)), [0, 0, 0, 0, 0, 0, 1])
    with pytest.raises(graspgmm.QueryError, match=r"\(5, 7\)"):
        planner.plan_batch(np.tile([0, 0, 0, 0, 0, 0, 1.0], (5, 1)), np.zeros((4, 7)))
    with pytest.raises(graspgmm.QueryError, match="length 6"):
        planner.plan_query(np.zeros(6))
    plain, _ = random_model(np.random.default_rng(2), 3, 4, 1, None)
    plain_planner = graspgmm.Planner(plain)
    with pytest.raises(graspgmm.QueryError, match="plain-vector"):
        plain_planner.plan([0, 0, 0, 0, 0, 0, 1], [0, 0, 0, 0, 0, 0, 1])
    with pytest.raises(graspgmm.ConfigError, match="sigma"):
        graspgmm.Planner(plain, sigma=-1.0)
    with pytest.raises(graspgmm.QueryError, match="unknown orientation encoding"):
        graspgmm.encode_orientation([0, 0, 0, 1], "quaternion")
    with pytest.raises(graspgmm.QueryError, match="norm"):
        graspgmm.encode_orientation([0, 0, 0, 2], "rot6")


def test_models_without_outputs_still_plan() -> None:
    model, _ = random_model(np.random.default_rng(4), 3, 7, 0, "axis_angle")
    planner = graspgmm.Planner(model)
    g = planner.plan([0.1, 0, 0, 0, 0, 0, 1], [0, 0, 0, 0, 0, 0, 1])
    assert g.joints.shape == (0,) and g.joints_cov.shape == (0, 0)
    batch = planner.plan_batch(np.tile([0.1, 0, 0, 0, 0, 0, 1.0], (3000, 1)), [0, 0, 0, 0, 0, 0, 1])
    assert batch.joints.shape == (3000, 0) and batch.joints_cov.shape == (3000, 0, 0)
    np.testing.assert_array_equal(batch.hand_pose[0], g.hand_pose)
    empty = planner.plan_batch(np.zeros((0, 7)), [0, 0, 0, 0, 0, 0, 1])
    assert len(empty) == 0 and empty.hand_pose.shape == (0, 7)
