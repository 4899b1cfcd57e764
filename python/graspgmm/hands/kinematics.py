"""A small, generic URDF kinematic-tree reader with vectorized forward kinematics.

The project's own forward kinematics: it reads joint origins, axes, limits and mimic
couplings from a URDF with :mod:`xml.etree.ElementTree` (no URDF library) and evaluates
link poses, points attached to links and their Jacobians for batches of joint vectors
with numpy. It is deliberately independent of any hand so that a later issue can export
the same chains to the Rust core.

Conventions: transforms are 4x4 homogeneous matrices; joint vectors list the *independent*
movable joints (revolute, continuous, prismatic without a ``<mimic>``) in URDF document
order; a mimic joint follows ``q = multiplier * q_master + offset``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = [
    "KinematicTree",
    "LinkMesh",
    "UrdfJoint",
    "UrdfParseError",
    "origin_transform",
    "parse_floats",
    "rpy_to_matrix",
    "transform",
]


class UrdfParseError(ValueError):
    """The URDF is malformed or uses a construct this reader does not support."""


def rpy_to_matrix(rpy: Sequence[float]) -> np.ndarray:
    """Rotation matrix of URDF fixed-axis roll, pitch, yaw: ``Rz(y) @ Ry(p) @ Rx(r)``.

    Parameters
    ----------
    rpy : sequence of 3 floats
        Roll, pitch, yaw in radians.

    Returns
    -------
    ndarray, shape (3, 3)
    """
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def transform(rotation: np.ndarray, translation: Sequence[float]) -> np.ndarray:
    """Homogeneous transform from a rotation (3, 3) and a translation (3,); returns (4, 4)."""
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = translation
    return out


def _axis_angle_matrices(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rodrigues rotations about one unit axis (3,) for angles (B,); returns (B, 3, 3)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    s = np.sin(angles)[:, None, None]
    c = np.cos(angles)[:, None, None]
    return np.eye(3)[None] + s * k[None] + (1.0 - c) * (k @ k)[None]


def parse_floats(text: str | None, n: int, default: Sequence[float], what: str) -> np.ndarray:
    """``n`` numbers from a URDF attribute such as ``xyz="0 0 0.1"``; ``default`` when absent.

    Raises
    ------
    UrdfParseError
        Naming ``what`` when the text is not ``n`` numbers.
    """
    if text is None:
        return np.asarray(default, dtype=float)
    try:
        values = np.array([float(v) for v in text.split()])
    except ValueError as exc:
        raise UrdfParseError(f"{what}: cannot parse numbers from {text!r}") from exc
    if values.shape != (n,):
        raise UrdfParseError(f"{what}: expected {n} numbers, got {text!r}")
    return values


def origin_transform(elem: ET.Element | None, what: str) -> np.ndarray:
    """The 4x4 transform of a URDF ``<origin xyz=".." rpy=".."/>`` element (identity if None).

    Raises
    ------
    UrdfParseError
        Naming ``what`` when ``xyz`` or ``rpy`` is not three numbers.
    """
    if elem is None:
        return np.eye(4)
    xyz = parse_floats(elem.get("xyz"), 3, (0.0, 0.0, 0.0), f"{what} origin xyz")
    rpy = parse_floats(elem.get("rpy"), 3, (0.0, 0.0, 0.0), f"{what} origin rpy")
    return transform(rpy_to_matrix(rpy), xyz)


@dataclass(frozen=True)
class UrdfJoint:
    """One URDF joint.

    Attributes
    ----------
    name, type, parent, child : str
        As in the URDF; ``type`` is one of revolute, continuous, prismatic, fixed.
    origin : ndarray, shape (4, 4)
        Parent-link frame to joint frame at zero position.
    axis : ndarray, shape (3,)
        Unit joint axis in the joint frame.
    lower, upper : float
        Position limits (``-inf``/``inf`` for continuous and fixed joints).
    effort, velocity : float
        Limits from ``<limit>`` (``inf`` when absent).
    mimic : tuple of (str, float, float) or None
        ``(master joint, multiplier, offset)`` when the joint mimics another.
    """

    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    lower: float = -np.inf
    upper: float = np.inf
    effort: float = np.inf
    velocity: float = np.inf
    mimic: tuple[str, float, float] | None = None

    @property
    def movable(self) -> bool:
        """Whether the joint has a position variable (its own or a mimicked one)."""
        return self.type in ("revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class LinkMesh:
    """A mesh attached to a link (``<collision>`` or ``<visual>``).

    Attributes
    ----------
    link : str
    filename : Path
        Resolved absolute path of the mesh file.
    scale : ndarray, shape (3,)
    origin : ndarray, shape (4, 4)
        Link frame to mesh frame.
    """

    link: str
    filename: Path
    scale: np.ndarray
    origin: np.ndarray


@dataclass
class KinematicTree:
    """A URDF kinematic tree with vectorized forward kinematics.

    Build it with :meth:`from_urdf`. ``joint_names`` lists the independent movable joints;
    every array of joint positions has that order in its last axis.
    """

    root: str
    links: list[str]
    joints: list[UrdfJoint]
    collision_meshes: list[LinkMesh] = field(default_factory=list)
    visual_meshes: list[LinkMesh] = field(default_factory=list)

    def __post_init__(self) -> None:
        by_name = {j.name: j for j in self.joints}
        self._joint_by_child = {j.child: j for j in self.joints}
        self.joint_names: list[str] = [j.name for j in self.joints if j.movable and j.mimic is None]
        self._index = {n: i for i, n in enumerate(self.joint_names)}
        for j in self.joints:
            if j.mimic is not None:
                master = by_name.get(j.mimic[0])
                if master is None or master.mimic is not None or not master.movable:
                    raise UrdfParseError(
                        f"joint {j.name!r} mimics {j.mimic[0]!r}, which is not an "
                        "independent movable joint"
                    )
        # Topological order of links from the root, so that parents are computed first.
        children: dict[str, list[UrdfJoint]] = {}
        for j in self.joints:
            children.setdefault(j.parent, []).append(j)
        order: list[UrdfJoint] = []
        stack = [self.root]
        while stack:
            link = stack.pop()
            for j in children.get(link, []):
                order.append(j)
                stack.append(j.child)
        self._ordered_joints = order
        self.link_index = {name: i for i, name in enumerate(self.links)}

    # ------------------------------------------------------------------ parsing
    @classmethod
    def from_urdf(
        cls, path: str | Path, package_dirs: Mapping[str, str | Path] | None = None
    ) -> KinematicTree:
        """Read a URDF file.

        Parameters
        ----------
        path : str or Path
            The URDF file.
        package_dirs : mapping of str to path, optional
            Where ``package://NAME/...`` mesh URIs resolve: ``NAME`` maps to a directory.

        Returns
        -------
        KinematicTree

        Raises
        ------
        UrdfParseError
            If the file is not a URDF tree this reader understands.
        FileNotFoundError
            If ``path`` does not exist.
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"URDF not found: {path}")
        try:
            robot = ET.parse(path).getroot()
        except ET.ParseError as exc:
            raise UrdfParseError(f"{path}: not valid XML: {exc}") from exc
        if robot.tag != "robot":
            raise UrdfParseError(f"{path}: root element is <{robot.tag}>, expected <robot>")
        package_dirs = {k: Path(v) for k, v in (package_dirs or {}).items()}

        def resolve(uri: str) -> Path:
            if uri.startswith("package://"):
                pkg, _, rest = uri[len("package://") :].partition("/")
                if pkg not in package_dirs:
                    raise UrdfParseError(f"{path}: mesh {uri!r} needs package_dirs[{pkg!r}]")
                return (package_dirs[pkg] / rest).resolve()
            if uri.startswith("file://"):
                return Path(uri[len("file://") :])
            p = Path(uri)
            return p if p.is_absolute() else (path.parent / p).resolve()

        links = [e.get("name", "") for e in robot.findall("link")]
        if len(set(links)) != len(links) or "" in links:
            raise UrdfParseError(f"{path}: link names must be unique and non-empty")
        meshes: dict[str, list[LinkMesh]] = {"collision": [], "visual": []}
        for le in robot.findall("link"):
            for kind in ("collision", "visual"):
                for ve in le.findall(kind):
                    me = ve.find("geometry/mesh")
                    if me is None:
                        continue
                    scale = parse_floats(me.get("scale"), 3, (1.0, 1.0, 1.0), "mesh scale")
                    meshes[kind].append(
                        LinkMesh(
                            link=le.get("name", ""),
                            filename=resolve(me.get("filename", "")),
                            scale=scale,
                            origin=origin_transform(ve.find("origin"), f"link {le.get('name')}"),
                        )
                    )
        joints: list[UrdfJoint] = []
        for je in robot.findall("joint"):
            name = je.get("name", "")
            jtype = je.get("type", "")
            if jtype not in ("revolute", "continuous", "prismatic", "fixed"):
                raise UrdfParseError(f"{path}: joint {name!r} has unsupported type {jtype!r}")
            parent = je.find("parent")
            child = je.find("child")
            if parent is None or child is None:
                raise UrdfParseError(f"{path}: joint {name!r} lacks <parent> or <child>")
            axis = parse_floats(
                je.find("axis").get("xyz") if je.find("axis") is not None else None,
                3,
                (1.0, 0.0, 0.0),
                f"joint {name} axis",
            )
            norm = np.linalg.norm(axis)
            if jtype != "fixed" and norm < 1e-9:
                raise UrdfParseError(f"{path}: joint {name!r} has a zero axis")
            lower, upper, effort, velocity = -np.inf, np.inf, np.inf, np.inf
            le = je.find("limit")
            if le is not None:
                effort = float(le.get("effort", "inf"))
                velocity = float(le.get("velocity", "inf"))
                if jtype in ("revolute", "prismatic"):
                    lower = float(le.get("lower", "0"))
                    upper = float(le.get("upper", "0"))
            elif jtype in ("revolute", "prismatic"):
                raise UrdfParseError(f"{path}: joint {name!r} of type {jtype} needs <limit>")
            mimic = None
            mi = je.find("mimic")
            if mi is not None:
                mimic = (
                    mi.get("joint", ""),
                    float(mi.get("multiplier", "1")),
                    float(mi.get("offset", "0")),
                )
            joints.append(
                UrdfJoint(
                    name=name,
                    type=jtype,
                    parent=parent.get("link", ""),
                    child=child.get("link", ""),
                    origin=origin_transform(je.find("origin"), f"joint {name}"),
                    axis=axis / norm if norm > 0 else axis,
                    lower=lower,
                    upper=upper,
                    effort=effort,
                    velocity=velocity,
                    mimic=mimic,
                )
            )
        child_links = [j.child for j in joints]
        if len(set(child_links)) != len(child_links):
            raise UrdfParseError(f"{path}: a link is the child of two joints")
        unknown = {j.parent for j in joints} | set(child_links)
        unknown -= set(links)
        if unknown:
            raise UrdfParseError(f"{path}: joints refer to unknown links {sorted(unknown)}")
        roots = [link for link in links if link not in set(child_links)]
        if len(roots) != 1:
            raise UrdfParseError(f"{path}: expected one root link, found {roots}")
        return cls(
            root=roots[0],
            links=links,
            joints=joints,
            collision_meshes=meshes["collision"],
            visual_meshes=meshes["visual"],
        )

    # ------------------------------------------------------------------ queries
    def joint(self, name: str) -> UrdfJoint:
        """The joint called ``name``; raises KeyError naming the known joints."""
        for j in self.joints:
            if j.name == name:
                return j
        raise KeyError(f"no joint {name!r}; joints are {[j.name for j in self.joints]}")

    def limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper limits of the independent joints, each shape (n_joints,)."""
        js = [self.joint(n) for n in self.joint_names]
        return np.array([j.lower for j in js]), np.array([j.upper for j in js])

    def chain(self, link: str) -> list[UrdfJoint]:
        """Joints from the root to ``link``, root first."""
        if link not in self.link_index:
            raise KeyError(f"no link {link!r}")
        out = []
        while link != self.root:
            j = self._joint_by_child[link]
            out.append(j)
            link = j.parent
        return out[::-1]

    def _joint_position(self, j: UrdfJoint, q: np.ndarray) -> np.ndarray:
        if j.mimic is not None:
            master, mult, off = j.mimic
            return mult * q[:, self._index[master]] + off
        return q[:, self._index[j.name]]

    def link_transforms(self, q: np.ndarray) -> np.ndarray:
        """Poses of all links in the root frame.

        Parameters
        ----------
        q : array_like, shape (n_joints,) or (B, n_joints)
            Independent joint positions, order ``joint_names``.

        Returns
        -------
        ndarray, shape (n_links, 4, 4) or (B, n_links, 4, 4)
            Link frames in ``links`` order.
        """
        q = np.asarray(q, dtype=float)
        single = q.ndim == 1
        qb = np.atleast_2d(q)
        if qb.ndim != 2 or qb.shape[1] != len(self.joint_names):
            raise ValueError(
                f"q must have shape ({len(self.joint_names)},) or (B, "
                f"{len(self.joint_names)}), got {q.shape}"
            )
        b = qb.shape[0]
        if b == 1:
            out1 = self._link_transforms_one(qb[0])
            return out1 if single else out1[None]
        out = np.empty((b, len(self.links), 4, 4))
        out[:, self.link_index[self.root]] = np.eye(4)
        for j in self._ordered_joints:
            parent = out[:, self.link_index[j.parent]]
            local = np.broadcast_to(j.origin, (b, 4, 4)).copy()
            if j.type in ("revolute", "continuous"):
                local[:, :3, :3] = j.origin[:3, :3] @ _axis_angle_matrices(
                    j.axis, self._joint_position(j, qb)
                )
            elif j.type == "prismatic":
                local[:, :3, 3] += (j.origin[:3, :3] @ j.axis)[None] * self._joint_position(j, qb)[
                    :, None
                ]
            out[:, self.link_index[j.child]] = parent @ local
        return out[0] if single else out

    def _link_transforms_one(self, q: np.ndarray) -> np.ndarray:
        """:meth:`link_transforms` for one joint vector: (n_links, 4, 4), no batch overhead.

        The optimizer calls forward kinematics once per evaluation; the batched path's
        broadcasting costs more than the arithmetic for a single configuration.
        """
        if not hasattr(self, "_fast"):
            # per ordered joint: parent index, child index, origin, K, K^2, type code
            fast = []
            for j in self._ordered_joints:
                k = np.array(
                    [
                        [0.0, -j.axis[2], j.axis[1]],
                        [j.axis[2], 0.0, -j.axis[0]],
                        [-j.axis[1], j.axis[0], 0.0],
                    ]
                )
                if j.mimic is not None:
                    src = (self._index[j.mimic[0]], j.mimic[1], j.mimic[2])
                elif j.movable:
                    src = (self._index[j.name], 1.0, 0.0)
                else:
                    src = None
                fast.append(
                    (
                        self.link_index[j.parent],
                        self.link_index[j.child],
                        j.origin,
                        k,
                        k @ k,
                        j.type,
                        src,
                        j.origin[:3, :3] @ j.axis,
                    )
                )
            self._fast = fast
        out = np.empty((len(self.links), 4, 4))
        out[self.link_index[self.root]] = np.eye(4)
        for parent, child, origin, k, k2, jtype, src, axis_p in self._fast:
            if src is None:
                local = origin
            else:
                v = src[1] * q[src[0]] + src[2]
                local = origin.copy()
                if jtype == "prismatic":
                    local[:3, 3] += axis_p * v
                else:
                    local[:3, :3] = origin[:3, :3] @ (
                        np.eye(3) + np.sin(v) * k + (1.0 - np.cos(v)) * k2
                    )
            out[child] = out[parent] @ local
        return out

    def point_jacobians(
        self, q: np.ndarray, link: str, points: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Positions of points fixed to a link and their Jacobians w.r.t. the joints.

        Parameters
        ----------
        q : array_like, shape (B, n_joints)
        link : str
        points : array_like, shape (P, 3)
            Points in the link frame.

        Returns
        -------
        x : ndarray, shape (B, P, 3)
            Points in the root frame.
        jac : ndarray, shape (B, P, 3, n_joints)
            ``d x / d q``; mimic joints add their multiplier times their column to the master.
        """
        qb = np.atleast_2d(np.asarray(q, dtype=float))
        points = np.atleast_2d(np.asarray(points, dtype=float))
        tf = self.link_transforms(qb)
        t_link = tf[:, self.link_index[link]]
        x = np.einsum("bij,pj->bpi", t_link[:, :3, :3], points) + t_link[:, None, :3, 3]
        jac = np.zeros((*x.shape, len(self.joint_names)))
        for j in self.chain(link):
            if not j.movable:
                continue
            t_joint = tf[:, self.link_index[j.parent]] @ j.origin
            axis_w = t_joint[:, :3, :3] @ j.axis
            if j.type == "prismatic":
                col = np.broadcast_to(axis_w[:, None, :], x.shape)
            else:
                col = np.cross(axis_w[:, None, :], x - t_joint[:, None, :3, 3])
            master, mult = (j.mimic[0], j.mimic[1]) if j.mimic else (j.name, 1.0)
            jac[..., self._index[master]] += mult * col
        return x, jac
