"""Figures of a fit: the K sweep and a slice of the mixture over the training grasps."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import graspgmm
from graspgmm.fitting.em import SweepResult, choose_k

__all__ = [
    "plot_slice",
    "plot_sweep",
]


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
