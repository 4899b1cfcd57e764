"""The model file's geometry section (docs/geometry-format.md), as graspgmm.geometry exports it.

The references are independent of the exporter: forward kinematics is recomputed here from
the exported dict alone and compared with PyBullet's own link frames; primitives are re-read
from the URDF with ElementTree; insideness of the object uses generalized winding numbers.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pybullet as pb
import pytest
from scipy.spatial import ConvexHull

import graspgmm
from graspgmm import geometry, scenario
from graspgmm.hands import get_hand
from graspgmm.hands.kinematics import KinematicTree
from graspgmm.objects import load_object

N_CONFIGS = 20

# PyBullet's wheels compute and report link states in single precision (float32 rounding of
# the base pose alone is ~1e-7), so 1e-9 against PyBullet cannot hold; the chain is checked
# to 1e-6 against PyBullet and to 1e-12 against a double-precision FK.
PYBULLET_ATOL = 1e-6


def _icub_available() -> bool:
    try:
        import icub_models  # noqa: F401
    except ImportError:
        return False
    return True


HANDS = [
    "barrett",
    pytest.param(
        "icub",
        marks=pytest.mark.skipif(not _icub_available(), reason="icub-models not installed"),
    ),
]


@pytest.fixture(scope="module")
def sphere():
    return load_object("sphere")


@pytest.fixture(scope="module", params=HANDS)
def exported(request, sphere):
    hand = get_hand(request.param)
    return hand, geometry.export_geometry(hand, sphere)


# ---------------------------------------------------------------- an independent FK


def _quat_matrix(q) -> np.ndarray:
    x, y, z, w = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _tf(pose) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = _quat_matrix(pose[3:])
    t[:3, 3] = pose[:3]
    return t


def _axis_rotation(axis, angle) -> np.ndarray:
    k = np.asarray(axis, dtype=float)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    t = np.eye(4)
    t[:3, :3] = np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx
    return t


def _fk(hand_dict: dict, values: np.ndarray) -> np.ndarray:
    """Link frames in the palm frame from the exported dict; values per exported joint."""
    out = np.full((len(hand_dict["links"]), 4, 4), np.nan)
    out[0] = _tf(hand_dict["root_in_palm"])
    for j, v in zip(hand_dict["joints"], values, strict=True):
        local = _tf(j["origin"])
        if j["kind"] == "revolute":
            local = local @ _axis_rotation(j["axis"], v)
        elif j["kind"] == "prismatic":
            local[:3, 3] += local[:3, :3] @ (np.asarray(j["axis"]) * v)
        out[j["child"]] = out[j["parent"]] @ local
    return out


def _values_from_rules(hand_dict: dict, outputs: np.ndarray) -> dict[str, float]:
    """Joint values by name from the exported ``value`` rules, clamped to the limits."""
    joints = hand_dict["joints"]
    raw = []
    for j in joints:
        v = j["value"]
        raw.append(outputs[v["output"]] if "output" in v else v.get("constant", np.nan))
    out = {}
    for j, r in zip(joints, raw, strict=True):
        v = j["value"]
        if "follow" in v:
            leader = joints[v["follow"]]
            assert "follow" not in leader["value"]
            r = v["ratio"] * np.clip(raw[v["follow"]], leader["lower"], leader["upper"])
            r += v["offset"]
        out[j["name"]] = float(np.clip(r, j["lower"], j["upper"]))
    return out


# ---------------------------------------------------------------- the chain


def test_forward_kinematics_from_the_dict_matches_pybullet(exported, sphere):
    from graspgmm.sim.scene import Scene

    hand, geom = exported
    h = geom["hand"]
    rng = np.random.default_rng(7)
    tree = KinematicTree.from_urdf(hand.urdf_path)
    worst = 0.0
    with Scene(hand, sphere) as scene:
        cid, hid = scene._cid, scene.hand_id
        link_index = {h["links"][0]["name"]: -1}
        for k in range(pb.getNumJoints(hid, physicsClientId=cid)):
            link_index[pb.getJointInfo(hid, k, physicsClientId=cid)[12].decode()] = k
        inertial = pb.getDynamicsInfo(hid, -1, physicsClientId=cid)[3:5]
        for _ in range(N_CONFIGS):
            q = rng.uniform(hand.lower, hand.upper)
            palm = np.r_[rng.uniform(-0.3, 0.3, 3), rng.normal(size=4)]
            palm[3:] /= np.linalg.norm(palm[3:])
            scene.set_joints(q)
            scene.set_palm_pose(palm)
            by_name = dict(zip(hand.joint_names, q, strict=True))
            values = np.array([by_name.get(j["name"], 0.0) for j in h["joints"]])
            world = _tf(palm) @ _fk(h, values)
            for i, link in enumerate(h["links"]):
                li = link_index[link["name"]]
                if li == -1:
                    # PyBullet places a base by its inertial frame; back out the link frame.
                    pos, orn = pb.getBasePositionAndOrientation(hid, physicsClientId=cid)
                    pos, orn = pb.multiplyTransforms(pos, orn, *pb.invertTransform(*inertial))
                else:
                    st = pb.getLinkState(
                        hid, li, computeForwardKinematics=True, physicsClientId=cid
                    )
                    pos, orn = st[4], st[5]
                ref = _tf(np.r_[pos, orn])
                np.testing.assert_allclose(
                    world[i], ref, rtol=0, atol=PYBULLET_ATOL, err_msg=link["name"]
                )
                worst = max(worst, float(np.max(np.abs(world[i] - ref))))
            # The double-precision reference: the project's URDF reader, to rounding.
            tf = tree.link_transforms(np.array([by_name.get(n, 0.0) for n in tree.joint_names]))
            palm_fk = _fk(h, values)
            for i, link in enumerate(h["links"]):
                ref = _tf(h["root_in_palm"]) @ tf[tree.link_index[link["name"]]]
                np.testing.assert_allclose(palm_fk[i], ref, rtol=0, atol=1e-12)
    print(f"largest deviation from PyBullet: {worst:.2e}")


def test_joint_values_reproduce_pregrasp_joints(exported):
    hand, geom = exported
    h = geom["hand"]
    lo, hi = hand.output_limits()
    rng = np.random.default_rng(11)
    samples = [lo, hi, *rng.uniform(lo, hi, (N_CONFIGS, hand.n_out))]
    for outputs in samples:
        values = _values_from_rules(h, outputs)
        expected = hand.pregrasp_joints(outputs)
        got = np.array([values[n] for n in hand.joint_names])
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-15)


def test_chain_is_topological_and_complete(exported):
    hand, geom = exported
    h = geom["hand"]
    seen = {0}
    for j in h["joints"]:
        assert j["parent"] in seen and j["child"] not in seen
        seen.add(j["child"])
    assert seen == set(range(len(h["links"])))
    assert {link["name"] for link in h["links"]} == set(hand.link_names)
    tree_root = ET.parse(hand.urdf_path).getroot()
    children = {e.find("child").get("link") for e in tree_root.findall("joint")}
    assert h["links"][0]["name"] not in children
    outputs = sorted(j["value"]["output"] for j in h["joints"] if "output" in j["value"])
    assert outputs == list(range(hand.n_out))
    for j in h["joints"]:
        assert abs(np.linalg.norm(j["axis"]) - 1) < 1e-12
        assert abs(np.linalg.norm(j["origin"][3:]) - 1) < 1e-12


# ---------------------------------------------------------------- link hulls


def _urdf_rotation(rpy) -> np.ndarray:
    r, p, y = rpy
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx


def _true_points(shape: ET.Element) -> np.ndarray:
    """Extreme points of a URDF primitive (box corners, cylinder rims) in its own frame."""
    if shape.tag == "box":
        s = np.array([float(v) for v in shape.get("size").split()])
        return 0.5 * s * np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)])
    if shape.tag == "cylinder":
        r, length = float(shape.get("radius")), float(shape.get("length"))
        a = np.linspace(0, 2 * np.pi, 720, endpoint=False)
        rim = np.c_[r * np.cos(a), r * np.sin(a)]
        return np.vstack([np.c_[rim, np.full(720, z)] for z in (-length / 2, length / 2)])
    raise AssertionError(f"the Barrett URDF has only boxes and cylinders, not {shape.tag}")


def _inside(hull_points, points, tol=1e-12) -> np.ndarray:
    eq = ConvexHull(np.asarray(hull_points)).equations
    return np.all(points @ eq[:, :3].T + eq[:, 3] <= tol, axis=1)


def test_barrett_primitives_lie_inside_their_hulls():
    hand = get_hand("barrett")
    geom = geometry.export_geometry(hand, load_object("cuboid"))
    hulls = {link["name"]: link["hulls"] for link in geom["hand"]["links"]}
    robot = ET.parse(hand.urdf_path).getroot()
    n_checked = 0
    for le in robot.findall("link"):
        shapes = le.findall("collision")
        assert len(hulls[le.get("name")]) == len(shapes)
        for ce, hull in zip(shapes, hulls[le.get("name")], strict=True):
            o = ce.find("origin")
            xyz = np.array([float(v) for v in o.get("xyz", "0 0 0").split()])
            rpy = np.array([float(v) for v in o.get("rpy", "0 0 0").split()])
            pts = _true_points(ce.find("geometry")[0]) @ _urdf_rotation(rpy).T + xyz
            assert np.all(_inside(hull, pts)), le.get("name")
            # and tight: every hull point is within 1 % of the shape's size of a true point
            gap = np.min(np.linalg.norm(np.asarray(hull)[:, None] - pts[None], axis=2), axis=1)
            assert np.max(gap) <= 0.01 * np.ptp(pts, axis=0).max()
            n_checked += 1
    assert n_checked == len(hulls) == 10


def test_cylinder_prism_is_circumscribed_and_tight():
    pts = geometry._cylinder_points(0.045, 0.075)
    assert pts.shape == (2 * geometry.CYLINDER_SIDES, 3)
    # the inradius of the polygon is the cylinder's radius
    eq = ConvexHull(pts).equations
    side = np.abs(eq[:, 2]) < 1e-12
    np.testing.assert_allclose(-eq[side, 3], 0.045, rtol=1e-12)


def test_sphere_points_contain_the_sphere():
    pts = geometry._sphere_points(0.02)
    eq = ConvexHull(pts).equations
    assert np.min(-eq[:, 3]) == pytest.approx(0.02, rel=1e-12)


def test_fingertips(exported):
    hand, geom = exported
    h = geom["hand"]
    assert [f["name"] for f in h["fingertips"]] == [f.name for f in hand.fingers]
    names = [link["name"] for link in h["links"]]
    for f, tip in zip(hand.fingers, h["fingertips"], strict=True):
        assert names[tip["link"]] == f.links[-1]
        # the point is on (or in) the link's hull: within 1 um of its surface
        hull = h["links"][tip["link"]]["hulls"]
        assert any(_inside(hv, np.array([tip["point"]]), tol=1e-6)[0] for hv in hull)
    if hand.name == "barrett":
        for tip in h["fingertips"]:
            np.testing.assert_allclose(tip["point"], [0.05, 0, 0], atol=1e-15)
    else:
        from graspgmm.hands.icub import shared_icub

        pads = {p.link: p.point for p in shared_icub().pads}
        for tip in h["fingertips"]:
            np.testing.assert_array_equal(tip["point"], pads[names[tip["link"]]])
            # thinning keeps the pad a vertex of its link's hull
            (hull,) = h["links"][tip["link"]]["hulls"]
            assert tip["point"] in hull


def test_mesh_hulls_are_thinned_and_stay_close():
    pytest.importorskip("icub_models")
    hand = get_hand("icub")
    geom = geometry.export_geometry(hand, load_object("cuboid"))
    from graspgmm.hands.icub import shared_icub

    full = shared_icub().link_hulls
    for link in geom["hand"]["links"]:
        (hull,) = link["hulls"]
        assert 4 <= len(hull) <= geometry.MAX_MESH_HULL_VERTICES
        # a subset of the full hull's vertices: inside it, and the full hull's vertices are
        # at most 0.5 mm outside the thinned one
        assert np.all(_inside(full[link["name"]].vertices, np.asarray(hull), tol=1e-9))
        eq = ConvexHull(np.asarray(hull)).equations
        excess = np.max(np.asarray(full[link["name"]].vertices) @ eq[:, :3].T + eq[:, 3])
        assert excess < 0.5e-3, (link["name"], excess)


# ---------------------------------------------------------------- object hulls


def _winding_numbers(mesh, points: np.ndarray) -> np.ndarray:
    """Generalized winding numbers of points (N, 3) w.r.t. a closed mesh (~1 in, ~0 out)."""
    tri = np.asarray(mesh.triangles)
    out = np.zeros(len(points))
    for s in range(0, len(points), 500):
        a, b, c = (tri[None, :, k, :] - points[s : s + 500, None, :] for k in range(3))
        la, lb, lc = (np.linalg.norm(v, axis=2) for v in (a, b, c))
        det = np.einsum("pti,pti->pt", a, np.cross(b, c))
        den = (
            la * lb * lc
            + np.einsum("pti,pti->pt", a, b) * lc
            + np.einsum("pti,pti->pt", b, c) * la
            + np.einsum("pti,pti->pt", c, a) * lb
        )
        out[s : s + 500] = np.arctan2(det, den).sum(axis=1) / (2 * np.pi)
    return out


def test_convex_object_is_one_hull():
    obj = load_object("cylinder")
    assert len(obj.mesh.convex_hull.vertices) <= geometry.MAX_OBJECT_HULL_VERTICES
    geom = geometry.export_geometry(get_hand("barrett"), obj)
    (hull,) = geom["object"]["hulls"]
    np.testing.assert_array_equal(np.asarray(hull), obj.mesh.convex_hull.vertices)
    assert geom["object"]["name"] == "cylinder"


def _closest_on_triangles(p, a, b, c) -> np.ndarray:
    """Closest points of triangles (a, b, c) (T, 3) to points p (N, 3); shape (N, T, 3).

    The Voronoi-region test of Ericson's Real-Time Collision Detection, section 5.1.5.
    """
    p, a, b, c = p[:, None], a[None], b[None], c[None]
    ab, ac = b - a, c - a

    def dot(x, y):
        return np.einsum("...i,...i->...", x, y)

    d1, d2 = dot(ab, p - a), dot(ac, p - a)
    d3, d4 = dot(ab, p - b), dot(ac, p - b)
    d5, d6 = dot(ab, p - c), dot(ac, p - c)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        den = va + vb + vc
        out = a + ab * (vb / den)[..., None] + ac * (vc / den)[..., None]
        regions = [  # lowest priority first; each overrides the ones before
            (
                (va <= 0) & (d4 >= d3) & (d5 >= d6),
                b + (c - b) * ((d4 - d3) / (d4 - d3 + d5 - d6))[..., None],
            ),
            ((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + ac * (d2 / (d2 - d6))[..., None]),
            ((d6 >= 0) & (d5 <= d6), c + 0 * p),
            ((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + ab * (d1 / (d1 - d3))[..., None]),
            ((d3 >= 0) & (d4 <= d3), b + 0 * p),
            ((d1 <= 0) & (d2 <= 0), a + 0 * p),
        ]
        for mask, q in regions:
            out = np.where(mask[..., None], q, out)
    return out


def _hull_distance(hull_points, points) -> np.ndarray:
    """Euclidean distance of each point (N, 3) to the solid convex hull of ``hull_points``."""
    h = ConvexHull(np.asarray(hull_points))
    d = np.zeros(len(points))
    out = np.flatnonzero(np.max(points @ h.equations[:, :3].T + h.equations[:, 3], axis=1) > 0)
    a, b, c = (h.points[h.simplices][:, k] for k in range(3))
    for s in range(0, len(out), 256):
        idx = out[s : s + 256]
        q = _closest_on_triangles(points[idx], a, b, c)
        d[idx] = np.min(np.linalg.norm(q - points[idx][:, None], axis=2), axis=1)
    return d


def test_hull_distance_reference():
    # against plane offsets (a lower bound) and the nearest of many points sampled on the
    # hull's surface (an upper bound, loose by the sampling's spacing)
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(2)
    verts = rng.normal(size=(30, 3))
    pts = 2 * rng.normal(size=(300, 3))
    d = _hull_distance(verts, pts)
    h = ConvexHull(verts)
    excess = np.max(pts @ h.equations[:, :3].T + h.equations[:, 3], axis=1)
    outside = excess > 0
    assert np.all(d[~outside] == 0) and np.all(d[outside] >= excess[outside] - 1e-12)
    tri = verts[h.simplices]
    r = rng.random((400_000, 2))
    r[r.sum(axis=1) > 1] = 1 - r[r.sum(axis=1) > 1]
    f = rng.integers(0, len(tri), len(r))
    surf = tri[f, 0] + r[:, :1] * (tri[f, 1] - tri[f, 0]) + r[:, 1:] * (tri[f, 2] - tri[f, 0])
    sampled = cKDTree(np.vstack([surf, verts])).query(pts[outside])[0]
    assert np.all(d[outside] <= sampled + 1e-12)
    assert np.max(sampled - d[outside]) < 0.03


# The documented bound (docs/geometry-format.md) on how far the original hull vertices lie
# outside the thinned object hulls at the default cap; measured 0.46 mm (iCub cylinder) and
# 0.20 mm (built-in shoe).
OBJECT_THINNING_BOUND = 0.5e-3


def _thinning_cases():
    from graspgmm.objects import object_from_mesh
    from graspgmm.superquadric import cylinder

    sq = cylinder()
    return {
        "icub-cylinder": object_from_mesh(sq.mesh, sq.name, source="superquadric"),
        "shoe": load_object("shoe"),
    }


@pytest.mark.parametrize("name", ["icub-cylinder", pytest.param("shoe", marks=pytest.mark.slow)])
def test_object_hulls_are_capped_and_stay_close(name, tmp_path):
    obj = _thinning_cases()[name]
    cap = geometry.MAX_OBJECT_HULL_VERTICES
    geom = geometry.export_geometry(get_hand("barrett"), obj, decomposition_cache=tmp_path)
    hulls = [np.asarray(h) for h in geom["object"]["hulls"]]
    # the originals, as the exporter gets them: the convex hull, or the same CoACD parts
    if name == "icub-cylinder":
        originals = [np.asarray(obj.mesh.convex_hull.vertices)]
    else:
        parts = geometry.convex_decomposition(obj, cache_dir=tmp_path)
        originals = [np.asarray(p.vertices) for p in parts]
    assert len(hulls) == len(originals)
    assert max(len(o) for o in originals) > cap  # the cap has work to do
    worst = 0.0
    for hull, orig in zip(hulls, originals, strict=True):
        assert 4 <= len(hull) <= cap
        if len(orig) <= cap:
            np.testing.assert_array_equal(hull, orig)
            continue
        # a subset of the original's vertices, so inside it ...
        assert np.all(np.min(np.linalg.norm(hull[:, None] - orig[None], axis=2), axis=1) == 0)
        # ... and the original's vertices are within the bound of it
        worst = max(worst, float(np.max(_hull_distance(hull, orig))))
    assert 0 < worst < OBJECT_THINNING_BOUND, worst
    print(f"{name}: {max(map(len, originals))} -> {max(map(len, hulls))} vertices, {worst:.2e} m")


def test_object_hull_cap_is_a_keyword_and_checked():
    hand, obj = get_hand("barrett"), load_object("sphere")
    for cap in (8, 64, 200):
        geom = geometry.export_geometry(hand, obj, max_object_hull_vertices=cap)
        (hull,) = geom["object"]["hulls"]
        assert 8 <= len(hull) <= cap and ConvexHull(np.asarray(hull)).volume > 0
    meta = {"hand": "barrett", "object": "sphere", "object_source": "builtin:sphere"}
    got = scenario.geometry_for_metadata(meta, max_object_hull_vertices=64)
    assert got == geometry.export_geometry(hand, obj, max_object_hull_vertices=64)
    for bad in (7, 0, 64.0, True):
        with pytest.raises(geometry.GeometryError, match="max_object_hull_vertices"):
            geometry.export_geometry(hand, obj, max_object_hull_vertices=bad)


@pytest.mark.slow
def test_concave_object_is_covered_by_its_decomposition(tmp_path):
    obj = load_object("ashtray")
    geom = geometry.export_geometry(get_hand("barrett"), obj, decomposition_cache=tmp_path)
    hulls = geom["object"]["hulls"]
    assert len(hulls) > 1
    rng = np.random.default_rng(3)
    lo, hi = obj.mesh.bounds
    cand = rng.uniform(lo, hi, (6000, 3))
    inside = cand[_winding_numbers(obj.mesh, cand) > 0.5]
    assert len(inside) > 500
    covered = np.zeros(len(inside), dtype=bool)
    for h in hulls:
        covered |= _inside(h, inside, tol=1e-9)
    assert covered.mean() >= 0.95


# ---------------------------------------------------------------- format


_HAND_KEYS = {"name", "root_in_palm", "links", "joints", "fingertips"}
_JOINT_KEYS = {"name", "kind", "parent", "child", "origin", "axis", "lower", "upper", "value"}


def _check_triangles(entry: dict) -> None:
    """Each hull's triangles enclose what scipy's hull of its points does: the volume by the
    divergence theorem, V = Σ a · (b × c) / 6 over outward triangles, equals qhull's."""
    if "triangles" not in entry:
        return
    assert len(entry["triangles"]) == len(entry["hulls"])
    for pts, tris in zip(entry["hulls"], entry["triangles"], strict=True):
        if not tris:
            continue
        p, t = np.asarray(pts), np.asarray(tris)
        assert t.shape == (2 * len(p) - 4, 3) and set(t.ravel()) == set(range(len(p)))
        a, b, c = p[t[:, 0]], p[t[:, 1]], p[t[:, 2]]
        volume = np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6
        assert volume == pytest.approx(ConvexHull(p).volume, rel=1e-9)


