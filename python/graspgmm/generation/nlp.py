"""Optimization-based grasp generation for the iCub hand (paper sec. III.A.1, eq. 1-3).

One NLP per initial condition, solved by IPOPT through cyipopt:

Variables (33)
    palm position ``p`` (3, object frame), palm orientation quaternion ``q`` (4, x y z w),
    the 8 output joints ``theta``, the contact forces ``f`` (3 x 3, object frame) that
    the thumb, index and middle fingertips apply to the object to hold it, and internal
    forces ``f_int`` (3 x 3) that certify force closure.
Constraints (the paper's five criteria)
    1. kinematic feasibility: joint limits (variable bounds), ``|q|^2 = 1``;
    2. force closure: internal forces with zero net wrench, each strictly inside its
       friction cone (normal component >= 1 N), exist;
    5. lift: the forces ``f`` balance the object's gravity wrench (``sum f + m g = 0``,
       ``sum c x f = 0``), each inside its friction cone with a minimum normal force, and
       the joint torques ``tau = J^T f`` are within bounds (eq. 2);
    3. no penetration: sample points on every link's convex hull satisfy ``G > 1 + margin``;
    4. the fingertip pads are on the surface, ``G(c_j) = 1``.
Objective (eq. 1)
    the joint torque needed to balance the gravity wrench, ``0.5 * sum_i (tau_i/tau_ref)^2``
    (a smooth form of the paper's ``||sum tau||``).

``G = F^(eps1/2)`` is the superquadric's homogeneous inside-outside function
(:mod:`graspgmm.superquadric`). All derivatives are analytic (the superquadric's Hessian
enters through the contact normals); the Hessian of the Lagrangian is a dense damped-BFGS
estimate built from them (:meth:`GraspNLP.hessian`; IPOPT's L-BFGS with
``NlpSettings(hessian="lbfgs")``).

Friction cones are linearized as in the quality code (8-edge pyramids, ``mu``). The NLP
imposes the cone of half-angle ``atan(mu cos(pi/8))``, the circle inscribed in the 8-edge
pyramid whatever its rotation about the normal, so every solution is inside the pyramid
the epsilon code builds, with no tangent basis in the NLP (a smooth basis on a closed
surface does not exist).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np

from graspgmm.hands.icub import FINGERTIP_LINKS, OUTPUT_JOINTS, ICubHand
from graspgmm.superquadric import Superquadric

__all__ = [
    "IPOPT_INSTALL_HINT",
    "GraspNLP",
    "IpoptMissingError",
    "NlpSettings",
    "cross",
    "import_cyipopt",
    "quat_to_matrix",
]

IPOPT_INSTALL_HINT = (
    "the iCub generator needs IPOPT through cyipopt, which is not installed.\n"
    "Install the system Ipopt and then cyipopt:\n"
    "  sudo apt-get install coinor-libipopt-dev liblapack-dev libblas-dev pkg-config\n"
    "  pip install cyipopt\n"
    "(or: conda install -c conda-forge cyipopt)"
)


class IpoptMissingError(ImportError):
    """cyipopt (and so IPOPT) cannot be imported; the message says what to install."""


def import_cyipopt():
    """Import cyipopt lazily, so that the rest of the package works without it.

    Raises
    ------
    IpoptMissingError
        With installation instructions, when cyipopt or the Ipopt library is missing.
    """
    try:
        import cyipopt
    except ImportError as exc:  # the library or its shared object is missing
        raise IpoptMissingError(f"{IPOPT_INSTALL_HINT}\n(import error: {exc})") from exc
    return cyipopt


@dataclass(frozen=True)
class NlpSettings:
    """Parameters of the grasp NLP.

    Attributes
    ----------
    mu : float
        Friction coefficient (also used by the epsilon check). 1.0: the project's quality
        default (GraspIt!'s rubber setting), for the iCub's silicone-covered fingertip pads;
        the check still uses hard point contacts, so no torsional friction is assumed.
    min_normal_force : float
        Lower bound on each contact's normal force (N); keeps all three fingers pressing.
    internal_normal_force : float
        Lower bound on each normal component of the internal (force-closure) forces (N);
        it only normalizes them, as any positive multiple is internal too.
    max_force : float
        Bound on each force component (N).
    torque_limit : float
        Joint torque bound (N m), eq. 2: ``-torque_limit <= tau_i <= torque_limit``.
    torque_ref : float
        Torque scale of the objective (N m).
    clearance : float
        Relative margin on ``G`` for link sample points (``G >= 1 + clearance``);
        0.01 is about 0.3 mm radially on these objects, for the gaps between samples.
    contact_offset : float
        Pads are placed at ``G = 1 + contact_offset`` (0.005: about 0.15 mm outside), a
        guard against PyBullet's GJK tolerance; the check allows a 2 mm gap.
    softmin_sharpness : float
        ``k`` of the log-sum-exp soft minimum over each group of sample points; the soft
        minimum is at most ``log(n)/k`` below the true minimum (conservative).
    sample_spacing : float
        Spacing of the link sample points (m).
    pad_radius : float
        Radius of each pad neighbourhood (m): its hull points must be no nearer the
        object than the contact point, so that the pad is the fingertip's closest point.
    pad_sharpness : float
        Soft-minimum ``k`` for the pad neighbourhoods (sharper: they sit at the contact).
    gravity : float
        Gravity (m/s^2) along the object frame's -z.
    max_iter : int
    tol : float
        IPOPT ``tol``; ``constr_viol_tol`` is 1e-6 (metres on the surface constraints).
    acceptable_tol : float
        IPOPT ``acceptable_tol``.
    acceptable_iter : int
        IPOPT ``acceptable_iter``: this many acceptable iterations in a row stop the solve
        (IPOPT's default is 15; 2 saves time without losing verified grasps).
    position_scale : float
        IPOPT variable scaling of the palm position (user scaling; 1 = none). 30 makes
        a 3 cm move one unit, like a radian of a joint or a newton, which shortens solves.
    hessian : {"bfgs", "lbfgs"}
        The Lagrangian Hessian IPOPT uses: ``"bfgs"``, a dense damped-BFGS estimate
        updated here from the analytic gradients (:meth:`GraspNLP.hessian`), or
        ``"lbfgs"``, IPOPT's own limited-memory approximation.
    stall_checks : tuple of (int, float)
        Not IPOPT's own: a start is stopped early when it is not getting feasible. Each
        pair ``(k, x)`` stops a start whose primal infeasibility (IPOPT's ``inf_pr``, the
        largest constraint violation) has not once been at most ``x`` by iteration ``k``:
        :meth:`GraspNLP.intermediate` returns False, IPOPT ends with status 5
        (``User_Requested_Stop``) and the result says ``stalled``. ``()`` disables it.
        The default ``((40, 1.0), (100, 0.01))`` lets through nearly every start that ends
        verified and stops most of those that would run to ``max_iter``
        (docs/icub-generation.md). CLI: ``--stall-checks``.
    ipopt_options : tuple of (str, value)
        Further IPOPT options.
    palm_cone_deg : float or None
        Not in the paper. When set, the palm stays within this angle (deg) of its
        starting direction from the object's centre, so that each start yields the
        optimum of its own region of the space rather than falling into the few deepest
        basins: more distinct optima (:func:`~graspgmm.generation.multistart.distinct_optima`)
        per verified grasp (docs/icub-generation.md). Off by default, to keep the paper's
        formulation. CLI: ``--palm-cone-deg``.
    """

    mu: float = 1.0
    min_normal_force: float = 0.2
    max_force: float = 10.0
    internal_normal_force: float = 1.0
    torque_limit: float = 0.3
    torque_ref: float = 0.01
    clearance: float = 0.01
    contact_offset: float = 0.005
    softmin_sharpness: float = 500.0
    sample_spacing: float = 0.006
    pad_radius: float = 0.008
    pad_sharpness: float = 3000.0
    gravity: float = 9.81
    max_iter: int = 300
    position_scale: float = 30.0
    ipopt_options: tuple = ()
    stall_checks: tuple = ((40, 1.0), (100, 0.01))
    palm_cone_deg: float | None = None
    hessian: str = "bfgs"
    tol: float = 1e-5
    acceptable_tol: float = 1e-2
    acceptable_iter: int = 2

    def to_dict(self) -> dict:
        """Settings as a JSON-ready dict."""
        out = asdict(self)
        out["ipopt_options"] = [list(o) for o in self.ipopt_options]
        out["stall_checks"] = [[int(k), float(x)] for k, x in self.stall_checks]
        return out


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a quaternion (x, y, z, w), the quadratic form; shape (3, 3).

    For a non-unit quaternion this is not a rotation; the NLP constrains ``|q| = 1``.
    """
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _quat_matrix_derivatives(q: np.ndarray) -> np.ndarray:
    """``d R / d q_i`` of :func:`quat_to_matrix`, shape (4, 3, 3)."""
    x, y, z, w = q
    return 2.0 * np.array(
        [
            [[0, y, z], [y, -2 * x, -w], [z, w, -2 * x]],
            [[-2 * y, x, w], [x, 0, z], [-w, z, -2 * y]],
            [[-2 * z, -w, x], [w, -2 * z, y], [x, y, 0]],
            [[0, -z, y], [z, 0, -x], [-y, x, 0]],
        ]
    )


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis, shapes (..., 3); faster than np.cross on small arrays."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


_EYE3 = np.eye(3)


def _skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices of vectors (..., 3); shape (..., 3, 3)."""
    out = np.zeros((*v.shape, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


# variable layout
X_POSITION = slice(0, 3)
X_QUATERNION = slice(3, 7)
X_JOINTS = slice(7, 15)
X_FORCES = slice(15, 24)
X_INTERNAL = slice(24, 33)
N_VARS = 33
_TRIL = np.tril_indices(N_VARS)


class GraspNLP:
    """The grasp NLP for one hand and one superquadric, in cyipopt's problem interface.

    Parameters
    ----------
    hand : ICubHand
    obj : Superquadric
    settings : NlpSettings, optional

    Notes
    -----
    Constraint rows, in order: ``|q|^2 - 1`` (1), ``G(c_j) - 1`` (3); for the lift forces:
    normal forces (3), friction cones (3), force balance (3), torque balance / r (3); joint
    torques (8); the same 12 rows for the internal forces; soft minima of ``G`` over
    groups of link sample points (n_groups).
    """

    def __init__(
        self, hand: ICubHand, obj: Superquadric, settings: NlpSettings | None = None
    ) -> None:
        self.hand = hand
        self.obj = obj
        self.settings = settings or NlpSettings()
        s = self.settings
        tree = hand.tree
        self._tree = tree
        self._m_rot = hand.link_in_palm[:3, :3]
        self._m_t = hand.link_in_palm[:3, 3]
        out_index = {n: k for k, n in enumerate(OUTPUT_JOINTS)}
        # per link: output joints in its chain, root first
        self._chain_out: dict[str, list[tuple[int, object]]] = {}
        for link in tree.links:
            self._chain_out[link] = [
                (out_index[j.name], j) for j in tree.chain(link) if j.name in out_index
            ]
        # Sample points, in groups: one per link (the palm in four pieces along its
        # length) plus one per fingertip pad neighbourhood. Each group enters as one
        # smooth-min constraint, a few rows instead of hundreds, which keeps IPOPT's linear
        # algebra small. The log-sum-exp soft minimum is never above the true minimum, so
        # the constraints stay conservative.
        samples = hand.sample_points(s.sample_spacing, s.pad_radius)
        pads = hand.pad_neighbourhoods(s.pad_radius)
        groups = []  # (link, points, lower bound, sharpness)
        for link in sorted(samples):
            pts = samples[link]
            n_split = 4 if len(pts) > 120 else 1
            order = np.argsort(pts[:, 0], kind="stable")
            for piece in np.array_split(order, n_split):
                groups.append((link, pts[np.sort(piece)], 1.0 + s.clearance, s.softmin_sharpness))
        for link in FINGERTIP_LINKS:
            # no lower than the contact point itself: the pad is the closest point
            groups.append((link, pads[link], 1.0 + s.contact_offset, s.pad_sharpness))
        self._pt_link = np.concatenate([np.full(len(g[1]), tree.link_index[g[0]]) for g in groups])
        self._pt_local = np.vstack([g[1] for g in groups])
        self._pt_mask = np.zeros((len(self._pt_local), 8), dtype=bool)
        sizes = np.array([len(g[1]) for g in groups])
        self._group_starts = np.r_[0, np.cumsum(sizes)[:-1]]
        self._group_of_point = np.repeat(np.arange(len(groups)), sizes)
        for gi, (link, _, _, _) in enumerate(groups):
            for idx, _ in self._chain_out[link]:
                self._pt_mask[self._group_starts[gi] : self._group_starts[gi] + sizes[gi], idx] = (
                    True
                )
        self._pt_sharpness = np.repeat([g[3] for g in groups], sizes)
        self._group_lower = np.array([g[2] for g in groups])
        self.n_samples = len(self._pt_local)
        self.n_groups = len(groups)
        self._group_mask = self._pt_mask[self._group_starts]
        # contact pads
        self._pad_link = np.array([tree.link_index[p.link] for p in hand.pads])
        self._pad_local = np.array([p.point for p in hand.pads])
        self._pad_mask = np.zeros((3, 8), dtype=bool)
        for j, p in enumerate(hand.pads):
            for idx, _ in self._chain_out[p.link]:
                self._pad_mask[j, idx] = True
        # output joints: URDF joint objects, for axes/origins
        self._out_joints = [tree.joint(n) for n in OUTPUT_JOINTS]
        self._out_parent = np.array([tree.link_index[j.parent] for j in self._out_joints])
        self._out_origin = np.array([j.origin for j in self._out_joints])
        self._out_axis = np.array([j.axis for j in self._out_joints], dtype=float)
        # sample points, then the three pads: one kinematics pass for both
        self._all_link = np.r_[self._pt_link, self._pad_link]
        self._all_local = np.vstack([self._pt_local, self._pad_local])
        self._r = obj.characteristic_radius
        self._mu_eff = s.mu * np.cos(np.pi / 8.0)
        self._cone_delta = 1e-3  # N
        self._gvec = np.array([0.0, 0.0, -s.gravity * obj.mass])

        self.n_small = 1 + 3 + (3 + 3 + 6) + 8 + (3 + 3 + 6)
        self._n_spread = 0 if s.palm_cone_deg is None else 1
        self.n_cons = self.n_small + self.n_groups + self._n_spread
        self.start_direction = np.array([0.0, 0.0, 1.0])  # set by solve() from x0
        # Jacobian structure. Small rows: contact rows over p, q, their finger's joints and
        # forces; balances over the forces (and for torques the pose); joint torques over q,
        # the joints and forces of the fingers whose chain holds the joint.
        m = np.zeros((self.n_small, N_VARS), dtype=bool)
        th = np.arange(8) + X_JOINTS.start
        pose_cols = np.r_[0:7]
        m[0, X_QUATERNION] = True
        all_chain = self._pad_mask.any(axis=0)
        for j in range(3):
            chain_j = th[self._pad_mask[j]]
            m[1 + j, pose_cols] = m[1 + j, chain_j] = True
            for base, col in ((4, X_FORCES.start), (24, X_INTERNAL.start)):
                fj = np.r_[col + 3 * j : col + 3 * j + 3]
                for r in (base + j, base + 3 + j):  # normal force, cone
                    m[r, pose_cols] = m[r, chain_j] = m[r, fj] = True
                for a in range(3):  # force balance component a
                    m[base + 6 + a, col + 3 * j + a] = True
                m[base + 9 : base + 12, pose_cols] = True
                m[base + 9 : base + 12, th[all_chain]] = True
                m[base + 9 : base + 12, fj] = True
            for k in np.flatnonzero(self._pad_mask[j]):
                m[16 + k, X_QUATERNION] = True
                m[16 + k, chain_j] = True
                m[16 + k, X_FORCES.start + 3 * j : X_FORCES.start + 3 * j + 3] = True
        self._small_nz = m
        small_r, small_c = np.nonzero(m)
        sample_cols = np.zeros((self.n_groups, N_VARS), dtype=bool)
        sample_cols[:, :7] = True
        sample_cols[:, X_JOINTS] = self._group_mask
        self._sample_nz = sample_cols
        sr, sc = np.nonzero(sample_cols)
        self._jac_rows = np.concatenate([small_r, sr + self.n_small])
        self._jac_cols = np.concatenate([small_c, sc])
        if self._n_spread:
            row = self.n_small + self.n_groups
            self._jac_rows = np.r_[self._jac_rows, row, row, row]
            self._jac_cols = np.r_[self._jac_cols, 0, 1, 2]
        # (finger, joint k, joint l, l proximal to or equal to k) for the torque derivatives
        triples = []
        for j, link in enumerate(FINGERTIP_LINKS):
            chain = [k for k, _ in self._chain_out[link]]
            for pk, k in enumerate(chain):
                for pl, kl in enumerate(chain):
                    triples.append((j, k, kl, pl <= pk))
        tr = np.array(triples)
        self._triples = (tr[:, 0], tr[:, 1], tr[:, 2], tr[:, 3].astype(bool))
        self._cache_key: bytes | None = None
        self._cache: dict = {}
        self._bfgs = np.eye(N_VARS)
        self._bfgs_prev, self._bfgs_scaled = None, False

    # ------------------------------------------------------------ bounds
    def bounds(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Variable bounds ``(lb, ub)`` (n_vars,) and constraint bounds ``(cl, cu)`` (m,)."""
        s = self.settings
        reach = self._r + 0.15
        lb = np.concatenate(
            [np.full(3, -reach), np.full(4, -1.0), self.hand.lower, np.full(18, -s.max_force)]
        )
        ub = np.concatenate(
            [np.full(3, reach), np.full(4, 1.0), self.hand.upper, np.full(18, s.max_force)]
        )
        inf = 2e19  # IPOPT's infinity
        cl = np.concatenate(
            [
                np.zeros(1 + 3),
                np.full(3, s.min_normal_force),
                np.zeros(3),
                np.zeros(6),
                np.full(8, -s.torque_limit),
                np.full(3, s.internal_normal_force),
                np.zeros(3),
                np.zeros(6),
                self._group_lower,
                np.zeros(self._n_spread),
            ]
        )
        cu = np.concatenate(
            [
                np.zeros(1 + 3),
                np.full(3, inf),
                np.full(3, inf),
                np.zeros(6),
                np.full(8, s.torque_limit),
                np.full(3, inf),
                np.full(3, inf),
                np.zeros(6),
                np.full(self.n_groups, inf),
                np.full(self._n_spread, inf),
            ]
        )
        return lb, ub, cl, cu

    # ------------------------------------------------------------ evaluation
    def _evaluate(self, x: np.ndarray, jac: bool = True) -> dict:
        """Values (and with ``jac`` the derivatives) at ``x``, cached for the last ``x``.

        IPOPT evaluates constraints at every line-search trial point but derivatives only
        at accepted points, so the value-only path is kept cheap, and a derivative request
        at the last point reuses that point's value pass (kinematics, sample points, soft
        minima) instead of starting over.
        """
        key = x.tobytes()
        if key != self._cache_key:
            self._cache = self._values(x)
            self._cache_key = key
        out = self._cache
        if jac and not out["has_jac"]:
            self._derivatives(out)
        return out

    def _force_block(self, st: dict, forces: np.ndarray, col: int, load: np.ndarray, want: bool):
        """Normal forces (3), cones (3), wrench balance (6) and, with ``want``, their rows."""
        nrm, xo_c = st["normals"], st["contacts"]
        # normal components along the inward normal -n: fingers push, never pull
        fn_out = np.einsum("ni,ni->n", forces, nrm)
        fn = -fn_out
        # second-order cone in homogeneous form, mu' fn - sqrt(|f_t|^2 + delta^2) >= 0,
        # scaled like a force (the quadratic form mu'^2 fn^2 - |f_t|^2 is badly scaled
        # for large forces); delta keeps it smooth at f_t = 0 and is conservative
        ft2 = np.maximum(np.einsum("ni,ni->n", forces, forces) - fn**2, 0.0)
        sq = np.sqrt(ft2 + self._cone_delta**2)
        cone = self._mu_eff * fn - sq
        fbal = forces.sum(axis=0) + load
        tbal = (cross(xo_c, forces).sum(axis=0) + cross(self.obj.center_of_mass, load)) / self._r
        values = np.concatenate([fn, cone, fbal, tbal])
        if not want:
            return values, None
        gn, hg_c, dc = st["gn"], st["hg_c"], st["dc"]
        # d (f . n) / d c = ((I - n n^T) f / |g|)^T H
        proj = forces - fn_out[:, None] * nrm
        dfn_dc = -np.einsum("ni,nij->nj", proj / gn[:, None], hg_c)
        rows = np.zeros((12, N_VARS))
        rows[:3] = np.einsum("nj,njv->nv", dfn_dc, dc)
        for j in range(3):
            rows[j, col + 3 * j : col + 3 * j + 3] -= nrm[j]
        rows[3:6] = (self._mu_eff + fn / sq)[:, None] * rows[:3]
        # d (c x f) = -[f]x dc + [c]x df
        rows[9:12] = -np.einsum("nij,njv->iv", _skew(forces), dc) / self._r
        skc = _skew(xo_c) / self._r
        for j in range(3):
            fs = slice(col + 3 * j, col + 3 * j + 3)
            rows[3 + j, fs] -= forces[j] / sq[j]
            rows[6:9, fs] = _EYE3
            rows[9:12, fs] += skc[j]
        return values, rows

    def _values(self, x: np.ndarray) -> dict:
        """The value pass of :meth:`_evaluate`, keeping what the derivatives need."""
        s = self.settings
        p, q, th = x[X_POSITION], x[X_QUATERNION], x[X_JOINTS]
        f = x[X_FORCES].reshape(3, 3)
        fint = x[X_INTERNAL].reshape(3, 3)
        rq = quat_to_matrix(q)
        tf = self._tree.link_transforms(self.hand.full_joints(th))  # (L, 4, 4) root frame
        # joint axes and origins in the root (palm-link) frame
        tj = tf[self._out_parent] @ self._out_origin
        axes = np.einsum("kij,kj->ki", tj[:, :3, :3], self._out_axis)
        origins = tj[:, :3, 3]
        a_rot = rq @ self._m_rot  # root frame -> object frame rotation
        # sample points and pads together: root, palm and object frame
        t = tf[self._all_link]
        xr = np.einsum("nij,nj->ni", t[:, :3, :3], self._all_local) + t[:, :3, 3]
        y = xr @ self._m_rot.T + self._m_t
        xo = y @ rq.T + p
        ns = self.n_samples
        xr_s, y_s, xo_s = xr[:ns], y[:ns], xo[:ns]
        xr_c, y_c, xo_c = xr[ns:], y[ns:], xo[ns:]
        g_pts, dg_pts = self.obj.radial(xo_s)
        # soft minimum per group: m - log(sum exp(-k (G - m))) / k, weights softmax(-k G)
        kk = self._pt_sharpness
        gs = self._group_starts
        gmin = np.minimum.reduceat(g_pts, gs)
        e = np.exp(-kk * (g_pts - gmin[self._group_of_point]))
        ssum = np.add.reduceat(e, gs)
        g_s = gmin - np.log(ssum) / kk[gs]
        g_c, dg_c, hg_c = self.obj.radial_hessian(xo_c)

        # joint torques tau_k = sum_j f_j . (A v_jk), v_jk = a_k x (c_j - o_k) (root frame)
        v = cross(axes[None], xr_c[:, None, :] - origins[None]) * self._pad_mask[..., None]
        av = np.einsum("ij,nkj->nki", a_rot, v)  # av[j, k] = A v_jk, shape (3, 8, 3)
        tau = np.einsum("nki,ni->k", av, f)

        gn = np.linalg.norm(dg_c, axis=1)
        nrm = dg_c / gn[:, None]
        st = {
            "has_jac": False,
            "x": x.copy(),
            "contacts": xo_c,
            "normals": nrm,
            "tau": tau,
            "gn": gn,
            "hg_c": hg_c,
            "dg_c": dg_c,
            "dg_pts": dg_pts,
            "e": e,
            "ssum": ssum,
            "xr_s": xr_s,
            "y_s": y_s,
            "xr_c": xr_c,
            "y_c": y_c,
            "axes": axes,
            "origins": origins,
            "a_rot": a_rot,
            "v": v,
            "av": av,
        }
        # lift: forces f balance the gravity wrench (criterion 5)
        lift, _ = self._force_block(st, f, X_FORCES.start, self._gvec, False)
        # force closure (criterion 2): internal forces strictly inside the cones with zero
        # net wrench exist; for frictional point contacts with a full-rank grasp map this is
        # equivalent to force closure (Murray, Li & Sastry 1994, sec. 5.2)
        internal, _ = self._force_block(st, fint, X_INTERNAL.start, np.zeros(3), False)

        cons = np.concatenate(
            [[q @ q - 1.0], g_c - 1.0 - s.contact_offset, lift, tau, internal, g_s]
        )
        if self._n_spread:
            # u0 . (p - c) - cos(a) |p - c| >= 0: the palm within a cone about u0
            rel = p - self.obj.center_of_mass
            dist = max(float(np.linalg.norm(rel)), 1e-9)
            cos_a = np.cos(np.deg2rad(s.palm_cone_deg))
            cons = np.r_[cons, self.start_direction @ rel - cos_a * dist]
            st.update(rel=rel, dist=dist, cos_a=cos_a)
        st["obj"] = 0.5 * np.sum((tau / s.torque_ref) ** 2)
        st["cons"] = cons
        return st

    def _derivatives(self, st: dict) -> None:
        """The derivative pass of :meth:`_evaluate`: adds ``jac`` and ``grad`` to ``st``."""
        s = self.settings
        x = st["x"]
        q = x[X_QUATERNION]
        f = x[X_FORCES].reshape(3, 3)
        fint = x[X_INTERNAL].reshape(3, 3)
        a_rot, v, av, y_c, xr_c = st["a_rot"], st["v"], st["av"], st["y_c"], st["xr_c"]
        axes, origins, tau = st["axes"], st["origins"], st["tau"]
        drq = _quat_matrix_derivatives(q)
        # d c_j / d vars (3, 3, n_vars): a_k x (c - o_k) for joints k in the chain
        dc = np.zeros((3, 3, N_VARS))
        dc[:, :, X_POSITION] = _EYE3
        dc[:, :, X_QUATERNION] = np.einsum("qij,nj->niq", drq, y_c)
        dc[:, :, X_JOINTS] = np.einsum("ij,nkj->nik", a_rot, v)
        st["dc"] = dc
        _, lift_rows = self._force_block(st, f, X_FORCES.start, self._gvec, True)
        _, internal_rows = self._force_block(st, fint, X_INTERNAL.start, np.zeros(3), True)

        # d tau / d q_i = sum_j f_j . dR_i M v_jk
        mv = np.einsum("ij,nkj->nki", self._m_rot, v)  # M v in palm frame
        dtau_dq = np.einsum("qab,nkb,na->kq", drq, mv, f)
        # d tau_k / d theta_l over all (finger j, joint k, joint l) triples of a chain
        tj, tk, tl, tprox = self._triples
        c = xr_c[tj]
        fr = f @ a_rot  # forces in the root frame, (3, 3)
        ck = c - origins[tk]
        dv_prox = cross(cross(axes[tl], axes[tk]), ck) + cross(axes[tk], cross(axes[tl], ck))
        dv_dist = cross(axes[tk], cross(axes[tl], c - origins[tl]))
        dv = np.where(tprox[:, None], dv_prox, dv_dist)
        dtau_dth = np.zeros((8, 8))
        np.add.at(dtau_dth, (tk, tl), np.einsum("ni,ni->n", fr[tj], dv))

        jm = np.zeros((self.n_small, N_VARS))
        jm[0, X_QUATERNION] = 2.0 * q
        jm[1:4] = np.einsum("ni,niv->nv", st["dg_c"], dc)
        jm[4:16] = lift_rows
        jm[16:24, X_QUATERNION] = dtau_dq
        jm[16:24, X_JOINTS] = dtau_dth
        jm[16:24, X_FORCES] = av.transpose(1, 0, 2).reshape(8, 9)
        jm[24:36] = internal_rows

        # Sample rows, summed over each group before any per-joint work:
        # d/dp = sum w dG; d/dq_i = <dR_i, sum w dG y^T>;
        # d/dtheta_k = a_k . (sum (x_r x g_r) - o_k x sum g_r), g_r = A^T w dG.
        gs = self._group_starts
        wdg = (st["e"] / st["ssum"][self._group_of_point])[:, None] * st["dg_pts"]
        js = np.zeros((self.n_groups, N_VARS))
        js[:, X_POSITION] = np.add.reduceat(wdg, gs)
        sy = np.add.reduceat((wdg[:, :, None] * st["y_s"][:, None, :]).reshape(-1, 9), gs)
        js[:, X_QUATERNION] = sy @ drq.reshape(4, 9).T
        gr = wdg @ a_rot
        mg = np.add.reduceat(cross(st["xr_s"], gr), gs)
        sg = np.add.reduceat(gr, gs)
        js[:, X_JOINTS] = (
            mg @ axes.T - np.einsum("ki,gki->gk", axes, cross(origins[None], sg[:, None, :]))
        ) * self._group_mask
        st["jac"] = np.concatenate([jm[self._small_nz], js[self._sample_nz]])
        if self._n_spread:
            st["jac"] = np.r_[
                st["jac"], self.start_direction - st["cos_a"] * st["rel"] / st["dist"]
            ]
        st["grad"] = (tau / s.torque_ref**2) @ jm[16:24]
        st["has_jac"] = True

    # cyipopt interface
    def objective(self, x: np.ndarray) -> float:
        """Objective (eq. 1), a float."""
        return float(self._evaluate(x, jac=False)["obj"])

    def gradient(self, x: np.ndarray) -> np.ndarray:
        """Objective gradient, shape (n_vars,)."""
        return self._evaluate(x)["grad"]

    def constraints(self, x: np.ndarray) -> np.ndarray:
        """Constraint values, shape (m,)."""
        return self._evaluate(x, jac=False)["cons"]

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """Constraint Jacobian values in :meth:`jacobianstructure` order, shape (nnz,)."""
        return self._evaluate(x)["jac"]

    def intermediate(self, alg_mod, iter_count, obj_value, inf_pr, *args) -> bool:
        """IPOPT's per-iteration callback: records the iteration, stops stalled starts.

        Returns False (IPOPT stops with ``User_Requested_Stop``) when, for a pair ``(k, x)``
        of ``settings.stall_checks``, the iteration is at least ``k`` and ``inf_pr`` has
        not once been at most ``x``. The smallest ``inf_pr`` so far only decreases, so
        the test at the first iteration past ``k`` decides. IPOPT reports the original
        problem's ``inf_pr`` in its restoration phase too (and calls this twice with the
        same count when leaving it), so every iteration counts the same way.
        """
        self._iterations = int(iter_count)
        self._best_inf_pr = min(self._best_inf_pr, float(inf_pr))
        for k, x in self.settings.stall_checks:
            if iter_count >= k and self._best_inf_pr > x:
                self._stalled = True
                return False
        return True

    def hessianstructure(self) -> tuple[np.ndarray, np.ndarray]:
        """Row and column indices of the Hessian's lower triangle (dense, for BFGS)."""
        return _TRIL

    def hessian(self, x: np.ndarray, lagrange: np.ndarray, obj_factor: float) -> np.ndarray:
        """The Lagrangian Hessian's dense damped-BFGS estimate, lower triangle.

        ``settings.hessian == "bfgs"``: each call at a new point updates the estimate with
        the step and the change of the Lagrangian's gradient (analytic, with the current
        multipliers at both points), with Powell's damping so that it stays positive
        definite. IPOPT then factors one augmented system per iteration, where its own
        limited-memory update needs a dozen extra solves.
        """
        ev = self._evaluate(np.asarray(x, dtype=float))
        lam = np.asarray(lagrange, dtype=float)
        prev = self._bfgs_prev
        if prev is not None:
            step = x - prev[0]
            if np.any(step != 0.0):
                jl = np.bincount(
                    self._jac_cols, (ev["jac"] - prev[2]) * lam[self._jac_rows], N_VARS
                )
                y = obj_factor * (ev["grad"] - prev[1]) + jl
                b = self._bfgs
                bs = b @ step
                sbs = float(step @ bs)
                sy = float(step @ y)
                if sbs > 0.0:
                    if not self._bfgs_scaled and sy > 0.0:
                        # first pair: scale the initial matrix (Nocedal & Wright, 6.20)
                        b *= (y @ y) / sy / np.mean(np.diag(b))
                        bs, sbs = b @ step, float(step @ b @ step)
                        self._bfgs_scaled = True
                    if sy < 0.2 * sbs:  # Powell's damping
                        theta = 0.8 * sbs / (sbs - sy)
                        y = theta * y + (1.0 - theta) * bs
                        sy = float(step @ y)
                    if sy > 1e-12 * sbs:
                        b += np.outer(y, y) / sy - np.outer(bs, bs) / sbs
        self._bfgs_prev = (np.array(x, dtype=float), ev["grad"].copy(), ev["jac"].copy())
        return self._bfgs[_TRIL]

    def jacobianstructure(self) -> tuple[np.ndarray, np.ndarray]:
        """Row and column indices of the Jacobian's nonzeros."""
        return self._jac_rows, self._jac_cols

    def dense_jacobian(self, x: np.ndarray) -> np.ndarray:
        """The constraint Jacobian as a dense (m, n_vars) array (for tests and diagnostics)."""
        out = np.zeros((self.n_cons, N_VARS))
        out[self._jac_rows, self._jac_cols] = self.jacobian(x)
        return out

    def with_forces(self, x: np.ndarray) -> np.ndarray:
        """``x`` with forces set from its contact normals, to start IPOPT near the cones.

        Lift forces: a third of the weight each plus a 1 N push along the inward normal;
        internal forces: 2 N along the inward normal.

        Parameters
        ----------
        x : ndarray, shape (n_vars,)

        Returns
        -------
        ndarray, shape (n_vars,)
        """
        x = np.array(x, dtype=float)
        x[X_QUATERNION] /= np.linalg.norm(x[X_QUATERNION])
        nin = -self._evaluate(x)["normals"]
        x[X_FORCES] = (np.tile(-self._gvec / 3.0, (3, 1)) + nin).ravel()
        x[X_INTERNAL] = (2.0 * nin).ravel()
        return x

    # ------------------------------------------------------------ solving
    def solve(self, x0: np.ndarray, print_level: int = 0) -> dict:
        """Run IPOPT from ``x0``.

        Parameters
        ----------
        x0 : ndarray, shape (n_vars,)
        print_level : int
            IPOPT's print level (0 silent).

        Returns
        -------
        dict
            ``x`` (n_vars,), ``status`` (IPOPT code; 0 solved, 1 acceptable, 5 stopped by
            ``settings.stall_checks``), ``converged`` (bool), ``stalled`` (bool, stopped by
            ``settings.stall_checks``), ``solve_time`` (s, wall clock of IPOPT and the callbacks),
            ``solve_cpu_time`` (s, this process's CPU time), ``iterations``, ``objective``,
            ``max_violation`` and the evaluated ``contacts`` (3, 3), ``normals`` (3, 3),
            ``tau`` (8,).
        """
        cyipopt = import_cyipopt()
        s = self.settings
        lb, ub, cl, cu = self.bounds()
        x0 = self.with_forces(np.clip(np.asarray(x0, dtype=float), lb, ub))
        rel0 = x0[X_POSITION] - self.obj.center_of_mass
        self.start_direction = rel0 / max(float(np.linalg.norm(rel0)), 1e-9)
        self._cache_key = None  # cached values used the previous start's direction
        problem = cyipopt.Problem(
            n=N_VARS, m=self.n_cons, problem_obj=self, lb=lb, ub=ub, cl=cl, cu=cu
        )
        if s.hessian == "bfgs":
            problem.add_option("hessian_approximation", "exact")
            scale = np.ones(N_VARS)
            scale[X_POSITION] = s.position_scale
            self._bfgs = np.diag(scale**2)
            self._bfgs_prev, self._bfgs_scaled = None, False
        else:
            problem.add_option("hessian_approximation", "limited-memory")
        problem.add_option("print_level", int(print_level))
        problem.add_option("sb", "yes")
        problem.add_option("max_iter", int(s.max_iter))
        problem.add_option("tol", float(s.tol))
        problem.add_option("constr_viol_tol", 1e-6)
        # Local optima only need to be feasible and near-stationary: the independent check
        # decides what is kept, so a loose "acceptable" optimality with tight feasibility
        # stops IPOPT's slow final L-BFGS tail.
        problem.add_option("acceptable_tol", float(s.acceptable_tol))
        problem.add_option("acceptable_constr_viol_tol", 1e-6)
        problem.add_option("acceptable_dual_inf_tol", 1e10)
        problem.add_option("acceptable_compl_inf_tol", 1e-4)
        problem.add_option("acceptable_iter", int(s.acceptable_iter))
        problem.add_option("mu_strategy", "adaptive")
        if s.position_scale != 1.0:
            xs = np.ones(N_VARS)
            xs[X_POSITION] = s.position_scale
            problem.set_problem_scaling(obj_scaling=1.0, x_scaling=xs)
            problem.add_option("nlp_scaling_method", "user-scaling")
        for name, value in s.ipopt_options:
            problem.add_option(name, value)
        self._iterations, self._best_inf_pr, self._stalled = 0, np.inf, False
        t0, c0 = time.perf_counter(), time.process_time()
        x, info = problem.solve(x0)
        elapsed, cpu = time.perf_counter() - t0, time.process_time() - c0
        ev = self._evaluate(np.asarray(x))
        viol = np.maximum(cl - ev["cons"], 0.0) + np.maximum(ev["cons"] - cu, 0.0)
        return {
            "x": np.asarray(x),
            "status": int(info["status"]),
            "converged": int(info["status"]) in (0, 1),
            "stalled": self._stalled,
            "solve_time": elapsed,
            "solve_cpu_time": cpu,
            "iterations": self._iterations,
            "objective": float(info["obj_val"]),
            "max_violation": float(viol.max()),
            "contacts": ev["contacts"].copy(),
            "normals": ev["normals"].copy(),
            "tau": ev["tau"].copy(),
        }
