"""Loading and planning a catalogue of models: `python benches/bench_catalog.py [--model FILE]
[--copies 1000]`.

Writes ``--copies`` model files (copies of ``--model``, else a synthetic rot6 model of K = 60
and 4 outputs, the Barrett's sizes) into a temporary folder, then prints the wall time of
``CatalogPlanner.load`` (best of 3) and the median time of single ``plan`` calls through the
catalogue against the same model's own ``Planner.plan``, measured in the same run.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

import graspgmm
from graspgmm.synthetic import random_model


def _median_ns(call, hands, objects) -> float:
    times = np.empty(len(hands))
    for i, (h, o) in enumerate(zip(hands, objects, strict=True)):
        t = time.perf_counter_ns()
        call(h, o)
        times[i] = time.perf_counter_ns() - t
    return float(np.median(times))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", type=Path, default=None, help="model file to copy")
    p.add_argument("--copies", type=int, default=1000)
    p.add_argument("--plans", type=int, default=20000)
    args = p.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="graspgmm-catalog-"))
    try:
        src = args.model
        if src is None:
            src = tmp / "model.json"
            random_model(np.random.default_rng(0), 60, 9, 4, "rot6")[0].save(src)
        paths = {}
        for i in range(args.copies):
            paths[f"object{i:05d}"] = tmp / f"object{i:05d}.json"
            shutil.copyfile(src, paths[f"object{i:05d}"])
        size = src.stat().st_size
        loads = []
        for _ in range(3):
            t = time.perf_counter()
            catalog = graspgmm.CatalogPlanner.load(paths)
            loads.append(time.perf_counter() - t)
        print(
            f"CatalogPlanner.load: {args.copies} models of {size / 1e3:.0f} kB: "
            f"{min(loads):.3f} s (best of 3; {min(loads) / args.copies * 1e6:.0f} µs per model)"
        )
        rng = np.random.default_rng(1)
        hands = np.c_[rng.normal(0, 0.3, (args.plans, 3)), Rotation.random(args.plans, 2).as_quat()]
        objects = np.tile([0.0, 0, 0, 0, 0, 0, 1], (args.plans, 1))
        names = list(paths)
        own = graspgmm.Planner.load(src)
        own_ns = _median_ns(own.plan, hands, objects)
        name = names[len(names) // 2]
        cat_ns = _median_ns(lambda h, o: catalog.plan(h, name, o), hands, objects)
        print(
            f"plan through Python, median of {args.plans}: catalogue {cat_ns / 1e3:.2f} µs, "
            f"the model's own Planner {own_ns / 1e3:.2f} µs (ratio {cat_ns / own_ns:.2f})"
        )
    finally:
        shutil.rmtree(tmp)


if __name__ == "__main__":
    main()