def test_dict_is_plain_json_with_the_documented_fields(exported):
    hand, geom = exported
    text = json.dumps(geom, allow_nan=False)
    assert json.loads(text) == geom
    assert set(geom) == {"hand", "object"}
    h = geom["hand"]
    assert set(h) == _HAND_KEYS and h["name"] == hand.name
    assert len(h["root_in_palm"]) == 7
    for link in h["links"]:
        assert set(link) <= {"name", "hulls", "triangles"} and "hulls" in link
        for hull in link["hulls"]:
            assert len(hull) >= 4 and all(len(p) == 3 for p in hull)
            assert ConvexHull(np.asarray(hull)).volume > 0
        _check_triangles(link)
    for j in h["joints"]:
        assert set(j) == _JOINT_KEYS
        assert j["kind"] in ("revolute", "prismatic", "fixed")
        assert len(j["origin"]) == 7 and len(j["axis"]) == 3 and j["lower"] <= j["upper"]
        v = j["value"]
        assert set(v) in ({"output"}, {"constant"}, {"follow", "ratio", "offset"})
    for tip in h["fingertips"]:
        assert set(tip) == {"name", "link", "point"} and len(tip["point"]) == 3
    assert set(geom["object"]) == {"name", "hulls", "triangles"}
    assert geom["object"]["name"] == "sphere"
    _check_triangles(geom["object"])
    # repeatable bit for bit
    again = geometry.export_geometry(hand, load_object("sphere"))
    assert json.dumps(again) == text


