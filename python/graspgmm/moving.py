"""``graspgmm demo --moving``: grasp a moving object, replanning in a 1 kHz loop.

The paper's case for real-time planning (sec. I) is a dynamic scene. Here the object moves on a
prescribed path (a conveyor line, or a tumbling handover), the planner replans every tick of
1 ms of simulated time, and the open hand follows the latest planned grasp with a velocity
limit. When the controller has arrived (or at the time limit) the object stops, the fingers
close and the project's judge decides: the three criteria of :func:`graspgmm.sim.judge.
close_and_judge` and the lift test, through :func:`graspgmm.sim.judge.execute_all` as
``graspgmm evaluate`` runs them. The same trials run with replanning at 10 Hz and with one plan
at the start.

The approach is kinematic: the object's motion is prescribed and the hand is a rate-limited
palm pose, so only the final placement meets the simulator. Every figure but the wall-clock
timings is a function of the model, the seed and the options (bit for bit).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import graspgmm
from graspgmm.poses import angle as quat_angle
from graspgmm.poses import compose as compose_pose
from graspgmm.poses import quat_conj, quat_mul
from graspgmm.poses import relative as relative_pose

__all__ = [
    "DEFAULT_TRIALS",
    "HOLD_TICKS",
    "MAX_ANGULAR_SPEED",
    "MAX_LINEAR_SPEED",
    "MAX_SECONDS",
    "MIN_SECONDS",
    "MOTIONS",
    "STRATEGIES",
    "TICK",
    "TRACK_ANGLE_TOL",
    "TRACK_POSITION_TOL",
    "Episode",
    "Motion",
    "MovingDemoError",
    "draw_motion",
    "run_episode",
    "run_moving",
]

#: Object motions: a straight line at constant speed, or a translation with a tumbling rotation.
MOTIONS = ("conveyor", "handover")
#: Strategies: name and planning period in ticks (None: one plan, at tick 0).
STRATEGIES = (("1kHz", 1), ("10Hz", 100), ("once", None))
#: Control tick (s of simulated time).
TICK = 1e-3
#: Velocity limits of the palm (m/s, rad/s): a fast arm, faster than the object so that it can
#: catch up (conveyor up to 0.2 m/s, a palm 10 cm from a tumbling object's centre ~0.1 m/s).
MAX_LINEAR_SPEED = 0.5
MAX_ANGULAR_SPEED = math.pi
#: The episode ends at the first tick after MIN_SECONDS at which the palm has been within the
#: tracking tolerances of its current target for HOLD_TICKS ticks (the controller "arrived"),
#: else at MAX_SECONDS.
MIN_SECONDS = 1.0
MAX_SECONDS = 3.0
TRACK_POSITION_TOL = 2e-3
TRACK_ANGLE_TOL = math.radians(2.0)
HOLD_TICKS = 50
#: Trials per run of ``graspgmm demo --moving`` (each runs the three strategies).
DEFAULT_TRIALS = 30
#: Random stream of the motions (``default_rng([seed, trial, MOTION_STREAM])``); the hand's
#: start pose is query ``trial`` of :func:`graspgmm.evaluation.queries.sample_queries`.
MOTION_STREAM = 23
#: Ticks between two ``on_tick`` calls (50 Hz).
CALLBACK_EVERY = 20


class MovingDemoError(ValueError):
    """Bad input to the moving-object demo (options, model); the CLI exits with status 2."""


def _step_toward(hand: np.ndarray, target: np.ndarray, dp: float, da: float) -> np.ndarray:
    """One tick of the rate-limited palm: at most ``dp`` (m) and ``da`` (rad) toward target."""
    d = target[:3] - hand[:3]
    n = float(np.linalg.norm(d))
    pos = target[:3].copy() if n <= dp else hand[:3] + d * (dp / n)
    r = quat_mul(target[3:], quat_conj(hand[3:]))
    if r[3] < 0:  # the short way round
        r = -r
    s = float(np.linalg.norm(r[:3]))
    if 2.0 * math.atan2(s, r[3]) <= da:
        q = target[3:].copy()
    else:
        q = quat_mul(np.r_[r[:3] / s * math.sin(da / 2), math.cos(da / 2)], hand[3:])
        q /= np.linalg.norm(q)
    return np.r_[pos, q]


# ------------------------------------------------------------------ object motions


@dataclass(frozen=True)
class Motion:
    """A prescribed object motion: its centre of mass moves at a constant velocity while the
    object spins at ``spin_rate`` about an axis that precesses about ``precession_axis``.

    ``R(t) = Rot(n, Ω t) · Rot(a, ω t) · R0``, so the angular velocity ``Ω n + ω Rot(n, Ω t) a``
    turns about ``n``; a conveyor has ``ω = Ω = 0``. All vectors in the world frame.

    Attributes
    ----------
    kind : str
    center : ndarray, shape (3,)
        Centre of mass in the object frame (the rotation is about it).
    com0, velocity : ndarray, shape (3,)
        World position of the centre of mass at t = 0 (m) and its velocity (m/s).
    r0 : ndarray, shape (4,)
        Orientation at t = 0 (quaternion x y z w).
    spin_axis, precession_axis : ndarray, shape (3,)
        ``a`` and ``n``, unit vectors.
    spin_rate, precession_rate : float
        ``ω`` and ``Ω`` (rad/s).
    """

    kind: str
    center: np.ndarray
    com0: np.ndarray
    velocity: np.ndarray
    r0: np.ndarray
    spin_axis: np.ndarray
    spin_rate: float
    precession_axis: np.ndarray
    precession_rate: float

    def poses(self, t: np.ndarray) -> np.ndarray:
        """World poses of the object frame at times ``t`` (s), shape (n, 7), ``qw >= 0``."""
        from scipy.spatial.transform import Rotation

        t = np.asarray(t, dtype=float).reshape(-1, 1)
        rot = (
            Rotation.from_rotvec(t * self.precession_rate * self.precession_axis)
            * Rotation.from_rotvec(t * self.spin_rate * self.spin_axis)
            * Rotation.from_quat(self.r0)
        )
        com = self.com0 + t * self.velocity
        q = rot.as_quat()
        q[q[:, 3] < 0] *= -1
        return np.c_[com - rot.apply(self.center), q]

    def to_json(self) -> dict:
        """The motion's parameters as JSON numbers (rates in deg/s)."""
        return {
            "com0_m": self.com0.tolist(),
            "velocity_m_s": self.velocity.tolist(),
            "speed_m_s": float(np.linalg.norm(self.velocity)),
            "r0": self.r0.tolist(),
            "spin_axis": self.spin_axis.tolist(),
            "spin_deg_s": math.degrees(self.spin_rate),
            "precession_axis": self.precession_axis.tolist(),
            "precession_deg_s": math.degrees(self.precession_rate),
        }


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def draw_motion(kind: str, center: np.ndarray, seed: int, trial: int) -> Motion:
    """The motion of trial ``trial``, from ``default_rng([seed, trial, MOTION_STREAM])``.

    ``conveyor``: upright with a random yaw, 0.10-0.20 m/s along a random horizontal direction,
    passing the world origin at t = 1 s. ``handover``: a random orientation, 0.05-0.10 m/s in a
    random direction (through the origin at t = 1 s), spinning at 30-60 deg/s about an axis 30°
    off a random precession axis, which it circles at 10-20 deg/s.

    Raises
    ------
    MovingDemoError
        An unknown ``kind``.
    """
    from scipy.spatial.transform import Rotation

    if kind not in MOTIONS:
        raise MovingDemoError(f"unknown motion {kind!r}; choose one of {', '.join(MOTIONS)}")
    rng = np.random.default_rng([seed, trial, MOTION_STREAM])
    center = np.asarray(center, dtype=float)
    zero = np.zeros(3)
    if kind == "conveyor":
        heading = rng.uniform(0.0, 2 * math.pi)
        v = rng.uniform(0.10, 0.20) * np.array([math.cos(heading), math.sin(heading), 0.0])
        r0 = Rotation.from_rotvec([0.0, 0.0, rng.uniform(0.0, 2 * math.pi)]).as_quat()
        return Motion(kind, center, -v * 1.0, v, r0, np.array([0, 0, 1.0]), 0.0, zero, 0.0)
    v = rng.uniform(0.05, 0.10) * _unit(rng.normal(size=3))
    r0 = Rotation.random(random_state=rng).as_quat()
    n = _unit(rng.normal(size=3))
    side = _unit(np.cross(n, _unit(rng.normal(size=3))))
    a = math.cos(math.radians(30)) * n + math.sin(math.radians(30)) * side
    spin = math.radians(rng.uniform(30.0, 60.0))
    prec = math.radians(rng.uniform(10.0, 20.0))
    return Motion(kind, center, -v * 1.0, v, r0, _unit(a), spin, n, prec)


