"""argparse value types shared by the subcommands, so every command words its errors alike."""

from __future__ import annotations

import argparse
import os

__all__ = [
    "add_workers",
    "fraction",
    "int_range",
    "k_range",
    "nonneg_int",
    "port_number",
    "positive_float",
    "positive_int",
    "stall_checks",
]


def positive_int(text: str) -> int:
    """An integer >= 1."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {v}")
    return v


def nonneg_int(text: str) -> int:
    """An integer >= 0."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {v}")
    return v


def int_range(lo: int, hi: int):
    """The type of an integer in ``lo..hi`` (both included); its error states that range."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected an integer in {lo}..{hi}, got {text!r}"
            ) from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"expected an integer in {lo}..{hi}, got {v}")
        return v

    parse.__name__ = f"int_range({lo}, {hi})"
    return parse


def positive_float(text: str) -> float:
    """A finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (v > 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"expected a positive finite number, got {text}")
    return v


def port_number(text: str) -> int:
    """A TCP port, 0..65535 (0: the system picks a free one)."""
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"port {port} is not in 0..65535")
    return port


def fraction(text: str) -> float:
    """A number in [0, 1]."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {text!r}") from None
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {text}")
    return v


def stall_checks(text: str) -> tuple:
    """``off`` (none) or comma-separated ``K:X``: iteration ``K >= 1``, infeasibility ``X > 0``."""
    if text.strip().lower() in ("off", "none", ""):
        return ()
    out = []
    for item in text.split(","):
        try:
            k_text, x_text = item.split(":")
            k, x = int(k_text), float(x_text)
        except ValueError:
            k, x = 0, 0.0
        if k < 1 or not (0.0 < x < float("inf")):
            raise argparse.ArgumentTypeError(
                f"expected 'off' or K:X[,K:X...] (iteration K >= 1, infeasibility X > 0), "
                f"got {text!r}"
            )
        out.append((k, x))
    return tuple(out)


def k_range(text: str) -> tuple[int, int]:
    """An inclusive range of component counts, ``LO:HI`` with ``1 <= LO <= HI``."""
    parts = text.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        lo, hi = int(parts[0]), int(parts[1])
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO:HI, e.g. 10:160, got {text!r}") from None
    if lo < 1 or hi < lo:
        raise argparse.ArgumentTypeError(f"expected 1 <= LO <= HI, got {text!r}")
    return lo, hi


def add_workers(p: argparse.ArgumentParser, what: str = "worker processes") -> None:
    """The ``--workers`` option of a command whose results do not depend on it (default: all
    cores)."""
    p.add_argument(
        "--workers",
        type=positive_int,
        default=os.cpu_count() or 1,
        help=f"{what} (default: all cores); results do not depend on it",
    )
