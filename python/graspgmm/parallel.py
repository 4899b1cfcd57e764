"""Chunks of work over workers: in this process, a pool of spawned processes, or Ray tasks.

Generation, the executions of selection and evaluation, and the EM sweep each map one function
over chunks of work with :func:`map_unordered`. A chunk's function takes the worker's state
(a PyBullet scene, a generation task) and the chunk; the state is built once per worker process
by ``setup(setup_arg)``, not once per chunk.

Where the chunks run
--------------------
- ``workers == 1``: in this process, one after another;
- ``workers > 1``: a pool of ``workers`` spawned processes (PyBullet clients must not be forked),
  started per call, or inside :func:`reused_pools` kept from call to call while the setup and
  its argument stay the same (a fit's selection makes dozens of calls; each new pool costs
  about a second of imports and scene building);
- inside :func:`ray_tasks`: every chunk is a Ray task, whatever ``workers`` says, on the local
  Ray the block started or the cluster it joined. A Ray worker process keeps the state of the
  last two setups it saw (keyed by the SHA-256 of the pickled setup and argument), so chunks
  of several objects can share a machine.

A chunk's result never depends on where it ran: the same seeds give the same outputs on one
worker, two, or Ray.
"""

from __future__ import annotations

import hashlib
import multiprocessing as mp
import os
import pickle
import threading
from collections import OrderedDict
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from graspgmm.extras import require

__all__ = [
    "ClusterError",
    "in_process",
    "map_unordered",
    "ray_cpus",
    "ray_tasks",
    "reused_pools",
    "using_ray",
]

#: Ray task retries when its worker process or node dies (Ray's own default is 3).
RAY_TASK_RETRIES = 3
#: Setups a Ray worker process keeps built, most recent first.
RAY_STATES_KEPT = 2

_RAY_ACTIVE = False  # set by ray_tasks() for the process that drives the work
_POOL_STATE: Any = None  # a pool worker's state, set once by its initializer
_RAY_STATES: OrderedDict[str, Any] = OrderedDict()  # a Ray worker's states by setup key
# Per thread (the catalogue drives objects from threads): reused_pools() depth, and the pool
# kept as (key, pool).
_LOCAL = threading.local()


class ClusterError(RuntimeError):
    """The Ray cluster could not be joined, or went away while chunks were running."""


def using_ray() -> bool:
    """Whether chunks run as Ray tasks (inside :func:`ray_tasks`)."""
    return _RAY_ACTIVE


def in_process(workers: int) -> bool:
    """Whether :func:`map_unordered` with ``workers`` runs in this process."""
    return workers <= 1 and not _RAY_ACTIVE


def ray_cpus() -> int:
    """CPUs of the Ray cluster joined by :func:`ray_tasks` (0 outside it)."""
    if not _RAY_ACTIVE:
        return 0
    import ray

    return int(ray.cluster_resources().get("CPU", 0))


@contextmanager
def ray_tasks(address: str | None = None, *, num_cpus: int | None = None) -> Iterator[None]:
    """Run every :func:`map_unordered` inside the block as Ray tasks.

    Parameters
    ----------
    address : str, optional
        A cluster to join (``ray://host:10001`` or ``host:6379``); None: ``RAY_ADDRESS`` when
        set, else a local Ray started for the block (and stopped after it).
    num_cpus : int, optional
        CPUs of the local Ray (default: the machine's).

    Raises
    ------
    graspgmm.extras.MissingExtraError
        Ray is not installed (the ``ray`` extra).
    ClusterError
        The cluster at ``address`` cannot be joined.
    """
    global _RAY_ACTIVE
    require("ray", what="running on Ray")
    import ray

    address = address or os.environ.get("RAY_ADDRESS") or None
    kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
    if address is None:
        kwargs["num_cpus"] = num_cpus
    else:
        _check_reachable(address)
    try:
        # Workers run this package from the driver's environment: a local Ray shares it, and a
        # cluster's nodes must have graspgmm installed (docs/catalog.md).
        ray.init(address=address, **kwargs)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        where = address or "a local Ray"
        raise ClusterError(f"cannot start or join {where}: {_first_line(exc)}") from None
    _RAY_ACTIVE = True
    try:
        yield
    finally:
        _RAY_ACTIVE = False
        ray.shutdown()


@contextmanager
def reused_pools() -> Iterator[None]:
    """Inside the block, :func:`map_unordered` keeps its process pool from one call to the
    next while ``workers``, ``setup`` and ``setup_arg`` stay the same (per thread); the pool
    is closed when the outermost block ends. A worker's state is built once for the block, so
    it must not depend on files that change inside it. Results are as without it."""
    depth = getattr(_LOCAL, "depth", 0)
    _LOCAL.depth = depth + 1
    try:
        yield
    finally:
        _LOCAL.depth = depth
        kept = getattr(_LOCAL, "pool", None)
        if depth == 0 and kept is not None:
            _LOCAL.pool = None
            kept[1].terminate()
            kept[1].join()


def _setup_key(setup, setup_arg) -> str:
    return hashlib.sha256(pickle.dumps((setup, setup_arg))).hexdigest()