# ------------------------------------------------------------------ the loop


@dataclass
class Episode:
    """One strategy's run of one trial (:func:`run_episode`).

    Attributes
    ----------
    ticks : int
        Ticks run; the fingers close at ``ticks * TICK`` s.
    arrived : bool
        Whether the controller arrived (else the time limit ended it).
    object_pose, hand_pose : ndarray, shape (7,)
        World poses at closing.
    palm_in_object : ndarray, shape (7,)
        The palm in the object frame at closing: the pose the judge places.
    planned_in_object : ndarray, shape (7,)
        The latest plan's palm pose in the object frame of the pose it was planned for.
    joints : ndarray, shape (n_out,)
        The latest plan's output joints.
    plan_ticks, plan_ns : ndarray, shape (n_plans,)
        Tick of each plan call and its duration (ns, through Python: wall clock).
    switches : int
        Plans whose component differed from the previous plan's.
    min_clearance : float
        Smallest hand-object clearance (m; negative: penetration) of the open hand along the
        approach, by the core's geometry check at every tick (``Planner.check_placement``,
        capped at the planner's clearance horizon). The approach itself is kinematic: this
        says whether a real arm on that path would have hit the object on the way.
    path : ndarray, shape (ticks + 1, 7 + 7 + n_out) or None
        With ``record``: object pose, hand pose and planned joints at every tick.
    """

    ticks: int
    arrived: bool
    object_pose: np.ndarray
    hand_pose: np.ndarray
    palm_in_object: np.ndarray
    planned_in_object: np.ndarray
    joints: np.ndarray
    plan_ticks: np.ndarray
    plan_ns: np.ndarray
    switches: int
    min_clearance: float
    path: np.ndarray | None = field(default=None, repr=False)

    @property
    def position_error(self) -> float:
        """Distance (m) between the palm and the latest planned grasp, on the object."""
        return float(np.linalg.norm(self.palm_in_object[:3] - self.planned_in_object[:3]))

    @property
    def angle_error(self) -> float:
        """Angle (rad) between the palm and the latest planned grasp, on the object."""
        return quat_angle(self.palm_in_object[3:], self.planned_in_object[3:])


