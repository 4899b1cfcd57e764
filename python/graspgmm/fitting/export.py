"""From a dataset to the model file the core loads: the sweep, the chosen K and the export with
the fit's provenance.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np

import graspgmm
from graspgmm.errors import FittingError, TooFewGraspsError
from graspgmm.fitting.em import (
    DEFAULT_K_RANGE,
    DEFAULT_K_STEP,
    DEFAULT_N_FOLDS,
    DEFAULT_N_INIT,
    DEFAULT_REG_COVAR,
    MIN_POINTS_PER_COMPONENT,
    SweepResult,
    choose_k,
    max_components,
    n_parameters,
    sweep,
)
from graspgmm.fitting.features import (
    DEFAULT_ENCODING,
    Normalization,
    dataset_features,
    near_cut_fraction,
)

__all__ = [
    "FitResult",
    "fit_dataset",
    "to_model",
]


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
    #: :func:`graspgmm.selection.validate_components`; a K without a mask keeps all.
    component_masks: dict = field(repr=False, default_factory=dict)

    def model_for(self, k: int, rule: str = "sweep") -> graspgmm.GmmModel:
        """The full-data fit of the sweep at K, exported like :attr:`model`.

        The hook for choosing K by grasp success (:mod:`graspgmm.selection`): evaluate
        ``model_for(K)`` for each K in ``sweep.ks``, then ``choose_k(sweep, "scores", scores={K:
        success})``.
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
        raise TooFewGraspsError(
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
