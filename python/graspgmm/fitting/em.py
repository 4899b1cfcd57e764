"""EM and the K sweep: scikit-learn's Gaussian mixtures over a range of K, scored by BIC and
cross-validated held-out log-likelihood, and the rules that choose K from them.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from graspgmm.errors import FittingError
from graspgmm.parallel import map_unordered, using_ray

__all__ = [
    "DEFAULT_K_RANGE",
    "DEFAULT_K_STEP",
    "DEFAULT_N_INIT",
    "DEFAULT_REG_COVAR",
    "MIN_POINTS_PER_COMPONENT",
    "RULES",
    "SweepResult",
    "choose_k",
    "fit_gmm",
    "max_components",
    "n_parameters",
    "sweep",
]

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


def n_parameters(k: int, d: int) -> int:
    """Free parameters of a K-component full-covariance GMM in D dims (what BIC counts)."""
    return (k - 1) + k * d + k * d * (d + 1) // 2


def max_components(n: int, n_folds: int = DEFAULT_N_FOLDS) -> int:
    """The largest K the data supports: :data:`MIN_POINTS_PER_COMPONENT` points per component
    in the smallest cross-validation training fold.

    Not ``n >= n_parameters(K)``: planned-grasp success keeps rising at K = 150 on 841 grasps
    (6,750 parameters), so the classical count would forbid the models that work. Below three
    points a component is a copy of single grasps whose covariance is the regularization alone, and
    k-means cannot place it meaningfully.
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


def _fit_on_worker(_state, task: tuple) -> tuple:
    return _fit_task(task)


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
        if using_ray():  # each (K, fold) fit is a Ray task
            for res in map_unordered(_fit_on_worker, tasks):
                collect(res)
        elif workers <= 1:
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
        planned-grasp success keeps rising with K well past the likelihood's optimum. This is the
        usual one-standard-error rule, but leaning to complexity instead of away from it.
    ``"cv"``
        The K of the best mean CV held-out log-likelihood.
    ``"bic"``
        BIC's argmin, the paper's rule; kept for comparison, known to pick too few components.
    ``"scores"``
        The K with the highest external score, ``scores = {K: value}`` over (a subset of) the
        sweep's K — the hook for choosing K by simulated grasp success on held-out queries
        (:mod:`graspgmm.selection`): evaluate :meth:`FitResult.model_for` for each K and pass the
        success rates. Ties go to the smaller K.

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
