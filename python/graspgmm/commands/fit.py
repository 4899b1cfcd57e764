"""``graspgmm fit DATA --out MODEL``: a Gaussian mixture grasp model from a dataset.

K comes from the success of planned grasps in the simulator by default
(:func:`graspgmm.selection.fit_model_by_success`), or from a likelihood rule of the sweep
(:func:`graspgmm.fitting.em.choose_k`), or is given.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
import time
from pathlib import Path

import numpy as np

import graspgmm
from graspgmm.argtypes import fraction, k_range, nonneg_int, positive_int
from graspgmm.errors import FittingError
from graspgmm.fitting.em import (
    DEFAULT_K_RANGE,
    DEFAULT_K_STEP,
    DEFAULT_MAX_ITER,
    DEFAULT_N_INIT,
    DEFAULT_REG_COVAR,
    choose_k,
)
from graspgmm.fitting.features import DEFAULT_ENCODING, NEAR_CUT_WARN
from graspgmm.fitting.plots import plot_slice, plot_sweep

__all__ = ["HELP", "NEEDS", "add_arguments", "fit_from_args", "run"]

HELP = "fit a Gaussian mixture grasp model to a dataset"
#: Extras: scikit-learn for EM, and the simulator for the geometry export and the success rule.
NEEDS = ("fit", "sim")


def _epilog() -> str:
    """The K rules, with the seeds and defaults of :mod:`graspgmm.selection`."""
    from graspgmm.selection import (
        DEFAULT_LANDING_MIN_SUCCESS,
        DEFAULT_LANDING_ROUNDS,
        DEFAULT_SUCCESS_K_RANGE,
        DEFAULT_SUCCESS_K_STEP,
        LANDING_SEED,
        LIFT_SEED,
        SUCCESS_SEED,
    )

    sweeps = (
        "The success rule sweeps K = {}..{} step {} by default, the others K = {}..{} step {}."
    ).format(*DEFAULT_SUCCESS_K_RANGE, DEFAULT_SUCCESS_K_STEP, *DEFAULT_K_RANGE, DEFAULT_K_STEP)

    return f"""K rules (--components):
  success  fit the sweep; execute each component's mean grasp in the simulator and keep
           the components whose mean succeeds (--keep-all-components: keep them all);
           then execute every K's planned grasps on --success-queries held-out queries
           (seed --seed + {SUCCESS_SEED}, never the evaluation's default 0; the geometry check
           on) and keep the K with the highest success (default: BIC picks far too few
           components for grasp data); then the planner threshold sigma in 1, 0.5, 0.2,
           0.1 by the same queries at that K, stored in the model (metadata planner_sigma,
           the planner's default); then --landing-queries more held-out queries (seed
           --seed + {LANDING_SEED} + round) are planned and executed, and the components whose
           planned grasps succeed less than {DEFAULT_LANDING_MIN_SUCCESS:.0%} of the time are
           dropped, for up to {DEFAULT_LANDING_ROUNDS} rounds (metadata components_landing); last,
           --lift-prune-queries more held-out queries (seed --seed + {LIFT_SEED}) are planned,
           every grasp is lift-tested, and the components whose grasps hold less often than
           --lift-min-hold are dropped, for up to --lift-rounds rounds of fresh queries
           (metadata components_lift)
  auto     largest K whose CV held-out log-likelihood is within one standard error of
           the best (no simulation)
  cv       K of the best CV held-out log-likelihood
  bic      BIC's argmin (the paper's rule)
  K        this many components, no sweep
{sweeps}
Runs are reproducible: the same data, options and --seed give the same model file."""


def _hand_ref(text: str) -> str:
    from graspgmm.hands import hand_ref

    return hand_ref(text)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``graspgmm fit`` options."""
    from graspgmm.selection import (
        DEFAULT_LANDING_MIN_SUCCESS,
        DEFAULT_LANDING_QUERIES,
        DEFAULT_LIFT_MIN_HOLD,
        DEFAULT_LIFT_ROUNDS,
        DEFAULT_SUCCESS_K_RANGE,
        DEFAULT_SUCCESS_K_STEP,
        DEFAULT_SUCCESS_QUERIES,
    )
    from graspgmm.trust_radii import DEFAULT_TRUST_MIN_SUCCESS, TRUST_GRID

    p.description = textwrap.fill(
        "Fit a Gaussian mixture to a grasp dataset (paper, sec. III.B): object-frame poses, "
        "orientations encoded as the planner encodes them, joints; normalized to zero mean and "
        "unit variance; EM with k-means initialization and restarts. K comes from the success "
        "of planned grasps in the simulator, or from a sweep with BIC and 5-fold "
        "cross-validation. Writes the model JSON the planner loads (docs/model-format.md) "
        "and, with --plots, the BIC/CV curves (k_sweep.png) and a 2-D slice of the model "
        "(slice_xy.png).",
        width=78,
    )
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.epilog = _epilog()
    p.add_argument("data", type=Path, metavar="DATA", help="grasp dataset (.npz from generate)")
    p.add_argument(
        "--out",
        required=True,
        type=Path,
        metavar="MODEL",
        help="model JSON to write (its folder must exist)",
    )
    p.add_argument(
        "--components",
        default="success",
        metavar="success|auto|cv|bic|K",
        help="how to choose the number of Gaussians (default success, see below)",
    )
    p.add_argument(
        "--k-range",
        type=k_range,
        default=None,
        metavar="LO:HI",
        help="inclusive K range of the sweep (default {}:{} with the success rule, {}:{} with "
        "the others; clipped to what the data supports)".format(
            *DEFAULT_SUCCESS_K_RANGE, *DEFAULT_K_RANGE
        ),
    )
    p.add_argument(
        "--k-step",
        type=positive_int,
        default=None,
        help=f"K step of the sweep (default {DEFAULT_SUCCESS_K_STEP} with the success rule, "
        f"{DEFAULT_K_STEP} with the others)",
    )
    p.add_argument(
        "--encoding",
        choices=graspgmm.ENCODINGS,
        default=DEFAULT_ENCODING,
        help="orientation encoding: rot6 (default, continuous), axis_angle (the paper's "
        "Barrett), euler (the paper's iCub)",
    )
    p.add_argument(
        "--hand",
        default=None,
        type=_hand_ref,
        metavar="NAME|FILE",
        help="refuse a dataset of any other hand (a built-in name or a hand file)",
    )
    p.add_argument(
        "--plots",
        type=Path,
        default=None,
        metavar="DIR",
        help="write PNG figures to DIR (created if missing; its parent must exist)",
    )
    p.add_argument("--seed", type=nonneg_int, default=0, help="seed of k-means/EM and folds (0)")
    p.add_argument(
        "--restarts",
        type=positive_int,
        default=DEFAULT_N_INIT,
        help=f"EM restarts per K on the full data (default {DEFAULT_N_INIT})",
    )
    p.add_argument(
        "--reg-covar",
        type=float,
        default=DEFAULT_REG_COVAR,
        help=f"added to covariance diagonals, normalized units (default {DEFAULT_REG_COVAR})",
    )
    p.add_argument(
        "--workers",
        type=positive_int,
        default=1,
        help="processes for the sweep and the success rule's executions (default 1); the "
        "model does not depend on it",
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument(
        "--no-geometry",
        action="store_true",
        help="leave out the hand and object collision geometry the model carries by default "
        "(docs/geometry-format.md)",
    )
    p.add_argument(
        "--success-queries",
        type=positive_int,
        default=DEFAULT_SUCCESS_QUERIES,
        metavar="N",
        help=f"success rule: held-out queries evaluated per K (default {DEFAULT_SUCCESS_QUERIES})",
    )
    p.add_argument(
        "--landing-queries",
        type=nonneg_int,
        default=DEFAULT_LANDING_QUERIES,
        metavar="N",
        help="success rule: after K and sigma, plan N more held-out queries per round and "
        "drop the components whose planned grasps succeed less than "
        f"{100 * DEFAULT_LANDING_MIN_SUCCESS:.0f}%% of the time "
        f"(default {DEFAULT_LANDING_QUERIES}; 0: off)",
    )
    p.add_argument(
        "--lift-prune-queries",
        type=nonneg_int,
        default=None,
        metavar="N",
        help="success rule: last, plan N more held-out queries, run the lift test on every "
        "planned grasp and drop the components whose grasps hold less often than "
        "--lift-min-hold (default: the hand file's [fit] lift_prune_queries, else 0; 0: off; a "
        "lift test costs about 20 executions)",
    )
    p.add_argument(
        "--lift-min-hold",
        type=fraction,
        default=None,
        metavar="F",
        help="success rule: the share of a component's planned grasps that must hold in the "
        "lift pruning (default: the hand file's [fit] lift_min_hold, else "
        f"{DEFAULT_LIFT_MIN_HOLD:g})",
    )
    p.add_argument(
        "--lift-rounds",
        type=positive_int,
        default=None,
        metavar="N",
        help="success rule: the lift pruning's most rounds, each on --lift-prune-queries "
        "fresh queries and run only while the previous one dropped components (default: "
        f"the hand file's [fit] lift_rounds, else {DEFAULT_LIFT_ROUNDS})",
    )
    p.add_argument(
        "--trust-samples",
        type=nonneg_int,
        default=0,
        metavar="N",
        help="last, grow each component's trust radius (metadata component_sigma) along "
        f"Mahalanobis radii {', '.join(f'{r:g}' for r in TRUST_GRID)} while at least "
        "--trust-min-success of N grasps on the radius pass and hold in the lift test; the "
        "planner then projects onto each component's own radius (default 0: off, one sigma)",
    )
    p.add_argument(
        "--trust-min-success",
        type=fraction,
        default=DEFAULT_TRUST_MIN_SUCCESS,
        metavar="F",
        help=f"share of a radius's grasps that must pass (default {DEFAULT_TRUST_MIN_SUCCESS:g})",
    )
    p.add_argument(
        "--trust-landing-queries",
        type=nonneg_int,
        default=0,
        metavar="N",
        help="with --trust-samples: then plan N held-out queries per round (at most 3) and step "
        "back the radius of each component whose planned grasps pass less often than "
        "--trust-min-success (default 0: off)",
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


def _check_outputs(args: argparse.Namespace) -> None:
    """The paths ``graspgmm fit`` writes, checked before it reads the data: the model file,
    ``OUT.train.npz`` with ``--min-quality-quantile``, the ``--plots`` folder."""
    from graspgmm.outputs import check_dir, check_file

    check_file(args.out, "model file")
    if args.min_quality_quantile:
        check_file(Path(args.out).with_suffix(".train.npz"), "training set")
    if args.plots is not None:
        check_dir(args.plots, "plots folder")


def run(args: argparse.Namespace) -> int:
    """The ``graspgmm fit`` handler; bad input raises a ValueError the CLI prints (exit 2)."""
    _check_outputs(args)
    if args.min_quality_quantile:
        args.data = _quality_filtered(args.data, args.out, args.min_quality_quantile)
    if args.components == "success":
        return _fit_by_success(args)
    return _fit_by_rule(args)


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


def settings_from_args(args: argparse.Namespace, hand=None, components: str | None = None):
    """The pipeline's fit settings (:class:`graspgmm.pipeline.FitSettings`) of the
    ``graspgmm fit`` options in ``args``, for a dataset of ``hand``.

    ``components`` overrides ``args.components``. Unless ``args.no_geometry``, the models carry
    the ``geometry`` section of the dataset's hand and object
    (:func:`graspgmm.scenario.geometry_for_metadata`; CoACD parts of concave objects are cached
    on disk, so a refit costs milliseconds).
    """
    from graspgmm.pipeline import FitSettings
    from graspgmm.selection import (
        DEFAULT_SUCCESS_K_RANGE,
        DEFAULT_SUCCESS_K_STEP,
        SUCCESS_SEED,
        lift_prune_queries_for,
    )
    from graspgmm.trust_radii import DEFAULT_TRUST_MIN_SUCCESS

    if not (args.reg_covar > 0 and np.isfinite(args.reg_covar)):
        raise FittingError(f"--reg-covar must be a positive number, got {args.reg_covar}")
    components = args.components if components is None else components
    success = args.components == "success"  # the sweep's defaults follow the rule asked for
    k_range = args.k_range or (DEFAULT_SUCCESS_K_RANGE if success else DEFAULT_K_RANGE)
    k_step = args.k_step or (DEFAULT_SUCCESS_K_STEP if success else DEFAULT_K_STEP)
    keep_all = getattr(args, "keep_all_components", False)
    lift_prune = getattr(args, "lift_prune_queries", None)
    if lift_prune is None:
        lift_prune = lift_prune_queries_for(hand)
    return FitSettings(
        components=components,
        k_range=tuple(k_range),
        k_step=k_step,
        encoding=args.encoding,
        seed=args.seed,
        success_queries=args.success_queries,
        # Another seed than `graspgmm evaluate`'s default (0), so that K is not chosen on its
        # queries.
        success_seed=args.seed + SUCCESS_SEED,
        landing_queries=0 if keep_all else args.landing_queries,
        lift_prune_queries=0 if keep_all else lift_prune,
        lift_min_hold=args.lift_min_hold,
        lift_rounds=args.lift_rounds,
        geometry=not getattr(args, "no_geometry", False),
        workers=args.workers,
        progress=not args.no_progress,
        restarts=args.restarts,
        reg_covar=args.reg_covar,
        hand=args.hand,
        validate=not keep_all,
        trust_samples=getattr(args, "trust_samples", 0),
        trust_min_success=getattr(args, "trust_min_success", DEFAULT_TRUST_MIN_SUCCESS),
        trust_landing_queries=getattr(args, "trust_landing_queries", 0),
    )


def _check_hand(ds) -> None:
    """The dataset's hand loads (a built-in, or a hand file still where it was), before any
    fitting: the geometry export and the success rule's simulator both need it."""
    from graspgmm.hands import get_hand

    get_hand(str(ds.metadata.get("hand")))


def fit_from_args(args: argparse.Namespace, components: str | None = None):
    """Load ``args.data`` and run the sweep of the ``graspgmm fit`` options in ``args``
    (:func:`graspgmm.pipeline.fit_sweep`); returns ``(dataset, FitResult)``."""
    from graspgmm.dataset import GraspDataset
    from graspgmm.pipeline import fit_sweep

    ds = GraspDataset.load(args.data)
    _check_hand(ds)
    settings = settings_from_args(args, ds.metadata.get("hand"), components)
    return ds, fit_sweep(ds, args.data, settings)


def _fit(args: argparse.Namespace):
    """The pipeline's fit step with the options in ``args``: ``(dataset, record, FitResult,
    model)``, the model written to ``args.out``."""
    from graspgmm.console import stdout_to_stderr
    from graspgmm.dataset import GraspDataset
    from graspgmm.pipeline import fit

    ds = GraspDataset.load(args.data)
    _check_hand(ds)
    settings = settings_from_args(args, ds.metadata.get("hand"))
    # PyBullet prints a banner from C when the success rule first loads it: not on stdout.
    with stdout_to_stderr():
        info, result = fit(args.data, args.out, settings)
    return ds, info, result, graspgmm.GmmModel.load(args.out)


def _fit_by_success(args: argparse.Namespace) -> int:
    """K by the success of planned grasps in the simulator (:mod:`graspgmm.selection`): each
    K's model is measured on the same held-out queries, the planner's nominal grasps only."""
    t0 = time.perf_counter()
    ds, info, result, model = _fit(args)
    seconds = time.perf_counter() - t0
    k, seed = info["k"], model.metadata["k_success"]["seed"]
    scores = {int(kk): v for kk, v in info["scores"].items()}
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
        print("lift     components  success  lift tests  held  dropped")
        for i, rd in enumerate(lifted["rounds"]):
            tests = f"{rd['lift_tests']}/{rd['lift_landings']}"
            held = "-" if rd["lift_held"] is None else f"{rd['lift_held']:.0%}"
            print(
                f"  {i:<7d}{rd['components']:<12d}{rd['success']:7.1%}  {tests:<10s}{held:>5s}"
                f"  {len(rd['dropped'])}"
            )
    again = model.metadata.get("sigma_pruned")
    if again:
        print(f"sigma again on the {again['components']} components left  success")
        for sg, sc in zip(again["sigmas"], again["success"], strict=True):
            print(f"  {sg:<5g}{sc:7.1%}{'  <-' if sg == again['planner_sigma'] else ''}")
    print(
        f"K = {k} (success on {args.success_queries} queries, seed {seed}; auto would pick "
        f"{result.k}) on {len(ds)} grasps, {args.encoding}: {seconds:.0f} s -> {args.out}"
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


def _fit_by_rule(args: argparse.Namespace) -> int:
    """A likelihood rule of the sweep, or a given K: no simulation."""
    from graspgmm.outputs import make_dir

    ds, _, result, model = _fit(args)
    md = model.metadata
    line = (
        f"K = {result.k} ({result.rule}) on {len(ds)} grasps x {result.features.shape[1]} dims, "
        f"{args.encoding}: BIC {md['bic']:.1f}, CV log-likelihood {md['cv_log_likelihood']:.3f}"
    )
    if result.sweep is not None:
        sw = result.sweep
        line += (
            f"; sweep K={sw.ks[0]}..{sw.ks[-1]} in {sw.seconds:.1f} s, BIC would pick "
            f"{choose_k(sw, 'bic')}, best CV {choose_k(sw, 'cv')}"
        )
    print(f"{line} -> {args.out}")
    if result.sweep is not None and result.sweep.n_not_converged:
        print(
            f"note: {result.sweep.n_not_converged} EM fits reached {DEFAULT_MAX_ITER} iterations",
            file=sys.stderr,
        )
    if result.near_cut > NEAR_CUT_WARN:
        print(
            f"warning: {result.near_cut:.0%} of the orientations lie within 10 degrees of the "
            f"{args.encoding} encoding's discontinuity; rot6 has none",
            file=sys.stderr,
        )
    if args.plots is not None:
        make_dir(args.plots)
        written = []
        if result.sweep is not None:
            written.append(plot_sweep(result.sweep, args.plots / "k_sweep.png", result.k))
        written.append(
            plot_slice(model, result.features, args.plots / "slice_xy.png", seed=args.seed)
        )
        print("plots: " + ", ".join(str(w) for w in written))
    return 0
