"""``graspgmm view`` without a browser: the viewer's plans are the planner's, its colours the
check's verdicts, its ghosts the model's components, and the command's errors one line."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import urllib.request

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import graspgmm
from graspgmm.cli import main
from graspgmm.poses import mean_grasps
from graspgmm.view import COLORS, GraspViewer, ViewError, plan_status
from graspgmm.view.shapes import compose, pose_from_rpy_deg, rpy_deg_of


@pytest.fixture(scope="module")
def viewer(tiny_cylinder_model):
    with GraspViewer(tiny_cylinder_model, port=0) as v:
        yield v


def _queries(n: int, seed: int) -> np.ndarray:
    """Palm poses 2-20 cm from the origin, random orientations, shape (n, 7)."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    pos = d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(0.02, 0.2, (n, 1))
    return np.c_[pos, Rotation.random(n, random_state=seed).as_quat()]


def _same_grasp(a: graspgmm.Grasp, b: graspgmm.Grasp) -> None:
    np.testing.assert_array_equal(a.hand_pose, b.hand_pose)
    np.testing.assert_array_equal(a.joints, b.joints)
    for f in ("nearest_component", "mahalanobis", "membership", "attempts", "component"):
        assert getattr(a, f) == getattr(b, f), f
    assert a.collision_free == b.collision_free


def test_the_displayed_plan_is_the_planners(viewer, tiny_cylinder_model) -> None:
    planner = graspgmm.Planner.load(tiny_cylinder_model)
    obj = np.r_[0.05, -0.02, 0.1, Rotation.from_euler("xyz", [10, -20, 30], degrees=True).as_quat()]
    for i, hand in enumerate(_queries(8, seed=3)):
        if i == 4:  # the object moves too; the planned grasp follows it
            shown = viewer.set_object_pose(obj)
            np.testing.assert_array_equal(shown.object_pose, obj)
        shown = viewer.set_query(hand)
        assert shown is viewer.last_plan
        np.testing.assert_array_equal(shown.hand_pose, hand)
        _same_grasp(shown.grasp, planner.plan(shown.hand_pose, shown.object_pose))
        assert shown.sigma == planner.sigma
    viewer.set_object_pose([0, 0, 0, 0, 0, 0, 1])


def test_the_hand_is_coloured_by_the_check(viewer) -> None:
    seen = set()
    default = viewer.planner.sigma
    # At σ = 3 fewer queries are projected onto a mean, and some collide whatever the fallback.
    for sigma in (default, 3.0):
        viewer.set_sigma(sigma)
        for hand in _queries(80, seed=5):
            shown = viewer.set_query(hand)
            g = shown.grasp
            expected = (
                "colliding"
                if not g.collision_free
                else "fallback"
                if g.attempts > 1 or g.component != g.nearest_component
                else "free"
            )
            assert shown.status == plan_status(g) == expected
            assert tuple(viewer.plan_mesh.color) == COLORS[expected]
            seen.add(expected)
    viewer.set_sigma(default)
    assert seen == {"free", "fallback", "colliding"}, seen


def test_sigma_rebuilds_the_planner(viewer, tiny_cylinder_model) -> None:
    hand = _queries(1, seed=9)[0]
    default = graspgmm.Planner.load(tiny_cylinder_model).sigma
    shown = viewer.set_sigma(0.3)
    assert shown.sigma == viewer.planner.sigma == 0.3
    viewer.set_query(hand)
    _same_grasp(
        viewer.last_plan.grasp,
        graspgmm.Planner.load(tiny_cylinder_model, 0.3).plan(hand, shown.object_pose),
    )
    with pytest.raises(graspgmm.ConfigError):
        viewer.set_sigma(-1.0)
    assert viewer.set_sigma(default).sigma == default


def test_a_refused_pose_keeps_the_last_plan(viewer) -> None:
    before = viewer.set_query(_queries(1, seed=2)[0])
    with pytest.raises(graspgmm.QueryError):
        viewer.set_query([2e6, 0, 0, 0, 0, 0, 1])
    with pytest.raises(graspgmm.QueryError):
        viewer.set_object_pose([0, 0, 0, 0, 0, 0, 0])
    assert viewer.last_plan is before
    assert viewer.set_query(before.hand_pose).grasp.hand_pose.tolist() == (
        before.grasp.hand_pose.tolist()
    )


def test_the_ghost_toggle_adds_one_hand_per_component(viewer, tiny_cylinder_model) -> None:
    model = graspgmm.GmmModel.load(tiny_cylinder_model)
    assert viewer.show_ghosts(True) == model.n_components
    assert viewer.show_ghosts(True) == model.n_components  # not twice
    assert viewer.show_ghosts(False) == 0


