"""The lift pruning's cost, every grasp tested against only what the verdicts need:
`python benches/bench_lift_pruning.py MODEL [--dataset DATA] [--queries 150] [--workers 2]`.

Runs one round of the lift pruning on a fitted model twice, in the same process, on the same
held-out queries (seed ``selection.LIFT_SEED``): first as before, every planned grasp executed
with its lift test (``planned_success(lift=True)``) and the components judged from all of them;
then ``selection.prune_by_lift``, which lift-tests only as many grasps as each verdict needs.
Prints both wall times, the lift tests each ran and whether the dropped components agree (they
must: the second is exact).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import graspgmm
from graspgmm.evaluation.evaluate import find_dataset, planned_success
from graspgmm.selection import LIFT_SEED, lift_min_hold_for, prune_by_lift
from graspgmm.sim.judge import EXEC_COLUMNS, passes_criteria


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("model", type=Path)
    p.add_argument("--dataset", type=Path, default=None)
    p.add_argument("--queries", type=int, default=150)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--min-landings", type=int, default=3)
    a = p.parse_args()
    model = graspgmm.GmmModel.load(a.model)
    data = find_dataset(a.model, dict(model.metadata), a.dataset)
    bar = lift_min_hold_for(model.metadata.get("hand"))
    k = model.n_components
    opts = dict(model=model, dataset=data, queries=a.queries, seed=LIFT_SEED)

    t0 = time.perf_counter()
    every = planned_success(**opts, workers=a.workers, progress=False, lift=True)
    t_every = time.perf_counter() - t0
    pq = every["per_query"]
    comp, plan = pq["plan_component"], pq["plan"]
    held = plan[:, EXEC_COLUMNS["lift"]] > 0
    landed = np.bincount(comp, minlength=k)
    bad = (landed >= a.min_landings) & (np.bincount(comp, weights=held, minlength=k) < bar * landed)
    if bad.all():
        bad[:] = False

    t0 = time.perf_counter()
    _, record = prune_by_lift(
        model,
        data,
        a.queries,
        min_landings=a.min_landings,
        rounds=1,
        workers=a.workers,
        progress=False,
    )
    t_need = time.perf_counter() - t0
    rd = record["rounds"][0]
    good = int(passes_criteria(plan).sum())
    print(f"{a.model.name}: K = {k}, {a.queries} queries, bar {bar:g}, {a.workers} worker(s)")
    print(f"{'':24s}{'wall (s)':>10s}{'lift tests':>12s}")
    print(f"{'every grasp tested':24s}{t_every:10.1f}{good:12d}")
    print(f"{'tests the verdicts need':24s}{t_need:10.1f}{rd['lift_tests']:12d}")
    print(
        f"speed-up {t_every / t_need:.2f}x, tests {rd['lift_tests'] / max(good, 1):.0%} of all; "
        f"dropped {np.flatnonzero(bad).tolist()} vs {rd['dropped']}: "
        f"{'same' if np.flatnonzero(bad).tolist() == rd['dropped'] else 'DIFFERENT'}"
    )


if __name__ == "__main__":
    main()
