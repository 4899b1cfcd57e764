"""The iCub hand (``left_hand_mk3`` from the official ``icub-models`` URDFs).

The URDF has 11 revolute joints. The paper (Huang et al., sec. III.A) models the iCub hand
in 8 dimensions, "the thumb, index and middle finger are taken into account": thumb 3,
index 2, middle 2 and index adduction 1. Those are the model's output joints
(:data:`OUTPUT_JOINTS`). The remaining three URDF joints are fixed:

* ``l_hand_metacarpus_joint`` (thumb opposition, URDF range 0-80 deg) is a separate motor
  on the real hand (axis ``l_thumb_oppose`` in icub-models' ``conf_left_hand_mk3/
  left_hand_phys.ini``). It is not among the paper's 8 dimensions, so it is held at
  0.9 rad (52 deg), its pre-grasp value in ``data/icub.toml``. Why that value: sampling
  thumb/index/middle configurations, it is where the thumb pad reaches the index/middle pads
  over the widest range of apertures (median thumb-to-fingers distance 4.2 cm; 80 % of
  configurations within 6 cm, against 28 % at 0 rad and a 3.3 cm median at 80 deg), which
  is what tripod grasps of a 5 cm object need.
* ``l_hand_pinky_proximal_joint`` and ``l_hand_pinky_distal_joint`` are driven by one
  motor on the real hand through a four-bar linkage (the ``icub_hand_mk3`` coupling of
  gazebo-yarp-plugins, ``HandMk3CouplingHandler``: the motor angle is proximal + distal and
  the proximal angle follows from the linkage). The paper does not model the little
  fingers; we keep them out of the way, fully flexed: motor angle at its 200.3 deg limit
  (``jntPosMax`` in ``left_hand_phys.ini``), which the linkage splits into the proximal and
  distal URDF upper limits, 95 + 105.3 deg.

On the real mk3 hand the index, middle and thumb distal joints are also linkage-coupled
to their proximal joints (same source); the paper's 8-D model keeps them independent and
so do we (its output joints 2 per finger), which is the paper's model, not the hardware's.

Palm frame (the hand pose in datasets): origin on the palm's inner face between the index
and middle knuckles, z out of the palm along the approach direction (URDF ``-z`` of
``l_hand_palm_link``), x along the extended fingers (URDF ``+x``), y = z x x.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from graspgmm.hands import get_hand
from graspgmm.hands.kinematics import KinematicTree, transform

__all__ = [
    "FINGERTIP_LINKS",
    "OUTPUT_JOINTS",
    "ICubHand",
    "icub_models_dir",
    "shared_icub",
]

#: The paper's 8 dimensions, in this order in every joint vector of the model.
OUTPUT_JOINTS: tuple[str, ...] = (
    "l_hand_thumb_rotation_joint",
    "l_hand_thumb_proximal_joint",
    "l_hand_thumb_distal_joint",
    "l_hand_index_proximal_joint",
    "l_hand_index_distal_joint",
    "l_hand_medium_proximal_joint",
    "l_hand_medium_distal_joint",
    "l_hand_index_adduction_joint",
)

#: The three contact fingers, in force/contact order: thumb, index, middle.
FINGERTIP_LINKS: tuple[str, ...] = (
    "l_hand_thumb_fingertip_link",
    "l_hand_index_fingertip_link",
    "l_hand_medium_fingertip_link",
)

# Direction of the fingertip pad's outward normal in the fingertip link frame. Fingers
# flex towards link +z (the palmar side); the pad is on that side near the tip, tilted
# towards the tip so that fingertip (not finger-side) contacts are modelled.
_PAD_DIRECTION = np.array([np.sin(np.deg2rad(35.0)), 0.0, np.cos(np.deg2rad(35.0))])


def icub_models_dir() -> Path:
    """The ``share/iCub`` directory of the installed ``icub-models`` package.

    Raises
    ------
    ImportError
        With the pip command, when ``icub-models`` is not installed.
    """
    try:
        import icub_models
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "the iCub hand needs the icub-models package: pip install icub-models"
        ) from exc
    return Path(icub_models.get_models_path()).parent


@dataclass(frozen=True)
class ContactPad:
    """A fingertip contact in its link frame.

    Attributes
    ----------
    link : str
    point : ndarray, shape (3,)
        Contact point on the convex hull of the fingertip's collision mesh.
    normal : ndarray, shape (3,)
        Outward unit normal of the pad at that point.
    """

    link: str
    point: np.ndarray
    normal: np.ndarray


class ICubHand:
    """The iCub mk3 left hand with the paper's 8 output joints.

    Attributes
    ----------
    name : str
        ``"icub"``.
    tree : KinematicTree
        The URDF kinematics (11 joints).
    output_joints : tuple of str
        :data:`OUTPUT_JOINTS`.
    lower, upper : ndarray, shape (8,)
        Output-joint limits from the URDF (rad).
    coupling : ndarray, shape (11, 8)
    coupling_offset : ndarray, shape (11,)
        URDF joint vector = ``coupling @ theta + coupling_offset`` (fixed joints in the offset).
    palm_in_link : ndarray, shape (4, 4)
        Palm frame in the ``l_hand_palm_link`` frame.
    pads : tuple of ContactPad
        Thumb, index and middle fingertip contacts.
    """

    name = "icub"

    def __init__(self) -> None:
        share = icub_models_dir()
        self.urdf_source = share / "robots" / "left_hand_mk3" / "model.urdf"
        self.tree = KinematicTree.from_urdf(self.urdf_source, {"iCub": share})
        #: The generic description, read from the built-in hand file ``data/icub.toml``: the
        #: fixed joints' values, the palm frame and the fingertip pads come from it.
        self.hand = get_hand("icub")
        self.output_joints = OUTPUT_JOINTS
        fixed = self.hand.pregrasp
        n_all = len(self.tree.joint_names)
        self.coupling = np.zeros((n_all, len(OUTPUT_JOINTS)))
        self.coupling_offset = np.zeros(n_all)
        index = {n: i for i, n in enumerate(self.tree.joint_names)}
        for k, name in enumerate(OUTPUT_JOINTS):
            self.coupling[index[name], k] = 1.0
        for name, value in fixed.items():
            self.coupling_offset[index[name]] = value
        if set(OUTPUT_JOINTS) | set(fixed) != set(self.tree.joint_names):
            raise RuntimeError("icub-models' left_hand_mk3 joints changed; update icub.py")
        lo, hi = self.tree.limits()
        self.lower = self.coupling.T @ lo
        self.upper = self.coupling.T @ hi
        from scipy.spatial.transform import Rotation

        off = self.hand.palm_offset
        self.palm_in_link = transform(Rotation.from_quat(off[3:]).as_matrix(), off[:3])
        self.link_in_palm = np.linalg.inv(self.palm_in_link)
        tips = {f.tip_link: f.tip_point for f in self.hand.fingers}
        self.pads = tuple(
            ContactPad(link=link, point=np.array(tips[link]), normal=_PAD_DIRECTION.copy())
            for link in FINGERTIP_LINKS
        )

    # ----------------------------------------------------------------- joints
    @property
    def n_out(self) -> int:
        """Number of output joints (8)."""
        return len(self.output_joints)

    def full_joints(self, theta: np.ndarray) -> np.ndarray:
        """URDF joint vector(s) from output joints.

        Parameters
        ----------
        theta : array_like, shape (8,) or (B, 8)

        Returns
        -------
        ndarray, shape (11,) or (B, 11)
            In ``tree.joint_names`` order.
        """
        theta = np.asarray(theta, dtype=float)
        if theta.shape[-1] != self.n_out:
            raise ValueError(f"theta must end in {self.n_out} joints, got shape {theta.shape}")
        return theta @ self.coupling.T + self.coupling_offset

    # ----------------------------------------------------------------- meshes
    @functools.cached_property
    def link_hulls(self) -> dict:
        """Convex hulls of each link's collision meshes in the link frame (trimesh).

        PyBullet collides URDF meshes as their convex hulls, so the optimizer's sample
        points and pads live on the same surfaces the independent check measures.
        """
        import trimesh

        parts: dict[str, list] = {}
        for m in self.tree.collision_meshes:
            mesh = trimesh.load_mesh(m.filename)
            mesh.apply_scale(m.scale)
            mesh.apply_transform(m.origin)
            parts.setdefault(m.link, []).append(mesh)
        return {link: trimesh.util.concatenate(ms).convex_hull for link, ms in parts.items()}

    def support_pad(self, link: str) -> ContactPad:
        """The pad of fingertip ``link`` computed from its hull, which the hand file's
        ``tip_point`` of that finger holds (a test checks they agree)."""
        hull = self.link_hulls[link]
        verts = np.asarray(hull.vertices)
        # Support point of the hull in the pad direction: the vertex furthest along it.
        point = verts[np.argmax(verts @ _PAD_DIRECTION)]
        return ContactPad(link=link, point=point, normal=_PAD_DIRECTION.copy())

    def sample_points(
        self, spacing: float = 0.006, pad_radius: float = 0.008
    ) -> dict[str, np.ndarray]:
        """Points on the links' convex hulls for the non-penetration constraints.

        Deterministic: hull vertices and face centres, thinned on a voxel grid of size
        ``spacing`` (the first candidate in each voxel). On fingertips the pad
        neighbourhood (within ``pad_radius`` of the contact point) is left out; it has its
        own dense set, :meth:`pad_neighbourhoods`.

        Parameters
        ----------
        spacing : float
            Voxel size in metres.
        pad_radius : float
            Radius around each pad's contact point that is left out, in metres.

        Returns
        -------
        dict of str to ndarray, shape (P_link, 3)
            Points in each link's frame; every link with a collision mesh appears.
        """
        pads = {p.link: p for p in self.pads}
        out = {}
        for link, hull in self.link_hulls.items():
            cand = np.vstack([hull.vertices, hull.triangles_center])
            keys = np.floor(cand / spacing).astype(np.int64)
            _, first = np.unique(keys, axis=0, return_index=True)
            pts = cand[np.sort(first)]
            if link in pads:
                pts = pts[np.linalg.norm(pts - pads[link].point, axis=1) > pad_radius]
            out[link] = pts
        return out

    def pad_neighbourhoods(
        self, pad_radius: float = 0.008, inner_radius: float = 0.0007
    ) -> dict[str, np.ndarray]:
        """All hull vertices and face centres around each fingertip's contact point.

        The optimizer keeps these at least as far from the object as the contact point
        itself, so that the pad point is the fingertip's closest point and the fingertip
        does not dig in beside it.

        Parameters
        ----------
        pad_radius : float
            Outer radius (m).
        inner_radius : float
            Points closer than this to the contact point are left out (m).

        Returns
        -------
        dict of str to ndarray, shape (P, 3)
            Points in each fingertip link's frame.
        """
        out = {}
        for pad in self.pads:
            hull = self.link_hulls[pad.link]
            cand = np.vstack([hull.vertices, hull.triangles_center])
            d = np.linalg.norm(cand - pad.point, axis=1)
            out[pad.link] = cand[(d <= pad_radius) & (d > inner_radius)]
        return out

    # ----------------------------------------------------------------- pybullet
    @property
    def pybullet_urdf(self) -> Path:
        """The URDF with absolute mesh paths, which PyBullet loads directly."""
        return Path(self.hand.urdf_path)


@functools.lru_cache(maxsize=1)
def shared_icub() -> ICubHand:
    """The iCub model, built once per process (parsing its URDF and meshes is slow)."""
    return ICubHand()
