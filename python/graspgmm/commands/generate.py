"""``graspgmm generate``: a training set of force-closure grasps in simulation.

The Barrett hand's candidates come from a lattice around the object, each closed in PyBullet
until contact; the iCub's from an IPOPT multistart on a superquadric, each verified in PyBullet.
The task is built by :func:`graspgmm.generation.tasks.build_task` and run, resumable, by
:func:`graspgmm.generation.runner.run`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from graspgmm.argtypes import (
    add_workers,
    nonneg_int,
    positive_float,
    positive_int,
    stall_checks,
)

__all__ = ["HELP", "NEEDS", "add_arguments", "run"]

HELP = "generate a training set of force-closure grasps in simulation"
#: ``--hand icub`` also needs the ``icub`` extra (checked in :func:`run`).
NEEDS = ("sim",)
DESCRIPTION_TAIL = (
    ". Candidates come from a lattice around the object (paper, sec. III.A.2); each is "
    "placed open, closed in PyBullet until contact, and kept when force-closure. Killed "
    "runs resume: run the same command again and it continues from the finished chunks "
    "(<out>.parts/), ending with exactly the file an uninterrupted run writes."
)


def _hand_ref(text: str) -> str:
    from graspgmm.hands import hand_ref

    return hand_ref(text)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``graspgmm generate`` options."""
    p.add_argument(
        "--hand",
        required=True,
        type=_hand_ref,
        metavar="NAME|FILE",
        help="built-in hand (barrett, icub, panda, pr2) or a hand file (.toml or .json, "
        "docs/hand-format.md)",
    )
    p.add_argument(
        "--object",
        required=True,
        metavar="NAME|PATH",
        help="built-in object (cylinder, cuboid, sphere, ashtray, shoe, joystick, airplane) or "
        "a mesh file trimesh reads (STL, OBJ, PLY, GLB, ...)",
    )
    p.add_argument(
        "--scale",
        type=positive_float,
        default=1.0,
        help="factor from the mesh file's units to metres (default 1)",
    )
    p.add_argument(
        "--candidates",
        "--starts",
        dest="candidates",
        type=positive_int,
        required=True,
        metavar="N",
        help="candidate grasps to try (the paper: 1,000-20,000 by object size); for --hand "
        "icub, IPOPT initial conditions (the paper: 1,000-2,000)",
    )
    p.add_argument(
        "--mass",
        type=positive_float,
        default=0.1,
        help="--hand icub: object mass in kg whose weight the grasp must hold (default 0.1)",
    )
    p.add_argument(
        "--palm-cone-deg",
        type=positive_float,
        default=None,
        metavar="DEG",
        help="--hand icub, not in the paper: keep the palm within DEG of its start's direction "
        "from the object's centre, for more distinct optima at a higher solve time (default off)",
    )
    p.add_argument(
        "--stall-checks",
        type=stall_checks,
        default=None,
        metavar="K:X[,K:X...]|off",
        help="--hand icub: stop an IPOPT start whose primal infeasibility has not once been "
        "at most X by iteration K (default 40:1,100:0.01; off: run every start to "
        "convergence or the iteration limit)",
    )
    p.add_argument(
        "--out",
        required=True,
        type=Path,
        metavar="FILE",
        help="dataset file to write (.npz, see docs/dataset-format.md)",
    )
    p.add_argument("--seed", type=nonneg_int, default=0, help="run seed (default 0)")
    add_workers(p)
    p.add_argument(
        "--mu",
        type=float,
        default=None,
        help="Coulomb friction coefficient (default 1.0, GraspIt!'s Barrett setting)",
    )
    p.add_argument(
        "--contact-model",
        choices=("soft", "hard"),
        default=None,
        help="soft-finger contacts with torsional friction (default) or hard points",
    )
    p.add_argument(
        "--aim",
        choices=("center", "surface", "mixed"),
        default="center",
        help="palm normal towards the centre of mass (the paper), against the nearest "
        "surface normal, or either at random",
    )
    p.add_argument(
        "--approach",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="not in the paper: move the open hand along its approach direction until it "
        "touches the object before closing (GraspIt!'s planner does this); about triples the "
        "yield on thin objects (default: the hand file's [generator] approach, on for the "
        "panda and pr2 grippers, off for the others)",
    )
    p.add_argument(
        "--chunk-size",
        type=positive_int,
        default=None,
        metavar="K",
        help="candidates per resumable part file (default 100); does not change the dataset",
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def run(args: argparse.Namespace) -> int:
    """The ``graspgmm generate`` handler: 0, 1 for an empty dataset, 3 without Ipopt."""
    from graspgmm.extras import require
    from graspgmm.generation.runner import check_outputs
    from graspgmm.hands import get_hand

    hand = get_hand(args.hand)
    optimization = hand.defaults.sampler == "optimization"
    if hand.defaults.extra:
        # cyipopt is only looked up here: one that cannot load the system Ipopt gets the
        # installation instructions below.
        require(hand.defaults.extra)
    check_outputs(args.out)
    import numpy as np

    from graspgmm.generation.nlp import IpoptMissingError
    from graspgmm.generation.runner import run as run_generation
    from graspgmm.generation.tasks import GenerationSpec, build_task, chunk_size

    spec = GenerationSpec(
        hand=args.hand,
        object=args.object,
        scale=args.scale,
        mu=args.mu,
        contact_model=args.contact_model,
        aim=args.aim,
        approach=args.approach,
        mass=args.mass,
        palm_cone_deg=args.palm_cone_deg,
        stall_checks=None if args.stall_checks is None else tuple(args.stall_checks),
    )
    try:
        task = build_task(spec, args.candidates)
    except IpoptMissingError as exc:
        print(f"graspgmm generate: error: {exc}", file=sys.stderr)
        return 3
    name = task.obj.name if optimization else task.object.name
    ds = run_generation(
        task,
        args.candidates,
        args.out,
        args.seed,
        args.workers,
        chunk_size=args.chunk_size or chunk_size(args.hand),
        progress=not args.no_progress,
        desc=f"{hand.name}/{name}",
    )
    if optimization:
        t = ds.extras["solve_time"] if len(ds) else np.zeros(0)
        median = f", median IPOPT solve {np.median(t):.3f} s" if len(t) else ""
        print(
            f"{len(ds)} verified grasps from {args.candidates} IPOPT starts "
            f"({len(ds) / args.candidates:.1%}){median} -> {args.out}"
        )
        return 0
    print(
        f"{len(ds)} force-closure grasps from {args.candidates} candidates "
        f"({len(ds) / args.candidates:.1%}) -> {args.out}"
    )
    if len(ds) == 0:
        print(
            "graspgmm generate: no force-closure grasp found (an empty dataset was written); "
            "try more --candidates, --approach, or check --scale (the object is "
            f"{max(task.object.extents):.3f} m across)",
            file=sys.stderr,
        )
        return 1
    return 0
