"""``graspgmm demo``: generate, fit, plan and render on a bundled object (:mod:`graspgmm.demo`)."""

from __future__ import annotations

import argparse

__all__ = ["HELP", "NEEDS", "add_arguments", "run"]

HELP = (
    "generate, fit, plan and render on a bundled object; writes a Markdown report "
    "(--moving: grasp a moving object, replanning at 1 kHz)"
)
NEEDS = ("sim", "fit")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``graspgmm demo`` options."""
    from graspgmm.demo import add_arguments as demo_arguments

    demo_arguments(p)


def run(args: argparse.Namespace) -> int:
    """The ``graspgmm demo`` handler."""
    from graspgmm.demo import run_cli

    return run_cli(args)
