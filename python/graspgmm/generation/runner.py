"""Generic grasp-generation runner: work items, per-item seeds, workers, resume, progress.

A *task* is a picklable object with

* ``metadata() -> dict``: JSON-serialisable description of the run (hand, object, parameters);
  it goes into the dataset and also identifies the run for resuming;
* ``n_out``, ``n_all``: the joint column counts of its records;
* ``evaluate(i: int, rng: numpy.random.Generator) -> list[GraspRecord]``: evaluate work item
  ``i`` (e.g. one lattice candidate or one optimiser start) with its own generator.

Item ``i`` always gets ``numpy.random.default_rng([seed, i])``, so results do not depend on the
number of workers or on the order in which chunks run. Items are grouped into chunks of fixed
size; each finished chunk is written atomically to ``<out>.parts/part-<chunk>.npz``. A run
killed at any moment (even ``kill -9``) and started again with the same arguments skips the
finished chunks, and the final file, assembled in item order, is byte-identical to that of an
uninterrupted run. The parts folder is removed once the dataset is written.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

import numpy as np

from graspgmm.dataset import FORMAT_VERSION, GraspDataset, timings_path
from graspgmm.outputs import OutputPathError, check_dir, check_file, write_text
from graspgmm.parallel import map_unordered

__all__ = ["DEFAULT_CHUNK", "GenerationError", "check_outputs", "run"]

#: Items per chunk (part file). Fixed, so that resuming never depends on the worker count.
DEFAULT_CHUNK = 100
GENERATOR_VERSION = "graspgmm-generation-1"


class GenerationError(ValueError):
    """Bad arguments to a generation run, or a parts folder from a different run."""


def _task_state(task):
    return task


def _run_chunk(task, args: tuple) -> tuple[int, int, GraspDataset]:
    # The worker returns the part and this process writes it: on Ray, workers run on other
    # machines than the parts folder.
    chunk, start, stop, seed, base_meta = args
    records = []
    for i in range(start, stop):
        records.extend(task.evaluate(i, np.random.default_rng([seed, i])))
    meta = dict(base_meta, chunk=chunk, items=[start, stop])
    return chunk, stop - start, GraspDataset.from_records(records, meta, task.n_out, task.n_all)


def check_outputs(out_path: str | os.PathLike) -> Path:
    """Check, before any work, that a run can write ``out_path``, its parts folder and its
    timing sidecar; returns ``out_path`` as a Path.

    Raises
    ------
    GenerationError
        When the dataset's folder is missing or read-only, or one of the three paths is of the
        wrong kind (a folder where a file goes, or the reverse).
    """
    try:
        out_path = check_file(out_path, "dataset")
        check_dir(out_path.with_name(out_path.name + ".parts"), "parts folder")
        check_file(timings_path(out_path), "timing sidecar")
    except OutputPathError as exc:
        raise GenerationError(str(exc)) from None
    return out_path


def run(
    task,
    n_items: int,
    out_path: str | os.PathLike,
    seed: int,
    workers: int | None = None,
    *,
    chunk_size: int = DEFAULT_CHUNK,
    progress: bool = True,
    desc: str = "generate",
) -> GraspDataset:
    """Evaluate ``n_items`` work items of ``task`` and write the dataset to ``out_path``.

    Parameters
    ----------
    task : object
        See the module docstring.
    n_items : int
        Number of work items (candidates, starts), > 0.
    out_path : path
        Dataset file to write (``.npz``); its sibling ``<name>.parts/`` holds the chunks.
    seed : int
        Run seed, >= 0.
    workers : int, optional
        Worker processes (default: all cores). 1 runs in this process; inside
        :func:`graspgmm.parallel.ray_tasks` the chunks are Ray tasks.
    chunk_size : int
        Items per part file.
    progress : bool
        Show a tqdm bar with grasps found and the rate.
    desc : str
        Progress-bar label.

    Returns
    -------
    GraspDataset
        The assembled dataset (also written to ``out_path``).
    """
    if not isinstance(n_items, int | np.integer) or n_items <= 0:
        raise GenerationError(f"n_items must be a positive integer, got {n_items!r}")
    if not isinstance(seed, int | np.integer) or seed < 0:
        raise GenerationError(f"seed must be a non-negative integer, got {seed!r}")
    workers = os.cpu_count() or 1 if workers is None else workers
    if not isinstance(workers, int) or workers < 1:
        raise GenerationError(f"workers must be a positive integer, got {workers!r}")
    if chunk_size < 1:
        raise GenerationError("chunk_size must be >= 1")
    out_path = check_outputs(out_path)
    from tqdm import tqdm

    base_meta = dict(task.metadata())
    base_meta.update(
        seed=int(seed),
        candidates_tried=int(n_items),
        format_version=FORMAT_VERSION,
        generator_version=GENERATOR_VERSION,
    )
    parts_dir = out_path.with_name(out_path.name + ".parts")
    run_id = json.dumps(dict(base_meta, chunk_size=int(chunk_size)), sort_keys=True)
    parts_dir.mkdir(exist_ok=True)
    id_file = parts_dir / "run.json"
    if id_file.is_file():
        if id_file.read_text() != run_id:
            raise GenerationError(
                f"{parts_dir} holds parts of a different run; delete it or use the same arguments"
            )
    else:
        write_text(id_file, run_id)

    n_chunks = (n_items + chunk_size - 1) // chunk_size
    bounds = [(c, c * chunk_size, min(n_items, (c + 1) * chunk_size)) for c in range(n_chunks)]
    done_items = found = 0
    todo = []
    for c, a, b in bounds:
        part = parts_dir / f"part-{c:06d}.npz"
        if part.is_file():
            done_items += b - a
            found += len(GraspDataset.load(part))
        else:
            todo.append((c, a, b, int(seed), base_meta))

    bar = tqdm(
        total=n_items,
        initial=done_items,
        desc=desc,
        unit="cand",
        disable=not progress,
        dynamic_ncols=True,
    )
    t0, new_items = time.perf_counter(), 0

    def advance(n_done: int, n_found: int) -> None:
        nonlocal found, new_items
        found += n_found
        new_items += n_done
        rate = new_items / max(time.perf_counter() - t0, 1e-9)
        bar.set_postfix(grasps=found, rate=f"{rate:.0f}/s")
        bar.update(n_done)

    try:
        chunks = map_unordered(_run_chunk, todo, workers=workers, setup=_task_state, setup_arg=task)
        for chunk, n_done, part in chunks:
            part.save(parts_dir / f"part-{chunk:06d}.npz")
            advance(n_done, len(part))
    finally:
        bar.close()

    parts = [GraspDataset.load(parts_dir / f"part-{c:06d}.npz") for c, _, _ in bounds]
    dataset = GraspDataset.concatenate(parts, base_meta)
    dataset.save(out_path)
    shutil.rmtree(parts_dir, ignore_errors=True)
    return dataset
