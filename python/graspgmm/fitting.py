"""Model learning (paper, sec. III.B): features, normalization, EM, the K sweep, export, plots.

The pipeline, from a :class:`~graspgmm.dataset.GraspDataset` to the model file the core loads:

1. :func:`feature_matrix` — one row per grasp: palm position in the object frame (m), the palm
   orientation encoded by :func:`graspgmm.encode_orientation` (the planner's own code), then the
   model-output joints (rad).
2. :class:`Normalization` — zero mean, unit variance per dimension (paper: "normalize the data so
   that all dimensions have a zero mean and a unit variance").
3. :func:`fit_gmm` — scikit-learn's EM with full covariances, k-means initialization, a small
   covariance regularization and several restarts, seeded so that a run is reproducible bit for
   bit.
4. :func:`sweep` — BIC and the 5-fold cross-validated held-out log-likelihood over a range of K
   (the paper's Fig. 3); :func:`choose_k` picks K by a documented rule.
5. :func:`to_model` — the fitted mixture as a :class:`graspgmm.GmmModel` (normalized parameters
   plus the normalization), with the fit's provenance in its metadata.

Orientation continuity
----------------------
The GMM must see orientations without jumps. Two sources of jumps exist:

* **The quaternion sign** (``q`` and ``-q`` are one rotation). Every encoding of the core is a
  function of the rotation matrix, not of the quaternion, so the sign never reaches the
  features: ``encode_orientation(q) == encode_orientation(-q)`` exactly (tested). No sign
  canonicalization is needed, in the fit or at query time.
* **The encoding's own cut.** ``rot6`` (two columns of the rotation matrix) is continuous on all
  of SO(3), so it has none; this is why it is the default. ``euler`` wraps at roll, yaw = ±π
  (and degenerates at pitch = ±π/2), ``axis_angle`` flips its axis at angle π and has an
  undefined axis at angle 0. For those two we deliberately do **not** unwrap or re-centre the
  angles: the planner encodes every query with the same core function in the object frame and
  has no place for a reference rotation, so data unwrapped relative to a reference would sit
  where no query is ever encoded. Instead the features are exactly the planner's encoding, a
  Gaussian never needs to model both sides of a cut as one blob as long as K is large enough,
  and :func:`near_cut_fraction` measures how much of the data lies within 10° of a cut; it is
  recorded in the model metadata (``orientation_near_cut``) and the CLI warns when it exceeds
  5%. (Removing the cut for these encodings would need a reference rotation in the model file,
  a core change.)

Choosing K
----------
See :func:`choose_k`. In short: BIC's argmin is reported, as in the paper, but not trusted
(FINDINGS.md: BIC picked K = 10 where K = 150 planned 5x more successful grasps). The default
rule ``"auto"`` takes the largest K whose 5-fold CV held-out log-likelihood is within one
standard error of the best CV score: CV guards against over-fitting, and among models CV cannot
tell apart we prefer the larger one, because planned-grasp success kept rising with K. The
final arbiter is grasp success on held-out queries in the simulator: ``choose_k(result.sweep,
"scores", scores={K: success})`` over the models of the sweep (:meth:`FitResult.model_for`),
with the scores of :func:`graspgmm.evaluation.success_scores`. ``graspgmm fit`` does this by
default (``--components success``, :func:`graspgmm.evaluation.fit_model_by_success`); this
module itself runs no simulation.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import textwrap
import time
import warnings
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

import graspgmm
from graspgmm.argtypes import nonneg_int, positive_int

__all__ = [
    "DEFAULT_ENCODING",
    "DEFAULT_K_RANGE",
    "DEFAULT_K_STEP",
    "DEFAULT_N_INIT",
    "DEFAULT_REG_COVAR",
    "MIN_POINTS_PER_COMPONENT",
    "RULES",
    "FitResult",
    "FittingError",
    "Normalization",
    "SweepResult",
    "add_arguments",
    "choose_k",
    "dataset_features",
    "feature_matrix",
    "fit_dataset",
    "fit_gmm",
    "max_components",
    "n_parameters",
    "near_cut_fraction",
    "plot_slice",
    "plot_sweep",
    "run_cli",
    "sweep",
    "to_model",
]

DEFAULT_ENCODING = "rot6"
DEFAULT_K_RANGE = (5, 80)
DEFAULT_K_STEP = 5
DEFAULT_N_INIT = 2
DEFAULT_N_FOLDS = 5
#: Added to every covariance diagonal, in normalized units (variance 1e-3 = 3% of a dimension's
#: standard deviation): keeps components with few points positive definite without visibly
#: smoothing the data.
DEFAULT_REG_COVAR = 1e-3
DEFAULT_MAX_ITER = 300
DEFAULT_TOL = 1e-3
#: K must leave at least this many points per component, on average, in a CV training fold.
MIN_POINTS_PER_COMPONENT = 3
RULES = ("auto", "cv", "bic", "scores")
#: Angle (rad) from an encoding's discontinuity within which a rotation counts as "near the cut".
NEAR_CUT_ANGLE = np.deg2rad(10.0)
NEAR_CUT_WARN = 0.05


class FittingError(ValueError):
    """The data or the options cannot give a model (bad input, never an internal failure)."""


# ---------------------------------------------------------------- features


def feature_matrix(
    hand_pose: np.ndarray, joints: np.ndarray, encoding: str = DEFAULT_ENCODING
) -> np.ndarray:
    """The GMM's data: position, encoded orientation, output joints.

    Parameters
    ----------
    hand_pose : ndarray, shape (N, 7)
        Palm poses in the object frame, ``(x, y, z, qx, qy, qz, qw)``; the quaternion's sign is
        irrelevant (see the module docstring).
    joints : ndarray, shape (N, n_out)
        Model-output joints.
    encoding : {"rot6", "axis_angle", "euler"}

    Returns
    -------
    ndarray, shape (N, 3 + dim(encoding) + n_out)

    Raises
    ------
    FittingError
        Unknown encoding, wrong shapes, or non-finite rows (the message lists the first rows).
    """
    if encoding not in graspgmm.ENCODINGS:
        raise FittingError(
            f"unknown orientation encoding {encoding!r}; known: {', '.join(graspgmm.ENCODINGS)}"
        )
    hand_pose = np.asarray(hand_pose, dtype=np.float64)
    joints = np.asarray(joints, dtype=np.float64)
    if hand_pose.ndim != 2 or hand_pose.shape[1] != 7:
        raise FittingError(f"hand_pose must have shape (N, 7), got {hand_pose.shape}")
    if joints.ndim != 2 or joints.shape[0] != hand_pose.shape[0]:
        raise FittingError(
            f"joints must have shape (N, n_out) with N = {len(hand_pose)}, got {joints.shape}"
        )
    bad = ~np.isfinite(hand_pose).all(axis=1) | ~np.isfinite(joints).all(axis=1)
    if bad.any():
        rows = np.flatnonzero(bad)
        shown = ", ".join(str(r) for r in rows[:5]) + (", ..." if len(rows) > 5 else "")
        raise FittingError(f"{len(rows)} rows contain NaN or infinity (rows {shown})")
    if len(hand_pose) == 0:
        raise FittingError("the dataset is empty: no grasp to fit")
    try:
        enc = graspgmm.encode_orientation(hand_pose[:, 3:], encoding)
    except graspgmm.GraspGmmError as exc:
        raise FittingError(f"cannot encode the orientations: {exc}") from None
    return np.hstack([hand_pose[:, :3], enc, joints])


def dataset_features(dataset, encoding: str = DEFAULT_ENCODING) -> tuple[np.ndarray, list[str]]:
    """:func:`feature_matrix` of a :class:`~graspgmm.dataset.GraspDataset`, with column names.

    Returns
    -------
    x : ndarray, shape (N, D)
    names : list of str, length D
    """
    x = feature_matrix(dataset.hand_pose, dataset.joints, encoding)
    d_enc = graspgmm.encoding_dim(encoding)
    names = ["x", "y", "z", *[f"{encoding}[{i}]" for i in range(d_enc)]]
    names += list(dataset.metadata.get("output_joints", []))
    names += [f"joint[{i}]" for i in range(len(names), x.shape[1])]
    return x, names[: x.shape[1]]


def near_cut_fraction(quaternions: np.ndarray, encoding: str) -> float:
    """Fraction of rotations within 10° of the encoding's discontinuity (0 for ``rot6``).

    ``euler``: roll or yaw within 10° of ±π, or pitch within 10° of ±π/2 (gimbal lock).
    ``axis_angle``: angle above π − 10° (the axis flips) or below 10° (the axis is undefined).

    Parameters
    ----------
    quaternions : ndarray, shape (N, 4)
    encoding : str

    Returns
    -------
    float
    """
    q = np.asarray(quaternions, dtype=np.float64)
    if len(q) == 0 or encoding == "rot6":
        return 0.0
    e = graspgmm.encode_orientation(q, encoding)
    if encoding == "euler":
        near = (
            (np.abs(e[:, 0]) > np.pi - NEAR_CUT_ANGLE)
            | (np.abs(e[:, 2]) > np.pi - NEAR_CUT_ANGLE)
            | (np.abs(e[:, 1]) > np.pi / 2 - NEAR_CUT_ANGLE)
        )
    elif encoding == "axis_angle":
        near = (e[:, 3] > np.pi - NEAR_CUT_ANGLE) | (e[:, 3] < NEAR_CUT_ANGLE)
    else:
        raise FittingError(f"unknown orientation encoding {encoding!r}")
    return float(near.mean())


@dataclass(frozen=True)
class Normalization:
    """Per-dimension affine map ``z = (x - mean) / scale`` to zero mean and unit variance.

    Attributes
    ----------
    mean, scale : ndarray, shape (D,)
        ``scale`` is the population standard deviation; a dimension whose standard deviation is
        below ``1e-12 * max(1, |mean|)`` (constant in the data) gets scale 1, so that it stays
        finite (all zeros) and the covariance regularization alone gives it a small variance.
    """

    mean: np.ndarray
    scale: np.ndarray

    @classmethod
    def fit(cls, x: np.ndarray) -> Normalization:
        """The normalization of data ``x``, shape (N, D)."""
        mean = x.mean(axis=0)
        std = x.std(axis=0)
        constant = std <= 1e-12 * np.maximum(1.0, np.abs(mean))
        return cls(mean=mean, scale=np.where(constant, 1.0, std))

    def apply(self, x: np.ndarray) -> np.ndarray:
        """Physical (N, D) -> normalized (N, D)."""
        return (x - self.mean) / self.scale

    def invert(self, z: np.ndarray) -> np.ndarray:
        """Normalized (N, D) -> physical (N, D)."""
        return z * self.scale + self.mean


# ---------------------------------------------------------------- EM


def n_parameters(k: int, d: int) -> int:
    """Free parameters of a K-component full-covariance GMM in D dims (what BIC counts)."""
    return (k - 1) + k * d + k * d * (d + 1) // 2


def max_components(n: int, n_folds: int = DEFAULT_N_FOLDS) -> int:
    """The largest K the data supports: :data:`MIN_POINTS_PER_COMPONENT` points per component
    in the smallest cross-validation training fold.

    Not ``n >= n_parameters(K)``: FINDINGS.md measured planned-grasp success still rising at
    K = 150 on 841 grasps (6,750 parameters), so the classical count would forbid the models
    that work. Below three points a component is a copy of single grasps whose covariance is the
    regularization alone, and k-means cannot place it meaningfully.
    """
    n_train = n - -(-n // n_folds) if n_folds > 1 else n  # n minus the largest fold
    return max(0, n_train // MIN_POINTS_PER_COMPONENT)


def _seed(seed: int, *key: int) -> int:
    """An independent 32-bit seed per (run seed, K, fold): results do not depend on order."""
    return int(np.random.SeedSequence([seed, *key]).generate_state(1)[0])


def fit_gmm(
    z: np.ndarray,
    k: int,
    *,
    seed: int = 0,
    n_init: int = DEFAULT_N_INIT,
    reg_covar: float = DEFAULT_REG_COVAR,
    max_iter: int = DEFAULT_MAX_ITER,
    tol: float = DEFAULT_TOL,
):
    """EM for a full-covariance GMM on normalized data, k-means initialized, best of ``n_init``.

    BLAS runs single-threaded: on a shared 2-core machine the default thread pools oversubscribe
    (a K = 80 fit took 22 s instead of 1.4 s), and one thread makes the result independent of the
    machine's core count. A fit that hits ``max_iter`` is kept (scikit-learn returns its best
    restart) and flagged by ``converged_``; the ConvergenceWarning is recorded, not raised.

    Parameters
    ----------
    z : ndarray, shape (N, D)
        Normalized data.
    k : int
    seed : int
        ``random_state`` of scikit-learn (k-means and the restarts).

    Returns
    -------
    sklearn.mixture.GaussianMixture
    """
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.mixture import GaussianMixture
    from threadpoolctl import threadpool_limits

    gmm = GaussianMixture(
        n_components=k,
        covariance_type="full",
        init_params="kmeans",
        reg_covar=reg_covar,
        n_init=n_init,
        max_iter=max_iter,
        tol=tol,
        random_state=seed,
    )
    with threadpool_limits(1), warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gmm.fit(z)
    return gmm


def _fit_task(args: tuple) -> tuple:
    """One unit of the sweep (picklable for the process pool)."""
    z, k, fold, train, test, seed, n_init, reg_covar = args
    if fold < 0:  # the full-data fit: BIC and the exportable model
        gmm = fit_gmm(z, k, seed=_seed(seed, k), n_init=n_init, reg_covar=reg_covar)
        return k, fold, gmm, float(gmm.bic(z)), float(gmm.score(z)), bool(gmm.converged_)
    gmm = fit_gmm(z[train], k, seed=_seed(seed, k, fold), n_init=1, reg_covar=reg_covar)
    return k, fold, None, float("nan"), float(gmm.score(z[test])), bool(gmm.converged_)


@dataclass
class SweepResult:
    """BIC and cross-validation over a range of K, on normalized data.

    Attributes
    ----------
    ks : ndarray of int, shape (M,)
    bic : ndarray, shape (M,)
        BIC of the full-data fit (best of ``n_init`` restarts); lower is better.
    train_ll : ndarray, shape (M,)
        Mean per-sample log-likelihood of the full-data fit on the data it was fitted to.
    cv_ll : ndarray, shape (M, n_folds)
        Mean per-sample held-out log-likelihood of each fold (normalized space; higher is
        better). One EM run per fold: the five folds already average the initialization noise.
    n_not_converged : int
        Fits that hit the iteration limit (kept; see :func:`fit_gmm`).
    seconds : float
        Wall time of the sweep.
    gmms : dict of int to GaussianMixture
        The full-data fit of every K, for export (:meth:`FitResult.model_for`).
    """

    ks: np.ndarray
    bic: np.ndarray
    train_ll: np.ndarray
    cv_ll: np.ndarray
    n_samples: int
    n_dims: int
    n_not_converged: int
    seconds: float
    gmms: dict = field(default_factory=dict, repr=False)

    @property
    def cv_mean(self) -> np.ndarray:
        """Mean over folds of the held-out log-likelihood, shape (M,)."""
        return self.cv_ll.mean(axis=1)

    @property
    def cv_sem(self) -> np.ndarray:
        """Standard error over folds of the held-out log-likelihood, shape (M,)."""
        n = self.cv_ll.shape[1]
        return self.cv_ll.std(axis=1, ddof=1) / np.sqrt(n) if n > 1 else np.zeros(len(self.ks))

    def index(self, k: int) -> int:
        """Position of K in :attr:`ks`."""
        hits = np.flatnonzero(self.ks == k)
        if not len(hits):
            raise FittingError(f"K = {k} is not in the sweep ({self.ks.tolist()})")
        return int(hits[0])


def sweep(
    z: np.ndarray,
    ks: Sequence[int],
    *,
    seed: int = 0,
    n_init: int = DEFAULT_N_INIT,
    n_folds: int = DEFAULT_N_FOLDS,
    reg_covar: float = DEFAULT_REG_COVAR,
    workers: int = 1,
    progress: bool = True,
) -> SweepResult:
    """Fit every K on all the data (BIC) and by ``n_folds``-fold cross-validation.

    The folds come from ``KFold(shuffle=True, random_state=seed)``; each fit has its own seed
    derived from ``(seed, K, fold)``, so the result does not depend on ``workers`` or on the
    order of the fits. Data are normalized once on the whole set (a linear map: it shifts
    every held-out log-likelihood by the same constant and cannot change which K wins).

    Parameters
    ----------
    z : ndarray, shape (N, D)
        Normalized data.
    ks : sequence of int
        Component counts, each in ``[1, max_components(N, n_folds)]``.
    workers : int
        Processes; 1 runs in this process.
    progress : bool
        A tqdm bar over the fits, on stderr.

    Returns
    -------
    SweepResult
    """
    from sklearn.model_selection import KFold
    from tqdm import tqdm

    ks = np.array(sorted(set(int(k) for k in ks)), dtype=np.int64)
    n, d = z.shape
    if len(ks) == 0:
        raise FittingError("the K range is empty")
    limit = max_components(n, n_folds)
    if ks[0] < 1 or ks[-1] > limit:
        raise FittingError(
            f"K = {ks[-1] if ks[-1] > limit else ks[0]} is outside what {n} grasps support "
            f"(1..{limit}: {MIN_POINTS_PER_COMPONENT} points per component in a CV fold)"
        )
    folds = list(KFold(n_folds, shuffle=True, random_state=seed).split(z))
    tasks = []
    for k in ks[::-1]:  # the largest K first: better load balance across workers
        tasks.append((z, int(k), -1, None, None, seed, n_init, reg_covar))
        for f, (train, test) in enumerate(folds):
            tasks.append((z, int(k), f, train, test, seed, n_init, reg_covar))
    bic = np.full(len(ks), np.nan)
    train_ll = np.full(len(ks), np.nan)
    cv = np.full((len(ks), n_folds), np.nan)
    gmms: dict[int, Any] = {}
    not_converged = 0
    t0 = time.perf_counter()
    bar = tqdm(total=len(tasks), desc=f"EM sweep K={ks[0]}..{ks[-1]}", disable=not progress)
    pos = {int(k): i for i, k in enumerate(ks)}

    def collect(res: tuple) -> None:
        nonlocal not_converged
        k, fold, gmm, b, ll, conv = res
        i = pos[k]
        if fold < 0:
            gmms[k], bic[i], train_ll[i] = gmm, b, ll
        else:
            cv[i, fold] = ll
        not_converged += not conv
        bar.set_postfix_str(f"K={k}", refresh=False)
        bar.update()

    try:
        if workers <= 1:
            for t in tasks:
                collect(_fit_task(t))
        else:
            with ProcessPoolExecutor(max_workers=workers) as pool:
                for res in pool.map(_fit_task, tasks, chunksize=1):
                    collect(res)
    finally:
        bar.close()
    return SweepResult(
        ks=ks,
        bic=bic,
        train_ll=train_ll,
        cv_ll=cv,
        n_samples=n,
        n_dims=d,
        n_not_converged=not_converged,
        seconds=time.perf_counter() - t0,
        gmms=gmms,
    )


def choose_k(
    result: SweepResult,
    rule: str = "auto",
    *,
    scores: Mapping[int, float] | None = None,
) -> int:
    """Pick K from a sweep.

    Rules
    -----
    ``"auto"`` (default)
        The largest K whose mean CV held-out log-likelihood is within one standard error (over
        folds) of the best mean. Cross-validation rejects the K that over-fit; within the band
        where held-out likelihood cannot distinguish the models, the larger K wins because
        planned-grasp success kept rising with K well past the likelihood's optimum
        (FINDINGS.md: 14% at BIC's K = 10, 65% at K = 150 on the ashtray). This is the
        usual one-standard-error rule, but leaning to complexity instead of away from it.
    ``"cv"``
        The K of the best mean CV held-out log-likelihood.
    ``"bic"``
        BIC's argmin, the paper's rule; kept for comparison, known to pick too few components.
    ``"scores"``
        The K with the highest external score, ``scores = {K: value}`` over (a subset of) the
        sweep's K — the hook for choosing K by simulated grasp success on held-out queries
        (issue 6): evaluate :meth:`FitResult.model_for` for each K and pass the success rates.
        Ties go to the smaller K.

    Returns
    -------
    int
    """
    if rule == "bic":
        return int(result.ks[int(np.argmin(result.bic))])
    if rule == "cv":
        return int(result.ks[int(np.argmax(result.cv_mean))])
    if rule == "auto":
        mean, sem = result.cv_mean, result.cv_sem
        best = int(np.argmax(mean))
        ok = np.flatnonzero(mean >= mean[best] - sem[best])
        return int(result.ks[ok.max()])
    if rule == "scores":
        if not scores:
            raise FittingError('rule "scores" needs scores={K: value}')
        known = set(result.ks.tolist())
        unknown = sorted(set(scores) - known)
        if unknown:
            raise FittingError(f"scores for K not in the sweep: {unknown}")
        return int(max(sorted(scores), key=lambda k: scores[k]))
    raise FittingError(f"unknown rule {rule!r}; known: {', '.join(RULES)}")


# ---------------------------------------------------------------- export


def to_model(
    gmm,
    normalization: Normalization,
    n_query: int,
    encoding: str | None,
    metadata: Mapping[str, Any],
    geometry: Mapping[str, Any] | None = None,
) -> graspgmm.GmmModel:
    """The fitted mixture as the core's model.

    scikit-learn fitted the *normalized* data, so its ``means_`` and ``covariances_`` are
    already in the model file's normalized space; the normalization goes alongside
    (``x = z * scale + mean``).

    Parameters
    ----------
    gmm : sklearn.mixture.GaussianMixture
        Fitted with ``covariance_type="full"`` on data of D columns.
    normalization : Normalization
    n_query : int
        The first ``n_query`` columns are the query (position and encoded orientation), the
        rest the outputs (joints).
    encoding : str or None
    metadata : mapping
        Must hold ``hand``, ``object`` (str) and ``training_size`` (int); any JSON value else.
    geometry : mapping, optional
        The model file's ``geometry`` section (docs/geometry-format.md), from
        :func:`graspgmm.geometry.export_geometry`; None writes none.
    """
    d = gmm.means_.shape[1]
    # Only passed when given, so that a model without geometry needs nothing of the core
    # beyond the constructor it always had.
    extra = {} if geometry is None else {"geometry": dict(geometry)}
    try:
        return graspgmm.GmmModel(
            np.asarray(gmm.weights_, dtype=np.float64),
            np.asarray(gmm.means_, dtype=np.float64),
            np.asarray(gmm.covariances_, dtype=np.float64),
            list(range(n_query)),
            list(range(n_query, d)),
            normalization.mean,
            normalization.scale,
            encoding,
            dict(metadata),
            **extra,
        )
    except graspgmm.ModelError as exc:
        raise FittingError(f"the fitted mixture is not a valid model: {exc}") from None


@dataclass
class FitResult:
    """What :func:`fit_dataset` returns.

    Attributes
    ----------
    model : graspgmm.GmmModel
    k : int
    rule : str
        ``"explicit"`` when K was given, else the rule of :func:`choose_k`.
    features : ndarray, shape (N, D)
        Physical-unit features the model was fitted to.
    names : list of str
    normalization : Normalization
    gmm : sklearn.mixture.GaussianMixture
    sweep : SweepResult or None
        None when K was given explicitly.
    fits : SweepResult
        The fits behind the model (the sweep, or the single explicit K); see :meth:`model_for`.
    cv_ll : ndarray, shape (n_folds,)
        Held-out log-likelihood per fold at the chosen K.
    near_cut : float
        :func:`near_cut_fraction` of the training orientations.
    seconds : float
    """

    model: graspgmm.GmmModel
    k: int
    rule: str
    features: np.ndarray
    names: list[str]
    normalization: Normalization
    gmm: Any
    sweep: SweepResult | None
    cv_ll: np.ndarray
    near_cut: float
    seconds: float
    fits: SweepResult | None = field(repr=False, default=None)
    encoding: str = DEFAULT_ENCODING
    base_metadata: dict = field(repr=False, default_factory=dict)
    #: The ``geometry`` section every exported model carries (None: none).
    geometry: dict | None = field(repr=False, default=None)
    #: Per K, which components :meth:`model_for` keeps (bool, shape (K,)), set by
    #: :func:`graspgmm.evaluation.validate_components`; a K without a mask keeps all.
    component_masks: dict = field(repr=False, default_factory=dict)

    def model_for(self, k: int, rule: str = "sweep") -> graspgmm.GmmModel:
        """The full-data fit of the sweep at K, exported like :attr:`model`.

        The hook for choosing K by grasp success (issue 6): evaluate ``model_for(K)`` for each
        K in ``sweep.ks``, then ``choose_k(sweep, "scores", scores={K: success})``.
        """
        res = self.fits
        i = res.index(k)
        gmm = res.gmms[int(k)]
        md = dict(self.base_metadata)
        keep = self.component_masks.get(int(k))
        if keep is not None:
            md["components_validated"] = {
                "fitted": int(k),
                "succeeded": int(keep.sum()),
                "rule": "the component's mean grasp, executed, is feasible, collision-free "
                "and force-closure; all are kept when none is",
            }
        if keep is not None and keep.any() and not keep.all():
            # A mixture of the kept components, priors renormalized to sum to 1.
            w = np.asarray(gmm.weights_)[keep]
            gmm = SimpleNamespace(
                weights_=w / w.sum(),
                means_=np.asarray(gmm.means_)[keep],
                covariances_=np.asarray(gmm.covariances_)[keep],
                converged_=gmm.converged_,
            )
        md.update(
            {
                "n_components": len(gmm.weights_),
                "k_rule": rule,
                "bic": float(res.bic[i]),
                "cv_log_likelihood": float(res.cv_mean[i]),
                "cv_log_likelihood_sem": float(res.cv_sem[i]),
                "train_log_likelihood": float(res.train_ll[i]),
                "converged": bool(gmm.converged_),
            }
        )
        n_query = 3 + graspgmm.encoding_dim(self.encoding)
        return to_model(gmm, self.normalization, n_query, self.encoding, md, self.geometry)


def _file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _parse_components(components: str | int) -> tuple[str, int | None]:
    if isinstance(components, (int, np.integer)) and not isinstance(components, bool):
        k = int(components)
    elif isinstance(components, str) and components.strip().lstrip("+").isdigit():
        k = int(components)
    elif isinstance(components, str) and components in ("auto", "cv", "bic"):
        return components, None
    else:
        raise FittingError(
            f"--components must be auto, cv, bic or a positive integer (graspgmm fit also "
            f"takes success), got {components!r}"
        )
    if k < 1:
        raise FittingError(f"the number of components must be >= 1, got {k}")
    return "explicit", k


def fit_dataset(
    dataset,
    *,
    components: str | int = "auto",
    k_range: tuple[int, int] = DEFAULT_K_RANGE,
    k_step: int = DEFAULT_K_STEP,
    encoding: str = DEFAULT_ENCODING,
    hand: str | None = None,
    seed: int = 0,
    n_init: int = DEFAULT_N_INIT,
    n_folds: int = DEFAULT_N_FOLDS,
    reg_covar: float = DEFAULT_REG_COVAR,
    workers: int = 1,
    progress: bool = False,
    dataset_sha256: str | None = None,
) -> FitResult:
    """Fit a grasp model to a dataset: features, normalization, K, EM, export.

    Parameters
    ----------
    dataset : GraspDataset
    components : "auto", "cv", "bic" or int
        A rule of :func:`choose_k` over a sweep of ``k_range``, or an explicit K (no sweep; the
        CV score at that K is still computed and recorded).
    k_range : (int, int)
        Inclusive range of the sweep, stepped by ``k_step`` (the upper end always included).
        An upper end beyond :func:`max_components` is clipped to it; a lower end beyond it is
        an error.
    encoding : str
        Orientation encoding; ``"rot6"`` by default (continuous, see the module docstring).
    hand : str, optional
        The hand the model is for; a dataset of another hand is rejected.
    seed : int
    dataset_sha256 : str, optional
        Recorded in the metadata (:func:`run_cli` passes the file's hash).

    Raises
    ------
    FittingError
        Bad input: empty or tiny dataset, non-finite rows, another hand, unknown encoding, a K
        the data cannot support.
    """
    t0 = time.perf_counter()
    meta = dataset.metadata
    if hand is not None and meta.get("hand") != hand:
        raise FittingError(
            f"the dataset is for hand {meta.get('hand')!r}, not the requested {hand!r}"
        )
    rule, k_explicit = _parse_components(components)
    x, names = dataset_features(dataset, encoding)
    n, d = x.shape
    one = n_parameters(1, d)
    if n < max(one, n_folds):
        raise FittingError(
            f"the dataset is too small: {n} grasps, fewer than the {one} parameters of a single "
            f"full-covariance Gaussian in {d} dimensions"
        )
    limit = max_components(n, n_folds)
    norm = Normalization.fit(x)
    z = norm.apply(x)
    if k_explicit is not None:
        if k_explicit > limit:
            raise FittingError(
                f"K = {k_explicit} is more than {n} grasps support (at most {limit}: "
                f"{MIN_POINTS_PER_COMPONENT} points per component in a CV training fold)"
            )
        ks = [k_explicit]
    else:
        lo, hi = int(k_range[0]), int(k_range[1])
        if lo < 1 or hi < lo or k_step < 1:
            raise FittingError(f"bad K range {lo}:{hi} (step {k_step})")
        if lo > limit:
            raise FittingError(
                f"the K range starts at {lo}, more than {n} grasps support (at most {limit})"
            )
        hi = min(hi, limit)
        ks = sorted(set(range(lo, hi + 1, k_step)) | {hi})
    res = sweep(
        z,
        ks,
        seed=seed,
        n_init=n_init,
        n_folds=n_folds,
        reg_covar=reg_covar,
        workers=workers,
        progress=progress,
    )
    k = k_explicit if k_explicit is not None else choose_k(res, rule)
    i = res.index(k)
    gmm = res.gmms[k]
    import sklearn

    near = near_cut_fraction(dataset.hand_pose[:, 3:], encoding)
    base = {
        "hand": str(meta.get("hand", "")),
        "object": str(meta.get("object", "")),
        "training_size": int(n),
        "cv_folds": int(n_folds),
        "encoding": encoding,
        "orientation_near_cut": near,
        "feature_names": names,
        "reg_covar": float(reg_covar),
        "n_init": int(n_init),
        "seed": int(seed),
        "sklearn_version": sklearn.__version__,
        "graspgmm_version": graspgmm.__version__,
    }
    if dataset_sha256 is not None:
        base["dataset_sha256"] = dataset_sha256
    if k_explicit is None:
        base["k_sweep"] = {
            "ks": res.ks.tolist(),
            "bic": res.bic.tolist(),
            "cv_log_likelihood": res.cv_mean.tolist(),
            "k_bic": choose_k(res, "bic"),
            "k_cv": choose_k(res, "cv"),
        }
    result = FitResult(
        model=None,
        k=int(k),
        rule=rule,
        features=x,
        names=names,
        normalization=norm,
        gmm=gmm,
        sweep=res if k_explicit is None else None,
        cv_ll=res.cv_ll[i].copy(),
        near_cut=near,
        seconds=0.0,
        fits=res,
        encoding=encoding,
        base_metadata=base,
    )
    result.model = result.model_for(k, rule)
    result.seconds = time.perf_counter() - t0
    return result


# ---------------------------------------------------------------- plots


def plot_sweep(result: SweepResult, path: str | Path, chosen_k: int | None = None) -> Path:
    """BIC and 5-fold CV curves over K, as the paper's Fig. 3 (PNG, Agg backend).

    Left: BIC of the full-data fit. Right: held-out log-likelihood per sample, mean ± standard
    deviation over folds, with the training log-likelihood for comparison. Vertical lines mark
    BIC's argmin and ``chosen_k``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(8.5, 3.2), dpi=90)
    k_bic = choose_k(result, "bic")
    ax1.plot(result.ks, result.bic, "o-", ms=3, color="C0")
    ax1.set_xlabel("number of Gaussians K")
    ax1.set_ylabel("BIC (lower is better)")
    ax1.set_title("Bayesian information criterion")
    sd = result.cv_ll.std(axis=1)
    ax2.errorbar(
        result.ks, result.cv_mean, yerr=sd, fmt="o-", ms=3, capsize=2, color="C1", label="held out"
    )
    ax2.plot(result.ks, result.train_ll, "--", color="0.5", label="training")
    ax2.set_xlabel("number of Gaussians K")
    ax2.set_ylabel("log-likelihood per grasp")
    ax2.set_title(f"{result.cv_ll.shape[1]}-fold cross-validation")
    for ax in (ax1, ax2):
        ax.axvline(k_bic, color="C0", ls=":", lw=1, label=f"BIC argmin K={k_bic}")
        if chosen_k is not None:
            ax.axvline(chosen_k, color="C3", ls="-", lw=1, label=f"chosen K={chosen_k}")
        ax.grid(alpha=0.3)
    ax2.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_slice(
    model: graspgmm.GmmModel,
    features: np.ndarray,
    path: str | Path,
    *,
    dims: tuple[int, int] = (0, 1),
    n_queries: int = 6,
    sigma: float = 1.0,
    seed: int = 0,
) -> Path:
    """A 2-D slice of the model, as the paper's Fig. 4 (PNG, Agg backend).

    Constant-likelihood contours of the model's marginal over two (query) dimensions, the 1σ
    ellipse of every Gaussian's marginal, the training points, and a few queries with their
    projections by :meth:`graspgmm.Planner.plan_query` joined by lines. A query is a training
    grasp's query with its position pushed outward from the data's centre by 1.5-3 standard
    deviations (the orientation kept), so most of them need projecting. The projection happens
    in the full query space; the figure shows its trace in the two dimensions.

    Parameters
    ----------
    model : graspgmm.GmmModel
    features : ndarray, shape (N, D)
        Physical-unit training features (:attr:`FitResult.features`).
    dims : (int, int)
        Two query dimensions (default: x and y).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Ellipse

    path = Path(path)
    i, j = dims
    mean, scale = model.mean, model.scale
    mu = model.means[:, [i, j]] * scale[[i, j]] + mean[[i, j]]
    s = np.outer(scale[[i, j]], scale[[i, j]])
    cov = model.covariances[:, [i, j]][:, :, [i, j]] * s
    pri = model.priors
    pts = features[:, [i, j]]
    lo, hi = pts.min(0), pts.max(0)
    pad = 0.35 * (hi - lo)
    gx = np.linspace(lo[0] - pad[0], hi[0] + pad[0], 160)
    gy = np.linspace(lo[1] - pad[1], hi[1] + pad[1], 160)
    xx, yy = np.meshgrid(gx, gy)
    grid = np.stack([xx.ravel(), yy.ravel()], axis=1)
    dens = np.zeros(len(grid))
    for p, m, c in zip(pri, mu, cov, strict=True):
        inv = np.linalg.inv(c)
        diff = grid - m
        md = np.einsum("ni,ij,nj->n", diff, inv, diff)
        dens += p * np.exp(-0.5 * md) / (2 * np.pi * np.sqrt(np.linalg.det(c)))
    fig, ax = plt.subplots(figsize=(5.2, 4.6), dpi=90)
    ax.scatter(pts[:, 0], pts[:, 1], s=2, color="0.6", alpha=0.5, label="training grasps")
    levels = np.quantile(dens[dens > 0], [0.5, 0.7, 0.85, 0.95, 0.99])
    ax.contour(
        xx, yy, dens.reshape(xx.shape), levels=np.unique(levels), cmap="viridis", linewidths=0.8
    )
    for m, c in zip(mu, cov, strict=True):
        w, v = np.linalg.eigh(c)
        ang = np.degrees(np.arctan2(v[1, 1], v[0, 1]))
        e = Ellipse(m, 2 * np.sqrt(w[1]), 2 * np.sqrt(w[0]), angle=ang, fill=False, lw=0.7)
        e.set_edgecolor("C0")
        ax.add_patch(e)
    planner = graspgmm.Planner(model, sigma=sigma)
    rng = np.random.default_rng(seed)
    nq = len(model.query_dims)
    centre = features[:, :3].mean(0)
    spread = features[:, :3].std(0)
    for r in rng.choice(len(features), size=min(n_queries, len(features)), replace=False):
        q = features[r, :nq].copy()
        u = (q[:3] - centre) / spread  # outward, in standard deviations
        u /= np.linalg.norm(u) + 1e-12
        q[:3] = centre + u * spread * rng.uniform(1.5, 3.0)
        q_star = planner.plan_query(q)[0]
        ax.plot([q[i], q_star[i]], [q[j], q_star[j]], "-", color="C3", lw=1)
        ax.plot(q[i], q[j], "x", color="C3", ms=6)
        ax.plot(q_star[i], q_star[j], "o", color="C3", ms=4, mfc="none")
    ax.plot([], [], "x-", color="C3", label="query → projection")
    ax.plot([], [], "-", color="C0", lw=0.7, label="1σ of each Gaussian")
    names = model.metadata.get("feature_names") or []
    ax.set_xlabel(f"{names[i] if i < len(names) else f'dim {i}'} (m)")
    ax.set_ylabel(f"{names[j] if j < len(names) else f'dim {j}'} (m)")
    ax.set_xlim(gx[0], gx[-1])
    ax.set_ylim(gy[0], gy[-1])
    ax.set_aspect("equal")
    ax.set_title(f"K = {model.n_components}: marginal likelihood contours", fontsize=10)
    ax.legend(fontsize=7, loc="upper right", framealpha=0.9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


# ---------------------------------------------------------------- CLI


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


def _core_takes_geometry() -> bool:
    """Whether the compiled core's GmmModel accepts a ``geometry`` section."""
    return hasattr(graspgmm.GmmModel, "geometry")


def fit_from_args(args: argparse.Namespace, components: str | None = None):
    """Load ``args.data`` and fit it with the ``graspgmm fit`` options in ``args``.

    ``components`` overrides ``args.components`` (the CLI's success rule fits the "auto" sweep
    first). Returns ``(dataset, FitResult)``. Unless ``args.no_geometry``, the result's models
    carry the ``geometry`` section of the dataset's hand and object
    (:func:`graspgmm.geometry.geometry_for_metadata`; CoACD parts of concave objects are cached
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
    # After the fit, so that bad options fail before any mesh work; a core built before the
    # geometry section existed gets the model without it.
    if not getattr(args, "no_geometry", False) and _core_takes_geometry():
        from graspgmm.geometry import geometry_for_metadata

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
