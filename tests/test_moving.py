"""``graspgmm demo --moving`` at a small size: the loop, the judge, the outputs, a rerun with the
same seed, and the bad input that exits 2."""

from __future__ import annotations

import json

import numpy as np
import pytest

import graspgmm
from graspgmm.cli import main
from graspgmm.moving import (
    MAX_ANGULAR_SPEED,
    MAX_LINEAR_SPEED,
    TICK,
    MovingDemoError,
    compose_pose,
    draw_motion,
    relative_pose,
    run_episode,
    run_moving,
)

SMALL = dict(trials=2, max_seconds=1.5, min_seconds=0.6, gif_frames=12, frame_size=96)


@pytest.fixture(scope="module")
def small_model(tmp_path_factory):
    """A K = 6 Barrett/ashtray model with geometry, from 600 lattice candidates (~1 min)."""
    d = tmp_path_factory.mktemp("moving")
    argv = ["generate", "--hand", "barrett", "--object", "ashtray", "--candidates", "600"]
    assert main([*argv, "--out", str(d / "ash.npz"), "--workers", "1", "--no-progress"]) == 0
    fit = ["fit", str(d / "ash.npz"), "--out", str(d / "ash.json"), "--components", "6"]
    assert main([*fit, "--landing-queries", "0", "--lift-prune-queries", "0", "--no-progress"]) == 0
    return d / "ash.json"


@pytest.fixture(scope="module")
def conveyor_runs(small_model, tmp_path_factory):
    """The small conveyor demo, run twice with the same seed into two folders."""
    outs = []
    for name in ("a", "b"):
        out = tmp_path_factory.mktemp(f"run_{name}")
        ticks = []
        run_moving(
            out, small_model, motion="conveyor", progress=False, on_tick=ticks.append, **SMALL
        )
        outs.append((out, ticks))
    return outs


def _figures(out) -> dict:
    doc = json.loads((out / "moving.json").read_text())
    doc.pop("timings")  # wall clock: the only key allowed to differ
    return doc


def test_pose_helpers_invert_each_other() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        q1, q2 = rng.normal(size=4), rng.normal(size=4)
        a = np.r_[rng.normal(size=3), q1 / np.linalg.norm(q1)]
        b = np.r_[rng.normal(size=3), q2 / np.linalg.norm(q2)]
        back = compose_pose(a, relative_pose(a, b))
        np.testing.assert_allclose(back[:3], b[:3], atol=1e-12)
        assert abs(abs(back[3:] @ b[3:]) - 1) < 1e-12


def test_motions_are_deterministic_and_as_documented() -> None:
    c = np.array([0.01, -0.02, 0.03])
    t = np.arange(0, 2001) * TICK
    conv = draw_motion("conveyor", c, 4, 1)
    np.testing.assert_array_equal(conv.poses(t), draw_motion("conveyor", c, 4, 1).poses(t))
    assert not np.array_equal(conv.poses(t), draw_motion("conveyor", c, 4, 2).poses(t))
    p = conv.poses(t)
    speed = np.linalg.norm(np.diff(p[:, :3], axis=0), axis=1) / TICK
    assert 0.1 <= speed.min() <= speed.max() <= 0.2 and abs(p[:, 2] - p[0, 2]).max() < 1e-12
    assert np.abs(p[:, 3:] - p[0, 3:]).max() < 1e-12  # no rotation on the belt
    hand = draw_motion("handover", c, 4, 1).poses(t)
    # |Ω n + ω a| with ω 30-60 and Ω 10-20 deg/s, 30° apart: 39-78 deg/s.
    dots = np.abs(np.einsum("ij,ij->i", hand[100::100, 3:], hand[:-100:100, 3:]))
    rate = np.degrees(2 * np.arccos(np.minimum(dots, 1.0))) / (100 * TICK)
    assert 35 < rate.min() and rate.max() < 80
    # The centre of mass moves on a straight line while the object turns about it.
    com_h = np.array([compose_pose(x, np.r_[c, 0, 0, 0, 1])[:3] for x in hand])
    step = np.diff(com_h, axis=0)
    np.testing.assert_allclose(step, np.broadcast_to(step[0], step.shape), atol=1e-12)
    with pytest.raises(MovingDemoError):
        draw_motion("sideways", c, 0, 0)