def test_component_means_decode_to_palm_poses(tiny_cylinder_model) -> None:
    model = graspgmm.GmmModel.load(tiny_cylinder_model)
    assert model.orientation_encoding == "rot6"
    poses, outputs = mean_grasps(model)
    x = model.means * model.scale + model.mean  # denormalized means
    q = x[:, model.query_dims]
    np.testing.assert_array_equal(poses[:, :3], q[:, :3])
    np.testing.assert_array_equal(outputs, x[:, model.output_dims])
    # A mean's rot6 is no rotation: the ghost's is its Gram-Schmidt one (docs/model-format.md).
    a, b = q[:, 3:6], q[:, 6:9]
    c1 = a / np.linalg.norm(a, axis=1, keepdims=True)
    c2 = b - np.einsum("ij,ij->i", c1, b)[:, None] * c1
    c2 /= np.linalg.norm(c2, axis=1, keepdims=True)
    expected = np.stack([c1, c2, np.cross(c1, c2)], axis=2)
    np.testing.assert_allclose(Rotation.from_quat(poses[:, 3:]).as_matrix(), expected, atol=1e-9)


def test_pose_helpers_agree_with_scipy() -> None:
    rpy = np.array([[10.0, -35.0, 120.0], [179.0, 5.0, -90.0], [0.0, 0.0, 0.0]])
    for angles in rpy:
        pose = pose_from_rpy_deg([0.1, 0.2, 0.3], angles)
        ref = Rotation.from_euler("xyz", angles, degrees=True)
        assert np.allclose(Rotation.from_quat(pose[3:]).as_matrix(), ref.as_matrix(), atol=1e-12)
        np.testing.assert_allclose(rpy_deg_of(pose), angles, atol=1e-9)
    a, b = _queries(2, seed=1)
    ab = compose(a, b)
    ra, rb = Rotation.from_quat(a[3:]), Rotation.from_quat(b[3:])
    np.testing.assert_allclose(ab[:3], a[:3] + ra.apply(b[:3]), atol=1e-12)
    assert np.allclose((ra * rb).as_matrix(), Rotation.from_quat(ab[3:]).as_matrix(), atol=1e-12)


def _error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    return err


def test_cli_errors_are_one_line(tiny_cylinder_model, tmp_path, capsys) -> None:
    assert main(["view", str(tmp_path / "missing.json")]) == 2
    assert "no such model file" in _error_line(capsys)

    bare = tmp_path / "bare.json"
    graspgmm.GmmModel.load(tiny_cylinder_model).with_geometry(None).save(bare)
    assert main(["view", str(bare), "--port", "0"]) == 2
    assert "graspgmm fit" in _error_line(capsys)

    for sigma in ("-1", "0", "nan", "many"):
        with pytest.raises(SystemExit) as exc:
            main(["view", str(tiny_cylinder_model), "--sigma", sigma])
        assert exc.value.code == 2
        _error_line(capsys)

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        assert main(["view", str(tiny_cylinder_model), "--port", str(port)]) == 2
        assert f"127.0.0.1:{port}" in _error_line(capsys)

    assert (
        main(["view", str(tiny_cylinder_model), "--port", "0", "--host", "no-such-host.invalid"])
        == 2
    )
    assert "check --host" in _error_line(capsys)


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def test_view_serves_the_page_until_ctrl_c(tiny_cylinder_model) -> None:
    argv = [sys.executable, "-m", "graspgmm", "view", str(tiny_cylinder_model), "--port", "0"]
    # Started with SIGINT ignored, as a script's background job is: Ctrl-C still stops it.
    popen = dict(stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    with subprocess.Popen(argv, **popen, preexec_fn=_ignore_sigint) as proc:
        try:
            line = ""
            while "graspgmm view: serving" not in line:
                line = proc.stdout.readline()
                assert line, proc.stderr.read()
            url = line.split(" at ")[1].split()[0]
            with urllib.request.urlopen(url, timeout=30) as page:
                assert page.status == 200
                assert b"<html" in page.read().lower()
            proc.send_signal(signal.SIGINT)
            proc.communicate(timeout=30)
            assert proc.returncode == 0
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()


def test_a_model_without_geometry_is_refused(tiny_cylinder_model) -> None:
    with pytest.raises(ViewError, match="graspgmm fit"):
        GraspViewer(graspgmm.GmmModel.load(tiny_cylinder_model).with_geometry(None), port=0)
