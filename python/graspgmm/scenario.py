"""What a dataset names, and how to rebuild it: the hand, the object and the contact model."""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from graspgmm.geometry import MAX_OBJECT_HULL_VERTICES, GeometryError, export_geometry
from graspgmm.hands.base import Hand
from graspgmm.objects import GraspObject

#: Object mass (kg) of the lift test.
DEFAULT_LIFT_MASS = 0.3
#: Placement penetration (m) beyond which a grasp counts as colliding.
DEFAULT_MAX_PENETRATION = 1e-3


@dataclass(frozen=True)
class ExecutorSpec:
    """Everything a worker needs to build its :class:`Executor` (picklable)."""

    hand: str
    object_source: str
    scale: float
    mu: float
    contact_model: str
    patch_radius: float
    merge_radius: float
    max_penetration: float
    lift_mass: float = DEFAULT_LIFT_MASS
    #: JSON of the superquadric (iCub datasets: ``object_source == "superquadric"``).
    superquadric: str | None = None

    @classmethod
    def from_metadata(
        cls, meta: dict, max_penetration: float, lift_mass: float = DEFAULT_LIFT_MASS
    ) -> ExecutorSpec:
        """From a dataset's metadata (the generator's parameters)."""
        from graspgmm import quality

        src = str(meta.get("object_source") or meta["object"])
        src = src.removeprefix("builtin:")
        model = str(meta.get("contact_model", quality.DEFAULT_CONTACT_MODEL))
        merge = meta.get(
            "contact_merge_radius", quality.MERGE_RADIUS.get(model, quality.MERGE_RADIUS["hard"])
        )
        return cls(
            hand=str(meta["hand"]),
            object_source=src,
            scale=float(meta.get("scale", 1.0)),
            mu=float(meta.get("mu", quality.DEFAULT_MU)),
            contact_model=model,
            patch_radius=float(meta.get("patch_radius", quality.DEFAULT_PATCH_RADIUS)),
            merge_radius=float(merge),
            max_penetration=float(max_penetration),
            lift_mass=float(lift_mass),
            superquadric=json.dumps(meta["superquadric"], sort_keys=True)
            if src == "superquadric" and "superquadric" in meta
            else None,
        )

    def build_object(self):
        """The object as generation built it: a built-in or mesh file at the dataset's scale, or
        the iCub generator's superquadric, meshed as the generator meshes it.

        Returns
        -------
        graspgmm.objects.GraspObject
        """
        from graspgmm.objects import load_object, object_from_mesh

        sq = self.build_superquadric()
        if sq is None:
            return load_object(self.object_source, self.scale)
        return object_from_mesh(sq.mesh, sq.name, source="superquadric")

    def build_superquadric(self):
        """The iCub generator's superquadric, with its exact surface normals; None for a mesh.

        Returns
        -------
        graspgmm.superquadric.Superquadric or None
        """
        if self.superquadric is None:
            return None
        from graspgmm.superquadric import Superquadric

        d = json.loads(self.superquadric)
        return Superquadric(*d["a"], *d["eps"], mass=d["mass"], name=d["name"])


def hand_and_object(metadata: Mapping[str, Any]) -> tuple[Hand, GraspObject]:
    """The hand and object of a dataset, rebuilt as ``graspgmm evaluate`` rebuilds them.

    The metadata is parsed by :meth:`ExecutorSpec.from_metadata`, and the
    object built as :meth:`ExecutorSpec.build_object` builds it (a built-in or mesh file
    at the dataset's scale, or the iCub generator's superquadric, meshed the same way).

    Parameters
    ----------
    metadata : mapping
        A dataset's metadata (``hand``, ``object`` / ``object_source``, ``scale``,
        ``superquadric`` for iCub datasets).

    Returns
    -------
    (Hand, GraspObject)
    """
    from graspgmm.hands import get_hand

    try:
        spec = ExecutorSpec.from_metadata(dict(metadata), max_penetration=0.0)
    except KeyError as exc:
        raise GeometryError(f"dataset metadata lacks {exc}") from None
    return get_hand(spec.hand), spec.build_object()


def geometry_for_metadata(
    metadata: Mapping[str, Any],
    *,
    decomposition_cache=None,
    max_object_hull_vertices: int = MAX_OBJECT_HULL_VERTICES,
) -> dict:
    """:func:`export_geometry` for the hand and object a dataset's metadata names.

    Parameters
    ----------
    metadata : mapping
        A dataset's metadata (see :func:`hand_and_object`).
    decomposition_cache : path, optional
        CoACD cache folder (see :func:`graspgmm.objects.convex_decomposition`).
    max_object_hull_vertices : int
        Cap on the vertices of each object hull (see :func:`export_geometry`).

    Returns
    -------
    dict
        The ``geometry`` section.

    Raises
    ------
    GeometryError, HandError, MeshError
        Metadata that names no known hand or no readable object, or an unexportable hand.
    """
    hand, obj = hand_and_object(metadata)
    return export_geometry(
        hand,
        obj,
        decomposition_cache=decomposition_cache,
        max_object_hull_vertices=max_object_hull_vertices,
    )