# ---------------------------------------------------------------- from metadata and fitting


def test_geometry_for_metadata_builds_what_the_evaluation_builds():
    from graspgmm.scenario import ExecutorSpec
    from graspgmm.sim.judge import Executor

    meta = {"hand": "barrett", "object": "cylinder", "object_source": "builtin:cylinder"}
    hand, obj = scenario.hand_and_object(meta)
    ex = Executor(ExecutorSpec.from_metadata(meta, 0.0))
    assert hand.name == ex.hand.name and hand.urdf_path == ex.hand.urdf_path
    np.testing.assert_array_equal(obj.mesh.vertices, ex.obj.mesh.vertices)
    got = scenario.geometry_for_metadata(meta)
    assert got == geometry.export_geometry(ex.hand, ex.obj)


def test_geometry_for_metadata_icub_superquadric():
    pytest.importorskip("icub_models")
    from graspgmm.scenario import ExecutorSpec
    from graspgmm.sim.judge import Executor
    from graspgmm.superquadric import cylinder

    sq = cylinder()
    meta = {
        "hand": "icub",
        "object": sq.name,
        "scale": 1.0,
        "object_source": "superquadric",
        "superquadric": sq.to_dict(),
    }
    hand, obj = scenario.hand_and_object(meta)
    ex = Executor(ExecutorSpec.from_metadata(meta, 0.0))
    assert hand.name == ex.hand.name == "icub"
    np.testing.assert_array_equal(obj.mesh.vertices, ex.obj.mesh.vertices)
    geom = scenario.geometry_for_metadata(meta)
    assert geom["hand"]["name"] == "icub" and geom["object"]["name"] == sq.name
    assert len(geom["object"]["hulls"]) == 1  # a superquadric with eps <= 2 is convex


