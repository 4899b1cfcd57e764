"""graspgmm.parallel's local pools: the same results with and without reused_pools, and the
pool kept only while the setup stays the same."""

from __future__ import annotations

import os

from graspgmm.parallel import map_unordered, reused_pools


def _pid_and_value(state: int, item: int) -> tuple[int, int]:
    return os.getpid(), state + item


def _run(setup_arg: int) -> tuple[set[int], list[int]]:
    out = list(map_unordered(_pid_and_value, range(6), workers=2, setup=int, setup_arg=setup_arg))
    return {pid for pid, _ in out}, sorted(v for _, v in out)


def test_reused_pools_keep_workers_while_the_setup_stays_the_same():
    alone_a, values = _run(10)
    alone_b, _ = _run(10)
    assert values == list(range(10, 16)) and os.getpid() not in alone_a
    assert not alone_a & alone_b  # a pool per call
    with reused_pools():
        first, v1 = _run(10)
        again, v2 = _run(10)
        with reused_pools():  # nested: the same kept pool
            inner, _ = _run(10)
        other, v3 = _run(20)
        after_other, _ = _run(20)
    assert v1 == v2 == values and v3 == list(range(20, 26))
    # A call may hand all its items to one worker, so the calls are compared by the processes
    # they saw together: three calls on fresh pools would see at least three.
    kept = first | again | inner
    assert len(kept) <= 2  # the same two worker processes
    kept_other = other | after_other
    assert len(kept_other) <= 2 and not kept_other & kept  # a new setup: a new pool, kept
    # The block's end closed the pool: a later call starts its own.
    later, _ = _run(20)
    assert not later & kept_other
