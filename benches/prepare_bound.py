"""Write the inputs of the timing-bound benchmark (benches/bound.rs): one checked model per
Table I row and its queries, drawn as the evaluator draws them.

For every row (``--rows``, default all nine) the script takes the row's dataset from a
``graspgmm table`` folder (``--table DIR``, its ``data/<row>.npz``) or generates one at the
sizes below, fits it at a fixed K (``--k``, ``--k-icub``; clipped to what the data supports,
every component kept) with the geometry the planner checks, stores the σ the benchmark plans
with, and draws
``--queries`` hand poses (3-50 cm from the surface, orientation uniform on SO(3), object frame;
``graspgmm.evaluation.queries.sample_queries``). Run::

    python benches/prepare_bound.py --table TABLE_DIR --graspit-dir GRASPIT --out target/bench-bound
    GRASPGMM_BOUND_DIR=$PWD/target/bench-bound cargo bench -p gmm-core --bench bound

Outputs in ``--out``: ``models/<row>.json``, ``queries/<row>.f64`` (little-endian float64,
``N × 7``: ``x, y, z, qx, qy, qz, qw``) and ``data/<row>.npz`` for generated datasets. Every step
skips when its output exists, so a killed run resumes.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from graspgmm.dataset import GraspDataset
from graspgmm.evaluation.queries import sample_queries
from graspgmm.fitting.em import max_components
from graspgmm.scenario import ExecutorSpec
from graspgmm.sim.judge import Executor
from graspgmm.table.rows import ROWS, resolve_rows

#: Candidates (Barrett lattice) or IPOPT starts (iCub) of a generated dataset, per hand.
GENERATED_SIZE = {"barrett": 2500, "icub": 300}


def run(cmd: list[str]) -> None:
    print("+", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True)


def dataset_for(row, args) -> Path:
    if args.table is not None:
        path = args.table / "data" / f"{row.name}.npz"
        if path.is_file():
            return path
    path = args.out / "data" / f"{row.name}.npz"
    if path.is_file():
        return path
    source = row.object
    if row.graspit:
        if args.graspit_dir is None:
            raise SystemExit(f"{row.name}: needs --graspit-dir (the GraspIt! meshes)")
        source = str((args.graspit_dir / row.object).resolve())
    path.parent.mkdir(parents=True, exist_ok=True)
    size = GENERATED_SIZE[row.hand]
    gen = ["generate", "--hand", row.hand, "--object", source, "--candidates", str(size)]
    gen += ["--out", str(path), "--workers", str(args.workers)]
    run([sys.executable, "-m", "graspgmm", *gen])
    return path


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("target/bench-bound"), help="folder")
    p.add_argument("--rows", default="all", help="rows or groups as graspgmm table takes them")
    p.add_argument("--table", type=Path, default=None, help="a graspgmm table --out folder")
    p.add_argument("--graspit-dir", type=Path, default=None, help="the GraspIt! meshes")
    p.add_argument("--k", type=int, default=100, help="components, Barrett rows (default 100)")
    p.add_argument("--k-icub", type=int, default=40, help="components, iCub rows (default 40)")
    p.add_argument("--sigma", type=float, default=0.2, help="planner sigma (default 0.2)")
    p.add_argument("--queries", type=int, default=20_000, help="hand poses (default 20000)")
    p.add_argument("--seed", type=int, default=0, help="query seed (default 0)")
    p.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    a = p.parse_args()
    for sub in ("models", "queries"):
        (a.out / sub).mkdir(parents=True, exist_ok=True)
    for row in resolve_rows(a.rows) if a.rows != "all" else list(ROWS.values()):
        data = dataset_for(row, a)
        ds = GraspDataset.load(data)
        model_path = a.out / "models" / f"{row.name}.json"
        if not model_path.is_file():
            k = min(a.k_icub if row.hand == "icub" else a.k, max_components(len(ds)))
            tmp = model_path.with_suffix(".fit.json")
            fit = ["fit", str(data), "--out", str(tmp), "--components", str(k), "--no-progress"]
            run([sys.executable, "-m", "graspgmm", *fit, "--workers", str(a.workers)])
            model = json.loads(tmp.read_text())
            model["metadata"]["planner_sigma"] = a.sigma
            model_path.write_text(json.dumps(model))
            tmp.unlink()
        queries_path = a.out / "queries" / f"{row.name}.f64"
        if not queries_path.is_file():
            ex = Executor(ExecutorSpec.from_metadata(ds.metadata, 1e-3))
            poses, _ = sample_queries(ex.obj, a.queries, a.seed)
            ex.scene.close()
            tmp = queries_path.with_suffix(".part")
            np.ascontiguousarray(poses, dtype="<f8").tofile(tmp)
            tmp.replace(queries_path)
        print(f"{row.name}: {model_path}, {queries_path}", flush=True)
    print(f"GRASPGMM_BOUND_DIR={a.out.resolve()}")


if __name__ == "__main__":
    main()