def _kept_pool(workers: int, setup, setup_arg):
    """The thread's kept pool for this setup, started (and the previous one closed) if
    needed."""
    key = (workers, _setup_key(setup, setup_arg))
    kept = getattr(_LOCAL, "pool", None)
    if kept is not None and kept[0] == key:
        return kept[1]
    if kept is not None:
        kept[1].terminate()
        kept[1].join()
    pool = mp.get_context("spawn").Pool(
        workers, initializer=_pool_init, initargs=(setup, setup_arg)
    )
    _LOCAL.pool = (key, pool)
    return pool


def map_unordered(
    fn: Callable[[Any, Any], Any],
    items: Iterable[Any],
    *,
    workers: int = 1,
    setup: Callable[[Any], Any] | None = None,
    setup_arg: Any = None,
) -> Iterator[Any]:
    """Yield ``fn(state, item)`` for every item, in the order the chunks finish.

    Parameters
    ----------
    fn : callable
        A module-level function (workers import it by name) of the worker's state and one item.
    items : iterable
    workers : int
        Processes outside Ray (1: this one); inside :func:`ray_tasks` the cluster decides.
    setup : callable, optional
        Builds a worker's state from ``setup_arg`` (state None without it).
    setup_arg : object
        Picklable; sent once per worker process, or once per call on Ray (``ray.put``).

    Raises
    ------
    ClusterError
        On Ray, a chunk failed because its node or the whole cluster went away.
    """
    todo: Sequence[Any] = list(items)
    if not todo:
        return
    if _RAY_ACTIVE:
        yield from _map_ray(fn, todo, setup, setup_arg)
    elif workers <= 1:
        state = setup(setup_arg) if setup is not None else None
        for item in todo:
            yield fn(state, item)
    elif getattr(_LOCAL, "depth", 0) > 0:
        pool = _kept_pool(workers, setup, setup_arg)
        yield from pool.imap_unordered(_pool_call, [(fn, item) for item in todo])
    else:
        ctx = mp.get_context("spawn")  # PyBullet clients must not be forked
        with ctx.Pool(
            min(workers, len(todo)), initializer=_pool_init, initargs=(setup, setup_arg)
        ) as pool:
            yield from pool.imap_unordered(_pool_call, [(fn, item) for item in todo])


#: Seconds to wait for a cluster's port before ray.init, which would otherwise retry for minutes.
CONNECT_TIMEOUT_S = 10.0


def _check_reachable(address: str) -> None:
    """A TCP connection to ``host:port`` (``ray://host:port``), so that a wrong address fails in
    seconds; ``auto`` and addresses without a port are left to Ray."""
    import socket

    hostport = address.split("://", 1)[-1]
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        return
    try:
        socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise ClusterError(f"cannot reach the Ray cluster at {address}: {exc}") from None


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _pool_init(setup: Callable[[Any], Any] | None, setup_arg: Any) -> None:
    global _POOL_STATE
    # Workers print nothing of their own; PyBullet's C banner must not reach a --json stdout.
    os.dup2(2, 1)
    _POOL_STATE = setup(setup_arg) if setup is not None else None


def _pool_call(args: tuple) -> Any:
    fn, item = args
    return fn(_POOL_STATE, item)


def _ray_state(key: str, setup: Callable[[Any], Any] | None, setup_arg: Any) -> Any:
    if setup is None:
        return None
    if key in _RAY_STATES:
        _RAY_STATES.move_to_end(key, last=False)
        return _RAY_STATES[key]
    while len(_RAY_STATES) >= RAY_STATES_KEPT:
        _, old = _RAY_STATES.popitem()
        close = getattr(old, "close", None)
        if callable(close):
            close()  # a PyBullet scene: disconnect its physics client
    state = setup(setup_arg)
    _RAY_STATES[key] = state
    _RAY_STATES.move_to_end(key, last=False)
    return state


def _ray_chunk(fn: Callable, setup: Callable | None, setup_arg: Any, key: str, item: Any) -> Any:
    return fn(_ray_state(key, setup, setup_arg), item)


_REMOTE: Any = None


def _remote_chunk():
    global _REMOTE
    if _REMOTE is None:
        import ray

        _REMOTE = ray.remote(num_cpus=1, max_retries=RAY_TASK_RETRIES)(_ray_chunk)
    return _REMOTE


def _map_ray(fn, todo: Sequence[Any], setup, setup_arg) -> Iterator[Any]:
    import ray
    from ray.exceptions import RayError, RayTaskError

    key = _setup_key(setup, setup_arg)
    remote = _remote_chunk()
    pending: list = []
    try:
        arg_ref = ray.put(setup_arg)
        pending = [remote.remote(fn, setup, arg_ref, key, item) for item in todo]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            try:
                result = ray.get(done[0])
            except RayTaskError as exc:
                cause = exc.cause
                if isinstance(cause, Exception):
                    raise cause from None  # the chunk's own error (bad input), as itself
                raise ClusterError(f"a Ray chunk failed: {_first_line(exc)}") from None
            yield result
    except (RayError, ConnectionError) as exc:
        raise ClusterError(
            f"Ray lost a chunk (a node or the cluster went away): {_first_line(exc)}"
        ) from None
    finally:
        for ref in pending:  # an error, or a consumer that stopped early
            try:
                ray.cancel(ref)
            except (RayError, ConnectionError, ValueError):
                pass  # the cluster is gone: nothing left to cancel
