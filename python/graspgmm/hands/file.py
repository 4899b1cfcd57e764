"""Hand files: a hand described in TOML or JSON, read into a :class:`~graspgmm.hands.base.Hand`.

A hand file names a URDF and says what the rest of the package needs to know about it: the
palm frame, the model's output joints, the pre-grasp values of the other joints, coupled
joints, the closing program of each finger, the links whose contacts count, the fingertips,
the contact model and the generator. ``docs/hand-format.md`` specifies every field. The
built-in hands (``barrett``, ``icub``, ``panda``, ``pr2``) are such files, shipped in
``graspgmm/hands/data/`` and read by the same code as a user's.

Everything is checked on load, each problem reported with the field it is in: unknown keys,
joints and links the URDF lacks, a palm frame that is not a rotation, a closing rate that
moves a fingertip away from the approach axis (its sign is wrong), a URDF mesh that is not
there. Reading a file runs no code: TOML or JSON values only.

The URDF is rewritten once into a cache folder (:func:`prepared_urdf`) with absolute mesh paths
and, when ``root_link`` is given, only the links below it (the hand of an arm's URDF), so that
PyBullet, the project's kinematics reader and the geometry export all read one file.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import re
import sysconfig
import tempfile
import xml.etree.ElementTree as ET
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from graspgmm.hands.base import ClosingStage, Finger, Hand, HandDefaults, HandError, Joint

__all__ = [
    "BUILTIN_HANDS",
    "HAND_FILE_FORMAT",
    "HAND_FILE_SUFFIXES",
    "HandFileError",
    "builtin_hand_file",
    "load_hand_file",
    "prepared_urdf",
    "read_hand_file",
]

#: The ``format`` a hand file declares; a file of another format is refused.
HAND_FILE_FORMAT = 1
#: Names of the hands the package ships as hand files.
BUILTIN_HANDS = ("barrett", "icub", "panda", "pr2")
#: File name endings read as hand files.
HAND_FILE_SUFFIXES = (".toml", ".json")

_TOP_KEYS = {
    "format",
    "name",
    "urdf",
    "packages",
    "root_link",
    "palm_link",
    "palm_position",
    "palm_rotation",
    "joints",
    "limits",
    "output_joints",
    "pregrasp",
    "couplings",
    "fingers",
    "contact",
    "generator",
    "fit",
    "lift",
}
_FINGER_KEYS = {"name", "links", "stages", "tip_link", "tip_point"}
_STAGE_KEYS = {"rates", "halt_links", "switch_links"}
_CONTACT_KEYS = {"links", "model", "friction"}
_GENERATOR_KEYS = {"sampler", "extra", "approach"}
_FIT_KEYS = {"lift_prune_queries", "lift_rounds", "lift_min_hold"}
_LIFT_KEYS = {"force", "torque"}
# Finite-difference step of the closing-direction check (rad or m of stage parameter).
_SIGN_STEP = 1e-4


class HandFileError(HandError):
    """A hand file that cannot be read or describes an inconsistent hand; names the field."""


# ---------------------------------------------------------------- locating files


def builtin_hand_file(name: str) -> Path:
    """The shipped hand file of built-in hand ``name`` (one of :data:`BUILTIN_HANDS`)."""
    if name not in BUILTIN_HANDS:
        raise HandError(f"unknown hand {name!r}; built-in: {list(BUILTIN_HANDS)} or a hand file")
    return Path(str(resources.files("graspgmm.hands") / "data" / f"{name}.toml"))


def _package_dir(module: str, what: str) -> Path:
    """The folder of an installed Python package, found without importing it."""
    spec = importlib.util.find_spec(module)
    if spec is None or not spec.submodule_search_locations:
        raise HandFileError(
            f"{what}: Python package {module!r} is not installed (pip install {module})"
        )
    return Path(next(iter(spec.submodule_search_locations)))


def _locate(text: Any, base: Path, what: str) -> Path:
    """A path field: ``pkg:MODULE/REST`` (inside an installed package), ``data:REST`` (in the
    Python installation's data folder), absolute, or relative to the hand file's folder."""
    if not isinstance(text, str) or not text:
        raise HandFileError(f"{what}: must be a non-empty string, not {text!r}")
    if text.startswith("pkg:"):
        module, _, rest = text[4:].partition("/")
        return (_package_dir(module, what) / rest).resolve()
    if text.startswith("data:"):
        # Where pip installs a distribution's data files (icub-models' share/iCub).
        return (Path(sysconfig.get_paths()["data"]) / text[5:]).resolve()
    p = Path(text).expanduser()
    return p if p.is_absolute() else (base / p).resolve()


# ---------------------------------------------------------------- the URDF


def _cache_dir() -> Path:
    root = os.environ.get("GRASPGMM_CACHE") or os.path.join(tempfile.gettempdir(), "graspgmm")
    return Path(root) / "hands"


def prepared_urdf(
    urdf: Path, packages: dict[str, Path], root_link: str | None, name: str
) -> tuple[Path, list[str]]:
    """The URDF as the package reads it: absolute mesh paths, cut at ``root_link``.

    Parameters
    ----------
    urdf : Path
        The hand's URDF (or an arm's, with ``root_link`` naming the hand's first link).
    packages : dict of str to Path
        Where ``package://NAME/...`` mesh paths resolve; a name not listed resolves to the
        URDF's folder, as PyBullet resolves it.
    root_link : str or None
        Keep only this link and the links below it; None keeps the whole tree.
    name : str
        The hand's name, for the cached file's name.

    Returns
    -------
    path : Path
        The rewritten URDF in the cache folder (``$GRASPGMM_CACHE/hands``, else the system's
        temporary folder), named by the hash of its content, so that every process shares it.
    missing : list of str
        Collision mesh files the URDF names that do not exist.

    Raises
    ------
    HandFileError
        A URDF that is not XML, or a ``root_link`` it does not have.
    """
    try:
        robot = ET.parse(urdf).getroot()
    except (ET.ParseError, OSError) as exc:
        raise HandFileError(f"urdf: cannot read {urdf} as XML: {exc}") from None
    if robot.tag != "robot":
        raise HandFileError(f"urdf: {urdf} is not a URDF (its root is <{robot.tag}>)")
    links = [e.get("name", "") for e in robot.findall("link")]
    if root_link is not None:
        if root_link not in links:
            raise HandFileError(f"root_link: the URDF has no link {root_link!r}")
        children: dict[str, list[str]] = {}
        for je in robot.findall("joint"):
            p, c = je.find("parent"), je.find("child")
            if p is not None and c is not None:
                children.setdefault(p.get("link", ""), []).append(c.get("link", ""))
        keep, stack = set(), [root_link]
        while stack:
            link = stack.pop()
            keep.add(link)
            stack.extend(children.get(link, []))
        for le in list(robot.findall("link")):
            if le.get("name") not in keep:
                robot.remove(le)
        for je in list(robot.findall("joint")):
            c = je.find("child")
            if c is None or c.get("link") not in keep or c.get("link") == root_link:
                robot.remove(je)
        # PyBullet takes the first link as the base: put the root first.
        root_elem = next(e for e in robot.findall("link") if e.get("name") == root_link)
        robot.remove(root_elem)
        robot.insert(0, root_elem)
    missing = []
    for kind in ("collision", "visual"):
        for le in robot.findall("link"):
            for ve in le.findall(kind):
                me = ve.find("geometry/mesh")
                if me is None:
                    continue
                uri = me.get("filename", "")
                if uri.startswith("package://"):
                    pkg, _, rest = uri[len("package://") :].partition("/")
                    path = packages[pkg] / rest if pkg in packages else urdf.parent / pkg / rest
                elif uri.startswith("file://"):
                    path = Path(uri[len("file://") :])
                else:
                    path = Path(uri) if Path(uri).is_absolute() else urdf.parent / uri
                path = path.resolve()
                if kind == "collision" and not path.is_file():
                    missing.append(str(path))
                me.set("filename", str(path))
    text = ET.tostring(robot, encoding="unicode")
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", name)  # a hand's name is not a path
    out = _cache_dir() / f"{stem}-{digest}.urdf"
    if not out.is_file():
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, out)  # atomic: a concurrent reader sees the whole file or none
    return out, missing


def _urdf_joints(path: Path) -> dict[str, dict]:
    """Movable joints of a URDF in document order: type, limits and ``<mimic>``."""
    out = {}
    for je in ET.parse(path).getroot().findall("joint"):
        jtype = je.get("type", "")
        if jtype not in ("revolute", "continuous", "prismatic"):
            continue
        le, mi = je.find("limit"), je.find("mimic")
        lo = float(le.get("lower", "0")) if le is not None and jtype != "continuous" else None
        hi = float(le.get("upper", "0")) if le is not None and jtype != "continuous" else None
        mimic = None
        if mi is not None:
            mimic = (
                mi.get("joint", ""),
                float(mi.get("multiplier", "1")),
                float(mi.get("offset", "0")),
            )
        out[je.get("name", "")] = {"type": jtype, "lower": lo, "upper": hi, "mimic": mimic}
    return out


# ---------------------------------------------------------------- reading values


def _keys(table: Any, allowed: set, what: str) -> dict:
    if not isinstance(table, dict):
        raise HandFileError(f"{what}: must be a table, not {type(table).__name__}")
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise HandFileError(f"{what}: unknown keys {unknown}; allowed: {sorted(allowed)}")
    return table


def _number(v: Any, what: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
        raise HandFileError(f"{what}: must be a finite number, not {v!r}")
    return float(v)


def _positive(v: Any, what: str) -> float:
    x = _number(v, what)
    if x <= 0:
        raise HandFileError(f"{what}: must be positive, not {v!r}")
    return x


def _numbers(v: Any, n: int, what: str) -> np.ndarray:
    if not isinstance(v, list) or len(v) != n:
        raise HandFileError(f"{what}: must be a list of {n} numbers, not {v!r}")
    return np.array([_number(x, f"{what}[{i}]") for i, x in enumerate(v)])


def _names(v: Any, what: str) -> tuple[str, ...]:
    if not isinstance(v, list) or not all(isinstance(x, str) and x for x in v):
        raise HandFileError(f"{what}: must be a list of names, not {v!r}")
    return tuple(v)


def _rotation_quaternion(v: Any, what: str) -> np.ndarray:
    """A quaternion (x, y, z, w) from 4 numbers or a 3x3 matrix, checked to be a rotation."""
    from scipy.spatial.transform import Rotation

    if isinstance(v, list) and len(v) == 3 and all(isinstance(r, list) for r in v):
        m = np.array([_numbers(r, 3, f"{what}[{i}]") for i, r in enumerate(v)])
        if np.abs(m @ m.T - np.eye(3)).max() > 1e-6 or np.linalg.det(m) < 0:
            raise HandFileError(f"{what}: the matrix is not a rotation (orthonormal, det +1)")
        q = Rotation.from_matrix(m).as_quat()
    else:
        q = _numbers(v, 4, what)
        if abs(np.linalg.norm(q) - 1.0) > 1e-6:
            raise HandFileError(
                f"{what}: the quaternion (x, y, z, w) has norm {np.linalg.norm(q):.6g}, not 1: "
                "it is not a rotation"
            )
    return q if q[3] >= 0 else -q


def read_hand_file(path: str | os.PathLike) -> dict:
    """The raw content of a hand file (TOML or JSON), checked to be a table.

    Raises
    ------
    HandFileError
        A file that is missing, of another suffix, or not valid TOML/JSON.
    """
    path = Path(path)
    if path.suffix.lower() not in HAND_FILE_SUFFIXES:
        raise HandFileError(f"hand file {path}: must end in .toml or .json")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise HandFileError(f"hand file {path}: cannot read it: {exc.strerror}") from None
    try:
        if path.suffix.lower() == ".json":
            data = json.loads(raw)
        else:
            try:
                import tomllib
            except ImportError:  # Python 3.10
                import tomli as tomllib  # type: ignore[no-redef]
            data = tomllib.loads(raw.decode())
    except (ValueError, UnicodeDecodeError) as exc:
        raise HandFileError(f"hand file {path}: not valid {path.suffix[1:]}: {exc}") from None
    if not isinstance(data, dict):
        raise HandFileError(f"hand file {path}: must hold a table of fields")
    return data


# ---------------------------------------------------------------- the hand


def load_hand_file(path: str | os.PathLike, *, ref: str | None = None) -> Hand:
    """Read and check a hand file.

    Parameters
    ----------
    path : path
        A ``.toml`` or ``.json`` hand file (``docs/hand-format.md``).
    ref : str, optional
        What datasets store to find the hand again (:attr:`Hand.ref`): a built-in hand's name;
        default the file's absolute path.

    Returns
    -------
    Hand

    Raises
    ------
    HandFileError
        Naming the field, for anything the file gets wrong (see the module docstring).
    """
    path = Path(path).resolve()
    try:
        return _load(path, ref)
    except HandError as exc:  # the file's checks, and those of Hand, Finger and ClosingStage
        text = str(exc)
        prefix = f"hand file {path}: "
        raise HandFileError(text if text.startswith(prefix) else prefix + text) from None


def _load(path: Path, ref: str | None) -> Hand:
    d = _keys(read_hand_file(path), _TOP_KEYS, "the file")
    if d.get("format") != HAND_FILE_FORMAT:
        raise HandFileError(f"format: must be {HAND_FILE_FORMAT}, not {d.get('format')!r}")
    name = d.get("name")
    if not isinstance(name, str) or not name:
        raise HandFileError(f"name: must be a non-empty string, not {name!r}")
    base = path.parent
    urdf = _locate(d.get("urdf"), base, "urdf")
    if not urdf.is_file():
        raise HandFileError(f"urdf: no file at {urdf}")
    packages = {
        str(k): _locate(v, base, f"packages.{k}")
        for k, v in _keys(d.get("packages", {}), set(d.get("packages", {})), "packages").items()
    }
    root_link = d.get("root_link")
    if root_link is not None and not isinstance(root_link, str):
        raise HandFileError(f"root_link: must be a link name, not {root_link!r}")
    urdf_path, missing = prepared_urdf(urdf, packages, root_link, name)
    if missing:
        raise HandFileError(f"urdf: collision meshes not found: {missing}")
    links = [e.get("name", "") for e in ET.parse(urdf_path).getroot().findall("link")]
    urdf_joints = _urdf_joints(urdf_path)

    def link(v: Any, what: str) -> str:
        if v not in links:
            raise HandFileError(f"{what}: the URDF has no link {v!r} (links: {links})")
        return v

    def joint(v: Any, what: str) -> str:
        if v not in urdf_joints:
            raise HandFileError(
                f"{what}: the URDF has no movable joint {v!r} (movable: {list(urdf_joints)})"
            )
        return v

    palm_link = link(d.get("palm_link", root_link or links[0]), "palm_link")
    position = _numbers(d.get("palm_position", [0.0, 0.0, 0.0]), 3, "palm_position")
    quat = _rotation_quaternion(d.get("palm_rotation", [0.0, 0.0, 0.0, 1.0]), "palm_rotation")

    order = _names(d["joints"], "joints") if "joints" in d else tuple(urdf_joints)
    for i, n in enumerate(order):
        joint(n, f"joints[{i}]")
    if set(order) != set(urdf_joints) or len(order) != len(urdf_joints):
        raise HandFileError(
            f"joints: must list every movable joint of the URDF once: {list(urdf_joints)}"
        )
    limits = _keys(d.get("limits", {}), set(d.get("limits", {})), "limits")
    for n in limits:
        joint(n, f"limits.{n}")
    joints = []
    for n in order:
        if n in limits:
            lo, hi = _numbers(limits[n], 2, f"limits.{n}")
        else:
            lo, hi = urdf_joints[n]["lower"], urdf_joints[n]["upper"]
            if lo is None:
                raise HandFileError(f"limits.{n}: a continuous joint needs limits here")
        if not lo <= hi:
            raise HandFileError(f"limits.{n}: lower {lo} above upper {hi}")
        joints.append(Joint(n, float(lo), float(hi)))
    by_name = {j.name: j for j in joints}

    outputs = _names(d.get("output_joints", []), "output_joints")
    for i, n in enumerate(outputs):
        joint(n, f"output_joints[{i}]")
    pregrasp = {}
    for n, v in _keys(d.get("pregrasp", {}), set(d.get("pregrasp", {})), "pregrasp").items():
        joint(n, f"pregrasp.{n}")
        v = _number(v, f"pregrasp.{n}")
        if not by_name[n].lower - 1e-9 <= v <= by_name[n].upper + 1e-9:
            raise HandFileError(
                f"pregrasp.{n}: {v} is outside the joint's limits "
                f"[{by_name[n].lower}, {by_name[n].upper}]"
            )
        pregrasp[n] = v
    # URDF <mimic> joints follow their leader; the file's couplings add to and override them.
    couplings: dict[str, tuple[str, float]] = {}
    for n, info in urdf_joints.items():
        if info["mimic"] is not None:
            leader, ratio, offset = info["mimic"]
            if offset != 0.0:
                raise HandFileError(
                    f"urdf: joint {n!r} mimics {leader!r} with an offset, which hands do not "
                    "support; give it a coupling in the hand file instead"
                )
            couplings[n] = (leader, ratio)
    for n, v in _keys(d.get("couplings", {}), set(d.get("couplings", {})), "couplings").items():
        what = f"couplings.{n}"
        joint(n, what)
        v = _keys(v, {"leader", "ratio"}, what)
        couplings[n] = (
            joint(v.get("leader"), f"{what}.leader"),
            _number(v.get("ratio", 1.0), what),
        )

    fingers = []
    raw_fingers = d.get("fingers")
    if not isinstance(raw_fingers, list) or not raw_fingers:
        raise HandFileError("fingers: must be a list of at least one finger")
    for i, f in enumerate(raw_fingers):
        what = f"fingers[{i}]"
        f = _keys(f, _FINGER_KEYS, what)
        fname = f.get("name", f"finger{i}")
        flinks = _names(f.get("links"), f"{what}.links")
        for k, ln in enumerate(flinks):
            link(ln, f"{what}.links[{k}]")
        stages = []
        if not isinstance(f.get("stages"), list) or not f["stages"]:
            raise HandFileError(f"{what}.stages: must be a list of at least one stage")
        for k, st in enumerate(f["stages"]):
            sw = f"{what}.stages[{k}]"
            st = _keys(st, _STAGE_KEYS, sw)
            rates = _keys(st.get("rates"), set(st.get("rates") or {}), f"{sw}.rates")
            rates = {
                joint(n, f"{sw}.rates.{n}"): _number(r, f"{sw}.rates.{n}") for n, r in rates.items()
            }
            stages.append(
                ClosingStage(
                    rates=rates,
                    halt_links=_names(st.get("halt_links", []), f"{sw}.halt_links"),
                    switch_links=_names(st.get("switch_links", []), f"{sw}.switch_links"),
                )
            )
        tip_point = f.get("tip_point")
        fingers.append(
            Finger(
                str(fname),
                flinks,
                tuple(stages),
                tip_link=link(f.get("tip_link", flinks[-1]), f"{what}.tip_link"),
                tip_point=None
                if tip_point is None
                else tuple(_numbers(tip_point, 3, f"{what}.tip_point")),
            )
        )

    contact = _keys(d.get("contact", {}), _CONTACT_KEYS, "contact")
    if "links" in contact:
        contact_links = _names(contact["links"], "contact.links")
        for k, ln in enumerate(contact_links):
            link(ln, f"contact.links[{k}]")
    else:
        contact_links = tuple(dict.fromkeys([palm_link, *(ln for f in fingers for ln in f.links)]))
    generator = _keys(d.get("generator", {}), _GENERATOR_KEYS, "generator")
    fit = _keys(d.get("fit", {}), _FIT_KEYS, "fit")
    lift = _keys(d.get("lift", {}), _LIFT_KEYS, "lift")
    squeeze = {k: _positive(lift[k], f"lift.{k}") for k in _LIFT_KEYS if k in lift}
    defaults = HandDefaults(
        sampler=generator.get("sampler", "lattice"),
        extra=generator.get("extra"),
        approach=generator.get("approach", False),
        mu=None if "friction" not in contact else _number(contact["friction"], "contact.friction"),
        contact_model=contact.get("model"),
        lift_prune_queries=fit.get("lift_prune_queries"),
        lift_rounds=fit.get("lift_rounds"),
        lift_min_hold=None
        if "lift_min_hold" not in fit
        else _number(fit["lift_min_hold"], "fit.lift_min_hold"),
        lift_force=squeeze.get("force"),
        lift_torque=squeeze.get("torque"),
    )
    hand = Hand(
        name=name,
        urdf_path=urdf_path,
        palm_link=palm_link,
        palm_offset=np.r_[position, quat],
        joints=tuple(joints),
        output_joints=outputs,
        pregrasp=pregrasp,
        fingers=tuple(fingers),
        contact_links=tuple(contact_links),
        couplings=couplings,
        ref=ref or str(path),
        defaults=defaults,
    )
    _check_closing_directions(hand)
    return hand


def _check_closing_directions(hand: Hand) -> None:
    """Each finger's first stage must bring the finger towards the approach axis.

    At the pre-grasp (output joints mid-range), the summed distance from the palm's approach
    axis (the palm frame's z line) of the finger's points (each link's origin and the origins
    of its collision shapes) must shrink for a small step of the stage: a rate of the wrong
    sign opens the finger instead.
    """
    from scipy.spatial.transform import Rotation

    from graspgmm.hands.kinematics import KinematicTree, origin_transform

    # Without <mimic>, every joint moves on its own, as each finger's closing stage moves it.
    robot = ET.parse(hand.urdf_path).getroot()
    for je in robot.findall("joint"):
        for mi in je.findall("mimic"):
            je.remove(mi)
    with tempfile.TemporaryDirectory() as tmp:
        free = Path(tmp) / "free.urdf"
        free.write_text(ET.tostring(robot, encoding="unicode"))
        tree = KinematicTree.from_urdf(free)
    shape_points: dict[str, list[np.ndarray]] = {}
    for le in robot.findall("link"):
        pts = [np.zeros(3)]
        for ce in le.findall("collision"):
            pts.append(origin_transform(ce.find("origin"), f"link {le.get('name')}")[:3, 3])
        shape_points[le.get("name", "")] = pts
    lo, hi = hand.output_limits()
    q = hand.pregrasp_joints(0.5 * (lo + hi))
    by_hand = {n: i for i, n in enumerate(hand.joint_names)}
    t_palm = np.eye(4)
    t_palm[:3, :3] = Rotation.from_quat(hand.palm_offset[3:]).as_matrix()
    t_palm[:3, 3] = hand.palm_offset[:3]
    zero = tree.link_transforms(np.zeros(len(tree.joint_names)))
    palm_in_root = zero[tree.link_index[hand.palm_link]] @ t_palm
    origin, axis = palm_in_root[:3, 3], palm_in_root[:3, 2]

    def spread(qh: np.ndarray, finger: Finger) -> float:
        poses = tree.link_transforms(np.array([qh[by_hand[n]] for n in tree.joint_names]))
        total = 0.0
        for ln in finger.links:
            t = poses[tree.link_index[ln]]
            for p in shape_points[ln]:
                v = t[:3, :3] @ p + t[:3, 3] - origin
                total += float(np.linalg.norm(v - (v @ axis) * axis))
        return total

    for f in hand.fingers:
        stage = f.stages[0]
        step = q.copy()
        for n, r in stage.rates.items():
            step[by_hand[n]] += _SIGN_STEP * r
        step = np.clip(step, hand.lower, hand.upper)
        if spread(step, f) > spread(q, f) + 1e-12:
            raise HandFileError(
                f"finger {f.name!r}: its first closing stage moves the finger away from the "
                f"approach axis at the pre-grasp (rates {stage.rates}): a rate has the wrong "
                "sign (positive closes towards a joint's upper limit, negative towards its lower)"
            )
