"""The PyBullet scene: one hand and one static object, kinematic placement and finger closing.

Generation and evaluation both use :class:`Scene`; neither writes its own simulator code.
The object sits at the world origin with identity orientation, so *world frame = object frame*
and every pose, point and normal here is in the object frame.

The hand is moved kinematically (``resetBasePositionAndOrientation`` / ``resetJointState``), no
dynamics are stepped. Fingers close by *conservative advancement*: each round, one query against
the object's convex hull (a single convex shape, so one GJK per link) gives every moving link a
lower bound ``d`` on its distance to the object, and a bound ``v`` on the speed of any point of
the link per radian of stage parameter (from joint-to-link distances, configuration independent)
makes a step of ``d / v`` collision-free. Only links within the contact tolerance of the hull
are checked against the exact concave mesh, link by link, which is the expensive query on meshes
with many triangles. Steps are at least ``max_step_travel / v`` (inside the hull's concavities
the bound is zero), and a step that ends in penetration is bisected back to contact. A grasp
takes a few tens of cheap queries instead of a dense sweep of exact distances.

The object's hull is an extra static body that takes part in no collision (filter mask 0) and
has no visual. Every distance is read through :meth:`Scene.closest_points`, which adds back the
collision margins PyBullet pads meshes with (1 mm per mesh shape), so distances are geometric.
A caller that wants a free, dynamic object (a lift test) creates its own body in
``scene.client`` and keeps using :meth:`Scene.contacts` etc. only for the static one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as pb

from graspgmm.hands.base import Hand, HandError
from graspgmm.objects import GraspObject, convex_decomposition
from graspgmm.sim.closing import ClosingProgram

__all__ = ["Contacts", "Scene", "SimulationError"]


class SimulationError(ValueError):
    """Bad input to the scene (pose, joints) or an unusable hand/object."""


@dataclass(frozen=True)
class Contacts:
    """Contacts between the hand and the object, object frame.

    Attributes
    ----------
    points : ndarray, shape (M, 3)
        Contact points on the object surface (m).
    normals : ndarray, shape (M, 3)
        Unit normals pointing into the object (the direction the hand pushes).
    links : ndarray of str, shape (M,)
        Hand link making each contact.
    distances : ndarray, shape (M,)
        Signed distance at each contact (m, negative = penetration).
    """

    points: np.ndarray
    normals: np.ndarray
    links: np.ndarray
    distances: np.ndarray

    def __len__(self) -> int:
        return len(self.points)


def check_pose(pose) -> np.ndarray:
    """Validate a 7-vector pose (position, quaternion x, y, z, w); returns it normalised."""
    p = np.asarray(pose, dtype=float)
    if p.shape != (7,):
        raise SimulationError(f"pose must be a 7-vector (x, y, z, qx, qy, qz, qw), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise SimulationError(f"pose must be finite, got {p}")
    qn = np.linalg.norm(p[3:])
    if abs(qn - 1.0) > 1e-3:
        raise SimulationError(f"pose quaternion must have unit norm, got norm {qn:.6f}")
    return np.r_[p[:3], p[3:] / qn]


#: How far (m) a convex object's vertices may lie outside the coarse hull that bounds its
#: distances in :class:`Scene` (``object_collision="convex"``). Bullet's support mapping visits
#: every vertex of a convex hull, so a whole-hand query against the 8,066-vertex iCub
#: superquadrics cost about 2.7 ms; at 0.1 mm qhull keeps 10-25% of them.
CONVEX_BOUND_TOLERANCE = 1e-4


def coarse_hull(hull, tolerance: float):
    """``hull`` with only the vertices qhull needs to keep every vertex within ``tolerance``
    (m) above one of its facets (qhull option ``W``).

    Parameters
    ----------
    hull : trimesh.Trimesh
        A convex mesh.
    tolerance : float

    Returns
    -------
    trimesh.Trimesh
        A convex hull of a subset of the vertices; ``hull`` itself when qhull fails on it
        (degenerate input: the full hull works, only slower).
    """
    import trimesh
    from scipy.spatial import ConvexHull, QhullError

    verts = np.asarray(hull.vertices, dtype=float)
    try:
        keep = ConvexHull(verts, qhull_options=f"Qt W{tolerance:.9g}").vertices
    except (QhullError, ValueError):
        return hull
    return trimesh.convex.convex_hull(verts[keep])


def _farthest_outside(points: np.ndarray, hull) -> float:
    """Largest Euclidean distance (m) of ``points`` outside the convex mesh ``hull`` (0 when all
    lie inside or on it)."""
    import trimesh

    # trimesh's signed distance is positive inside and negative outside.
    d = trimesh.proximity.signed_distance(hull, np.asarray(points, dtype=float))
    return float(max(0.0, -np.min(d)))


def _cluster(items: list, radius: float) -> list[list]:
    """Greedy clusters of ``(point, normal, distance)`` items, in input order."""
    groups: list[list] = []
    for it in items:
        for g in groups:
            if np.linalg.norm(g[0][0] - it[0]) < radius:
                g.append(it)
                break
        else:
            groups.append([it])
    return groups


class Scene(ClosingProgram):
    """A PyBullet DIRECT-mode scene with one hand and one static object.

    Parameters
    ----------
    hand : Hand
    obj : GraspObject
    object_collision : {"mesh", "convex", "decomposition"}
        ``"mesh"`` (default): the exact triangle mesh as a static concave shape;
        ``"convex"``: the mesh as one convex shape, for convex objects only (exact there, one
        closest point per link, and 15-40 times faster to query than the concave mesh; the
        hull body that bounds its distances is then a coarser hull, see :meth:`closest_points`);
        ``"decomposition"``: a compound of CoACD convex hulls (approximate, cached).
    query_margin : float
        Distance (m) up to which link-object distances are measured; farther counts as free.
    contact_tolerance : float
        Gap (m) at or below which a link counts as touching.
    max_step_travel : float
        Largest travel (m) of any link point in one closing step that is not proven
        collision-free. A step can only tunnel through a part when it travels further than
        the link's thickness plus the part's (over 16 mm for the Barrett links), so this
        default leaves a wide margin while keeping bisections short.
    merge_radius : float
        Contact points of one link closer than this (m) are merged into one contact.
    decomposition_cache : path, optional
        Cache folder for ``object_collision="decomposition"`` (see
        :func:`graspgmm.objects.convex_decomposition`).

    Notes
    -----
    Use as a context manager or call :meth:`close` to disconnect the physics client.
    """

    def __init__(
        self,
        hand: Hand,
        obj: GraspObject,
        *,
        object_collision: str = "mesh",
        query_margin: float = 0.02,
        contact_tolerance: float = 5e-4,
        max_step_travel: float = 0.006,
        merge_radius: float = 0.005,
        decomposition_cache: str | None = None,
    ) -> None:
        if object_collision not in ("mesh", "convex", "decomposition"):
            raise SimulationError(
                "object_collision must be 'mesh', 'convex' or 'decomposition', got "
                f"{object_collision!r}"
            )
        if object_collision == "convex" and not obj.mesh.is_convex:
            raise SimulationError(
                f"object_collision='convex' needs a convex mesh; {obj.name!r} is not convex"
            )
        self.hand, self.obj = hand, obj
        self.object_collision = object_collision
        self.query_margin = float(query_margin)
        self.contact_tolerance = float(contact_tolerance)
        self.max_step_travel = float(max_step_travel)
        self.merge_radius = float(merge_radius)
        self._decomposition_cache = decomposition_cache
        self._cid = pb.connect(pb.DIRECT)
        try:
            self._setup(object_collision)
        except Exception:
            pb.disconnect(self._cid)
            raise

    # ---------------------------------------------------------------- setup

    def _setup(self, object_collision: str) -> None:
        cid = self._cid
        mesh = self.obj.mesh
        verts = np.asarray(mesh.vertices, dtype=float)
        faces = np.asarray(mesh.faces, dtype=np.int64).reshape(-1)
        vis = pb.createVisualShape(
            pb.GEOM_MESH,
            vertices=verts.tolist(),
            indices=faces.tolist(),
            rgbaColor=[0.75, 0.6, 0.45, 1],
            physicsClientId=cid,
        )
        if object_collision == "mesh":
            col = pb.createCollisionShape(
                pb.GEOM_MESH,
                vertices=verts.tolist(),
                indices=faces.tolist(),
                flags=pb.GEOM_FORCE_CONCAVE_TRIMESH,
                physicsClientId=cid,
            )
            self.object_id = pb.createMultiBody(0, col, vis, physicsClientId=cid)
        elif object_collision == "convex":
            # Vertices without indices: PyBullet builds a convex hull shape, which is the
            # object itself when the mesh is convex.
            col = pb.createCollisionShape(
                pb.GEOM_MESH, vertices=verts.tolist(), physicsClientId=cid
            )
            self.object_id = pb.createMultiBody(0, col, vis, physicsClientId=cid)
        else:
            # One convex shape per hull; extra hulls ride on fixed links of the same body, so
            # that one body id still answers every query (PyBullet's shape arrays take files,
            # not vertices).
            shapes = [
                pb.createCollisionShape(
                    pb.GEOM_MESH, vertices=np.asarray(h.vertices).tolist(), physicsClientId=cid
                )
                for h in convex_decomposition(self.obj, cache_dir=self._decomposition_cache)
            ]
            k = len(shapes) - 1
            self.object_id = pb.createMultiBody(
                0,
                shapes[0],
                vis,
                linkMasses=[0] * k,
                linkCollisionShapeIndices=shapes[1:],
                linkVisualShapeIndices=[-1] * k,
                linkPositions=[[0, 0, 0]] * k,
                linkOrientations=[[0, 0, 0, 1]] * k,
                linkInertialFramePositions=[[0, 0, 0]] * k,
                linkInertialFrameOrientations=[[0, 0, 0, 1]] * k,
                linkParentIndices=[0] * k,
                linkJointTypes=[pb.JOINT_FIXED] * k,
                linkJointAxis=[[0, 0, 1]] * k,
                physicsClientId=cid,
            )
        self._bounds = np.asarray(mesh.bounds, dtype=float)
        # The object's convex hull contains the object, so the distance to it is a lower bound
        # on the distance to the object: one GJK query per link gives safe closing steps,
        # where the exact concave mesh would return a point per nearby triangle. It takes part
        # in no collision (filter mask 0) and has no visual.
        hull = mesh.convex_hull
        self._hull_slack = 0.0
        if object_collision == "convex":
            # The object is its own hull, so a bound is only worth having when it is cheaper:
            # a hull of fewer vertices, its distances lowered by how far the object reaches
            # out of it (the object lies in the coarse hull dilated by that slack).
            coarse = coarse_hull(hull, CONVEX_BOUND_TOLERANCE)
            if coarse is not hull:
                self._hull_slack = _farthest_outside(hull.vertices, coarse)
                hull = coarse
        hcol = pb.createCollisionShape(
            pb.GEOM_MESH, vertices=np.asarray(hull.vertices).tolist(), physicsClientId=cid
        )
        self.hull_id = pb.createMultiBody(0, hcol, -1, physicsClientId=cid)
        pb.setCollisionFilterGroupMask(self.hull_id, -1, 0, 0, physicsClientId=cid)
        self.hand_id = pb.loadURDF(str(self.hand.urdf_path), useFixedBase=True, physicsClientId=cid)
        hid = self.hand_id
        nj = pb.getNumJoints(hid, physicsClientId=cid)
        self._link_index = {pb.getBodyInfo(hid, physicsClientId=cid)[0].decode(): -1}
        joint_index, parent, jtype = {}, {}, {}
        for j in range(nj):
            info = pb.getJointInfo(hid, j, physicsClientId=cid)
            joint_index[info[1].decode()] = j
            self._link_index[info[12].decode()] = j
            parent[j] = info[16]
            jtype[j] = info[2]
        self._link_name = {v: k for k, v in self._link_index.items()}
        self._margin_offsets()
        links = sorted(self._link_index.values())
        self._self_pairs = [
            (a, b)
            for i, a in enumerate(links)
            for b in links[i + 1 :]
            if parent.get(b) != a and parent.get(a) != b
        ]
        missing = [n for n in self.hand.joint_names if n not in joint_index]
        missing += [n for n in self.hand.contact_links if n not in self._link_index]
        missing += [n for f in self.hand.fingers for n in f.links if n not in self._link_index]
        if self.hand.palm_link not in self._link_index:
            missing.append(self.hand.palm_link)
        if missing:
            raise HandError(f"hand {self.hand.name!r}: names not in the URDF: {missing}")
        self._jidx = [joint_index[n] for n in self.hand.joint_names]
        self._prismatic = set()
        for n, j in zip(self.hand.joint_names, self._jidx, strict=True):
            if jtype[j] == pb.JOINT_PRISMATIC:
                self._prismatic.add(j)
            elif jtype[j] != pb.JOINT_REVOLUTE:
                raise HandError(
                    f"joint {n!r} is neither revolute nor prismatic; only those can close"
                )
        self._parent = parent
        # Base placement: PyBullet positions a base by its inertial frame.
        dyn = pb.getDynamicsInfo(hid, -1, physicsClientId=cid)
        self._base_inertial = (dyn[3], dyn[4])
        self._set_base_link_pose((0, 0, 0), (0, 0, 0, 1))
        self.set_joints(np.zeros(len(self._jidx)))
        pl = self._link_index[self.hand.palm_link]
        if pl == -1:
            base_to_palmlink = ((0, 0, 0), (0, 0, 0, 1))
        else:
            st = pb.getLinkState(hid, pl, computeForwardKinematics=True, physicsClientId=cid)
            base_to_palmlink = (st[4], st[5])
        off = self.hand.palm_offset
        self._base_to_palm = pb.multiplyTransforms(
            *base_to_palmlink, off[:3].tolist(), off[3:].tolist()
        )
        self._palm_to_base = pb.invertTransform(*self._base_to_palm)
        self._speed_bounds()
        self._q = np.zeros(len(self._jidx))

    def _shape_offset(self, body: int, link: int) -> float:
        """Distance PyBullet's margin hides for one link's collision shape (m).

        Bullet pads convex meshes and triangle meshes by their collision margin (PyBullet's
        default 1 mm, not changeable for a multibody's links) and reports distances less
        the padding. Boxes, spheres, capsules and cylinders embed their margin in the shape,
        so they need no correction. A link mixing both kinds is counted as padded.
        """
        cid = self._cid
        shapes = pb.getCollisionShapeData(body, link, physicsClientId=cid)
        if not any(sh[2] == pb.GEOM_MESH for sh in shapes):
            return 0.0
        return float(pb.getDynamicsInfo(body, link, physicsClientId=cid)[-1])

    def _margin_offsets(self) -> None:
        cid = self._cid
        self._offset = {
            body: {
                li: self._shape_offset(body, li)
                for li in range(-1, pb.getNumJoints(body, physicsClientId=cid))
            }
            for body in (self.hand_id, self.object_id, self.hull_id)
        }
        hand_max = max(self._offset[self.hand_id].values())
        self._max_offset = {
            body: hand_max + max(self._offset[body].values())
            for body in (self.object_id, self.hull_id)
        }

    @property
    def client(self) -> int:
        """The PyBullet client id of this scene (``physicsClientId``)."""
        return self._cid

    @property
    def joint_indices(self) -> list[int]:
        """PyBullet joint index of each of the hand's joints, in ``hand.joint_names`` order."""
        return list(self._jidx)

    @property
    def link_indices(self) -> dict[str, int]:
        """PyBullet link index of each hand link by name (the base link is -1)."""
        return dict(self._link_index)

    @property
    def base_link(self) -> str:
        """Name of the hand's URDF base link (PyBullet link index -1)."""
        return self._link_name[-1]

    @property
    def hull_slack(self) -> float:
        """How far (m) the object reaches out of the hull body that bounds its distances: 0,
        except with ``object_collision="convex"`` (a coarser hull, :meth:`closest_points`)."""
        return self._hull_slack

    def margins(self) -> dict[str, float]:
        """The collision-margin padding added back to PyBullet's distances (m).

        Keys: the hand's link names, ``"object"`` and ``"hull"`` (the object's largest).
        A hand-object distance is PyBullet's value plus the two shapes' entries.
        """
        out = {name: self._offset[self.hand_id][li] for name, li in self._link_index.items()}
        out["object"] = max(self._offset[self.object_id].values())
        out["hull"] = max(self._offset[self.hull_id].values())
        return out

    def closest_points(
        self, distance: float, *, hull: bool = False, link: int | None = None
    ) -> list[tuple[int, np.ndarray, np.ndarray, float]]:
        """Hand-object closest points within a true distance, margins added back.

        Every distance :class:`Scene` reports goes through here: PyBullet's
        ``getClosestPoints`` is asked ``distance`` plus the largest padding, and each
        point's distance gets its two shapes' padding (:meth:`margins`) added back, so it
        is the geometric distance. Points on the object are moved back onto its unpadded
        surface.

        Parameters
        ----------
        distance : float
            Largest true distance returned (m).
        hull : bool
            Query the object's convex hull instead of the object. Its distances are lower
            bounds on the object's. With ``object_collision="convex"`` the hull is a coarser
            one (:data:`CONVEX_BOUND_TOLERANCE`) and its distances are lowered by the object's
            largest reach out of it (:attr:`hull_slack`), so the bound holds, and its points
            lie on that coarse hull; otherwise the slack is 0.
        link : int, optional
            Only this PyBullet link index of the hand.

        Returns
        -------
        list of (link, point, normal, distance)
            Hand link index, point on the object (3,), PyBullet's normal on the object
            (3,, from the object towards the hand) and the signed distance (m).
        """
        body = self.hull_id if hull else self.object_id
        slack = self._hull_slack if hull else 0.0
        kw = {} if link is None else {"linkIndexA": link}
        hand_off, body_off = self._offset[self.hand_id], self._offset[body]
        out = []
        for c in pb.getClosestPoints(
            self.hand_id,
            body,
            distance + slack + self._max_offset[body],
            physicsClientId=self._cid,
            **kw,
        ):
            ob = body_off.get(c[4], 0.0)
            d = c[8] + hand_off.get(c[3], 0.0) + ob - slack
            if d <= distance:
                n = np.asarray(c[7], dtype=float)
                out.append((c[3], np.asarray(c[6], dtype=float) - ob * n, n, d))
        return out

    def self_distances(self, distance: float = 0.005) -> dict[tuple[str, str], float]:
        """Signed distances between the hand's own links, margins added back (m).

        Every pair of links that are not parent and child (those share a joint and touch
        by construction) is asked once; pairs farther apart than ``distance`` are absent.

        Parameters
        ----------
        distance : float
            Largest true distance reported (m).

        Returns
        -------
        dict
            ``(link_a, link_b) -> distance`` (negative: the links interpenetrate).
        """
        cid, hid = self._cid, self.hand_id
        off = self._offset[hid]
        query = distance + 2 * max(off.values())
        out: dict[tuple[str, str], float] = {}
        for a, b in self._self_pairs:
            best = np.inf
            for c in pb.getClosestPoints(
                hid, hid, query, linkIndexA=a, linkIndexB=b, physicsClientId=cid
            ):
                best = min(best, c[8] + off[a] + off[b])
            if best <= distance:
                out[(self._link_name[a], self._link_name[b])] = float(best)
        return out

    def _link_origin(self, link: int) -> np.ndarray:
        if link == -1:
            pos, orn = pb.getBasePositionAndOrientation(self.hand_id, physicsClientId=self._cid)
            return np.array(
                pb.multiplyTransforms(pos, orn, *pb.invertTransform(*self._base_inertial))[0]
            )
        st = pb.getLinkState(
            self.hand_id, link, computeForwardKinematics=True, physicsClientId=self._cid
        )
        return np.array(st[4])

    def _speed_bounds(self) -> None:
        # At the zero configuration with the base at the origin: joint origins and link bounding
        # spheres. Distances along a rigid link do not change with the configuration, so
        # B(j, L) = sum of joint-to-joint distances from j to L + sphere offset + radius bounds
        # |x - o_j| for every point x of link L and any configuration.
        cid, hid = self._cid, self.hand_id
        self._sphere_bound = {}
        for name, li in self._link_index.items():
            lo, hi = pb.getAABB(hid, li, physicsClientId=cid)
            lo, hi = np.array(lo), np.array(hi)
            self._sphere_bound[li] = (
                np.linalg.norm((lo + hi) / 2 - self._link_origin(li)) + np.linalg.norm(hi - lo) / 2
            )
            del name
        self._reach = {}
        for li in self._link_index.values():
            if li == -1:
                continue
            acc, k = 0.0, li
            chain = {}
            while k != -1:
                chain[k] = acc + self._sphere_bound[li]
                par = self._parent[k]
                acc += np.linalg.norm(self._link_origin(k) - self._link_origin(par))
                k = par
            self._reach[li] = chain  # joint index -> bound on |x - o_joint| for x in link li

    # ---------------------------------------------------------------- state

    def _set_base_link_pose(self, pos, orn) -> None:
        com_pos, com_orn = pb.multiplyTransforms(pos, orn, *self._base_inertial)
        pb.resetBasePositionAndOrientation(
            self.hand_id, com_pos, com_orn, physicsClientId=self._cid
        )

    def set_joints(self, q: np.ndarray) -> None:
        """Set all hand joints, shape (n_all,), without any check (fast path)."""
        for j, v in zip(self._jidx, q, strict=True):
            pb.resetJointState(self.hand_id, j, float(v), physicsClientId=self._cid)
        self._q = np.array(q, dtype=float)

    def set_palm_pose(self, pose: np.ndarray) -> None:
        """Move the palm frame to ``pose`` (7-vector, object frame)."""
        pose = check_pose(pose)
        pos, orn = pb.multiplyTransforms(pose[:3].tolist(), pose[3:].tolist(), *self._palm_to_base)
        self._set_base_link_pose(pos, orn)

    def joint_angles(self) -> np.ndarray:
        """Current joint vector, shape (n_all,)."""
        return self._q.copy()

    def palm_pose(self) -> np.ndarray:
        """Current palm pose in the object frame, shape (7,)."""
        pos, orn = pb.getBasePositionAndOrientation(self.hand_id, physicsClientId=self._cid)
        pos, orn = pb.multiplyTransforms(pos, orn, *pb.invertTransform(*self._base_inertial))
        pos, orn = pb.multiplyTransforms(pos, orn, *self._base_to_palm)
        orn = np.asarray(orn)
        return np.r_[pos, orn / np.linalg.norm(orn)]

    # ---------------------------------------------------------------- queries

    def near_link_distances(self, margin: float) -> dict[int, float]:
        """Exact smallest distance per link within ``margin``, asking only links whose distance
        to the convex hull (a lower bound) is within ``margin``."""
        out: dict[int, float] = {}
        for li, d in self.link_distances(margin, hull=True).items():
            if d <= margin:
                for _, _, _, dc in self.closest_points(margin, link=li):
                    out[li] = min(out.get(li, np.inf), dc)
        return out

    def link_distances(
        self, margin: float | None = None, *, hull: bool = False
    ) -> dict[int, float]:
        """Smallest signed distance per link within ``margin`` (links farther away are absent).

        With ``hull=True`` distances are to the object's convex hull: lower bounds, cheap.
        """
        out: dict[int, float] = {}
        m = self.query_margin if margin is None else margin
        for li, _, _, d in self.closest_points(m, hull=hull):
            if d < out.get(li, np.inf):
                out[li] = d
        return out

    def clearance(self, margin: float | None = None) -> float:
        """Signed distance between hand and object (m): negative = penetration depth.

        Parameters
        ----------
        margin : float, optional
            Distances above it are not resolved (default ``query_margin``); a small margin is
            much faster on meshes with many triangles.

        Returns
        -------
        float
            The distance, ``margin`` when nothing is nearer, and ``-inf`` when a link is wholly
            inside the object (no surface within reach but enclosed by it).
        """
        margin = self.query_margin if margin is None else float(margin)
        d = self.near_link_distances(margin)
        if d:
            return float(min(d.values()))
        if not self.link_distances(hull=True):
            return margin  # far outside the hull, so outside the object
        if self._any_link_inside():
            return -np.inf
        return self.query_margin

    def _any_link_inside(self) -> bool:
        # Parity of the surface crossings of a ray from each link origin (Moller-Trumbore over
        # all triangles, in numpy): odd means inside. Rare path: only when no surface is near.
        tri = self.obj.mesh.triangles
        lo, hi = self._bounds
        d = np.array([0.5773, 0.5774, 0.5773])
        e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
        pvec = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, pvec)
        ok = np.abs(det) > 1e-15
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        for li in self._link_index.values():
            o = self._link_origin(li)
            if np.any(o < lo) or np.any(o > hi):
                continue
            tvec = o - tri[:, 0]
            u = np.einsum("ij,ij->i", tvec, pvec) * inv
            qvec = np.cross(tvec, e1)
            v = (qvec @ d) * inv
            t = np.einsum("ij,ij->i", e2, qvec) * inv
            hits = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
            if np.count_nonzero(hits) % 2 == 1:
                return True
        return False

    def contacts(
        self, tolerance: float | None = None, merge_radius: float | None = None
    ) -> Contacts:
        """Contacts between the hand's contact links and the object, within ``tolerance`` (m).

        A concave mesh reports one point per touching triangle. Points of one link within
        ``merge_radius`` (default: the scene's) of a cluster's first point form one contact at
        their mean, with their mean normal. With soft-finger contacts a whole contact patch is
        one contact (that is what the soft-finger model is for), so a radius of a couple of
        centimetres fits; with hard contacts keep it small so that a patch keeps its extent.

        Returns
        -------
        Contacts
        """
        tol = 2 * self.contact_tolerance if tolerance is None else float(tolerance)
        allowed = {self._link_index[n] for n in self.hand.contact_links}
        per_link: dict[int, list] = {}
        # Only links within tol of the hull can touch the object: ask those one by one.
        near = [li for li, d in self.link_distances(tol, hull=True).items() if d <= tol]
        points = [c for li in near if li in allowed for c in self.closest_points(tol, link=li)]
        for li, point, normal_on_object, d in points:
            n = -normal_on_object  # contactNormalOnB points from the object to the hand
            if not np.all(np.isfinite(n)) or np.linalg.norm(n) < 0.5:
                continue
            per_link.setdefault(li, []).append((point, n / np.linalg.norm(n), d))
        pts, nrm, links, dist = [], [], [], []
        for li in sorted(per_link):
            # A concave mesh reports one point per touching triangle; points of one link closer
            # than merge_radius are one physical contact, merged to their mean.
            radius = self.merge_radius if merge_radius is None else float(merge_radius)
            for group in _cluster(per_link[li], radius):
                p = np.mean([g[0] for g in group], axis=0)
                n = np.sum([g[1] for g in group], axis=0)
                if np.linalg.norm(n) < 1e-6:
                    n = group[0][1]
                pts.append(p)
                nrm.append(n / np.linalg.norm(n))
                links.append(self._link_name[li])
                dist.append(min(g[2] for g in group))
        return Contacts(
            np.array(pts, dtype=float).reshape(-1, 3),
            np.array(nrm, dtype=float).reshape(-1, 3),
            np.array(links, dtype=str),
            np.array(dist, dtype=float),
        )

    # ---------------------------------------------------------------- actions

    def place(self, pose: np.ndarray, joints: np.ndarray, margin: float | None = None) -> float:
        """Place the hand at a palm pose with a joint vector and report the clearance.

        Parameters
        ----------
        pose : ndarray, shape (7,)
            Palm pose in the object frame.
        joints : ndarray, shape (n_all,)
            All joints, within limits (e.g. from :meth:`Hand.pregrasp_joints`).
        margin : float, optional
            Passed to :meth:`clearance`.

        Returns
        -------
        float
            :meth:`clearance`: negative values are penetration depths; callers reject e.g.
            ``< -1e-3``.
        """
        q = self.hand.check_joints(joints)
        self.set_palm_pose(pose)
        self.set_joints(q)
        return self.clearance(margin)

    def _min_link_distance(self, links) -> float:
        """Smallest distance of ``links`` to the object: exact within tol, else a lower bound."""
        tol = self.contact_tolerance
        bound = self.link_distances(hull=True)
        best = self.query_margin
        for li in links:
            b = bound.get(li, self.query_margin)
            if b <= tol:
                for _, _, _, dc in self.closest_points(tol, link=li):
                    best = min(best, dc)
                best = min(best, max(b, 1.5 * tol)) if best > tol else best
            else:
                best = min(best, b)
        return best

    def close(self) -> None:
        """Disconnect the physics client (idempotent)."""
        if getattr(self, "_cid", None) is not None:
            try:
                pb.disconnect(self._cid)
            except pb.error:
                pass
            self._cid = None

    def __enter__(self) -> Scene:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown: pybullet may already be gone
            pass
