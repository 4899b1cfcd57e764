"""The one place a generation task is built: from a :class:`GenerationSpec` to the task the runner
executes (the Barrett lattice sampler or the iCub IPOPT multistart).
"""

from __future__ import annotations

from dataclasses import dataclass

from graspgmm.generation.runner import DEFAULT_CHUNK

__all__ = ["HANDS", "ICUB_CHUNK", "GenerationSpec", "build_task", "chunk_size"]

#: The hands a generator exists for, and how it samples.
HANDS = {"barrett": "lattice", "icub": "optimization"}
#: IPOPT starts per resumable part file: a start costs about a second, a lattice candidate
#: milliseconds, so the iCub's parts are smaller.
ICUB_CHUNK = 25


@dataclass(frozen=True)
class GenerationSpec:
    """What to generate grasps for, and with which generator settings.

    Parameters
    ----------
    hand : {"barrett", "icub"}
    object : str
        A built-in object name or a mesh path (Barrett); ``cylinder``, ``cuboid`` or
        ``sq:a1,a2,a3,eps1,eps2`` (iCub).
    scale : float
        Mesh units to metres (Barrett).
    mu : float, optional
        Coulomb friction; default :data:`graspgmm.quality.DEFAULT_MU`.
    contact_model : {"soft", "hard"}, optional
        Default :data:`graspgmm.quality.DEFAULT_CONTACT_MODEL` (Barrett).
    aim : {"center", "surface", "mixed"}
        Palm-normal rule of the lattice sampler.
    approach : bool
        Move the open hand along its approach axis until contact before closing (Barrett).
    mass : float
        Object mass (kg) whose weight the grasp must hold (iCub).
    palm_cone_deg : float, optional
        Keep the palm within this angle of its start's direction (iCub).
    stall_checks : tuple of (int, float), optional
        Stop a start whose infeasibility is not below X by iteration K (iCub).
    """

    hand: str
    object: str
    scale: float = 1.0
    mu: float | None = None
    contact_model: str | None = None
    aim: str = "center"
    approach: bool = False
    mass: float = 0.1
    palm_cone_deg: float | None = None
    stall_checks: tuple | None = None


def build_task(spec: GenerationSpec, candidates: int):
    """The runner's task for ``spec`` with ``candidates`` work items.

    Raises
    ------
    ValueError
        An unknown hand, or settings its generator refuses.
    graspgmm.generation.nlp.IpoptMissingError
        ``hand="icub"`` without a working cyipopt/Ipopt.
    """
    if spec.hand == "icub":
        from graspgmm.generation.nlp import NlpSettings
        from graspgmm.generation.optimization import ICubOptimizationTask

        kw: dict = {}
        if spec.mu is not None:
            kw["mu"] = float(spec.mu)
        if spec.palm_cone_deg is not None:
            kw["palm_cone_deg"] = float(spec.palm_cone_deg)
        if spec.stall_checks is not None:
            kw["stall_checks"] = tuple(spec.stall_checks)
        return ICubOptimizationTask(spec.object, mass=spec.mass, settings=NlpSettings(**kw))
    if spec.hand == "barrett":
        from graspgmm import quality
        from graspgmm.generation.lattice import LatticeTask

        return LatticeTask(
            spec.hand,
            spec.object,
            spec.scale,
            candidates,
            mu=quality.DEFAULT_MU if spec.mu is None else spec.mu,
            contact_model=spec.contact_model or quality.DEFAULT_CONTACT_MODEL,
            aim=spec.aim,
            approach=spec.approach,
        )
    known = ", ".join(f"{h} ({how})" for h, how in HANDS.items())
    raise ValueError(f"unknown hand {spec.hand!r}; known: {known}")


def chunk_size(hand: str) -> int:
    """Work items per resumable part file for ``hand``'s generator (does not change the data)."""
    return ICUB_CHUNK if hand == "icub" else DEFAULT_CHUNK
