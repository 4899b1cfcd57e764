"""TODO"""

from __future__ import annotations

import argparse
import sys
import textwrap
from pathlib import Path

import numpy as np

import graspgmm
from graspgmm.argtypes import nonneg_int, positive_int
from graspgmm.errors import FittingError
from graspgmm.fitting.em import (
    DEFAULT_K_RANGE,
    DEFAULT_K_STEP,
    DEFAULT_MAX_ITER,
    DEFAULT_N_INIT,
    DEFAULT_REG_COVAR,
    choose_k,
)
from graspgmm.fitting.export import _file_sha256, fit_dataset
from graspgmm.fitting.features import DEFAULT_ENCODING, NEAR_CUT_WARN
from graspgmm.fitting.plots import plot_slice, plot_sweep

__all__ = [
    "add_arguments",
    "run_cli",
]

def _k_range(text: str) -> tuple[int, int]:
    parts = text.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        lo, hi = int(parts[0]), int(parts[1])
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO:HI, e.g. 5:80, got {text!r}") from None
    if lo < 1 or hi < lo:
        raise argparse.ArgumentTypeError(f"expected 1 <= LO <= HI, got {text!r}")
    return lo, hi


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``graspgmm fit`` options."""
    p.description = textwrap.fill(
        "Fit a Gaussian mixture to a grasp dataset (paper, sec. III.B): object-frame poses, "
        "orientations encoded as the planner encodes them, joints; normalized to zero mean and "
        "unit variance; EM with k-means initialization and restarts. K comes from a sweep with "
        "BIC and 5-fold cross-validation. Writes the model JSON the planner loads "
        "(docs/model-format.md) and, with --plots, the BIC/CV curves (k_sweep.png) and a 2-D "
        "slice of the model (slice_xy.png).",
        width=78,
    )
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.epilog = (
        "K rules (--components):\n"
        "  auto  largest K whose CV held-out log-likelihood is within one standard error of\n"
        "        the best (default; BIC picks far too few components for grasp data)\n"
        "  cv    K of the best CV held-out log-likelihood\n"
        "  bic   BIC's argmin (the paper's rule)\n"
        "  K     this many components, no sweep\n"
        "Runs are reproducible: the same data, options and --seed give the same model file."
    )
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
        default="auto",
        metavar="auto|cv|bic|K",
        help="how to choose the number of Gaussians (default auto, see below)",
    )
    p.add_argument(
        "--k-range",
        type=_k_range,
        default=DEFAULT_K_RANGE,
        metavar="LO:HI",
        help=f"inclusive K range of the sweep (default {DEFAULT_K_RANGE[0]}:{DEFAULT_K_RANGE[1]};"
        " clipped to what the data supports)",
    )
    p.add_argument(
        "--k-step",
        type=positive_int,
        default=DEFAULT_K_STEP,
        help="K step of the sweep (default 5)",
    )
    p.add_argument(
        "--encoding",
        choices=graspgmm.ENCODINGS,
        default=DEFAULT_ENCODING,
        help="orientation encoding: rot6 (default, continuous), axis_angle (the paper's "
        "Barrett), euler (the paper's iCub)",
    )
    p.add_argument("--hand", default=None, help="refuse a dataset of any other hand")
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
        help="processes for the sweep (default 1); the model does not depend on it",
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument(
        "--no-geometry",
        action="store_true",
        help="leave out the hand and object collision geometry the model carries by default "
        "(docs/geometry-format.md)",
    )


def fit_from_args(args: argparse.Namespace, components: str | None = None):
    """Load ``args.data`` and fit it with the ``graspgmm fit`` options in ``args``.

    ``components`` overrides ``args.components`` (the CLI's success rule fits the "auto" sweep
    first). Returns ``(dataset, FitResult)``. Unless ``args.no_geometry``, the result's models
    carry the ``geometry`` section of the dataset's hand and object
    (:func:`graspgmm.scenario.geometry_for_metadata`; CoACD parts of concave objects are cached
    on disk, so a refit costs milliseconds).
    """
    from graspgmm.dataset import GraspDataset

    if not (args.reg_covar > 0 and np.isfinite(args.reg_covar)):
        raise FittingError(f"--reg-covar must be a positive number, got {args.reg_covar}")
    ds = GraspDataset.load(args.data)
    result = fit_dataset(
        ds,
        components=args.components if components is None else components,
        k_range=args.k_range,
        k_step=args.k_step,
        encoding=args.encoding,
        hand=args.hand,
        seed=args.seed,
        n_init=args.restarts,
        reg_covar=args.reg_covar,
        workers=args.workers,
        progress=not args.no_progress,
        dataset_sha256=_file_sha256(args.data),
    )
    # After the fit, so that bad options fail before any mesh work.
    if not getattr(args, "no_geometry", False):
        from graspgmm.scenario import geometry_for_metadata

        try:
            result.geometry = geometry_for_metadata(ds.metadata)
        except (ValueError, OSError) as exc:
            raise FittingError(
                f"cannot export the hand and object geometry ({exc}); --no-geometry fits without it"
            ) from None
        result.model = result.model_for(result.k, result.rule)
    return ds, result


def run_cli(args: argparse.Namespace) -> int:
    """The ``graspgmm fit`` handler; bad input raises a ValueError the CLI prints (exit 2).

    ``graspgmm.cli`` has checked the output paths before calling it."""
    from graspgmm.outputs import make_dir

    ds, result = fit_from_args(args)
    result.model.save(args.out)
    md = result.model.metadata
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
            plot_slice(result.model, result.features, args.plots / "slice_xy.png", seed=args.seed)
        )
        print("plots: " + ", ".join(str(w) for w in written))
    return 0

