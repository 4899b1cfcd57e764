"""iCub multistart benchmark: verified grasps per object, IPOPT solve-time distribution, starts/s.

Runs the same task as ``graspgmm generate --hand icub`` through the shared runner, but keeps a
record for every start (verified or not) so that the solve-time distribution covers all starts.

Usage::

    PYTHONPATH=python python benches/bench_icub.py [--starts 1500] [--workers 2] [--seed 0]
        [--objects cylinder cuboid] [--keep DIR] [--stall-checks K:X[,K:X...]|off]

Solve times are per start: ``CPU`` is the solving process's CPU time (IPOPT and the Python
callbacks), ``wall`` its wall clock. Starts stopped by the stall checks (IPOPT status 5) count
in the all-starts figures with the time they took.
"""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from graspgmm.argtypes import stall_checks
from graspgmm.generation.multistart import distinct_optima
from graspgmm.generation.nlp import NlpSettings
from graspgmm.generation.optimization import ICubOptimizationTask
from graspgmm.generation.runner import run


def _dist(t: np.ndarray) -> str:
    if len(t) == 0:
        return "n/a"
    p10, p90 = np.percentile(t, [10, 90])
    return (
        f"median {np.median(t):.3f} p10 {p10:.3f} p90 {p90:.3f} max {t.max():.3f} "
        f"mean {t.mean():.3f} sd {t.std():.3f} s"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=1500)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--objects", nargs="+", default=["cylinder", "cuboid"])
    ap.add_argument("--keep", type=Path, default=None, help="folder to keep the datasets in")
    ap.add_argument(
        "--stall-checks",
        type=stall_checks,
        default=None,
        help="K:X[,K:X...] or off (default: NlpSettings' stall_checks)",
    )
    args = ap.parse_args()
    kw = {} if args.stall_checks is None else {"stall_checks": args.stall_checks}
    settings = NlpSettings(**kw)
    with tempfile.TemporaryDirectory() as tmp:
        out_dir = args.keep or Path(tmp)
        out_dir.mkdir(parents=True, exist_ok=True)
        for name in args.objects:
            task = ICubOptimizationTask(name, settings=settings, record_all=True)
            t0 = time.perf_counter()
            ds = run(
                task,
                args.starts,
                out_dir / f"icub_{name}_all.npz",
                args.seed,
                args.workers,
                chunk_size=25,
                progress=False,
            )
            wall = time.perf_counter() - t0
            ex = ds.extras
            conv = ex["converged"] == 1
            ver = ex["verified"] == 1
            print(
                f"{name}: {args.starts} starts, {int(conv.sum())} converged, "
                f"{int(ver.sum())} verified grasps; {args.starts / wall:.2f} starts/s "
                f"({args.workers} workers, {wall:.0f} s)"
            )
            status, counts = np.unique(ex["ipopt_status"].astype(int), return_counts=True)
            print(
                "  IPOPT status: "
                + ", ".join(f"{st}: {n}" for st, n in zip(status, counts, strict=True))
                + f" (stall checks {list(settings.stall_checks)})"
            )
            print(f"  IPOPT CPU time, all starts:        {_dist(ex['solve_cpu_time'])}")
            print(f"  IPOPT CPU time, converged starts:  {_dist(ex['solve_cpu_time'][conv])}")
            print(f"  IPOPT wall time, all starts:       {_dist(ex['solve_time'])}")
            print(f"  IPOPT wall time, converged starts: {_dist(ex['solve_time'][conv])}")
            it = ex["iterations"]
            print(
                f"  iterations: median {np.median(it):.0f}, p90 {np.percentile(it, 90):.0f}; "
                f"converged: median {np.median(it[conv]):.0f}, p90 "
                f"{np.percentile(it[conv], 90):.0f}"
            )
            if ver.any():
                print(
                    f"  verified: epsilon median {np.median(ds.epsilon[ver]):.4f}, "
                    f"Q median {np.median(ds.quality_q[ver]) * 1000:.1f} mm, max penetration "
                    f"{ex['penetration'][ver].max() * 1000:.2f} mm, max fingertip gap "
                    f"{ex['max_fingertip_gap'][ver].max() * 1000:.2f} mm"
                )
                n_opt = distinct_optima(ds.hand_pose[ver], ds.joints[ver], task.obj).max() + 1
                n_raw = distinct_optima(ds.hand_pose[ver], ds.joints[ver]).max() + 1
                print(f"  distinct optima: {n_opt} (without the symmetry reduction {n_raw})")


if __name__ == "__main__":
    main()
