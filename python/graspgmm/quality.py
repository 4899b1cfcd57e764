"""Grasp quality: force closure, the Ferrari–Canny L1 epsilon, and the paper's Q (eq. 3).

Pure numpy/scipy; no simulator.

Model
-----
Each contact ``i`` has a point ``p_i`` and a unit normal ``n_i`` pointing *into* the object (the
direction in which the finger pushes). Coulomb friction with coefficient ``mu`` is linearised by a
pyramid of ``n_edges`` edges ``d_ik = n_i + mu (cos a_k t1 + sin a_k t2)``, so each edge has unit
normal component. A *hard* point contact contributes the primitive wrenches
``(d_ik, (p_i - c) x d_ik / rho)``; a *soft-finger* contact can also resist a torsional moment
about ``n_i`` up to ``gamma f_n`` with ``gamma = (2/3) mu a`` (uniform pressure on a disc of radius
``a``, the contact-patch radius), giving ``2 n_edges`` primitives ``(d_ik, ((p_i - c) x d_ik
+/- gamma n_i) / rho)``. ``c`` is the object's centre of mass and ``rho`` its characteristic
radius, so torques are scale-free.

The L1 grasp wrench space is the convex hull of all primitives (the sum of normal forces is at
most one). The grasp is force-closure when the origin lies strictly inside it; epsilon is the
distance from the origin to the nearest facet (0 when not force-closure).

Defaults: ``mu = 1.0`` with soft-finger contacts, GraspIt!'s setting for the rubber-coated Barrett
links against wood, which is how the paper's Barrett data were generated; hard contacts at ``mu =
0.5`` yield about three times fewer force-closure grasps. Both are configurable.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError

__all__ = [
    "DEFAULT_CONTACT_MODEL",
    "DEFAULT_MU",
    "DEFAULT_PATCH_RADIUS",
    "MERGE_RADIUS",
    "QualityError",
    "contact_wrenches",
    "ferrari_canny_l1",
    "friction_pyramid",
    "is_force_closure",
    "paper_quality_q",
    "wrench_space_epsilon",
]

DEFAULT_MU = 1.0
DEFAULT_CONTACT_MODEL = "soft"
#: Contact-patch radius (m) of a soft finger pad, for the torsional friction limit.
DEFAULT_PATCH_RADIUS = 0.005
#: Contacts closer than this (m) merge into one, by contact model: a soft-finger contact models
#: a whole patch; hard contacts keep a patch's extent.
MERGE_RADIUS = {"soft": 0.02, "hard": 0.005}
_MODELS = ("hard", "soft")


class QualityError(ValueError):
    """Bad input to a quality function (shapes, non-finite values, bad parameters)."""


def _check_contacts(points, normals) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(points, dtype=float)
    n = np.asarray(normals, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or n.shape != p.shape:
        raise QualityError(f"points and normals must both be (M, 3), got {p.shape} and {n.shape}")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(n))):
        raise QualityError("contact points and normals must be finite")
    norm = np.linalg.norm(n, axis=1)
    if np.any(norm < 1e-9):
        raise QualityError("contact normals must be non-zero")
    return p, n / norm[:, None]


def friction_pyramid(normals: np.ndarray, mu: float, n_edges: int = 8) -> np.ndarray:
    """Edges of linearised friction cones.

    Parameters
    ----------
    normals : ndarray, shape (M, 3)
        Unit inward contact normals.
    mu : float
        Coulomb friction coefficient, >= 0.
    n_edges : int
        Edges per pyramid, >= 3.

    Returns
    -------
    ndarray, shape (M, n_edges, 3)
        Edge force directions, each with unit component along its normal.
    """
    if not (np.isfinite(mu) and mu >= 0):
        raise QualityError(f"friction coefficient must be finite and >= 0, got {mu}")
    if int(n_edges) != n_edges or n_edges < 3:
        raise QualityError(f"n_edges must be an integer >= 3, got {n_edges}")
    n = np.asarray(normals, dtype=float)
    # Any tangent basis will do; pick the axis least aligned with n to stay well conditioned.
    helper = np.eye(3)[np.argmin(np.abs(n), axis=1)]
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1, axis=1)[:, None]
    t2 = np.cross(n, t1)
    a = 2 * np.pi * np.arange(n_edges) / n_edges
    tang = np.cos(a)[None, :, None] * t1[:, None, :] + np.sin(a)[None, :, None] * t2[:, None, :]
    return n[:, None, :] + mu * tang


def contact_wrenches(
    points: np.ndarray,
    normals: np.ndarray,
    center: np.ndarray,
    radius: float,
    *,
    mu: float = DEFAULT_MU,
    contact_model: str = DEFAULT_CONTACT_MODEL,
    patch_radius: float = DEFAULT_PATCH_RADIUS,
    n_edges: int = 8,
) -> np.ndarray:
    """Primitive contact wrenches of a grasp.

    Parameters
    ----------
    points : ndarray, shape (M, 3)
        Contact points (object frame, m).
    normals : ndarray, shape (M, 3)
        Inward contact normals (normalised here).
    center : ndarray, shape (3,)
        Torque reference point, normally the centre of mass.
    radius : float
        Characteristic radius dividing torques, > 0.
    mu : float
        Friction coefficient.
    contact_model : {"soft", "hard"}
    patch_radius : float
        Soft-contact patch radius (m) for the torsion limit ``(2/3) mu a``.
    n_edges : int
        Pyramid edges.

    Returns
    -------
    ndarray, shape (M * n_edges * k, 6)
        Force (3) then scaled torque (3) per primitive; ``k`` is 1 (hard) or 2 (soft).
    """
    p, n = _check_contacts(points, normals)
    c = np.asarray(center, dtype=float).reshape(-1)
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise QualityError(f"center must be a finite 3-vector, got {center!r}")
    if not (np.isfinite(radius) and radius > 0):
        raise QualityError(f"characteristic radius must be > 0, got {radius}")
    if contact_model not in _MODELS:
        raise QualityError(f"contact_model must be one of {_MODELS}, got {contact_model!r}")
    edges = friction_pyramid(n, mu, n_edges)  # (M, E, 3)
    torque = np.cross((p - c)[:, None, :], edges)  # (M, E, 3)
    if contact_model == "soft":
        if not (np.isfinite(patch_radius) and patch_radius >= 0):
            raise QualityError(f"patch_radius must be >= 0, got {patch_radius}")
        gamma = (2.0 / 3.0) * mu * patch_radius
        spin = gamma * n[:, None, :]
        edges = np.concatenate([edges, edges], axis=1)
        torque = np.concatenate([torque + spin, torque - spin], axis=1)
    w = np.concatenate([edges, torque / radius], axis=2)
    return w.reshape(-1, 6)


def wrench_space_epsilon(wrenches: np.ndarray) -> float:
    """Distance from the origin to the boundary of the convex hull of ``wrenches``.

    Parameters
    ----------
    wrenches : ndarray, shape (K, 6)

    Returns
    -------
    float
        Epsilon > 0 when the origin is strictly inside the hull, else 0.0 (including hulls that
        are flat, i.e. wrenches spanning fewer than six dimensions).
    """
    w = np.asarray(wrenches, dtype=float)
    if w.ndim != 2 or w.shape[1] != 6:
        raise QualityError(f"wrenches must be (K, 6), got {w.shape}")
    if len(w) < 7 or np.linalg.matrix_rank(w, tol=1e-9) < 6:
        return 0.0
    # Necessary conditions first, in 3-D where a hull costs microseconds: the projections of
    # the wrench hull on forces and on torques must both surround the origin. They reject most
    # non-force-closure grasps before the 6-D hull.
    if _hull_depth(w[:, :3]) <= _EPS_MIN or _hull_depth(w[:, 3:]) <= _EPS_MIN:
        return 0.0
    eps = _hull_depth(w)
    return eps if eps > _EPS_MIN else 0.0


#: Depths at or below this count as "origin on the boundary": joggling moves facets by ~1e-11.
_EPS_MIN = 1e-9


def _hull_depth(points: np.ndarray) -> float:
    """Signed distance of the origin inside conv(points): > 0 inside, <= 0 outside or flat."""
    if np.linalg.matrix_rank(points, tol=1e-9) < points.shape[1]:
        return 0.0
    try:
        # Joggled input ("QJ") avoids qhull's facet merging on the many coplanar primitive
        # wrenches of friction pyramids: three times faster, facets move by ~1e-11.
        hull = ConvexHull(points, qhull_options="QJ")
    except QhullError:
        return 0.0
    # Facet equations: unit normal . x + offset <= 0 inside; the origin's distance to facet f
    # is -offset_f, so all offsets negative means the origin is inside.
    return float(-np.max(hull.equations[:, -1]))


def ferrari_canny_l1(
    points: np.ndarray,
    normals: np.ndarray,
    center: np.ndarray,
    radius: float,
    *,
    mu: float = DEFAULT_MU,
    contact_model: str = DEFAULT_CONTACT_MODEL,
    patch_radius: float = DEFAULT_PATCH_RADIUS,
    n_edges: int = 8,
) -> float:
    """Ferrari–Canny epsilon quality in the L1 grasp wrench space.

    Parameters are those of :func:`contact_wrenches`. An empty contact set gives 0.

    Returns
    -------
    float
        Epsilon (0 when the grasp is not force-closure).
    """
    p = np.asarray(points, dtype=float)
    if p.size == 0:
        return 0.0
    w = contact_wrenches(
        points,
        normals,
        center,
        radius,
        mu=mu,
        contact_model=contact_model,
        patch_radius=patch_radius,
        n_edges=n_edges,
    )
    return wrench_space_epsilon(w)


def is_force_closure(
    points: np.ndarray,
    normals: np.ndarray,
    center: np.ndarray,
    radius: float,
    **kwargs,
) -> bool:
    """Whether the contacts achieve force closure; keyword arguments as :func:`ferrari_canny_l1`."""
    return ferrari_canny_l1(points, normals, center, radius, **kwargs) > 0.0


def paper_quality_q(points: np.ndarray, center: np.ndarray | None = None) -> float:
    """The paper's grasp quality Q (eq. 3): distance of the contacts' centroid from the centre.

    ``Q = || (1/m) sum_j (c_j - center) ||`` over the ``m`` contact points; the paper writes it
    for three fingertips (m = 3). Smaller is better: the contacts surround the centre.

    Parameters
    ----------
    points : ndarray, shape (m, 3)
        Contact points, object frame.
    center : ndarray, shape (3,), optional
        Object centre (default: the object-frame origin).

    Returns
    -------
    float
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0 or not np.all(np.isfinite(p)):
        raise QualityError(f"points must be a non-empty finite (m, 3) array, got {p.shape}")
    c = np.zeros(3) if center is None else np.asarray(center, dtype=float).reshape(3)
    return float(np.linalg.norm(np.mean(p - c, axis=0)))
