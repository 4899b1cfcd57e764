"""Why checked plans still collide in PyBullet: the planner's verdict against the judge's.

For the queries of ``graspgmm evaluate MODEL --queries N --seed S`` (the same sampler, planner
and placement), plan with the geometry check, place each planned hand in PyBullet as the
evaluator does (open hand, before closing) and, for every placement that PyBullet finds
penetrating by more than the judge's 1 mm, report which links penetrate and by how much, the
core's own clearance of that placement, its verdict (``collision_free``) and its tries.

    python benches/diagnose_collisions.py MODEL [--dataset DATA] [--queries 1000] [--seed 0]
                                          [--max-attempts 4] [--json OUT]

Placement only (no finger closing, no force closure): about 5 ms per Barrett query.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np

import graspgmm
from graspgmm import evaluation as ev


def diagnose(
    model_path: Path, dataset: Path | None, queries: int, seed: int, max_attempts: int = 4
) -> dict:
    """Per-query planner verdicts and PyBullet link penetrations (see the module docstring)."""
    if dataset is None:  # a graspgmm table folder: DIR/models/<row>.json, DIR/data/<row>.npz
        guess = model_path.parent.parent / "data" / f"{model_path.stem}.npz"
        dataset = guess if guess.is_file() else None
    model, _meta, ds, _ = ev._load_inputs(model_path, dataset, None)
    (model,) = ev._with_geometry([model], ds.metadata, True)
    planner = ev._make_planner(model, 1.0, True, max_attempts, ev.DEFAULT_MAX_PENETRATION, 0)
    spec = ev.ExecutorSpec.from_metadata(ds.metadata, ev.DEFAULT_MAX_PENETRATION)
    ex = ev.Executor(spec)
    q_poses, _ = ev.sample_queries(ex.obj, queries, seed)
    batch, p_pose, p_joints = ev._plan(planner, q_poses)
    free = np.asarray(batch.collision_free, dtype=bool)
    core_clear = np.asarray(batch.clearance, dtype=float)
    attempts = np.asarray(batch.attempts, dtype=int)
    scene, hand = ex.scene, ex.hand
    lo, hi = ex.out_lo, ex.out_hi
    judge = spec.max_penetration
    rows = []
    for i in range(queries):
        q0 = hand.pregrasp_joints(np.clip(p_joints[i], lo, hi))
        clear = scene.place(p_pose[i], q0, margin=judge)
        if clear >= -judge:
            continue
        per_link = scene.near_link_distances(0.0)
        links = {
            scene._link_name.get(li, str(li)): round(float(d) * 1e3, 3)
            for li, d in sorted(per_link.items(), key=lambda kv: kv[1])
            if d < -judge
        }
        core_at = planner.check_placement(p_pose[i], p_joints[i])[0]
        rows.append(
            {
                "query": i,
                "pybullet_clearance_mm": float(clear) * 1e3,
                "penetrating_links_mm": links,
                "core_clearance_mm": float(core_clear[i]) * 1e3,
                "core_check_placement_mm": float(core_at) * 1e3,
                "core_collision_free": bool(free[i]),
                "attempts": int(attempts[i]),
            }
        )
    ex.scene.close()
    believed_free = [r for r in rows if r["core_collision_free"]]
    link_count = Counter(n for r in rows for n in r["penetrating_links_mm"])
    return {
        "model": str(model_path),
        "queries": queries,
        "seed": seed,
        "max_attempts": max_attempts,
        "planner_max_penetration_mm": planner.max_penetration * 1e3,
        "judge_max_penetration_mm": judge * 1e3,
        "planner_collision_free_rate": float(np.mean(free)),
        "fallback_rate": float(np.mean(attempts > 1)),
        "pybullet_collisions": len(rows),
        "pybullet_collision_free_rate": 1 - len(rows) / queries,
        "collisions_planner_believed_free": len(believed_free),
        "collisions_planner_flagged": len(rows) - len(believed_free),
        "penetrating_links": dict(link_count.most_common()),
        "rows": rows,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("model", type=Path)
    p.add_argument("--dataset", type=Path, default=None)
    p.add_argument("--queries", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-attempts", type=int, default=4, help="the planner's tries (default 4)")
    p.add_argument("--json", type=Path, default=None, help="write the full result here")
    args = p.parse_args(argv)
    res = diagnose(args.model, args.dataset, args.queries, args.seed, args.max_attempts)
    if args.json:
        args.json.write_text(json.dumps(res, indent=2) + "\n")
    head = {k: v for k, v in res.items() if k != "rows"}
    print(json.dumps(head, indent=2))
    for r in res["rows"]:
        print(json.dumps(r))
    return 0


if __name__ == "__main__":
    assert graspgmm.__version__
    sys.exit(main())
