"""Generation: determinism across worker counts, resume after kill -9, CLI errors."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from graspgmm.generation import GenerationError, run
from graspgmm.generation.lattice import LatticeTask, build_lattice
from graspgmm.objects import load_object

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT / "python"))


def cli(*args, **kw):
    return subprocess.run(
        [sys.executable, "-m", "graspgmm.cli", *args], env=ENV, capture_output=True, text=True, **kw
    )


def test_lattice_is_sized_and_denser_at_edges():
    obj = load_object("cuboid")
    lat = build_lattice(obj, 2000)
    assert 2000 <= len(lat.points) < 2600
    flat = build_lattice(obj, 2000, density_gain=0.0)
    assert len(np.unique(flat.points, axis=0)) == len(flat.points)
    # With the gain, lattice points near edges/corners are repeated.
    uniq, counts = np.unique(lat.points, axis=0, return_counts=True)
    assert counts.max() > 1 and len(uniq) < len(lat.points)


def test_candidates_are_reproducible_and_aimed():
    task = LatticeTask("barrett", "sphere", 1.0, 500)
    a = task.candidate(17, np.random.default_rng([5, 17]))
    b = task.candidate(17, np.random.default_rng([5, 17]))
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    from scipy.spatial.transform import Rotation

    cos = []
    for i in range(200):
        pose, spread = task.candidate(i, np.random.default_rng([0, i]))
        z = Rotation.from_quat(pose[3:]).apply([0, 0, 1])
        cos.append(np.dot(z, -pose[:3] / np.linalg.norm(pose[:3])))
        assert 0 <= spread[0] <= np.pi
    assert np.median(cos) > 0.97  # palm normals point to the centre, with a small tilt


@pytest.mark.slow
def test_same_dataset_whatever_the_worker_count(tmp_path):
    task = LatticeTask("barrett", "sphere", 1.0, 120)
    one = run(task, 120, tmp_path / "w1.npz", seed=4, workers=1, chunk_size=30, progress=False)
    run(task, 120, tmp_path / "w2.npz", seed=4, workers=2, chunk_size=30, progress=False)
    assert len(one) > 10
    assert (tmp_path / "w1.npz").read_bytes() == (tmp_path / "w2.npz").read_bytes()
    assert not (tmp_path / "w1.npz.parts").exists()
    assert one.metadata["candidates_tried"] == 120 and one.metadata["seed"] == 4
    other = run(task, 120, tmp_path / "s5.npz", seed=5, workers=1, chunk_size=30, progress=False)
    assert not np.array_equal(other.hand_pose, one.hand_pose)
    # Every stored grasp is force-closure and in the object frame around the sphere.
    assert np.all(one.epsilon > 0)
    assert np.all(np.linalg.norm(one.contact_points, axis=1) < 0.052)


@pytest.mark.slow
def test_resume_after_kill_9_gives_the_uninterrupted_dataset(tmp_path):
    args = [
        "generate",
        "--hand",
        "barrett",
        "--object",
        "sphere",
        "--candidates",
        "360",
        "--seed",
        "11",
        "--workers",
        "1",
        "--chunk-size",
        "30",
        "--no-progress",
    ]
    ref = cli(*args, "--out", str(tmp_path / "ref.npz"), timeout=300)
    assert ref.returncode == 0, ref.stderr
    out = tmp_path / "killed.npz"
    proc = subprocess.Popen(
        [sys.executable, "-m", "graspgmm.cli", *args, "--out", str(out)],
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    parts = tmp_path / "killed.npz.parts"
    deadline = time.time() + 120
    while time.time() < deadline and len(list(parts.glob("part-*.npz"))) < 3:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    n_parts = len(list(parts.glob("part-*.npz")))
    assert 3 <= n_parts < 12 and not out.exists()  # really killed mid-run
    again = cli(*args, "--out", str(out), timeout=300)
    assert again.returncode == 0, again.stderr
    assert out.read_bytes() == (tmp_path / "ref.npz").read_bytes()
    assert not parts.exists()


def test_resume_refuses_parts_of_another_run(tmp_path):
    task = LatticeTask("barrett", "sphere", 1.0, 20)
    (tmp_path / "x.npz.parts").mkdir()
    (tmp_path / "x.npz.parts" / "run.json").write_text("{}")
    with pytest.raises(GenerationError, match="different run"):
        run(task, 20, tmp_path / "x.npz", seed=0, workers=1, progress=False)


def test_runner_argument_errors(tmp_path):
    task = LatticeTask("barrett", "sphere", 1.0, 20)
    with pytest.raises(GenerationError, match="n_items"):
        run(task, 0, tmp_path / "a.npz", seed=0, workers=1)
    with pytest.raises(GenerationError, match="seed"):
        run(task, 5, tmp_path / "a.npz", seed=-1, workers=1)
    with pytest.raises(GenerationError, match="does not exist"):
        run(task, 5, tmp_path / "nope" / "a.npz", seed=0, workers=1)


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--object", "teapot"], "neither a built-in"),
        (["--object", "sphere", "--candidates", "-3"], "positive integer"),
        (["--object", "sphere", "--scale", "nan"], "positive finite"),
        (["--object", "sphere", "--hand", "shadow"], "unknown hand"),
    ],
)
def test_cli_bad_input_exits_2_with_a_message(tmp_path, extra, message):
    base = {"--hand": "barrett", "--candidates": "10", "--out": str(tmp_path / "o.npz")}
    for k, v in zip(extra[::2], extra[1::2], strict=True):
        base[k] = v
    args = ["generate", *[x for kv in base.items() for x in kv]]
    if "--object" not in base:
        args += ["--object", "sphere"]
    res = cli(*args, timeout=120)
    assert res.returncode == 2
    assert message in res.stderr
    assert "Traceback" not in res.stderr


def test_cli_help_explains_itself():
    res = cli("generate", "--help", timeout=60)
    assert res.returncode == 0
    for word in ("--candidates", "--workers", "built-in object", "resum"):
        assert word in res.stdout


@pytest.mark.slow
def test_approach_option_records_the_pose_after_the_approach():
    plain = LatticeTask("barrett", "sphere", 1.0, 300)
    moved = LatticeTask("barrett", "sphere", 1.0, 300, approach=True)
    n_plain = n_moved = 0
    for i in range(40):
        rng_a, rng_b = np.random.default_rng([1, i]), np.random.default_rng([1, i])
        start, _ = moved.candidate(i, np.random.default_rng([1, i]))
        a, b = plain.evaluate(i, rng_a), moved.evaluate(i, rng_b)
        n_plain, n_moved = n_plain + len(a), n_moved + len(b)
        for r in b:
            # Same orientation, moved along the palm normal, and closer to the sphere.
            assert abs(np.dot(r.hand_pose[3:], start[3:])) == pytest.approx(1, abs=1e-6)
            assert np.linalg.norm(r.hand_pose[:3]) <= np.linalg.norm(start[:3]) + 0.05
            assert r.epsilon > 0
    assert n_moved >= n_plain > 0
    assert moved.metadata()["approach"] is True


@pytest.mark.slow
def test_stored_grasps_replay_without_penetration(tmp_path):
    # Replaying a stored grasp in a fresh scene: nothing penetrates, the fingers touch, and
    # the same contacts give the same epsilon.
    from graspgmm import quality
    from graspgmm.sim.scene import Scene

    task = LatticeTask("barrett", "ashtray", 1.0, 80)
    ds = run(task, 80, tmp_path / "a.npz", seed=2, workers=1, chunk_size=40, progress=False)
    assert len(ds) > 5
    obj = task.object
    with Scene(task.hand, obj) as scene:
        for i in range(len(ds)):
            assert scene.place(ds.hand_pose[i], ds.joint_angles[i], margin=0.005) > -1e-4
            c = scene.contacts(merge_radius=task.merge_radius)
            np.testing.assert_allclose(c.points, ds.contacts(i)[0], atol=1e-9)
            eps = quality.ferrari_canny_l1(
                c.points, c.normals, obj.center_of_mass, obj.characteristic_radius
            )
            assert eps == pytest.approx(ds.epsilon[i], rel=1e-6)
