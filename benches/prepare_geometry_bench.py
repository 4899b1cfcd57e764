"""Write the inputs of the Rust geometry benchmark (benches/geometry.rs) for a fitted model.

The benchmark needs a model file with its geometry section and hand poses drawn as the
evaluator draws its queries (3-50 cm from the surface, orientation uniform on SO(3), object
frame). Run::

    python benches/prepare_geometry_bench.py MODEL --out target/bench-geometry
    GRASPGMM_BENCH_MODEL=$PWD/target/bench-geometry/<name>.json \\
    GRASPGMM_BENCH_QUERIES=$PWD/target/bench-geometry/<name>.queries.json \\
        cargo bench -p gmm-core --bench geometry

The model's dataset is found as ``graspgmm evaluate`` finds it (``--dataset`` to name it).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import graspgmm
from graspgmm.dataset import GraspDataset
from graspgmm.evaluation.evaluate import find_dataset
from graspgmm.evaluation.queries import sample_queries
from graspgmm.scenario import ExecutorSpec, geometry_for_metadata
from graspgmm.sim.judge import Executor


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("model", type=Path, help="model JSON (graspgmm fit)")
    p.add_argument("--dataset", type=Path, default=None, help="its training set")
    p.add_argument("--queries", type=int, default=2000, help="hand poses (default 2000)")
    p.add_argument("--seed", type=int, default=0, help="query seed (default 0)")
    p.add_argument("--out", type=Path, default=Path("target/bench-geometry"), help="folder")
    a = p.parse_args()
    model = graspgmm.GmmModel.load(a.model)
    ds = GraspDataset.load(find_dataset(a.model, dict(model.metadata), a.dataset))
    if model.geometry is None:
        model = model.with_geometry(geometry_for_metadata(ds.metadata))
    ex = Executor(ExecutorSpec.from_metadata(ds.metadata, 1e-3))
    poses, _ = sample_queries(ex.obj, a.queries, a.seed)
    ex.scene.close()
    a.out.mkdir(parents=True, exist_ok=True)
    name = a.model.stem
    model.save(a.out / f"{name}.json")
    (a.out / f"{name}.queries.json").write_text(json.dumps(poses.tolist()))
    out = a.out.resolve()  # cargo bench runs in the crate's folder: absolute paths
    print(f"GRASPGMM_BENCH_MODEL={out / f'{name}.json'}")
    print(f"GRASPGMM_BENCH_QUERIES={out / f'{name}.queries.json'}")


if __name__ == "__main__":
    main()
