"""The ``geometry`` section of a model file: the hand's chain and hulls, the object's hulls.

:func:`export_geometry` turns a :class:`~graspgmm.hands.base.Hand` and a
:class:`~graspgmm.objects.GraspObject` into the plain-JSON dict that
``docs/geometry-format.md`` specifies and the Rust core reads (forward kinematics and parry
collision checks at plan time). :func:`geometry_for_metadata` rebuilds the hand and object
from a dataset's metadata, as the evaluation harness does, and exports them; ``graspgmm fit``
embeds its result in every model it writes.

Everything is read from the hand's URDF with :mod:`xml.etree.ElementTree` and the project's
own reader (:class:`~graspgmm.hands.kinematics.KinematicTree`); nothing depends on PyBullet.
Link frames are URDF link frames, not the inertial frames PyBullet places bodies by.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from typing import Any

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from graspgmm.hands.base import Hand
from graspgmm.hands.kinematics import KinematicTree, UrdfJoint, origin_transform, parse_floats
from graspgmm.objects import GraspObject, convex_decomposition

__all__ = [
    "CONVEX_VOLUME_RTOL",
    "CYLINDER_SIDES",
    "MAX_MESH_HULL_VERTICES",
    "MAX_OBJECT_HULL_VERTICES",
    "GeometryError",
    "export_geometry",
]

#: Sides of the polygonal prism that stands in for a URDF cylinder (circumscribed).
CYLINDER_SIDES = 32

#: A link mesh's convex hull with more vertices than this is thinned (see ``_thin_hull``).
MAX_MESH_HULL_VERTICES = 64

#: Default cap on the vertices of each object hull (convex hull or decomposition part); a
#: larger one is thinned by ``_thin_hull``. The planner's GJK support function scans every
#: vertex, so its cost grows with this. At 160, the original vertices of every built-in
#: object but the sphere, of the GraspIt! originals and of the iCub superquadric presets are
#: at most 0.46 mm outside the thinned hulls (the sphere: 1.19 mm; docs/geometry-format.md).
MAX_OBJECT_HULL_VERTICES = 160

#: An object whose convex hull's volume is within this relative tolerance of the mesh's
#: volume counts as convex and is exported as that single hull.
CONVEX_VOLUME_RTOL = 1e-6

# Hull points within this distance (m) of the farthest one along the fingertip direction
# count as tied; their centroid is the fingertip (a box's end face gives its centre).
_TIP_TIE = 1e-6


class GeometryError(ValueError):
    """The hand or object cannot be exported (an unsupported URDF construct, bad metadata)."""


# ---------------------------------------------------------------- small helpers


def _floats(a) -> list:
    """Nested lists of plain Python floats (JSON-serializable, full double precision)."""
    return np.asarray(a, dtype=float).tolist()


def _pose(t: np.ndarray) -> list[float]:
    """A 4x4 rigid transform as ``[x, y, z, qx, qy, qz, qw]`` with ``qw >= 0``."""
    q = Rotation.from_matrix(t[:3, :3]).as_quat()  # scalar last, like the file format
    if q[3] < 0:
        q = -q  # one of the two signs, so that an export is repeatable bit for bit
    return _floats(np.r_[t[:3, 3], q])


def _pose_matrix(p: Sequence[float]) -> np.ndarray:
    """Inverse of :func:`_pose`: a 7-vector pose (x, y, z, qx, qy, qz, qw) as a 4x4."""
    t = np.eye(4)
    t[:3, :3] = Rotation.from_quat(np.asarray(p[3:], dtype=float)).as_matrix()
    t[:3, 3] = p[:3]
    return t


def _apply(t: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Points (N, 3) mapped by the 4x4 transform ``t``."""
    return pts @ t[:3, :3].T + t[:3, 3]


# ---------------------------------------------------------------- link hulls