def test_episode_respects_the_velocity_limit(small_model) -> None:
    planner = graspgmm.Planner.load(small_model)
    t = np.arange(0, 1201) * TICK
    poses = draw_motion("handover", np.zeros(3), 1, 0).poses(t)
    hand0 = compose_pose(poses[0], np.array([0.3, 0.1, 0.2, 0, 0, 0, 1.0]))
    ep = run_episode(planner, poses, hand0, 1, min_ticks=500, record=True)
    path = ep.path[:, 7:14]
    assert len(path) == ep.ticks + 1 and len(ep.plan_ns) == ep.ticks
    dp = np.linalg.norm(np.diff(path[:, :3], axis=0), axis=1)
    assert dp.max() <= MAX_LINEAR_SPEED * TICK * (1 + 1e-9)
    dots = np.abs(np.einsum("ij,ij->i", path[1:, 3:], path[:-1, 3:]))
    assert (2 * np.arccos(np.minimum(dots, 1.0))).max() <= MAX_ANGULAR_SPEED * TICK * (1 + 1e-6)
    once = run_episode(planner, poses, hand0, None, min_ticks=500)
    assert len(once.plan_ns) == 1 and list(once.plan_ticks) == [0]
    ten = run_episode(planner, poses, hand0, 100, min_ticks=500)
    assert list(ten.plan_ticks) == list(range(0, ten.ticks, 100))


def test_the_approach_is_checked_at_every_tick(small_model) -> None:
    """``min_clearance`` is the smallest clearance of the open hand over the recorded path, by
    the core's check on the object where it is (one plan, so the joints stay those of tick 0);
    a hand that starts inside the object's hull is reported as penetrating."""
    planner = graspgmm.Planner.load(small_model)
    t = np.arange(0, 801) * TICK
    poses = draw_motion("conveyor", np.zeros(3), 2, 0).poses(t)
    for start in ([0.25, -0.1, 0.15, 0, 0, 0, 1.0], [0.0, 0.0, 0.0, 0, 0, 0, 1.0]):
        hand0 = compose_pose(poses[0], np.array(start))
        ep = run_episode(planner, poses, hand0, None, min_ticks=400, record=True)
        joints = ep.path[0, 14:]
        seen = [
            planner.check_placement(relative_pose(row[:7], row[7:14]), joints)[0]
            for row in ep.path[1:]
        ]
        assert ep.min_clearance == min(seen)
    assert ep.min_clearance < 0  # the palm at the ashtray's origin is inside it


@pytest.mark.slow
def test_moving_demo_writes_its_outputs_and_reruns_bit_for_bit(conveyor_runs) -> None:
    from PIL import Image

    (a, ticks_a), (b, ticks_b) = conveyor_runs
    for name in (
        "moving.json",
        "moving.md",
        "moving.gif",
        "moving_frames.png",
        "moving_latency.png",
    ):
        assert (a / name).stat().st_size > 500, name
    assert _figures(a) == _figures(b)
    doc = json.loads((a / "moving.json").read_text())
    with Image.open(a / "moving.gif") as gif:
        assert gif.n_frames == doc["animation"]["frames"] == SMALL["gif_frames"] + 1
        assert gif.size == (SMALL["frame_size"], SMALL["frame_size"])
    with Image.open(a / "moving_frames.png") as strip:
        assert strip.size[1] == SMALL["frame_size"] and strip.size[0] > 5 * SMALL["frame_size"]
    s = doc["strategies"]
    assert set(s) == {"1kHz", "10Hz", "once"}
    for v in s.values():
        assert v["trials"] == 2 and 0 <= v["grasped"] <= v["success"] <= 2
        lo, hi = v["grasped_ci95"]
        assert lo <= v["grasped_rate"] <= hi
    # Planning periods: one plan per tick, one per 100 ticks, one per episode.
    ticks = [t["1kHz"]["ticks"] for t in doc["per_trial"]]
    assert s["1kHz"]["plans"] == sum(ticks)
    assert s["once"]["plans"] == 2
    assert set(doc["timings"]["strategies"]["1kHz"]["plan_us"]) >= {"p50", "p99", "max"}
    report = (a / "moving.md").read_text()
    assert "replan at 1 kHz" in report and "moving.gif" in report
    # The callback sees every episode, then each judged one.
    assert len(ticks_a) == len(ticks_b) > 0
    judged = [t for t in ticks_a if t.get("judged")]
    assert len(judged) == 6 and {t["strategy"] for t in judged} == set(s)
    assert all(t["hand_pose"].shape == (7,) and t["grasp_pose"].shape == (7,) for t in ticks_a)


