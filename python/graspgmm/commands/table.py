"""``graspgmm table``: Table I of the paper regenerated end to end (:mod:`graspgmm.table`)."""

from __future__ import annotations

import argparse

__all__ = ["HELP", "NEEDS", "add_arguments", "run"]

HELP = "regenerate Table I end to end (generate, fit, evaluate every row), resumable"
NEEDS = ("sim", "fit")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``graspgmm table`` options."""
    from graspgmm.table import add_arguments as table_arguments

    table_arguments(p)


def run(args: argparse.Namespace) -> int:
    """The ``graspgmm table`` handler."""
    from graspgmm.table import run_cli

    return run_cli(args)
