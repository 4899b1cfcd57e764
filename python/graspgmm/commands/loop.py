"""``graspgmm loop``: re-plan at a fixed rate while the object moves, as a controller does.

This is the core's control loop (``gmm_core::control_loop``, the Rust example runs the same
loop); it prints the planning latency's percentiles.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from graspgmm.argtypes import positive_float

__all__ = ["HELP", "NEEDS", "add_arguments", "run"]

HELP = (
    "re-plan at a fixed rate while the object moves on a conveyor, as a controller does, and "
    "print the planning latency (the core's control loop, crates/gmm-core/examples)"
)
NEEDS = ()


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``graspgmm loop`` options."""
    p.add_argument(
        "model",
        nargs="?",
        type=Path,
        help="model file (graspgmm fit); default: a synthetic model of the Barrett airplane's "
        "size (K = 55, position + axis-angle -> 1 joint)",
    )
    p.add_argument("--seconds", type=positive_float, default=3.0, help="how long to run")
    p.add_argument("--rate", type=positive_float, default=1000.0, help="ticks per second")


def run(args: argparse.Namespace) -> int:
    """The ``graspgmm loop`` handler."""
    import numpy as np

    import graspgmm

    if args.model is None:
        from graspgmm.synthetic import random_model

        print("no model file given: a synthetic model (K = 55, position + axis-angle -> 1 joint)")
        dq = 3 + graspgmm.encoding_dim("axis_angle")
        model, _ = random_model(np.random.default_rng(7), 55, dq, 1, "axis_angle")
        planner = graspgmm.Planner(model)
    else:
        planner = graspgmm.Planner.load(args.model)
    r = graspgmm.run_control_loop(planner, args.seconds, args.rate)
    lat = r["latency_ns"]

    def pct(q: float) -> int:
        return int(lat[min(int(len(lat) * q), len(lat) - 1)])

    print(
        f"{r['ticks']} plans in {r['elapsed_s']:.2f} s at {args.rate:.0f} Hz "
        f"({r['projected']} projected, {r['errors']} errors); last joints "
        f"{np.round(r['last_joints'], 4).tolist()}"
    )
    print(
        f"planning latency (ns): median {pct(0.5)}  p90 {pct(0.9)}  p99 {pct(0.99)}  "
        f"p99.9 {pct(0.999)}  max {pct(1.0)}"
    )
    return 0