def run_episode(
    planner: graspgmm.Planner,
    object_poses: np.ndarray,
    hand0: np.ndarray,
    period: int | None,
    *,
    min_ticks: int = round(MIN_SECONDS / TICK),
    record: bool = False,
    on_tick: Callable[[dict], None] | None = None,
    info: dict | None = None,
    pregrasp: Callable[[np.ndarray], np.ndarray] | None = None,
) -> Episode:
    """Run one episode: plan every ``period`` ticks, step the palm toward the latest plan.

    Tick ``k`` (time ``k * TICK``): on a planning tick, ``Planner.plan(hand, object)`` with the
    world poses of now (timed with ``time.perf_counter_ns``); then the palm moves toward the
    latest planned palm pose by at most ``MAX_LINEAR_SPEED * TICK`` and
    ``MAX_ANGULAR_SPEED * TICK``. The episode ends after tick ``k`` when ``k + 1 >= min_ticks``
    and the palm has been within the tracking tolerances of its target for ``HOLD_TICKS`` ticks,
    or at the last object pose; the object is then at its pose of time ``(k + 1) * TICK``.

    Parameters
    ----------
    planner : graspgmm.Planner
    object_poses : ndarray, shape (n_ticks + 1, 7)
        World pose of the object frame at every tick (:meth:`Motion.poses`).
    hand0 : ndarray, shape (7,)
        World palm pose at t = 0.
    period : int or None
        Ticks between plans (1: every tick); None: plan only at tick 0.
    min_ticks : int
        No closing before this tick.
    record : bool
        Keep the object pose, palm pose and planned joints of every tick (``Episode.path``).
    on_tick : callable, optional
        Called every :data:`CALLBACK_EVERY` ticks and at the end with a dict: ``tick``, ``t``
        (s), ``object_pose``, ``hand_pose``, ``grasp_pose`` (the latest plan, world, shape (7,)),
        ``joints`` (its outputs), ``pregrasp`` (the open hand's joints, with ``pregrasp``),
        ``done``, and the items of ``info``.
    info : dict, optional
        Added to every ``on_tick`` state (e.g. trial and strategy).
    pregrasp : callable, optional
        Outputs to the open hand's full joint vector (for ``on_tick``).

    Returns
    -------
    Episode
    """
    n_ticks = len(object_poses) - 1
    dp, da = MAX_LINEAR_SPEED * TICK, MAX_ANGULAR_SPEED * TICK
    hand = np.asarray(hand0, dtype=float).copy()
    plan_ticks, plan_ns = [], []
    target = planned_rel = joints = None
    component, switches, held = None, 0, 0
    min_clearance = math.inf
    rows = [] if record else None
    k = 0
    arrived = False
    for k in range(n_ticks):
        obj = object_poses[k]
        if (period is None and k == 0) or (period is not None and k % period == 0):
            a = time.perf_counter_ns()
            g = planner.plan(hand, obj)
            plan_ns.append(time.perf_counter_ns() - a)
            plan_ticks.append(k)
            target = np.asarray(g.hand_pose, dtype=float)
            joints = np.asarray(g.joints, dtype=float)
            planned_rel = relative_pose(obj, target)
            switches += component is not None and g.component != component
            component = g.component
        if rows is not None:
            rows.append(np.r_[obj, hand, joints])
        hand = _step_toward(hand, target, dp, da)
        # The open hand against the object where it is at the end of this tick.
        clearance = planner.check_placement(relative_pose(object_poses[k + 1], hand), joints)[0]
        min_clearance = min(min_clearance, clearance)
        near = (
            np.linalg.norm(hand[:3] - target[:3]) <= TRACK_POSITION_TOL
            and quat_angle(hand[3:], target[3:]) <= TRACK_ANGLE_TOL
        )
        held = held + 1 if near else 0
        arrived = k + 1 >= min_ticks and held >= HOLD_TICKS
        done = arrived or k + 1 == n_ticks
        if on_tick is not None and (done or k % CALLBACK_EVERY == 0):
            on_tick(
                {
                    **(info or {}),
                    "tick": k,
                    "t": k * TICK,
                    "object_pose": obj.copy(),
                    "hand_pose": hand.copy(),
                    "grasp_pose": target.copy(),
                    "joints": joints.copy(),
                    "pregrasp": None if pregrasp is None else pregrasp(joints),
                    "done": done,
                }
            )
        if done:
            break
    ticks = k + 1
    final_obj = object_poses[ticks]
    if rows is not None:
        rows.append(np.r_[final_obj, hand, joints])
    return Episode(
        ticks=ticks,
        arrived=bool(arrived),
        object_pose=final_obj.copy(),
        hand_pose=hand,
        palm_in_object=relative_pose(final_obj, hand),
        planned_in_object=planned_rel,
        joints=joints,
        plan_ticks=np.asarray(plan_ticks, dtype=np.int64),
        plan_ns=np.asarray(plan_ns, dtype=np.int64),
        switches=int(switches),
        min_clearance=float(min_clearance),
        path=None if rows is None else np.array(rows),
    )


