"""``graspgmm bench``: the planner through Python against the gmr package (:mod:`graspgmm.bench`).

The hard timing bound is measured by the criterion benches (``cargo bench -p gmm-core``).
"""

from __future__ import annotations

import argparse

from graspgmm.argtypes import nonneg_int, positive_int

__all__ = ["HELP", "NEEDS", "add_arguments", "run"]

HELP = (
    "time the planner through Python against the gmr package (Table I model sizes); the hard "
    "timing bound is measured by `cargo bench -p gmm-core --bench planner`"
)
NEEDS = ("bench",)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``graspgmm bench`` options."""
    p.add_argument("--batch", type=positive_int, default=200_000, help="plan_batch size")
    p.add_argument(
        "--seed", type=nonneg_int, default=0, help="seed of the synthetic models and queries"
    )


def run(args: argparse.Namespace) -> int:
    """The ``graspgmm bench`` handler."""
    from graspgmm.bench import run as run_bench

    run_bench(batch_size=args.batch, seed=args.seed)
    return 0
