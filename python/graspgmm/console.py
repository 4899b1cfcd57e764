"""Console plumbing shared by the commands."""

from __future__ import annotations

import contextlib
import os
import sys

__all__ = [
    "stdout_to_stderr",
]


def _flush_c_stdout() -> None:
    import ctypes

    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # no C library handle: nothing buffered we can reach
        pass


@contextlib.contextmanager
def stdout_to_stderr(enabled: bool = True):
    """Context: file descriptor 1 points at stderr, so that PyBullet's banner (printed from C)
    does not land in a command's output; restored, with C's buffers flushed, on exit. With
    ``enabled=False`` nothing is redirected."""
    if not enabled:
        yield
        return
    sys.stdout.flush()
    real_stdout = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        _flush_c_stdout()
        os.dup2(real_stdout, 1)
        os.close(real_stdout)
