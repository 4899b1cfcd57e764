"""Command-line interface: ``graspgmm <subcommand> ...``.

Subcommands register themselves in :data:`SUBCOMMANDS` as ``name -> (help, add_arguments,
handler)``; another module adds one with :func:`register`. Handlers return an exit code.

Every error a user can cause is one line on stderr, ``graspgmm <cmd>: error: ...``, and exit
status 2 (:func:`main` is the one place that maps them): a bad option, the project's errors
(:class:`graspgmm.GraspGmmError` and the ``ValueError`` subclasses of ``graspgmm``'s modules:
mesh, hand, dataset, generation, output-path errors), an ``OSError`` on a file, and a missing
optional extra (:class:`graspgmm.extras.MissingExtraError`). Any other exception is a bug and
keeps its traceback. Each handler checks its extras and its output paths before any work.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable
from pathlib import Path

from graspgmm.argtypes import fraction as _fraction
from graspgmm.argtypes import nonneg_int as _nonneg_int
from graspgmm.argtypes import positive_float as _positive_float
from graspgmm.argtypes import positive_int as _positive_int
from graspgmm.argtypes import stall_checks as _stall_checks
from graspgmm.extras import MissingExtraError, extra_of, require

__all__ = ["SUBCOMMANDS", "main", "register"]

SUBCOMMANDS: dict[str, tuple[str, Callable, Callable]] = {}
#: The extras each subcommand needs whatever its options (``generate --hand icub`` also needs
#: ``icub``). ``fit`` needs ``sim`` for the geometry export (trimesh) and the success rule's
#: simulator.
_NEEDS = {
    "generate": ("sim",),
    "fit": ("fit", "sim"),
    "evaluate": ("sim", "fit"),
    "table": ("sim", "fit"),
    "demo": ("sim", "fit"),
    "bench": ("bench",),
}


def _require_for(command: str) -> None:
    """Raise :class:`MissingExtraError` unless the extras of ``command`` are installed."""
    for extra in _NEEDS.get(command, ()):
        require(extra)


def register(name: str, help: str, add_arguments: Callable, handler: Callable) -> None:
    """Add a subcommand: ``add_arguments(parser)`` fills its parser, ``handler(args) -> int``."""
    SUBCOMMANDS[name] = (help, add_arguments, handler)


def _generate_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--hand", required=True, help="hand model: barrett, or icub (IPOPT multistart)")
    p.add_argument(
        "--object",
        required=True,
        metavar="NAME|PATH",
        help="built-in object (cylinder, cuboid, sphere, ashtray, shoe, joystick, airplane) or "
        "a mesh file trimesh reads (STL, OBJ, PLY, GLB, ...)",
    )
    p.add_argument(
        "--scale",
        type=_positive_float,
        default=1.0,
        help="factor from the mesh file's units to metres (default 1)",
    )
    p.add_argument(
        "--candidates",
        "--starts",
        dest="candidates",
        type=_positive_int,
        required=True,
        metavar="N",
        help="candidate grasps to try (the paper: 1,000-20,000 by object size); for --hand "
        "icub, IPOPT initial conditions (the paper: 1,000-2,000)",
    )
    p.add_argument(
        "--mass",
        type=_positive_float,
        default=0.1,
        help="--hand icub: object mass in kg whose weight the grasp must hold (default 0.1)",
    )
    p.add_argument(
        "--palm-cone-deg",
        type=_positive_float,
        default=None,
        metavar="DEG",
        help="--hand icub, not in the paper: keep the palm within DEG of its start's direction "
        "from the object's centre, for more distinct optima at a higher solve time (default off)",
    )
    p.add_argument(
        "--stall-checks",
        type=_stall_checks,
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
    p.add_argument("--seed", type=_nonneg_int, default=0, help="run seed (default 0)")
    p.add_argument(
        "--workers",
        type=_positive_int,
        default=os.cpu_count() or 1,
        help="worker processes (default: all cores); results do not depend on it",
    )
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
        action="store_true",
        help="not in the paper: move the open hand along its approach direction until it "
        "touches the object before closing (GraspIt!'s planner does this); about triples the "
        "yield on thin objects",
    )
    p.add_argument(
        "--chunk-size",
        type=_positive_int,
        default=None,
        metavar="K",
        help="candidates per resumable part file (default 100); does not change the dataset",
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def _generate(args: argparse.Namespace) -> int:
    _require_for("generate")
    if args.hand == "icub":
        # cyipopt is only looked up: a cyipopt that is there but cannot load the system Ipopt
        # gets generate_icub's installation instructions.
        require("icub")
    from graspgmm.generation.runner import check_outputs

    check_outputs(args.out)

    from graspgmm import quality
    from graspgmm.generation import run
    from graspgmm.generation.lattice import LatticeTask

    if args.hand == "icub":  # optimization-based generator (paper, sec. III.A.1)
        from graspgmm.generation.optimization import generate_icub

        return generate_icub(args)
    if args.hand != "barrett":
        raise ValueError(
            f"unknown hand {args.hand!r}; known: barrett (lattice), icub (optimization)"
        )
    task = LatticeTask(
        args.hand,
        args.object,
        args.scale,
        args.candidates,
        mu=quality.DEFAULT_MU if args.mu is None else args.mu,
        contact_model=args.contact_model or quality.DEFAULT_CONTACT_MODEL,
        aim=args.aim,
        approach=args.approach,
    )
    from graspgmm.generation.runner import DEFAULT_CHUNK

    ds = run(
        task,
        args.candidates,
        args.out,
        args.seed,
        args.workers,
        chunk_size=args.chunk_size or DEFAULT_CHUNK,
        progress=not args.no_progress,
        desc=f"{args.hand}/{task.object.name}",
    )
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


register(
    "generate",
    "generate a training set of force-closure grasps in simulation",
    _generate_arguments,
    _generate,
)


#: ``graspgmm fit --components success`` defaults: queries per K, the sweep's K range and step
#: (the likelihood rules keep :data:`graspgmm.fitting.DEFAULT_K_RANGE` and ``DEFAULT_K_STEP``).
#: Small K are left out: they never win on success and their failed grasps are the slowest
#: to execute (K = 5: 0.67 s per grasp against 0.1 s at K = 45 on the shoe, docs/fitting.md).
#: Up to 160, as the session-3 table ran: thin parts want many components (the ashtray chose
#: K = 100, the P-51 K = 140, docs/results.md).
SUCCESS_QUERIES = 300
SUCCESS_K_RANGE = (10, 160)
SUCCESS_K_STEP = 10
#: ``--landing-queries`` default: :data:`graspgmm.evaluation.DEFAULT_LANDING_QUERIES` (a test
#: checks they agree; the CLI does not import the evaluation to build its help).
LANDING_QUERIES = 2000

_FIT_EPILOG = """K rules (--components):
  success  fit the sweep; execute each component's mean grasp in the simulator and keep
           the components whose mean succeeds (--keep-all-components: keep them all);
           then execute every K's planned grasps on --success-queries held-out queries
           (seed --seed + 7919, never the evaluation's default 0; the geometry check on)
           and keep the K with the highest success (default; FINDINGS.md: BIC picks far
           too few components for grasp data); last, the planner threshold sigma in
           1, 0.5, 0.2, 0.1 by the same queries at that K, stored in the model
           (metadata planner_sigma, the planner's default); then --landing-queries more
           held-out queries (seed --seed + 104729 + round) are planned and executed, and
           the components whose planned grasps succeed less than 80% of the time (with
           at least 3 of them) are dropped, for up to 3 rounds (metadata
           components_landing); last, --lift-prune-queries more held-out queries
           (seed --seed + 1299709; default 600 for the Barrett hand, 200 for the iCub,
           whose lift test is 3-4 times slower) are planned and every grasp is
           lift-tested, and the components whose grasps hold less often than
           --lift-min-hold (default half the time for the Barrett hand, 75% for the
           iCub; with at least 3 of them) are dropped, for up to --lift-rounds rounds
           of fresh queries (default 1 for the Barrett hand, 2 for the iCub; metadata
           components_lift)
  auto     largest K whose CV held-out log-likelihood is within one standard error of
           the best (no simulation)
  cv       K of the best CV held-out log-likelihood
  bic      BIC's argmin (the paper's rule)
  K        this many components, no sweep
The success rule sweeps K = 10..160 step 10 by default, the others K = 5..80 step 5.
Runs are reproducible: the same data, options and --seed give the same model file."""


def _fit_arguments(p: argparse.ArgumentParser) -> None:
    from graspgmm.fitting.em import DEFAULT_K_RANGE, DEFAULT_K_STEP
    from graspgmm.commands.fit import add_arguments

    add_arguments(p)
    p.epilog = _FIT_EPILOG
    for action in p._actions:
        if action.dest == "components":
            action.default = "success"
            action.metavar = "success|auto|cv|bic|K"
            action.help = "how to choose the number of Gaussians (default success, see below)"
        elif action.dest == "workers":
            action.help = (
                "processes for the sweep and the success rule's executions (default 1); the "
                "model does not depend on it"
            )
        elif action.dest == "k_range":
            action.default = None
            action.help = (
                "inclusive K range of the sweep (default {}:{} with the success rule, {}:{} with "
                "the others; clipped to what the data supports)".format(
                    *SUCCESS_K_RANGE, *DEFAULT_K_RANGE
                )
            )
        elif action.dest == "k_step":
            action.default = None
            action.help = (
                f"K step of the sweep (default {SUCCESS_K_STEP} with the success rule, "
                f"{DEFAULT_K_STEP} with the others)"
            )
    p.add_argument(
        "--success-queries",
        type=_positive_int,
        default=SUCCESS_QUERIES,
        metavar="N",
        help=f"success rule: held-out queries evaluated per K (default {SUCCESS_QUERIES})",
    )
    p.add_argument(
        "--landing-queries",
        type=_nonneg_int,
        default=LANDING_QUERIES,
        metavar="N",
        help="success rule: after K and sigma, plan N more held-out queries per round and "
        "drop the components whose planned grasps succeed less than 80%% of the time "
        f"(default {LANDING_QUERIES}; 0: off)",
    )
    p.add_argument(
        "--lift-prune-queries",
        type=_nonneg_int,
        default=None,
        metavar="N",
        help="success rule: last, plan N more held-out queries, run the lift test on every "
        "planned grasp and drop the components whose grasps hold less often than "
        "--lift-min-hold (default: 600 for the Barrett hand, 200 for the iCub; 0: off; a "
        "lift test costs about 20 executions)",
    )
    p.add_argument(
        "--lift-min-hold",
        type=_fraction,
        default=None,
        metavar="F",
        help="success rule: the share of a component's planned grasps that must hold in the "
        "lift pruning (default: 0.5 for the Barrett hand, 0.75 for the iCub)",
    )
    p.add_argument(
        "--lift-rounds",
        type=_positive_int,
        default=None,
        metavar="N",
        help="success rule: the lift pruning's most rounds, each on --lift-prune-queries "
        "fresh queries and run only while the previous one dropped components (default: 1 "
        "for the Barrett hand, 2 for the iCub)",
    )
    p.add_argument(
        "--min-quality-quantile",
        type=float,
        default=0.0,
        metavar="F",
        help="fit only the grasps whose epsilon is at least its F quantile (e.g. 0.25 drops "
        "the weakest quarter, which seldom survives the lift test); the kept grasps are "
        "written next to the model as OUT.train.npz, the training set `graspgmm evaluate` "
        "finds (default 0: every grasp)",
    )
    p.add_argument(
        "--keep-all-components",
        action="store_true",
        help="success rule: keep the components whose mean grasp fails in the simulator "
        "(the paper's mixture; by default they are dropped)",
    )


def _check_fit_outputs(args: argparse.Namespace) -> None:
    """The paths ``graspgmm fit`` writes, checked before it reads the data: the model file,
    ``OUT.train.npz`` with ``--min-quality-quantile``, the ``--plots`` folder."""
    from graspgmm.outputs import check_dir, check_file

    check_file(args.out, "model file")
    if args.min_quality_quantile:
        check_file(Path(args.out).with_suffix(".train.npz"), "training set")
    if args.plots is not None:
        check_dir(args.plots, "plots folder")


def _fit(args: argparse.Namespace) -> int:
    _require_for("fit")
    _check_fit_outputs(args)
    from graspgmm.fitting.em import DEFAULT_K_RANGE, DEFAULT_K_STEP
    from graspgmm.commands.fit import run_cli

    success = args.components == "success"
    if args.min_quality_quantile:
        args.data = _quality_filtered(args.data, args.out, args.min_quality_quantile)
    if args.k_range is None:
        args.k_range = SUCCESS_K_RANGE if success else DEFAULT_K_RANGE
    if args.k_step is None:
        args.k_step = SUCCESS_K_STEP if success else DEFAULT_K_STEP
    if success:
        return _fit_by_success(args)
    return run_cli(args)


def _quality_filtered(data: Path, out: Path, quantile: float) -> Path:
    """The grasps of ``data`` above the epsilon ``quantile``, saved as ``OUT.train.npz``."""
    from graspgmm.dataset import GraspDataset

    kept = GraspDataset.load(data).above_quality_quantile(quantile)
    path = Path(out).with_suffix(".train.npz")
    kept.save(path)
    qf = kept.metadata["quality_filter"]
    print(
        f"kept {qf['kept']} of {qf['of']} grasps (epsilon >= {qf['min_epsilon']:.4g}, the "
        f"{quantile:g} quantile) -> {path}",
        file=sys.stderr,
    )
    return path


def _fit_by_success(args: argparse.Namespace) -> int:
    """K by the success of planned grasps in the simulator, not by likelihood (FINDINGS.md: BIC
    picks far too few components for grasp data). Lives here because it joins fitting and
    evaluation, which know nothing of each other. Each K's model is measured by the light
    evaluation (:func:`graspgmm.evaluation.planned_success`: the planner's nominal grasps only,
    geometry check on) on the same held-out queries."""
    import time

    from graspgmm.selection import SUCCESS_SEED, fit_model_by_success
    from graspgmm.console import stdout_to_stderr
    from graspgmm.commands.fit import fit_from_args
    from graspgmm.fitting.plots import plot_slice, plot_sweep
    from graspgmm.table import DEFAULT_LIFT_PRUNE_QUERIES

    t0 = time.perf_counter()
    ds, result = fit_from_args(args, components="auto")
    t_sweep = time.perf_counter() - t0
    lift_prune = args.lift_prune_queries
    if lift_prune is None:
        lift_prune = DEFAULT_LIFT_PRUNE_QUERIES.get(str(ds.metadata.get("hand")), 0)
    # Another seed than `graspgmm evaluate`'s default (0), so that K is not chosen on its
    # queries.
    seed = args.seed + SUCCESS_SEED
    with stdout_to_stderr():
        k, scores, model = fit_model_by_success(
            result,
            args.data,
            queries=args.success_queries,
            seed=seed,
            workers=args.workers,
            progress=not args.no_progress,
            validate=not args.keep_all_components,
            landing_queries=0 if args.keep_all_components else args.landing_queries,
            lift_queries=0 if args.keep_all_components else lift_prune,
            lift_min_hold=args.lift_min_hold,
            lift_rounds=args.lift_rounds,
        )
    t_success = time.perf_counter() - t0 - t_sweep
    model.save(args.out)
    masks = result.component_masks
    print("K  success  kept")
    for kk in sorted(scores):
        kept = int(masks[kk].sum()) if kk in masks else kk
        print(f"{kk:<3}{scores[kk]:8.1%}{kept:6d}{'  <-' if kk == k else ''}")
    ss = model.metadata.get("sigma_success")
    if ss:
        print("sigma  success")
        # The first choice; the prunings may have changed it (sigma_pruned, below).
        best = model.metadata.get("sigma_pruned", {}).get("from", model.metadata["planner_sigma"])
        for sg, sc in zip(ss["sigmas"], ss["success"], strict=True):
            print(f"  {sg:<5g}{sc:7.1%}{'  <-' if sg == best else ''}")
    landing = model.metadata.get("components_landing")
    if landing:
        print("landing  components  success  dropped")
        for i, rd in enumerate(landing["rounds"]):
            print(f"  {i:<7d}{rd['components']:<12d}{rd['success']:7.1%}  {len(rd['dropped'])}")
    lifted = model.metadata.get("components_lift")
    if lifted:
        print("lift     components  success  lift  dropped")
        for i, rd in enumerate(lifted["rounds"]):
            print(
                f"  {i:<7d}{rd['components']:<12d}{rd['success']:7.1%}{rd['lift']:6.0%}  "
                f"{len(rd['dropped'])}"
            )
    again = model.metadata.get("sigma_pruned")
    if again:
        print(f"sigma again on the {again['components']} components left  success")
        for sg, sc in zip(again["sigmas"], again["success"], strict=True):
            print(f"  {sg:<5g}{sc:7.1%}{'  <-' if sg == again['planner_sigma'] else ''}")
    print(
        f"K = {k} (success on {args.success_queries} queries, seed {seed}; auto would pick "
        f"{result.k}) on {len(ds)} grasps, {args.encoding}: sweep {t_sweep:.0f} s, success "
        f"{t_success:.0f} s -> {args.out}"
    )
    if args.plots is not None:
        from graspgmm.outputs import make_dir

        make_dir(args.plots)
        written = [plot_sweep(result.sweep, Path(args.plots) / "k_sweep.png", k)]
        written.append(
            plot_slice(model, result.features, Path(args.plots) / "slice_xy.png", seed=args.seed)
        )
        print("plots: " + ", ".join(str(w) for w in written))
    return 0


register("fit", "fit a Gaussian mixture grasp model to a dataset", _fit_arguments, _fit)


def _evaluate_arguments(p: argparse.ArgumentParser) -> None:
    from graspgmm.commands.evaluate import add_arguments

    add_arguments(p)


def _evaluate(args: argparse.Namespace) -> int:
    _require_for("evaluate")
    from graspgmm.commands.evaluate import run_cli

    return run_cli(args)


register(
    "evaluate",
    "evaluate a grasp model in simulation against the nearest training grasp",
    _evaluate_arguments,
    _evaluate,
)


def _demo_arguments(p: argparse.ArgumentParser) -> None:
    from graspgmm.demo import add_arguments

    add_arguments(p)


def _demo(args: argparse.Namespace) -> int:
    _require_for("demo")
    from graspgmm.demo import run_cli

    return run_cli(args)


register(
    "demo",
    "generate, fit, plan and render on a bundled object; writes a Markdown report",
    _demo_arguments,
    _demo,
)


def _table_arguments(p: argparse.ArgumentParser) -> None:
    from graspgmm.table import add_arguments

    add_arguments(p)


def _table(args: argparse.Namespace) -> int:
    _require_for("table")
    from graspgmm.table import run_cli

    return run_cli(args)


register(
    "table",
    "regenerate Table I end to end (generate, fit, evaluate every row), resumable",
    _table_arguments,
    _table,
)


def _bench_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--batch", type=_positive_int, default=200_000, help="plan_batch size")
    p.add_argument(
        "--seed", type=_nonneg_int, default=0, help="seed of the synthetic models and queries"
    )


def _bench(args: argparse.Namespace) -> int:
    _require_for("bench")
    from graspgmm.bench import run

    run(batch_size=args.batch, seed=args.seed)
    return 0


register(
    "bench",
    "time the planner through Python against the gmr package (Table I model sizes); the hard "
    "timing bound is measured by `cargo bench -p gmm-core --bench planner`",
    _bench_arguments,
    _bench,
)


def _loop_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "model",
        nargs="?",
        type=Path,
        help="model file (graspgmm fit); default: a synthetic model of the Barrett airplane's "
        "size (K = 55, position + axis-angle -> 1 joint)",
    )
    p.add_argument("--seconds", type=_positive_float, default=3.0, help="how long to run")
    p.add_argument("--rate", type=_positive_float, default=1000.0, help="ticks per second")


def _loop(args: argparse.Namespace) -> int:
    import numpy as np

    import graspgmm

    if args.model is None:
        from graspgmm.synthetic import random_model

        print("no model file given: a synthetic model (K = 55, position + axis-angle -> 1 joint)")
        dq = 3 + graspgmm.encoding_dim("axis_angle")
        model, _ = random_model(np.random.default_rng(7), 55, dq, 1, "axis_angle")
        planner = graspgmm.Planner(model)
    else:
        planner = graspgmm.Planner.load(args.model)
    r = graspgmm.run_control_loop(planner, args.seconds, args.rate)
    lat = r["latency_ns"]

    def pct(q: float) -> int:
        return int(lat[min(int(len(lat) * q), len(lat) - 1)])

    print(
        f"{r['ticks']} plans in {r['elapsed_s']:.2f} s at {args.rate:.0f} Hz "
        f"({r['projected']} projected, {r['errors']} errors); last joints "
        f"{np.round(r['last_joints'], 4).tolist()}"
    )
    print(
        f"planning latency (ns): median {pct(0.5)}  p90 {pct(0.9)}  p99 {pct(0.99)}  "
        f"p99.9 {pct(0.999)}  max {pct(1.0)}"
    )
    return 0


register(
    "loop",
    "re-plan at a fixed rate while the object moves on a conveyor, as a controller does, and "
    "print the planning latency (the core's control loop, crates/gmm-core/examples)",
    _loop_arguments,
    _loop,
)


_EPILOGS = {
    "generate": (
        ". Candidates come from a lattice around the object (paper, sec. III.A.2); each is "
        "placed open, closed in PyBullet until contact, and kept when force-closure. Killed "
        "runs resume: run the same command again and it continues from the finished chunks "
        "(<out>.parts/), ending with exactly the file an uninterrupted run writes."
    )
}


class _Parser(argparse.ArgumentParser):
    """An argparse parser whose usage errors are one line (the usage stays in ``--help``)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _unavailable(name: str, exc: ImportError) -> Callable:
    """The handler of a subcommand whose options could not be built without an extra."""

    def handler(args: argparse.Namespace) -> int:
        _require_for(name)
        raise exc  # not a module of an extra: a broken install, shown as it is

    return handler


def version() -> str:
    """The installed distribution's version, else the package's ``__version__``."""
    from importlib import metadata

    try:
        return metadata.version("graspgmm")
    except metadata.PackageNotFoundError:  # run from a source tree that was never installed
        import graspgmm

        return graspgmm.__version__


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every registered subcommand.

    A subcommand whose options need a missing extra (``evaluate`` imports scipy to build them)
    still appears; running it reports the extra to install.
    """
    parser = _Parser(
        prog="graspgmm",
        description="Real-time grasp planning for multi-fingered hands from a Gaussian mixture "
        "of stable grasps (Huang, El-Khoury, Li, Billard).",
    )
    parser.add_argument("--version", action="version", version=f"graspgmm {version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, (help_text, add_arguments, handler) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text + _EPILOGS.get(name, ""))
        try:
            add_arguments(p)
        except ImportError as exc:  # the imports come first: no option was added yet
            p.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
            handler = _unavailable(name, exc)
        p.set_defaults(_handler=handler)
    return parser


def _package_dir() -> Path:
    return Path(__file__).resolve().parent


def _raised_here(exc: BaseException) -> bool:
    """Whether ``exc`` comes from a ``raise`` statement of this package: one of its checks, not
    an error of numpy, scipy or a C function called from it (a bug, e.g. mismatched shapes)."""
    import linecache

    tb = exc.__traceback__
    last = None
    while tb is not None:
        last = tb
        tb = tb.tb_next
    if last is None:
        return False
    filename = last.tb_frame.f_code.co_filename
    try:
        Path(filename).resolve().relative_to(_package_dir())
    except ValueError:
        return False
    return linecache.getline(filename, last.tb_lineno).lstrip().startswith("raise")


def user_error(exc: BaseException) -> str | None:
    """The one-line message of an error the user caused, or None for a bug.

    User errors: :class:`graspgmm.extras.MissingExtraError` and an ``ImportError`` of an
    extra's module; :class:`graspgmm.GraspGmmError`; a ``ValueError`` of a class defined in
    this package, or a plain ``ValueError`` from a ``raise`` statement of its own (a check); an
    ``OSError`` (a file that cannot be read or written). A ``ValueError`` raised inside a
    dependency or a C function, or any other exception, is a bug and keeps its traceback.
    """
    import graspgmm

    if isinstance(exc, MissingExtraError):
        return str(exc)
    if isinstance(exc, ImportError):
        extra = extra_of(exc.name)
        if extra is None:
            return None
        return f"{exc.name} cannot be imported ({exc}): pip install 'graspgmm[{extra}]'"
    if isinstance(exc, OSError):
        return str(exc)
    if isinstance(exc, graspgmm.GraspGmmError):
        return str(exc)
    if isinstance(exc, ValueError):
        module = type(exc).__module__
        if module == "graspgmm" or module.startswith("graspgmm."):
            return str(exc)
        if type(exc) is ValueError and _raised_here(exc):
            return str(exc)
    return None


def _one_line(text: str) -> str:
    return " ".join(text.split()) or "(no message)"


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit code (2 on bad input, with one line on stderr)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._handler(args) or 0)
    except KeyboardInterrupt:
        print("interrupted; run the same command again to resume", file=sys.stderr)
        return 130
    except Exception as exc:
        message = user_error(exc)
        if message is None:
            raise
        print(f"graspgmm {args.command}: error: {_one_line(message)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