def _box_points(size: np.ndarray) -> np.ndarray:
    """The 8 corners of a box of edge lengths ``size`` (3,) centred at the origin; (8, 3)."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return 0.5 * signs * size


def _cylinder_points(radius: float, length: float) -> np.ndarray:
    """A prism around a URDF cylinder (axis z, centred); shape (2 * CYLINDER_SIDES, 3).

    The polygon's circumradius is ``r / cos(pi / n)``, so its inradius is ``r``: the prism
    contains the true cylinder (a collision check on it is conservative by at most
    ``r (1 / cos(pi / n) - 1)``, 0.5 % of the radius for 32 sides).
    """
    n = CYLINDER_SIDES
    a = 2.0 * np.pi * np.arange(n) / n
    rc = radius / np.cos(np.pi / n)
    ring = np.stack([rc * np.cos(a), rc * np.sin(a)], axis=1)
    top = np.c_[ring, np.full(n, 0.5 * length)]
    bottom = np.c_[ring, np.full(n, -0.5 * length)]
    return np.vstack([top, bottom])


def _sphere_points(radius: float) -> np.ndarray:
    """An icosphere (subdivisions 1, 42 vertices) that contains the sphere; shape (42, 3).

    The unit icosphere's vertices lie on the sphere, so its faces cut inside it; scaling by
    one over the smallest face-plane distance puts every face outside the sphere.
    """
    ico = trimesh.creation.icosphere(subdivisions=1, radius=1.0)
    normals = np.asarray(ico.face_normals)
    inradius = float(np.min(np.einsum("ij,ij->i", normals, ico.triangles[:, 0])))
    return np.asarray(ico.vertices) * (radius / inradius)


def _thin_hull(points: np.ndarray, keep: np.ndarray, max_vertices: int) -> np.ndarray:
    """At most ``max_vertices`` of a hull's vertices, chosen greedily to stay close to it.

    Parameters
    ----------
    points : ndarray, shape (V, 3)
        Vertices of a convex hull.
    keep : ndarray, shape (P, 3)
        Points that must stay when they are vertices of this hull (the iCub fingertip pads,
        so that each fingertip point stays on its link's exported hull).
    max_vertices : int

    Returns
    -------
    ndarray, shape (<= max_vertices, 3)
        Vertices of the hull of the chosen subset.

    Notes
    -----
    Start from the kept points and the extreme vertices along x, y, z, then repeatedly add
    the vertex farthest outside the current subset's hull (the step of an incremental
    quickhull, stopped early), which greedily shrinks the largest gap. The thinned hull lies
    *inside* the original one (its vertices are a subset): it trades containment for a
    bounded vertex count on the real-time path. On the iCub links the original vertices end
    up at most 0.45 mm outside it (tests/test_geometry_export.py measures it); for object
    hulls see :data:`MAX_OBJECT_HULL_VERTICES`; docs/geometry-format.md compares it with
    other thinning rules.
    """
    from scipy.spatial import ConvexHull, QhullError

    if len(points) <= max_vertices:
        return points
    chosen: list[int] = []
    for p in keep:
        d = np.linalg.norm(points - p, axis=1)
        if d.min() < 1e-12:
            chosen.append(int(np.argmin(d)))
    for axis in range(3):
        chosen += [int(np.argmin(points[:, axis])), int(np.argmax(points[:, axis]))]
    chosen = list(dict.fromkeys(chosen))
    # Vertices inside the subset's hull stay inside as it grows: only the others are scanned.
    cand = np.arange(len(points))
    while len(chosen) < max_vertices:
        try:
            eq = ConvexHull(points[chosen]).equations
        except QhullError:  # a flat start (qhull cannot build it): add the farthest point
            d = np.min(np.linalg.norm(points[:, None] - points[chosen][None], axis=2), axis=1)
            chosen.append(int(np.argmax(d)))
            continue
        outside = np.max(points[cand] @ eq[:, :3].T + eq[:, 3], axis=1)
        out = outside > 0.0
        if not out.any():
            break  # the subset's hull already holds every vertex
        cand, outside = cand[out], outside[out]
        chosen.append(int(cand[np.argmax(outside)]))
    return np.asarray(trimesh.convex.convex_hull(points[sorted(chosen)]).vertices)


def _surface(points: np.ndarray) -> tuple[list, list]:
    """A hull as the file stores it: its vertices and outward triangles of them.

    The core checks the triangles on load (closed, wound one way, every vertex on or behind
    every triangle's plane) and builds parry's hull from them instead of searching for it. When
    qhull's triangulation has a sliver or a vertex a hair in front of a triangle (tighter than
    the core's tolerances), the points go out as they are with no triangles ([]), and the core
    builds that hull itself.

    Returns
    -------
    points : list, shape (V, 3)
    triangles : list, shape (2V − 4, 3) or empty
    """
    hull = trimesh.convex.convex_hull(np.asarray(points, dtype=float))
    v = np.asarray(hull.vertices, dtype=float)
    f = np.asarray(hull.faces, dtype=np.int64)
    extent = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
    a = v[f[:, 0]]
    normal = np.cross(v[f[:, 1]] - a, v[f[:, 2]] - a)
    area2 = np.linalg.norm(normal, axis=1)
    # Euler's formula for a closed triangulated sphere, F = 2V − 4, and no sliver.
    if len(f) != 2 * len(v) - 4 or area2.min() <= 1e-9 * extent**2:
        return _floats(points), []
    normal /= area2[:, None]
    # Signed height of every vertex over every triangle's plane: n_f · (v − a_f) ≤ 0.
    front = v @ normal.T - np.einsum("fi,fi->f", normal, a)
    if front.max() > 1e-10 * extent:
        return _floats(points), []
    return _floats(v), f.tolist()


def _hull_entries(hulls: list[np.ndarray]) -> dict:
    """``{"hulls": [...], "triangles": [...]}`` for a link or the object (no ``triangles`` key
    when no hull has them)."""
    surfaces = [_surface(h) for h in hulls]
    entry: dict = {"hulls": [p for p, _ in surfaces]}
    if any(t for _, t in surfaces):
        entry["triangles"] = [t for _, t in surfaces]
    return entry


def _mesh_hull_points(filename, scale: np.ndarray) -> np.ndarray:
    """Vertices of the convex hull of a mesh file, scaled, in the mesh frame; (V, 3)."""
    try:
        mesh = trimesh.load(filename, force="mesh")
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise GeometryError(f"cannot read link mesh {filename}: {exc}") from None
    verts = np.asarray(mesh.vertices, dtype=float) * scale
    return np.asarray(trimesh.convex.convex_hull(verts).vertices)


def _link_collisions(hand: Hand, tree: KinematicTree) -> dict[str, list[np.ndarray]]:
    """Each link's ``<collision>`` shapes as hull points in the link frame.

    Mesh elements are resolved by the project's reader (``tree.collision_meshes``, in the
    same document order) so that ``package://`` and relative paths mean what they mean for
    the rest of the project; primitives are read here, as the reader ignores them.

    Returns
    -------
    dict of str to list of ndarray, shape (V, 3)
        Unthinned hull points per link (thinning comes after the fingertips are chosen).
    """
    meshes: dict[str, list] = {}
    for m in tree.collision_meshes:
        meshes.setdefault(m.link, []).append(m)
    robot = ET.parse(hand.urdf_path).getroot()
    out: dict[str, list[np.ndarray]] = {}
    for le in robot.findall("link"):
        name = le.get("name", "")
        hulls = []
        for ce in le.findall("collision"):
            what = f"link {name} collision"
            geom = ce.find("geometry")
            shape = None if geom is None or len(geom) == 0 else geom[0]
            if shape is None:
                raise GeometryError(f"{hand.urdf_path}: {what} has no geometry")
            if shape.tag == "box":
                pts = _box_points(
                    parse_floats(shape.get("size"), 3, [np.nan] * 3, f"{what} box size")
                )
            elif shape.tag == "cylinder":
                pts = _cylinder_points(
                    float(shape.get("radius", "nan")), float(shape.get("length", "nan"))
                )
            elif shape.tag == "sphere":
                pts = _sphere_points(float(shape.get("radius", "nan")))
            elif shape.tag == "mesh":
                m = meshes[name].pop(0)
                hulls.append(_apply(m.origin, _mesh_hull_points(m.filename, m.scale)))
                continue
            else:
                raise GeometryError(f"{hand.urdf_path}: {what}: unsupported <{shape.tag}>")
            if not np.all(np.isfinite(pts)):
                raise GeometryError(f"{hand.urdf_path}: {what}: missing or bad dimensions")
            hulls.append(_apply(origin_transform(ce.find("origin"), what), pts))
        out[name] = hulls
    return out


# ---------------------------------------------------------------- fingertips


def _fingertip_point(hulls: list[np.ndarray]) -> np.ndarray:
    """The generic fingertip of a link from its hull points (link frame); shape (3,).

    Direction ``u`` from the link origin to the centroid of the hull vertices; the fingertip
    is the centroid of the vertices farthest along ``u`` (ties within 1 um). For a box
    link that is the centre of its far end face, the Barrett distal tip (0.05, 0, 0).
    """
    pts = np.vstack(hulls)
    u = pts.mean(axis=0)
    norm = np.linalg.norm(u)
    if norm < 1e-12:
        raise GeometryError("a fingertip link's hull is centred on its origin; no tip direction")
    s = pts @ (u / norm)
    return pts[s >= s.max() - _TIP_TIE].mean(axis=0)


# ---------------------------------------------------------------- joints


def _topological_joints(tree: KinematicTree) -> tuple[list[str], list[UrdfJoint]]:
    """Links and joints depth first from the root, siblings in URDF document order.

    Each finger's chain then comes out contiguous (the Barrett: F1 knuckle, proximal,
    distal, then F2, ...), as in the format's example.
    """
    children: dict[str, list[UrdfJoint]] = {}
    for j in tree.joints:
        children.setdefault(j.parent, []).append(j)
    links, joints = [tree.root], []
    stack = list(reversed(children.get(tree.root, [])))
    while stack:
        j = stack.pop()
        joints.append(j)
        links.append(j.child)
        stack.extend(reversed(children.get(j.child, [])))
    return links, joints


def _joint_kind(j: UrdfJoint) -> str:
    # A continuous joint is a revolute one without limits; the format has no "continuous".
    return {"continuous": "revolute"}.get(j.type, j.type)


def _constant_value(hand: Hand, name: str) -> float:
    """The value :meth:`Hand.pregrasp_joints` gives a non-output, non-coupled joint."""
    k = hand.joint_index(name)
    v = hand.pregrasp.get(name, hand.joints[k].lower)
    return float(np.clip(v, hand.joints[k].lower, hand.joints[k].upper))


def _joint_entries(hand: Hand, tree: KinematicTree, link_index: dict, joints: list) -> list:
    """The ``joints`` list of the format (see the module docs for the value rules)."""
    index = {j.name: i for i, j in enumerate(joints)}
    hand_joints = {j.name: j for j in hand.joints}
    outputs = {n: i for i, n in enumerate(hand.output_joints)}
    entries = []
    for j in joints:
        e: dict[str, Any] = {
            "name": j.name,
            "kind": _joint_kind(j),
            "parent": link_index[j.parent],
            "child": link_index[j.child],
            "origin": _pose(j.origin),
            "axis": _floats(j.axis if j.type != "fixed" else (1.0, 0.0, 0.0)),
        }
        if j.name in hand_joints:
            # The hand's limits, which pregrasp_joints clips to (they may round the URDF's).
            lo, hi = hand_joints[j.name].lower, hand_joints[j.name].upper
        elif j.movable and np.isfinite(j.lower) and np.isfinite(j.upper):
            lo, hi = j.lower, j.upper
        else:
            # Fixed joints ignore limits; a continuous joint outside the hand is only ever a
            # constant 0 or a follower, and one turn either way covers any follower value.
            lo, hi = (0.0, 0.0) if j.type == "fixed" else (-np.pi, np.pi)
        e["lower"], e["upper"] = float(lo), float(hi)
        if j.type == "fixed":
            value: dict[str, Any] = {"constant": 0.0}
        elif j.name in outputs:
            value = {"output": outputs[j.name]}
        elif j.name in hand.couplings or j.mimic is not None:
            leader, ratio, offset = (
                (*hand.couplings[j.name], 0.0) if j.name in hand.couplings else j.mimic
            )
            if leader not in index:
                raise GeometryError(f"joint {j.name!r} follows {leader!r}, not in the URDF")
            if leader in hand.couplings or tree.joint(leader).mimic is not None:
                raise GeometryError(
                    f"joint {j.name!r} follows {leader!r}, itself a follower; the format "
                    "allows one level"
                )
            value = {"follow": index[leader], "ratio": float(ratio), "offset": float(offset)}
        elif j.name in hand_joints:
            value = {"constant": _constant_value(hand, j.name)}
        else:
            # A movable URDF joint the Hand does not list: the simulator leaves it at 0.
            value = {"constant": float(np.clip(0.0, lo, hi))}
        e["value"] = value
        entries.append(e)
    return entries


# ---------------------------------------------------------------- object


def _object_hulls(obj: GraspObject, decomposition_cache, max_vertices: int) -> dict:
    """The object's hulls (:func:`_hull_entries`): its convex hull when it is convex, else
    CoACD's parts.

    Each hull with more than ``max_vertices`` vertices is thinned to at most that many
    (:func:`_thin_hull`, nothing kept); smaller ones are written as they are.
    """
    hull = obj.mesh.convex_hull
    vol = float(obj.mesh.volume)
    if abs(float(hull.volume) - vol) <= CONVEX_VOLUME_RTOL * abs(vol):
        hulls = [np.asarray(hull.vertices, dtype=float)]
    else:
        parts = convex_decomposition(obj, cache_dir=decomposition_cache)
        hulls = [np.asarray(p.vertices, dtype=float) for p in parts]
    no_keep = np.empty((0, 3))
    return _hull_entries(
        [_thin_hull(h, no_keep, max_vertices) if len(h) > max_vertices else h for h in hulls]
    )


# ---------------------------------------------------------------- public API


def export_geometry(
    hand: Hand,
    obj: GraspObject,
    *,
    decomposition_cache=None,
    max_object_hull_vertices: int = MAX_OBJECT_HULL_VERTICES,
) -> dict:
    """The ``geometry`` section of a model file for ``hand`` grasping ``obj``.

    Parameters
    ----------
    hand : Hand
        Its URDF gives the chain and the link collision shapes; ``output_joints``,
        ``couplings`` and ``pregrasp`` give the joint values.
    obj : GraspObject
        Mesh in the object frame (the frame the model is expressed in).
    decomposition_cache : path, optional
        Cache folder of :func:`graspgmm.objects.convex_decomposition` (for concave objects).
    max_object_hull_vertices : int
        Cap on the vertices of each object hull, at least 8 (the thinning starts from the 6
        extreme vertices along x, y, z); a larger hull is thinned to a subset of its
        vertices (see :data:`MAX_OBJECT_HULL_VERTICES`).

    Returns
    -------
    dict
        ``{"hand": {...}, "object": {...}}`` exactly as docs/geometry-format.md specifies,
        plain JSON types only. Link hulls: box -> 8 corners; cylinder -> a circumscribed
        32-sided prism (64 points); sphere -> a circumscribed icosphere (42 points); mesh ->
        convex hull, thinned to at most :data:`MAX_MESH_HULL_VERTICES` vertices. Joint
        values: ``{"output": i}`` for ``hand.output_joints[i]``; ``{"follow": ...}`` for a
        coupled follower or a URDF ``<mimic>``; ``{"constant": v}`` otherwise, with ``v`` the
        value of :meth:`Hand.pregrasp_joints` (fixed joints 0), so that the joint vector the
        file describes is ``hand.pregrasp_joints(outputs)``. Object hulls: the convex hull
        or CoACD's parts, each thinned to at most ``max_object_hull_vertices`` vertices.
        Each hull is written as its vertices, with its outward triangles under
        ``triangles`` when qhull's triangulation passes the core's checks (the core then
        skips its own hull search on load).

    Raises
    ------
    GeometryError
        A URDF construct the format cannot express (a follower of a follower, an unsupported
        collision shape, a fingertip link without collision shape), or a vertex cap below 8.
    """
    cap = max_object_hull_vertices
    if isinstance(cap, bool) or not isinstance(cap, (int, np.integer)) or cap < 8:
        raise GeometryError(f"max_object_hull_vertices must be an integer >= 8, not {cap!r}")
    try:
        tree = KinematicTree.from_urdf(hand.urdf_path)
    except ValueError as exc:
        raise GeometryError(f"hand {hand.name!r}: {exc}") from None
    links, joints = _topological_joints(tree)
    if len(links) != len(tree.links):
        raise GeometryError(f"hand {hand.name!r}: links not connected to the root {tree.root}")
    link_index = {name: i for i, name in enumerate(links)}
    collisions = _link_collisions(hand, tree)

    # Fingertips before thinning, so that the hand file's tip points (the iCub's pads) stay
    # hull vertices.
    fingertips, kept = [], []
    for f in hand.fingers:
        link = f.tip_link
        if f.tip_point is not None:
            point = np.asarray(f.tip_point, dtype=float)
            kept.append(point)
        elif collisions.get(link):
            point = _fingertip_point(collisions[link])
        else:
            raise GeometryError(f"finger {f.name!r}: link {link!r} has no collision shape")
        fingertips.append({"name": f.name, "link": link_index[link], "point": _floats(point)})
    keep = np.array(kept).reshape(-1, 3)
    link_entries = []
    for name in links:
        hulls = []
        for pts in collisions.get(name, []):
            if len(pts) > MAX_MESH_HULL_VERTICES:
                pts = _thin_hull(pts, keep, MAX_MESH_HULL_VERTICES)
            hulls.append(pts)
        link_entries.append({"name": name, **_hull_entries(hulls)})

    # Palm pose in the root frame at the zero configuration, as the PyBullet scene measures it.
    t_root_palmlink = tree.link_transforms(np.zeros(len(tree.joint_names)))[
        tree.link_index[hand.palm_link]
    ]
    t_root_palm = t_root_palmlink @ _pose_matrix(hand.palm_offset)
    root_in_palm = np.linalg.inv(t_root_palm)

    return {
        "hand": {
            # What datasets and models name the hand by: a built-in name or a hand file path.
            "name": hand.ref,
            "root_in_palm": _pose(root_in_palm),
            "links": link_entries,
            "joints": _joint_entries(hand, tree, link_index, joints),
            "fingertips": fingertips,
        },
        "object": {
            "name": obj.name,
            **_object_hulls(obj, decomposition_cache, int(cap)),
        },
    }
