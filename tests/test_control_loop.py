"""The core's fixed-rate re-planning loop through Python (graspgmm.run_control_loop) and the
`graspgmm loop` command that make demo runs on the model the demo fitted."""

from __future__ import annotations

import numpy as np
import pytest

import graspgmm
from graspgmm import cli
from graspgmm.synthetic import random_model


def _planner() -> graspgmm.Planner:
    dq = 3 + graspgmm.encoding_dim("axis_angle")
    model, _ = random_model(np.random.default_rng(3), 6, dq, 2, "axis_angle")
    return graspgmm.Planner(model)


def _conveyor(t: float) -> tuple[np.ndarray, np.ndarray]:
    # gmm_core::control_loop::conveyor, written again here as the reference.
    s, c = np.sin(0.25 * t), np.cos(0.25 * t)
    obj = np.array([0.2 * np.sin(0.5 * t), 0.05 * t, 0.0, 0.0, 0.0, s, c])
    hand = np.array([0.0, 0.05 * t, 0.35 - 0.02 * t, 1.0, 0.0, 0.0, 0.0])
    return hand, obj


def test_one_plan_per_tick_and_the_last_is_the_planners():
    planner = _planner()
    r = graspgmm.run_control_loop(planner, seconds=0.01, rate=1000.0)
    assert r["ticks"] == 10 and r["errors"] == 0
    lat = r["latency_ns"]
    assert lat.dtype == np.uint64 and lat.shape == (10,)
    assert np.all(np.diff(lat.astype(np.int64)) >= 0)
    assert r["elapsed_s"] >= 0.009
    hand, obj = _conveyor(9 / 1000.0)
    np.testing.assert_array_equal(r["last_joints"], planner.plan(hand, obj).joints)
    projected = sum(planner.plan(*_conveyor(i / 1000.0)).projected for i in range(10))
    assert r["projected"] == projected


@pytest.mark.parametrize(
    ("seconds", "rate"), [(0.0, 1000.0), (1.0, -5.0), (np.nan, 1.0), (1e6, 1e6)]
)
def test_bad_loop_settings_raise_query_error(seconds, rate):
    with pytest.raises(graspgmm.QueryError, match="control loop"):
        graspgmm.run_control_loop(_planner(), seconds=seconds, rate=rate)


def test_loop_command_prints_the_latency(tmp_path, capsys):
    path = tmp_path / "model.json"
    _planner().model.save(path)
    assert cli.main(["loop", str(path), "--seconds", "0.02", "--rate", "500"]) == 0
    out = capsys.readouterr().out
    assert "10 plans in" in out and "0 errors" in out and "planning latency (ns): median" in out


def test_loop_command_refuses_a_bad_rate_in_one_line(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["loop", "--rate", "0"])
    assert exc.value.code == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
