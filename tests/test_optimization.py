"""The iCub grasp NLP: derivatives, solves that pass the independent check, determinism."""

import subprocess
import sys

import numpy as np
import pytest

from graspgmm.generation.multistart import distinct_optima, initial_guess
from graspgmm.generation.nlp import IPOPT_INSTALL_HINT, GraspNLP, NlpSettings
from graspgmm.generation.optimization import ICubOptimizationTask, parse_object
from graspgmm.hands.icub import ICubHand
from graspgmm.superquadric import cuboid, cylinder


@pytest.fixture(scope="module")
def hand():
    return ICubHand()


@pytest.mark.parametrize(
    ("make", "settings"),
    [(cylinder, NlpSettings()), (cuboid, NlpSettings(palm_cone_deg=20.0))],
)
def test_jacobian_and_gradient_vs_finite_differences(hand, make, settings):
    obj = make()
    nlp = GraspNLP(hand, obj, settings)
    rng = np.random.default_rng(5)
    x = initial_guess(hand, obj, rng)
    x[3:7] += rng.normal(size=4) * 0.05
    nlp.start_direction = np.array([0.6, 0.0, 0.8])
    pattern = np.zeros((nlp.n_cons, x.size), dtype=bool)
    pattern[nlp.jacobianstructure()] = True
    jac = nlp.dense_jacobian(x)
    h = 1e-6
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        fd = (nlp.constraints(x + e) - nlp.constraints(x - e)) / (2 * h)
        np.testing.assert_allclose(jac[:, i], fd, rtol=1e-4, atol=1e-4)
        assert not np.any((np.abs(fd) > 1e-6) & ~pattern[:, i])  # the declared sparsity
        fdo = (nlp.objective(x + e) - nlp.objective(x - e)) / (2 * h)
        np.testing.assert_allclose(nlp.gradient(x)[i], fdo, rtol=1e-5, atol=1e-6)


@pytest.mark.slow
def test_solves_converge_and_pass_check_deterministically():
    task = ICubOptimizationTask("cylinder", record_all=True)
    recs = [task.evaluate(i, np.random.default_rng([0, i]))[0] for i in range(6)]
    conv = [r.extras["converged"] for r in recs]
    ver = [r for r in recs if r.extras["verified"] == 1.0]
    assert sum(conv) >= 4
    assert len(ver) >= 2
    for r in ver:
        assert r.extras["penetration"] <= 1e-3
        assert r.extras["max_fingertip_gap"] <= 2e-3
        assert r.epsilon > 0
        assert np.isclose(np.linalg.norm(r.hand_pose[3:]), 1.0)
    again = task.evaluate(0, np.random.default_rng([0, 0]))[0]
    np.testing.assert_array_equal(again.hand_pose, recs[0].hand_pose)
    np.testing.assert_array_equal(again.joints, recs[0].joints)


def test_missing_ipopt_message(tmp_path):
    # A cyipopt that cannot be imported (shadowed by a broken module) gives the hint.
    (tmp_path / "cyipopt.py").write_text("raise ImportError('libipopt.so not found')\n")
    code = (
        "from graspgmm.generation.nlp import import_cyipopt, IpoptMissingError\n"
        "try:\n    import_cyipopt()\nexcept IpoptMissingError as e:\n    print(e)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={"PYTHONPATH": f"{tmp_path}:python", "PATH": ""},
        check=True,
    )
    assert "coinor-libipopt-dev" in out.stdout and "pip install cyipopt" in out.stdout
    assert IPOPT_INSTALL_HINT.splitlines()[0] in out.stdout


def test_parse_object():
    assert parse_object("cuboid").name == "cuboid"
    sq = parse_object("sq:0.02,0.02,0.03,0.5,1.0")
    assert sq.a3 == 0.03
    with pytest.raises(ValueError, match="sq:a1"):
        parse_object("sphere")


def test_cli_without_ipopt_says_what_to_install(tmp_path):
    (tmp_path / "cyipopt.py").write_text("raise ImportError('libipopt.so.3: cannot open')\n")
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "graspgmm.cli",
            "generate",
            "--hand",
            "icub",
            "--object",
            "cylinder",
            "--starts",
            "3",
            "--out",
            str(tmp_path / "x.npz"),
        ],
        capture_output=True,
        text=True,
        env={"PYTHONPATH": f"{tmp_path}:python", "PATH": ""},
        check=False,
    )
    assert out.returncode == 3
    assert "Traceback" not in out.stderr
    assert "coinor-libipopt-dev" in out.stderr and "pip install cyipopt" in out.stderr


