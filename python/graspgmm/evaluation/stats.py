"""Summary statistics of an evaluation: rates with Wilson intervals, and timing figures."""

from __future__ import annotations

import numpy as np

from graspgmm.errors import EvaluationError

__all__ = [
    "rate_interval",
    "timing_stats",
]


def timing_stats(ns: np.ndarray) -> dict:
    """``{mean, var, p50, p99, max}`` in µs (var in µs²) of durations in nanoseconds."""
    us = np.asarray(ns, dtype=float) / 1e3
    return {
        "mean": float(us.mean()),
        "var": float(us.var()),
        "p50": float(np.percentile(us, 50)),
        "p99": float(np.percentile(us, 99)),
        "max": float(us.max()),
    }


def mean_rate(x: np.ndarray) -> float:
    return float(np.mean(x))


def rate_interval(successes: int, trials: int, confidence: float = 0.95) -> list[float] | None:
    """Wilson score interval of a success rate, ``[low, high]`` (None for no trials).

    A lift rate from 100 queries carries about ±5 points at 95% confidence, so a figure near a
    target says little on its own; the Wilson interval (scipy's ``binomtest``) stays inside
    [0, 1] and keeps its coverage at rates near 0 or 1, where the normal approximation fails.

    Parameters
    ----------
    successes, trials : int
        ``0 <= successes <= trials``.
    confidence : float
        In (0, 1).
    """
    from scipy.stats import binomtest

    successes, trials = int(successes), int(trials)
    if trials == 0:
        return None
    if not 0 <= successes <= trials:
        raise EvaluationError(f"successes must be in 0..{trials}, got {successes}")
    if not 0.0 < confidence < 1.0:
        raise EvaluationError(f"confidence must be in (0, 1), got {confidence!r}")
    ci = binomtest(successes, trials).proportion_ci(confidence, method="wilson")
    return [float(ci.low), float(ci.high)]


def rate_interval_of(x: np.ndarray) -> list[float] | None:
    """:func:`rate_interval` of a boolean array (its True entries are the successes)."""
    return rate_interval(int(np.count_nonzero(x)), len(x))
