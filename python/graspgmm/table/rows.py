"""The rows of Table I: one hand and one object each, and how a ``--rows`` list names them."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "DEFAULT_CANDIDATES",
    "DEFAULT_STARTS",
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
        ``barrett`` (lattice generator) or ``icub`` (IPOPT).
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
        """``hand/object`` as printed in the table."""
        obj = f"{Path(self.object).stem} (GraspIt!)" if self.graspit else self.object
        return f"{self.hand}/{obj}"


#: Table I's six rows on the built-in objects, then the Barrett rows on the GraspIt! originals.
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
    )
}
#: Named groups of rows for ``--rows``.
GROUPS = {
    "all": list(ROWS),
    "table": [n for n, r in ROWS.items() if not r.graspit],
    "icub": [n for n, r in ROWS.items() if r.hand == "icub"],
    "barrett": [n for n, r in ROWS.items() if r.hand == "barrett" and not r.graspit],
    "graspit": [n for n, r in ROWS.items() if r.graspit],
}


def resolve_rows(spec: str | Sequence[str]) -> list[Row]:
    """Rows from names, groups and ad-hoc ``hand_object`` names.

    Parameters
    ----------
    spec : str or sequence of str
        Comma-separated or listed names: a row of :data:`ROWS`, a group (``all``, ``table``:
        the six rows of Table I, ``icub``, ``barrett``: the four Barrett rows on built-in
        objects, ``graspit``), or ``barrett_<object>`` / ``icub_<object>`` for another
        built-in object (e.g. ``barrett_cylinder``, :data:`DEFAULT_CANDIDATES` candidates).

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
            hand, _, obj = name.partition("_")
            if hand in ("barrett", "icub") and obj in BUILTIN_OBJECTS:
                if hand == "icub" and obj not in ("cylinder", "cuboid"):
                    raise TableError(f"the iCub generator knows cylinder and cuboid, not {obj!r}")
                size = DEFAULT_STARTS if hand == "icub" else DEFAULT_CANDIDATES
                out[name] = Row(name, hand, obj, size, None)
            else:
                known = ", ".join([*GROUPS, *ROWS])
                raise TableError(
                    f"unknown row {name!r}; known: {known}, or barrett_<built-in object>"
                )
    if not out:
        raise TableError("no rows selected")
    order = list(ROWS)
    return sorted(out.values(), key=lambda r: order.index(r.name) if r.name in ROWS else 99)