@pytest.mark.slow
def test_runner_results_do_not_depend_on_workers(tmp_path):
    from graspgmm.generation.runner import run

    task = ICubOptimizationTask("cuboid")
    a = run(task, 4, tmp_path / "a.npz", 7, 1, chunk_size=2, progress=False)
    b = run(task, 4, tmp_path / "b.npz", 7, 2, chunk_size=2, progress=False)
    assert len(a) == len(b) and len(a) > 0
    # the archives are byte-identical; only the timing sidecars differ
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    assert (tmp_path / "a.timings.json").is_file()
    assert len(a.extras["solve_time"]) == len(a)
    np.testing.assert_array_equal(a.hand_pose, b.hand_pose)
    np.testing.assert_array_equal(a.joints, b.joints)
    np.testing.assert_array_equal(a.epsilon, b.epsilon)
    assert a.metadata["hand"] == "icub" and a.joints.shape[1] == 8


def test_check_rejects_interpenetrating_fingers():
    """The independent check asks PyBullet for finger-finger distances (not the palm's hull)."""
    task = ICubOptimizationTask("cylinder")
    x = np.zeros(33)
    x[:3], x[3:7] = [0.5, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]  # far from the object
    # thumb and index fingertips through each other (PyBullet: about 17 mm deep)
    x[7:15] = [-0.523, 1.143, 0.544, 1.649, 1.086, 0.697, 0.544, 0.111]
    check = task.verify(x)
    assert check["finger_penetration"] > 0.01 and not check["ok"]
    x[7:15] = task.hand.lower  # the open hand: no finger touches another
    assert task.verify(x)["finger_penetration"] == 0.0


def test_distinct_optima_count_symmetric_copies_once():
    from scipy.spatial.transform import Rotation

    obj = cylinder()
    rng = np.random.default_rng(0)
    base = Rotation.from_rotvec(rng.normal(size=3))
    p0 = np.array([0.06, 0.0, 0.02])
    turns = Rotation.from_rotvec(np.outer(np.linspace(0, 2 * np.pi, 7)[:-1], [0, 0, 1]))
    # six copies of one grasp about the axis, and a seventh copy upside down (half turn
    # about x); an eighth grasp with other joints
    rots = [t * base for t in turns] + [Rotation.from_rotvec([np.pi, 0, 0]) * base]
    pos = [t.apply(p0) for t in turns] + [Rotation.from_rotvec([np.pi, 0, 0]).apply(p0)]
    pose = np.array([np.r_[p, r.as_quat()] for p, r in zip(pos, rots, strict=True)])
    joints = np.zeros((7, 8))
    pose, joints = np.vstack([pose, pose[:1]]), np.vstack([joints, np.full((1, 8), 0.5)])
    assert distinct_optima(pose, joints, obj).max() + 1 == 2
    assert distinct_optima(pose, joints).max() + 1 == 8


@pytest.mark.slow
def test_stall_checks_stop_an_infeasible_start_and_leave_a_converging_one(hand):
    """Cuboid start 4 (seed 0) is still infeasible at iteration 40 and would run to max_iter."""
    obj = cuboid()
    checks = NlpSettings().stall_checks
    assert checks == ((40, 1.0), (100, 0.01))
    on, off = GraspNLP(hand, obj), GraspNLP(hand, obj, NlpSettings(stall_checks=()))

    def x0(i):
        return initial_guess(hand, obj, np.random.default_rng([0, i]))

    stalled = on.solve(x0(4))
    assert stalled["stalled"] and stalled["status"] == 5  # IPOPT's User_Requested_Stop
    assert not stalled["converged"] and stalled["iterations"] == 40
    assert on._best_inf_pr > 1.0
    full = off.solve(x0(4))
    assert not full["stalled"] and full["status"] == -1  # Maximum_Iterations_Exceeded
    assert full["iterations"] == NlpSettings().max_iter
    # start 0 converges in 71 iterations: the checks do not touch it
    a, b = on.solve(x0(0)), off.solve(x0(0))
    assert a["converged"] and not a["stalled"] and a["status"] == b["status"]
    assert a["iterations"] == b["iterations"] > checks[0][0]  # past the first check
    np.testing.assert_array_equal(a["x"], b["x"])


def test_stall_checks_argument():
    import argparse

    from graspgmm.argtypes import stall_checks

    assert stall_checks("40:1,100:0.01") == ((40, 1.0), (100, 0.01))
    assert stall_checks("off") == ()
    for bad in ("40", "0:1", "40:-1", "40:1,"):
        with pytest.raises(argparse.ArgumentTypeError, match="K:X"):
            stall_checks(bad)