@pytest.mark.slow
def test_replanning_tracks_the_conveyor_better_than_one_plan(conveyor_runs) -> None:
    doc = json.loads((conveyor_runs[0][0] / "moving.json").read_text())
    s = doc["strategies"]
    assert s["1kHz"]["position_error_mm"]["max"] <= s["once"]["position_error_mm"]["median"]
    assert s["1kHz"]["position_error_mm"]["median"] <= s["10Hz"]["position_error_mm"]["median"]
    for t in doc["per_trial"]:
        assert t["1kHz"]["position_error_mm"] <= t["once"]["position_error_mm"]
        if t["1kHz"]["arrived"]:  # then it lags the belt by one tick's travel (0.2 m/s × 1 ms)
            assert t["1kHz"]["position_error_mm"] <= 0.2 + 1e-9


@pytest.mark.slow
def test_handover_runs_on_the_cli(small_model, tmp_path, capsys) -> None:
    out = tmp_path / "h"
    argv = [
        "demo",
        "--moving",
        "--motion",
        "handover",
        "--trials",
        "1",
        "--model",
        str(small_model),
    ]
    assert main([*argv, "--out", str(out), "--workers", "1", "--no-progress"]) == 0
    assert "moving.md" in capsys.readouterr().out
    doc = json.loads((out / "moving.json").read_text())
    assert doc["motion"] == "handover" and doc["per_trial"][0]["motion"]["spin_deg_s"] >= 30


def test_bad_input_exits_2_with_one_line(small_model, tmp_path, capsys) -> None:
    def fails(argv, needle):
        try:
            code = main(["demo", "--moving", *argv])
        except SystemExit as exc:  # argparse's own errors
            code = exc.code
        assert code == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and needle in err, err

    fails(["--trials", "0"], "positive integer")
    fails(["--motion", "sideways"], "invalid choice")
    fails(["--model", str(tmp_path / "none.json"), "--out", str(tmp_path / "o")], "does not exist")
    fails(["--out", str(tmp_path / "no" / "such")], "does not exist")
    bare = small_model.parent / "bare.json"  # beside its training set
    graspgmm.GmmModel.load(small_model).with_geometry(None).save(bare)
    fails(["--model", str(bare), "--out", str(tmp_path / "o")], "no geometry")
    lone = tmp_path / "lone" / "m.json"
    lone.parent.mkdir()
    graspgmm.GmmModel.load(small_model).save(lone)  # no training set next to it
    fails(["--model", str(lone), "--out", str(tmp_path / "o")], "training set")
    assert not (tmp_path / "o").exists()  # nothing written before the checks
    assert main(["demo", "--trials", "2"]) == 2
    assert "--moving" in capsys.readouterr().err
    with pytest.raises(MovingDemoError):
        run_moving(tmp_path / "o", small_model, trials=0)


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_the_viewer_follows_the_trials(small_model, tmp_path) -> None:
    """``--view``: the page shows each tick's object and hand, plans from the hand as the 1 kHz
    strategy does, and draws the strategy's target; the CLI serves it on the port asked for."""
    from graspgmm.demo import follow_in_viewer
    from graspgmm.view import GraspViewer

    states = []
    with GraspViewer(small_model, port=0) as viewer:
        show = follow_in_viewer(viewer, realtime=False)

        def on_tick(state: dict) -> None:
            show(state)
            if not state.get("judged"):
                states.append(state)

        run_moving(tmp_path / "v", small_model, progress=False, on_tick=on_tick, **SMALL)
        last = states[-1]
        assert np.array_equal(viewer.object_pose, last["object_pose"])
        assert np.array_equal(viewer.hand_pose, last["hand_pose"])
        expected = graspgmm.Planner.load(small_model).plan(last["hand_pose"], last["object_pose"])
        shown = viewer.last_plan.grasp
        assert np.array_equal(shown.hand_pose, expected.hand_pose)
        assert np.array_equal(shown.joints, expected.joints)
    assert {s["strategy"] for s in states} == {"1kHz", "10Hz", "once"}

    argv = ["demo", "--moving", "--trials", "1", "--model", str(small_model), "--view"]
    argv += ["--port", str(_free_port()), "--out", str(tmp_path / "cli"), "--workers", "1"]
    assert main([*argv, "--no-progress"]) == 0
    assert (tmp_path / "cli" / "moving.json").is_file()