# ------------------------------------------------------------------ the demo


def load_moving_model(model_path: str | Path):
    """The model, its training set and its path, for the moving demo.

    Returns
    -------
    (graspgmm.GmmModel, graspgmm.dataset.GraspDataset, Path)

    Raises
    ------
    MovingDemoError
        A missing model file, or a model without a geometry section (the loop plans with the
        geometry check, as ``graspgmm evaluate`` does).
    graspgmm.errors.EvaluationError
        An unreadable model, or no training set next to it (the judge rebuilds the hand and
        object from the dataset's metadata).
    """
    from graspgmm.evaluation.evaluate import load_inputs

    path = Path(model_path)
    if not path.is_file():
        raise MovingDemoError(f"model file {path} does not exist")
    model, _, ds, ds_path = load_inputs(path, None, None)
    if model.geometry is None:
        raise MovingDemoError(
            f"the model {path} has no geometry section; fit it with the geometry "
            "(graspgmm fit's default) so that the planner checks its placements"
        )
    return model, ds, ds_path


def _stats(x: np.ndarray, scale: float = 1.0) -> dict:
    x = np.asarray(x, dtype=float) * scale
    return {"median": float(np.median(x)), "mean": float(np.mean(x)), "max": float(np.max(x))}


def run_moving(
    out_dir: str | Path,
    model_path: str | Path,
    *,
    motion: str = "conveyor",
    trials: int = DEFAULT_TRIALS,
    seed: int = 0,
    workers: int = 1,
    progress: bool = True,
    max_seconds: float = MAX_SECONDS,
    min_seconds: float = MIN_SECONDS,
    gif_frames: int = 40,
    frame_size: int = 220,
    on_tick: Callable[[dict], None] | None = None,
) -> Path:
    """Run the moving-object demo and write its outputs; returns the report's path.

    Trial ``i`` draws its motion with :func:`draw_motion` and its hand start from query ``i``
    of :func:`graspgmm.evaluation.queries.sample_queries` (palm poses 3-50 cm from the surface,
    uniform orientation), placed around the object's pose at t = 0. Each of
    :data:`STRATEGIES` runs :func:`run_episode` on it; the palm in the object frame at closing
    and the latest plan's joints are then executed with the lift test
    (:func:`graspgmm.sim.judge.execute_all`, ``graspgmm evaluate``'s code path).

    Parameters
    ----------
    out_dir : path
        Folder of ``moving.json``, ``moving.md``, ``moving.gif``, ``moving_frames.png`` and
        ``moving_latency.png`` (created if missing; its parent must exist).
    model_path : path
        A model with a geometry section, its training set next to it.
    motion : {"conveyor", "handover"}
    trials : int
        Trials (>= 1); each runs every strategy.
    seed : int
        Seed of the motions and the hand starts.
    workers : int
        Simulator processes of the judge.
    progress : bool
        tqdm bars on stderr.
    max_seconds, min_seconds : float
        Time limit of an episode, and the earliest closing (s).
    gif_frames, frame_size : int
        Frames of the approach in the animation (trial 0, 1 kHz; one closed frame follows) and
        their side (pixels).
    on_tick : callable, optional
        Per-tick callback of :func:`run_episode` (``info``: ``trial``, ``strategy``,
        ``motion``); after the judge it is called once per episode with ``done`` and
        ``judged`` true, ``closed_joints`` (the joints after closing), ``grasped``.

    Raises
    ------
    MovingDemoError, graspgmm.errors.EvaluationError, graspgmm.outputs.OutputPathError
        Bad options, model or output folder (all checked before the loop runs).
    """
    from tqdm import tqdm

    from graspgmm import moving_media as media
    from graspgmm.evaluation.evaluate import make_planner
    from graspgmm.evaluation.queries import sample_queries
    from graspgmm.evaluation.stats import rate_interval, timing_stats
    from graspgmm.outputs import check_dir, json_clean, make_dir, write_json, write_text
    from graspgmm.scenario import DEFAULT_LIFT_MASS, DEFAULT_MAX_PENETRATION, ExecutorSpec
    from graspgmm.sim.judge import EXEC_COLUMNS, EXEC_FIELDS, Executor, execute_all, passes_criteria

    out = check_dir(out_dir, "demo folder")
    if motion not in MOTIONS:
        raise MovingDemoError(f"unknown motion {motion!r}; choose one of {', '.join(MOTIONS)}")
    if isinstance(trials, bool) or not isinstance(trials, int | np.integer) or trials < 1:
        raise MovingDemoError(f"trials must be a positive integer, got {trials!r}")
    if not (0 < min_seconds <= max_seconds <= 60):
        raise MovingDemoError(
            f"need 0 < min_seconds <= max_seconds <= 60, got {min_seconds}, {max_seconds}"
        )
    if gif_frames < 2 or frame_size < 32:
        raise MovingDemoError("need at least 2 GIF frames of at least 32 pixels")
    model, ds, ds_path = load_moving_model(model_path)
    t_start = time.perf_counter()
    spec = ExecutorSpec.from_metadata(ds.metadata, DEFAULT_MAX_PENETRATION, DEFAULT_LIFT_MASS)
    ex = Executor(spec)
    hand, obj = ex.hand, ex.obj
    lo, hi = hand.output_limits()

    def pregrasp(joints: np.ndarray) -> np.ndarray:
        return hand.pregrasp_joints(np.clip(joints, lo, hi))

    planner = make_planner(model, None, True, 4, DEFAULT_MAX_PENETRATION, 0)
    make_dir(out)
    starts, start_distance = sample_queries(obj, trials, seed)
    n_ticks = round(max_seconds / TICK)
    times = np.arange(n_ticks + 1) * TICK
    ident = np.array([0.0, 0, 0, 0, 0, 0, 1])
    for k in range(min(50, trials * 10)):  # warm caches before timing, as evaluate does
        planner.plan(starts[k % trials], ident)

    names = [s[0] for s in STRATEGIES]
    episodes: list[list[Episode]] = []
    motions = []
    t0 = time.perf_counter()
    bar = tqdm(
        range(trials),
        desc=f"moving/{motion}",
        unit="trial",
        disable=not progress,
        file=sys.stderr,
    )
    for i in bar:
        m = draw_motion(motion, obj.center_of_mass, seed, i)
        poses = m.poses(times)
        hand0 = compose_pose(poses[0], starts[i])
        motions.append(m)
        row = []
        for name, period in STRATEGIES:
            row.append(
                run_episode(
                    planner,
                    poses,
                    hand0,
                    period,
                    min_ticks=round(min_seconds / TICK),
                    record=i == 0 and name == "1kHz",
                    on_tick=on_tick,
                    info={"trial": i, "strategy": name, "motion": motion},
                    pregrasp=pregrasp,
                )
            )
        episodes.append(row)
    t_loop = time.perf_counter() - t0

    flat = [e for row in episodes for e in row]
    t1 = time.perf_counter()
    rows = execute_all(
        spec,
        np.array([e.palm_in_object for e in flat]),
        np.array([e.joints for e in flat]),
        workers,
        progress,
        f"judge {spec.hand}/{obj.name}",
        ex,
        np.ones(len(flat), dtype=bool),
    )
    t_judge = time.perf_counter() - t1
    ok = passes_criteria(rows)
    held = rows[:, EXEC_COLUMNS["lift"]] > 0
    grasped = ok & held
    closed = rows[:, len(EXEC_FIELDS) :]
    n_s = len(STRATEGIES)
    if on_tick is not None:
        for j, e in enumerate(flat):
            i, s = divmod(j, n_s)
            on_tick(
                {
                    "trial": i,
                    "strategy": names[s],
                    "motion": motion,
                    "tick": e.ticks - 1,
                    "t": (e.ticks - 1) * TICK,
                    "object_pose": e.object_pose.copy(),
                    "hand_pose": e.hand_pose.copy(),
                    "grasp_pose": compose_pose(e.object_pose, e.planned_in_object),
                    "joints": e.joints.copy(),
                    "pregrasp": pregrasp(e.joints),
                    "done": True,
                    "judged": True,
                    "closed_joints": closed[j].copy(),
                    "grasped": bool(grasped[j]),
                }
            )

    summary, timings = {}, {}
    for s, name in enumerate(names):
        eps = [row[s] for row in episodes]
        idx = np.arange(s, len(flat), n_s)
        g = int(grasped[idx].sum())
        summary[name] = {
            "plan_period_ticks": STRATEGIES[s][1],
            "trials": trials,
            "grasped": g,
            "grasped_rate": g / trials,
            "grasped_ci95": rate_interval(g, trials),
            "success": int(ok[idx].sum()),
            "force_closure": int((rows[idx, EXEC_COLUMNS["force_closure"]] > 0).sum()),
            "collision_free": int((rows[idx, EXEC_COLUMNS["collision_free"]] > 0).sum()),
            "arrived": int(sum(e.arrived for e in eps)),
            "position_error_mm": _stats([e.position_error for e in eps], 1e3),
            "angle_error_deg": _stats([e.angle_error for e in eps], 180 / math.pi),
            "closing_time_s": _stats([e.ticks * TICK for e in eps]),
            "plans": int(sum(len(e.plan_ns) for e in eps)),
            "component_switches": _stats([e.switches for e in eps]),
            # Penetrating deeper than the judge allows at the grasp, somewhere on the way.
            "approach_collisions": int(
                sum(e.min_clearance < -DEFAULT_MAX_PENETRATION for e in eps)
            ),
            "approach_min_clearance_mm": _stats([e.min_clearance for e in eps], 1e3),
        }
        ns = np.concatenate([e.plan_ns for e in eps])
        timings[name] = {
            "plan_us": timing_stats(ns),
            "over_1ms": int((ns > 1_000_000).sum()),
        }
    per_trial = []
    for i, row in enumerate(episodes):
        rec = {
            "trial": i,
            "motion": motions[i].to_json(),
            "hand_start_in_object": starts[i].tolist(),
            "hand_start_distance_m": float(start_distance[i]),
        }
        for s, e in enumerate(row):
            j = i * n_s + s
            rec[names[s]] = {
                "ticks": e.ticks,
                "arrived": e.arrived,
                "position_error_mm": 1e3 * e.position_error,
                "angle_error_deg": math.degrees(e.angle_error),
                "palm_in_object": e.palm_in_object.tolist(),
                "planned_in_object": e.planned_in_object.tolist(),
                "joints": e.joints.tolist(),
                "component_switches": e.switches,
                "approach_min_clearance_mm": 1e3 * e.min_clearance,
                **{k: float(rows[j, EXEC_COLUMNS[k]]) for k in EXEC_FIELDS},
                "grasped": bool(grasped[j]),
            }
        per_trial.append(rec)

    t2 = time.perf_counter()
    shown = episodes[0][0]
    frames = media.animation(
        ex.scene,
        hand,
        shown,
        TICK,
        motions[0].velocity,
        closed[0],
        bool(grasped[0]),
        bool(ok[0]),
        gif_frames,
        frame_size,
    )
    media.write_gif(out / "moving.gif", frames, shown.ticks * TICK)
    media.write_strip(out / "moving_frames.png", frames)
    first = [row[0] for row in episodes]
    media.plot_latency(out / "moving_latency.png", first, TICK, timings["1kHz"]["plan_us"], motion)
    t_render = time.perf_counter() - t2
    ex.scene.close()

    meta = dict(model.metadata)
    doc = {
        "motion": motion,
        "trials": trials,
        "seed": seed,
        "model": str(Path(model_path)),
        "dataset": str(ds_path),
        "hand": str(meta.get("hand")),
        "object": str(meta.get("object")),
        "components": int(model.n_components),
        "sigma": float(planner.sigma),
        "controller": {
            "tick_s": TICK,
            "max_linear_speed_m_s": MAX_LINEAR_SPEED,
            "max_angular_speed_rad_s": MAX_ANGULAR_SPEED,
            "min_seconds": float(min_seconds),
            "max_seconds": float(max_seconds),
            "track_position_tol_m": TRACK_POSITION_TOL,
            "track_angle_tol_rad": TRACK_ANGLE_TOL,
            "hold_ticks": HOLD_TICKS,
        },
        "lift_mass_kg": DEFAULT_LIFT_MASS,
        "max_penetration_m": DEFAULT_MAX_PENETRATION,
        "strategies": summary,
        "per_trial": per_trial,
        "animation": {"trial": 0, "strategy": "1kHz", "frames": len(frames)},
        # Wall clock: the only figures that differ between two runs with the same seed.
        "timings": {
            "strategies": timings,
            "seconds": {
                "loop": t_loop,
                "judge": t_judge,
                "render": t_render,
                "total": time.perf_counter() - t_start,
            },
            "workers": int(workers),
        },
    }
    write_json(out / "moving.json", json_clean(doc))
    report = out / "moving.md"
    write_text(report, media.report(doc))
    return report
