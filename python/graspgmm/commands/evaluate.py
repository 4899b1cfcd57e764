"""``graspgmm evaluate MODEL``: Table I's criteria for one model."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from graspgmm.argtypes import add_workers, int_range, nonneg_int, positive_float, positive_int

__all__ = ["HELP", "NEEDS", "add_arguments", "run"]

HELP = "evaluate a grasp model in simulation against the nearest training grasp"
NEEDS = ("sim", "fit")


def _finite_nonneg(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (np.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text}")
    return v


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``graspgmm evaluate``."""
    from graspgmm.evaluation.queries import DEFAULT_NOISE_POS, DEFAULT_NOISE_ROT_DEG
    from graspgmm.scenario import DEFAULT_LIFT_MASS, DEFAULT_MAX_PENETRATION

    p.add_argument("model", type=Path, metavar="MODEL", help="model JSON (graspgmm fit)")
    p.add_argument(
        "--dataset",
        type=Path,
        default=None,
        metavar="FILE",
        help="its training set (default: the .npz next to the model whose SHA-256 matches)",
    )
    p.add_argument("--queries", type=positive_int, default=3000, help="(default 3000)")
    p.add_argument("--seed", type=nonneg_int, default=0, help="query seed (default 0)")
    p.add_argument(
        "--sigma",
        type=float,
        default=None,
        help="planner threshold (default: the sigma the model was validated with, "
        "metadata planner_sigma, else the paper's 1)",
    )
    add_workers(p)
    p.add_argument(
        "--object-noise-pos",
        type=_finite_nonneg,
        default=DEFAULT_NOISE_POS,
        metavar="M",
        help="object position noise sigma for robust success (m, default 0.005)",
    )
    p.add_argument(
        "--object-noise-rot",
        type=_finite_nonneg,
        default=DEFAULT_NOISE_ROT_DEG,
        metavar="DEG",
        help="object rotation noise sigma (degrees, default 3)",
    )
    p.add_argument(
        "--max-penetration",
        type=_finite_nonneg,
        default=DEFAULT_MAX_PENETRATION,
        metavar="M",
        help="placement penetration counted as collision (m, default 0.001)",
    )
    p.add_argument(
        "--lift-queries",
        type=nonneg_int,
        default=0,
        metavar="N",
        help="run the physical lift test on the first N queries (default 0: lift_rate null)",
    )
    p.add_argument(
        "--lift-mass",
        type=positive_float,
        default=DEFAULT_LIFT_MASS,
        metavar="KG",
        help=f"object mass for the lift test (default {DEFAULT_LIFT_MASS})",
    )
    p.add_argument(
        "--no-check",
        action="store_true",
        help="plan without the geometry check and fallback (the paper's open-loop plan)",
    )
    p.add_argument(
        "--max-attempts",
        type=int_range(1, 16),
        default=4,
        metavar="M",
        help="tries per query when the planned placement collides (1..16, default 4)",
    )
    p.add_argument(
        "--backoff-steps",
        type=int_range(0, 8),
        default=0,
        metavar="B",
        help="back-off repairs along the approach axis per try (default 0, at most 8)",
    )
    p.add_argument(
        "--validated-baseline",
        action="store_true",
        help="also judge the nearest validated training grasp: every training grasp replayed, "
        "lift-tested and perturbed 3 times first (about 24 executions per grasp)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="write the report into DIR (created if missing; its parent must exist)",
    )
    p.add_argument(
        "--renders", type=nonneg_int, default=4, help="queries rendered with --out (default 4)"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def run(args: argparse.Namespace) -> int:
    """The ``graspgmm evaluate`` handler.

    While it runs, file descriptor 1 points at stderr (:func:`stdout_to_stderr`): PyBullet
    prints a banner from C, which would otherwise land in the middle of ``--json`` output. The
    result goes to the original stdout. The report folder is checked before any work.
    """
    from graspgmm.console import stdout_to_stderr
    from graspgmm.outputs import check_dir

    if args.out is not None:
        check_dir(args.out, "report folder")
    with stdout_to_stderr():
        text = _run(args)
    print(text)
    return 0


def _run(args: argparse.Namespace) -> str:
    from graspgmm.evaluation.evaluate import evaluate
    from graspgmm.evaluation.report import pct, write_report
    from graspgmm.outputs import json_clean

    res = evaluate(
        args.model,
        dataset=args.dataset,
        queries=args.queries,
        seed=args.seed,
        sigma=args.sigma,
        workers=args.workers,
        noise_pos=args.object_noise_pos,
        noise_rot_deg=args.object_noise_rot,
        max_penetration=args.max_penetration,
        progress=not args.no_progress,
        lift_queries=args.lift_queries,
        lift_mass=args.lift_mass,
        check_geometry=not args.no_check,
        max_attempts=args.max_attempts,
        backoff_steps=args.backoff_steps,
        validated_baseline=args.validated_baseline,
    )
    s = res["summary"]
    if args.out is not None:
        write_report(res, args.out, renders=args.renders)
    if args.json:
        return json.dumps(json_clean(s))
    b, v = s["baseline"], s.get("validated_baseline")
    return (
        f"{s['hand']}/{s['object']}, {s['queries']} queries, K = {s['components']}: "
        f"success {pct(s['success_rate'])} (force-closure {pct(s['force_closure_rate'])}"
        f", collision-free {pct(s['collision_free_rate'])}, feasible "
        f"{pct(s['feasible_rate'])}), robust {pct(s['robust_success_rate'])}; "
        f"baseline {pct(b['success_rate'])}, robust {pct(b['robust_success_rate'])}; "
        + (
            f"validated baseline ({v['validated']} of {v['of']} grasps) robust "
            f"{pct(v.get('robust_success_rate'))}; "
            if v
            else ""
        )
        + f"plan {s['plan_time_us']['mean']:.1f} µs, lookup {b['plan_time_us']['mean']:.1f} µs"
        + (f" -> {args.out}" if args.out is not None else "")
    )
