"""The one place a generation task is built: from a :class:`GenerationSpec` to the task the runner
executes: the lattice sampler, for any hand, or the iCub's IPOPT multistart, as the hand file's
``[generator] sampler`` says.
"""

from __future__ import annotations

from dataclasses import dataclass

from graspgmm.generation.runner import DEFAULT_CHUNK

__all__ = ["ICUB_CHUNK", "GenerationSpec", "build_task", "chunk_size"]

#: IPOPT starts per resumable part file: a start costs about a second, a lattice candidate
#: milliseconds, so the iCub's parts are smaller.
ICUB_CHUNK = 25


@dataclass(frozen=True)
class GenerationSpec:
    """What to generate grasps for, and with which generator settings.

    Parameters
    ----------
    hand : str
        A built-in hand's name or a hand file's path (:func:`graspgmm.hands.get_hand`).
    object : str
        A built-in object name or a mesh path (Barrett); ``cylinder``, ``cuboid`` or
        ``sq:a1,a2,a3,eps1,eps2`` (iCub).
    scale : float
        Mesh units to metres (Barrett).
    mu : float, optional
        Coulomb friction; default the hand file's, else :data:`graspgmm.quality.DEFAULT_MU`.
    contact_model : {"soft", "hard"}, optional
        Default the hand file's, else :data:`graspgmm.quality.DEFAULT_CONTACT_MODEL` (lattice).
    aim : {"center", "surface", "mixed"}
        Palm-normal rule of the lattice sampler.
    approach : bool, optional
        Move the open hand along its approach axis until contact before closing (lattice);
        None: the hand file's ``[generator] approach``.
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
    approach: bool | None = None
    mass: float = 0.1
    palm_cone_deg: float | None = None
    stall_checks: tuple | None = None


def build_task(spec: GenerationSpec, candidates: int):
    """The runner's task for ``spec`` with ``candidates`` work items.

    Raises
    ------
    ValueError
        An unknown hand or a bad hand file (:class:`graspgmm.hands.HandError`), or settings
        its generator refuses.
    graspgmm.generation.nlp.IpoptMissingError
        ``hand="icub"`` without a working cyipopt/Ipopt.
    """
    from graspgmm.hands import get_hand

    hand = get_hand(spec.hand)  # an unknown name or a bad file: HandError, a ValueError
    if hand.defaults.sampler == "optimization":
        if hand.ref != "icub":
            raise ValueError(
                f"hand {hand.name!r}: the optimization sampler is the built-in iCub hand's "
                'superquadric program; a hand file\'s hand uses sampler = "lattice"'
            )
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
    from graspgmm import quality
    from graspgmm.generation.lattice import LatticeTask

    mu = spec.mu if spec.mu is not None else hand.defaults.mu
    model = spec.contact_model or hand.defaults.contact_model
    return LatticeTask(
        hand.ref,
        spec.object,
        spec.scale,
        candidates,
        mu=quality.DEFAULT_MU if mu is None else mu,
        contact_model=model or quality.DEFAULT_CONTACT_MODEL,
        aim=spec.aim,
        approach=hand.defaults.approach if spec.approach is None else spec.approach,
    )


def chunk_size(hand: str) -> int:
    """Work items per resumable part file for ``hand``'s generator (does not change the data)."""
    from graspgmm.hands import get_hand

    return ICUB_CHUNK if get_hand(hand).defaults.sampler == "optimization" else DEFAULT_CHUNK