def test_geometry_for_metadata_rejects_unknown_objects():
    with pytest.raises(ValueError, match="neither a built-in"):
        scenario.geometry_for_metadata({"hand": "barrett", "object": "no-such-thing"})


def _close(a, b, tol=1e-12) -> bool:
    """Nested JSON values equal, numbers to ``tol`` (a writer may renormalize quaternions)."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_close(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return isinstance(b, list) and len(a) == len(b) and all(map(_close, a, b))
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    return abs(a - b) <= tol


def _tiny_barrett_dataset(n: int = 240):
    from scipy.spatial.transform import Rotation

    from graspgmm.dataset import FORMAT_VERSION, GraspDataset, GraspRecord

    rng = np.random.default_rng(5)
    quats = Rotation.random(n, random_state=rng).as_quat()
    recs = [
        GraspRecord(
            hand_pose=np.r_[rng.normal(0, 0.05, 3), quats[i]],
            joints=rng.uniform(0.5, 2.5, 1),
            joint_angles=np.zeros(8),
            contact_points=np.zeros((3, 3)),
            contact_normals=np.tile([0.0, 0, 1], (3, 1)),
            epsilon=0.1,
            quality_q=0.01,
        )
        for i in range(n)
    ]
    meta = {
        "format_version": FORMAT_VERSION,
        "hand": "barrett",
        "object": "sphere",
        "scale": 1.0,
        "seed": 0,
        "output_joints": ["bh_f1_spread"],
    }
    return GraspDataset.from_records(recs, meta, 1, 8)


def test_fit_embeds_the_geometry_unless_told_not_to(tmp_path):
    if not hasattr(graspgmm.GmmModel, "geometry"):
        pytest.skip("the compiled core predates the geometry section")
    from graspgmm.cli import main

    ds = _tiny_barrett_dataset()
    data = tmp_path / "g.npz"
    ds.save(data)
    expected = scenario.geometry_for_metadata(ds.metadata)
    with_geom, without = tmp_path / "a.json", tmp_path / "b.json"
    argv = ["fit", str(data), "--components", "3", "--no-progress"]
    assert main([*argv, "--out", str(with_geom)]) == 0
    assert main([*argv, "--out", str(without), "--no-geometry"]) == 0
    assert _close(json.loads(with_geom.read_text())["geometry"], expected)
    assert "geometry" not in json.loads(without.read_text())
    graspgmm.Planner.load(with_geom)


def test_fit_from_args_passes_the_geometry_to_every_exported_model(tmp_path, monkeypatch):
    # The wiring alone, whatever the compiled core: a stand-in constructor records what it
    # is given and builds the model without it.
    from graspgmm.cli import build_parser
    from graspgmm.commands.fit import fit_from_args

    real = graspgmm.GmmModel
    seen = []

    def recording(*args, geometry=None):
        seen.append(geometry)
        return real(*args)

    monkeypatch.setattr(graspgmm, "GmmModel", recording)
    ds = _tiny_barrett_dataset()
    data = tmp_path / "g.npz"
    ds.save(data)
    expected = scenario.geometry_for_metadata(ds.metadata)
    args = build_parser().parse_args(["fit", str(data), "--out", "m.json", "--no-progress"])
    _, result = fit_from_args(args, components="3")
    assert seen[-1] == expected and result.geometry == expected
    result.model_for(3)
    assert seen[-1] == expected
    seen.clear()
    args.no_geometry = True
    fit_from_args(args, components="3")
    assert seen and all(g is None for g in seen)
