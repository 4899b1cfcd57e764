"""The rows of Table I: one hand and one object each, and how a ``--rows`` list names them."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "DEFAULT_CANDIDATES",
    "DEFAULT_STARTS",
    "GRIPPERS",
    "GRIPPER_GRASPIT_OBJECTS",
    "GRIPPER_OBJECTS",
    "GRIPPER_SIZES",
    "GROUPS",
    "ROWS",
    "Row",
    "TableError",
    "resolve_rows",
]

#: Default IPOPT starts for the iCub rows.
DEFAULT_STARTS = 1500
#: Candidates for an ad-hoc Barrett row on another built-in object (``barrett_<object>``).
DEFAULT_CANDIDATES = 2000


class TableError(ValueError):
    """Bad options to ``graspgmm table``, or a step whose output cannot be used."""


@dataclass(frozen=True)
class Row:
    """One row of the table.

    Attributes
    ----------
    name : str
        File stem of the row's outputs (``barrett_ashtray``).
    hand : str
        A built-in hand (``barrett``, ``panda``, ``pr2``: the lattice generator; ``icub``:
        IPOPT), or a hand file's absolute path.
    object : str
        Built-in object name, or a mesh file name inside the GraspIt! folder (``graspit``).
    size : int
        Default lattice candidates (Barrett) or IPOPT starts (iCub).
    paper : tuple of str or None
        Key of :data:`graspgmm.evaluation.evaluate.PAPER_TABLE_I`.
    graspit : bool
        The object is a file of ``--graspit-dir``.
    """

    name: str
    hand: str
    object: str
    size: int
    paper: tuple[str, str] | None
    graspit: bool = False

    @property
    def label(self) -> str:
        """``hand/object`` as printed in the table (a hand file by its file name's stem)."""
        obj = f"{Path(self.object).stem} (GraspIt!)" if self.graspit else self.object
        hand = Path(self.hand).stem if self.hand.endswith((".toml", ".json")) else self.hand
        return f"{hand}/{obj}"


#: The parallel-jaw grippers with rows of their own, and their objects with lattice candidates.
GRIPPERS = ("panda", "pr2")
GRIPPER_OBJECTS = (("ashtray", 12000), ("shoe", 15000), ("joystick", 12000), ("airplane", 15000))
GRIPPER_GRASPIT_OBJECTS = (("ashtray.stl", 12000), ("shoe.stl", 15000), ("airplane_p51.stl", 15000))
#: Rows that need more candidates than their object's default. The PR2's jaws close in force
#: closure on under 1% of the P-51's candidates. 15,000 candidates gave 115 grasps, and one
#: validated component whose grasp slipped in the lift test; 40,000 give 290 grasps.
GRIPPER_SIZES = {("pr2", "airplane_p51.stl"): 40000}

#: Table I's six rows on the built-in objects, the Barrett rows on the GraspIt! originals, then
#: the grippers' rows.
ROWS: dict[str, Row] = {
    r.name: r
    for r in (
        Row("icub_cylinder", "icub", "cylinder", DEFAULT_STARTS, ("icub", "cylinder")),
        Row("icub_cuboid", "icub", "cuboid", DEFAULT_STARTS, ("icub", "cuboid")),
        Row("barrett_ashtray", "barrett", "ashtray", 4000, ("barrett", "ashtray")),
        Row("barrett_shoe", "barrett", "shoe", 5000, ("barrett", "shoe")),
        Row("barrett_joystick", "barrett", "joystick", 5000, ("barrett", "joystick")),
        Row("barrett_airplane", "barrett", "airplane", 15000, ("barrett", "airplane")),
        Row("graspit_ashtray", "barrett", "ashtray.stl", 4000, ("barrett", "ashtray"), True),
        Row("graspit_shoe", "barrett", "shoe.stl", 4000, ("barrett", "shoe"), True),
        Row(
            "graspit_airplane", "barrett", "airplane_p51.stl", 20000, ("barrett", "airplane"), True
        ),
        # The parallel-jaw grippers on the same objects (not in the paper). Their lattice
        # candidates approach until contact and 1-3% of them close in force closure.
        *(
            Row(f"{hand}_{obj}", hand, obj, size, None)
            for hand in GRIPPERS
            for obj, size in GRIPPER_OBJECTS
        ),
        *(
            Row(
                f"{hand}_graspit_{Path(obj).stem}",
                hand,
                obj,
                GRIPPER_SIZES.get((hand, obj), size),
                None,
                True,
            )
            for hand in GRIPPERS
            for obj, size in GRIPPER_GRASPIT_OBJECTS
        ),
    )
}
#: Named groups of rows for ``--rows``.
GROUPS = {
    "all": list(ROWS),
    "table": [n for n, r in ROWS.items() if r.paper is not None and not r.graspit],
    "icub": [n for n, r in ROWS.items() if r.hand == "icub"],
    "barrett": [n for n, r in ROWS.items() if r.hand == "barrett" and not r.graspit],
    "graspit": [n for n, r in ROWS.items() if r.graspit and r.hand == "barrett"],
    **{hand: [n for n, r in ROWS.items() if r.hand == hand] for hand in GRIPPERS},
    "grippers": [n for n, r in ROWS.items() if r.hand in GRIPPERS],
}


def resolve_rows(spec: str | Sequence[str], hands: Mapping[str, str] | None = None) -> list[Row]:
    """Rows from names, groups and ad-hoc ``hand_object`` names.

    Parameters
    ----------
    spec : str or sequence of str
        Comma-separated or listed names: a row of :data:`ROWS`, a group (``all``, ``table``:
        the six rows of Table I, ``icub``, ``barrett``: the four Barrett rows on built-in
        objects, ``graspit``: the Barrett's GraspIt! rows, ``panda``, ``pr2``, ``grippers``:
        both grippers' rows), or ``<hand>_<object>`` for another built-in object (e.g.
        ``barrett_cylinder``, ``panda_cylinder``, :data:`DEFAULT_CANDIDATES` candidates).
    hands : mapping of str to str, optional
        Hand files' names to their paths (``graspgmm table --hand FILE``): ``<name>_<object>``
        is then a row of that hand on a built-in object.

    Returns
    -------
    list of Row
        In table order, without duplicates.

    Raises
    ------
    TableError
        For an unknown name.
    """
    from graspgmm.objects import BUILTIN_OBJECTS

    items = spec.split(",") if isinstance(spec, str) else [x for s in spec for x in s.split(",")]
    out: dict[str, Row] = {}
    for raw in items:
        name = raw.strip()
        if not name:
            continue
        if name in GROUPS:
            out.update((n, ROWS[n]) for n in GROUPS[name])
        elif name in ROWS:
            out[name] = ROWS[name]
        else:
            files = dict(hands or {})
            # The longest hand name that prefixes the row: a hand file's name may hold "_".
            known_hands = sorted([*files, "barrett", "icub", *GRIPPERS], key=len, reverse=True)
            hand = next((h for h in known_hands if name.startswith(h + "_")), "")
            obj = name[len(hand) + 1 :] if hand else ""
            if hand in files and obj in BUILTIN_OBJECTS:
                out[name] = Row(name, files[hand], obj, DEFAULT_CANDIDATES, None)
            elif hand in ("barrett", "icub", *GRIPPERS) and obj in BUILTIN_OBJECTS:
                if hand == "icub" and obj not in ("cylinder", "cuboid"):
                    raise TableError(f"the iCub generator knows cylinder and cuboid, not {obj!r}")
                size = DEFAULT_STARTS if hand == "icub" else DEFAULT_CANDIDATES
                out[name] = Row(name, hand, obj, size, None)
            else:
                known = ", ".join([*GROUPS, *ROWS])
                raise TableError(
                    f"unknown row {name!r}; known: {known}, or <hand>_<built-in object> for "
                    f"hand barrett, icub, {', '.join(GRIPPERS)}"
                )
    if not out:
        raise TableError("no rows selected")
    order = list(ROWS)
    return sorted(out.values(), key=lambda r: order.index(r.name) if r.name in ROWS else 99)
