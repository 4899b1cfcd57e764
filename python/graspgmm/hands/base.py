"""The hand abstraction: a URDF hand with a palm frame, model-output joints and a closing rule.

A hand is described by data, not by simulator code: :class:`Hand` holds the URDF path, the
joint limits, the palm frame, which joints the grasp model outputs, the pre-grasp values of the
remaining joints, and a closing program per finger. :mod:`graspgmm.sim.scene` executes the
closing program kinematically in PyBullet; the Rust core later reads the same URDF for its
collision hulls and kinematic chain. The Barrett hand (:mod:`graspgmm.hands.barrett`), the iCub
hand and a user's own URDF hand are all instances of :class:`Hand`.

Conventions
-----------
The palm frame has its z axis along the approach direction, pointing out of the palm face into
the space the fingers close around; a grasp pose is the pose of the palm frame in the object
frame, a 7-vector (x, y, z, qx, qy, qz, qw).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["ClosingStage", "Finger", "Hand", "HandDefaults", "HandError", "Joint"]


class HandError(ValueError):
    """A hand description or a joint vector is inconsistent."""


@dataclass(frozen=True)
class Joint:
    """One movable joint of the hand, as named in the URDF.

    Parameters
    ----------
    name : str
        Joint name in the URDF.
    lower, upper : float
        Joint limits in radians, ``lower <= upper``.
    """

    name: str
    lower: float
    upper: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.lower) and np.isfinite(self.upper)) or self.lower > self.upper:
            raise HandError(f"joint {self.name!r}: bad limits [{self.lower}, {self.upper}]")


@dataclass(frozen=True)
class ClosingStage:
    """One stage of a finger's closing motion.

    During a stage the joints in ``rates`` move together, joint ``j`` by ``rates[j] * s`` for a
    stage parameter ``s >= 0``, starting from where the previous stage stopped. A positive rate
    closes towards the joint's upper limit, a negative one towards its lower limit (a gripper
    whose fingers are open at the upper limit). The stage ends at the smallest ``s`` at which

    * a link in ``halt_links`` touches the object: the whole finger stops;
    * a link in ``switch_links`` touches the object: the finger goes on with the next stage;
    * a moving joint reaches its limit: the finger goes on with the next stage.

    Parameters
    ----------
    rates : dict of str to float
        Joint name to rate; nonzero and finite, its sign the closing direction.
    halt_links, switch_links : tuple of str
        Link names, all belonging to the finger.
    """

    rates: dict[str, float]
    halt_links: tuple[str, ...] = ()
    switch_links: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not self.rates or any(not (r != 0 and np.isfinite(r)) for r in self.rates.values()):
            raise HandError(f"closing stage needs nonzero finite rates, got {self.rates}")


@dataclass(frozen=True)
class Finger:
    """A finger: its links (the ones that may touch the object) and its closing program.

    Parameters
    ----------
    name : str
        Finger name, e.g. ``"f1"``.
    links : tuple of str
        URDF link names of the finger, proximal to distal.
    stages : tuple of ClosingStage
        Closing program, executed in order.
    tip_link : str, optional
        The link whose fingertip point the planner's geometry check reports; default the last
        of ``links``.
    tip_point : tuple of 3 floats, optional
        The fingertip point in ``tip_link``'s frame; default the centre of that link's far end
        (:mod:`graspgmm.geometry`).
    """

    name: str
    links: tuple[str, ...]
    stages: tuple[ClosingStage, ...]
    tip_link: str = ""
    tip_point: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if not self.links or not self.stages:
            raise HandError(f"finger {self.name!r} needs links and at least one closing stage")
        for st in self.stages:
            stray = set(st.halt_links) | set(st.switch_links)
            if not stray <= set(self.links):
                raise HandError(
                    f"finger {self.name!r}: stage names links {stray - set(self.links)}"
                )
        if not self.tip_link:
            object.__setattr__(self, "tip_link", self.links[-1])
        if self.tip_link not in self.links:
            raise HandError(f"finger {self.name!r}: tip link {self.tip_link!r} is not its link")
        if self.tip_point is not None:
            tip = tuple(float(v) for v in self.tip_point)
            if len(tip) != 3 or not np.all(np.isfinite(tip)):
                raise HandError(f"finger {self.name!r}: tip point must be 3 finite numbers")
            object.__setattr__(self, "tip_point", tip)


@dataclass(frozen=True)
class HandDefaults:
    """What a hand brings besides its kinematics: its generator and default settings.

    Parameters
    ----------
    sampler : {"lattice", "optimization"}
        ``graspgmm generate``'s generator: the lattice of palm poses closed in simulation
        (any hand), or the superquadric IPOPT program (the built-in iCub hand only).
    extra : str, optional
        The package extra the hand needs besides ``sim`` (``"icub"``: cyipopt, icub-models).
    approach : bool
        The lattice sampler's default for ``--approach``: move the open hand along its approach
        axis until it touches before closing (the parallel-jaw grippers'; their open fingers
        must straddle the object, which a palm pose off the surface seldom gives).
    mu : float, optional
        Coulomb friction of the generator when ``--mu`` is not given.
    contact_model : {"soft", "hard"}, optional
        Contact model of the generator when ``--contact-model`` is not given.
    lift_prune_queries, lift_rounds : int, optional
        ``graspgmm fit``'s lift pruning defaults for this hand (queries, most rounds).
    lift_min_hold : float, optional
        ``graspgmm fit``'s lift pruning hold rate for this hand.
    lift_force, lift_torque : float, optional
        The lift test's squeeze of each prismatic (N) and revolute (N m) closing joint, the
        hand's rated grip: it replaces the URDF's ``effort`` (pybullet_data's Panda says 20 N;
        the Franka hand's rated continuous force is 70 N). None: the test's defaults, capped by
        the URDF's ``effort``.
    """

    sampler: str = "lattice"
    extra: str | None = None
    approach: bool = False
    mu: float | None = None
    contact_model: str | None = None
    lift_prune_queries: int | None = None
    lift_rounds: int | None = None
    lift_min_hold: float | None = None
    lift_force: float | None = None
    lift_torque: float | None = None

    def __post_init__(self) -> None:
        if self.sampler not in ("lattice", "optimization"):
            raise HandError(f"sampler must be 'lattice' or 'optimization', not {self.sampler!r}")
        if not isinstance(self.approach, bool):
            raise HandError(f"approach must be true or false, not {self.approach!r}")
        if self.contact_model not in (None, "soft", "hard"):
            raise HandError(f"contact model must be 'soft' or 'hard', not {self.contact_model!r}")
        if self.mu is not None and not (np.isfinite(self.mu) and self.mu >= 0):
            raise HandError(f"friction must be a finite number >= 0, not {self.mu}")
        for what in ("lift_force", "lift_torque"):
            v = getattr(self, what)
            if v is not None and not (np.isfinite(v) and v > 0):
                raise HandError(f"{what} must be a positive number, not {v!r}")
        for what in ("lift_prune_queries", "lift_rounds"):
            v = getattr(self, what)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 0):
                raise HandError(f"{what} must be an integer >= 0, not {v!r}")
        if self.lift_min_hold is not None and not 0.0 <= self.lift_min_hold <= 1.0:
            raise HandError(f"lift_min_hold must be within [0, 1], not {self.lift_min_hold}")


@dataclass(frozen=True)
class Hand:
    """A hand described by a URDF, its palm frame, output joints and closing rule.

    Parameters
    ----------
    name : str
        Short name, e.g. ``"barrett"``; stored in dataset metadata.
    urdf_path : Path
        URDF file. Collision geometry should be convex primitives or convex meshes.
    palm_link : str
        URDF link carrying the palm frame; for the base link give its name.
    palm_offset : ndarray, shape (7,)
        Pose of the palm frame in the ``palm_link`` frame (position, quaternion x, y, z, w).
    joints : tuple of Joint
        All movable joints, in the order used by every joint vector (``n_all``).
    output_joints : tuple of str
        Names of the joints that the grasp model outputs (``n_out``), a subset of ``joints``.
    pregrasp : dict of str to float
        Values of the other joints when the hand is placed before closing.
    couplings : dict of str to tuple of (str, float)
        ``follower -> (leader, ratio)``: when an output joint is set, a follower joint gets
        ``ratio * leader`` (the Barrett F1 and F2 spread joints share one value).
    fingers : tuple of Finger
        The fingers and their closing programs.
    contact_links : tuple of str
        All links whose contacts with the object count for grasp quality (palm included).
    ref : str, optional
        What a dataset's ``hand`` field stores to rebuild this hand: a built-in hand's name
        or a hand file's absolute path (default ``name``).
    defaults : HandDefaults, optional
        The hand's generator and default settings (:class:`HandDefaults`).
    """

    name: str
    urdf_path: Path
    palm_link: str
    palm_offset: np.ndarray
    joints: tuple[Joint, ...]
    output_joints: tuple[str, ...]
    pregrasp: dict[str, float]
    fingers: tuple[Finger, ...]
    contact_links: tuple[str, ...]
    couplings: dict[str, tuple[str, float]] = field(default_factory=dict)
    ref: str = ""
    defaults: HandDefaults = field(default_factory=lambda: HandDefaults())

    def __post_init__(self) -> None:
        if not self.ref:
            object.__setattr__(self, "ref", self.name)
        if not Path(self.urdf_path).is_file():
            raise HandError(f"hand {self.name!r}: URDF not found at {self.urdf_path}")
        names = self.joint_names
        if len(set(names)) != len(names):
            raise HandError(f"hand {self.name!r}: duplicate joint names")
        unknown = set(self.output_joints) - set(names)
        unknown |= set(self.pregrasp) - set(names)
        unknown |= set(self.couplings) - set(names)
        unknown |= {lead for lead, _ in self.couplings.values()} - set(names)
        for f in self.fingers:
            for st in f.stages:
                unknown |= set(st.rates) - set(names)
        if unknown:
            raise HandError(f"hand {self.name!r}: unknown joints {sorted(unknown)}")
        off = np.asarray(self.palm_offset, dtype=float)
        if off.shape != (7,) or not np.all(np.isfinite(off)):
            raise HandError("palm_offset must be a finite 7-vector")
        if abs(float(np.linalg.norm(off[3:])) - 1.0) > 1e-6:
            raise HandError(
                f"hand {self.name!r}: the palm frame's quaternion {off[3:].tolist()} is not a "
                "rotation (its norm is not 1)"
            )
        object.__setattr__(self, "palm_offset", off)

    @property
    def link_names(self) -> tuple[str, ...]:
        """All link names of the URDF, in file order (read as XML; nothing is executed)."""
        import xml.etree.ElementTree as ET

        try:
            root = ET.parse(self.urdf_path).getroot()
        except ET.ParseError as exc:
            raise HandError(f"hand {self.name!r}: URDF is not valid XML: {exc}") from None
        return tuple(link.get("name") for link in root.findall("link"))

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of all movable joints, in joint-vector order."""
        return tuple(j.name for j in self.joints)

    @property
    def lower(self) -> np.ndarray:
        """Lower joint limits, shape (n_all,)."""
        return np.array([j.lower for j in self.joints])

    @property
    def upper(self) -> np.ndarray:
        """Upper joint limits, shape (n_all,)."""
        return np.array([j.upper for j in self.joints])

    @property
    def n_out(self) -> int:
        """Number of model-output joints."""
        return len(self.output_joints)

    def joint_index(self, name: str) -> int:
        """Index of joint ``name`` in the joint vector."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise HandError(f"hand {self.name!r} has no joint {name!r}") from None

    def output_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Limits of the output joints, two arrays of shape (n_out,)."""
        idx = [self.joint_index(n) for n in self.output_joints]
        return self.lower[idx], self.upper[idx]

    def pregrasp_joints(self, outputs: np.ndarray) -> np.ndarray:
        """Full joint vector for placing the hand, from the model outputs.

        Parameters
        ----------
        outputs : array_like, shape (n_out,)
            Values of the output joints (radians), within their limits.

        Returns
        -------
        ndarray, shape (n_all,)
            Output joints as given, coupled followers from their leaders, the rest at their
            pre-grasp values (or their lower limit when no pre-grasp value is given).
        """
        out = np.asarray(outputs, dtype=float).reshape(-1)
        if out.shape != (self.n_out,):
            raise HandError(
                f"hand {self.name!r} expects {self.n_out} output joints, got {out.size}"
            )
        if not np.all(np.isfinite(out)):
            raise HandError(f"output joints must be finite, got {out}")
        lo, hi = self.output_limits()
        if np.any(out < lo - 1e-9) or np.any(out > hi + 1e-9):
            raise HandError(f"output joints {out} outside limits [{lo}, {hi}]")
        q = self.lower.copy()
        for name, value in self.pregrasp.items():
            q[self.joint_index(name)] = value
        for name, value in zip(self.output_joints, out, strict=True):
            q[self.joint_index(name)] = value
        for follower, (leader, ratio) in self.couplings.items():
            q[self.joint_index(follower)] = ratio * q[self.joint_index(leader)]
        return np.clip(q, self.lower, self.upper)

    def check_joints(self, q: np.ndarray) -> np.ndarray:
        """Validate a full joint vector, shape (n_all,); returns it as a float array."""
        q = np.asarray(q, dtype=float)
        if q.shape != (len(self.joints),):
            raise HandError(f"hand {self.name!r} expects {len(self.joints)} joints, got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise HandError(f"joint vector must be finite, got {q}")
        if np.any(q < self.lower - 1e-6) or np.any(q > self.upper + 1e-6):
            raise HandError(f"joint vector {q} outside the limits")
        return q
