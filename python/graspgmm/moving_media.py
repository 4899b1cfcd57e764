"""Pictures and report of ``graspgmm demo --moving`` (:mod:`graspgmm.moving`): the animation
of one trial, its frame strip, the plan-latency plot and ``moving.md``."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["animation", "plot_latency", "report", "write_gif", "write_strip"]


def _in_frame(frame: np.ndarray, point: np.ndarray) -> np.ndarray:
    """A world point in the frame of the pose ``frame`` (7-vector), shape (3,)."""
    return Rotation.from_quat(frame[3:]).inv().apply(np.asarray(point) - frame[:3])


def _pose_in_frame(frame: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """A world pose in the frame of the pose ``frame`` (7-vectors), shape (7,)."""
    rot = Rotation.from_quat(frame[3:]).inv() * Rotation.from_quat(pose[3:])
    return np.r_[_in_frame(frame, pose[:3]), rot.as_quat()]


#: Elevation of the animation's fixed camera above the horizontal (z up).
_CAMERA_ELEVATION_DEG = 30.0
_FOV_DEG = 45.0
#: Room (m) around the object's path for the hand in the animation (a Barrett palm and fingers).
_HAND_ROOM = 0.12
#: Display time (s) of the animation's last frame, the closed hand.
_CLOSED_SECONDS = 1.5


def _camera_direction(velocity: np.ndarray) -> np.ndarray:
    """Unit vector from the scene to the camera: square to the object's path, from above."""
    side = np.cross([0.0, 0.0, 1.0], velocity)
    side = np.array([1.0, -1.0, 0.0]) if np.linalg.norm(side) < 1e-9 else side
    e = math.radians(_CAMERA_ELEVATION_DEG)
    return math.cos(e) * side / np.linalg.norm(side) + math.sin(e) * np.array([0.0, 0.0, 1.0])


def animation(scene, hand, ep, tick, velocity, closed, grasped, criteria, n_frames, size) -> list:
    """Frames (PIL images) of a recorded episode from a camera fixed in the world, square to
    the object's ``velocity`` (m/s, shape (3,)), then one frame of the closed hand. The scene
    holds the object at its origin, so the camera is moved into the object frame of each tick
    instead of moving the object.

    Parameters
    ----------
    scene : graspgmm.sim.scene.Scene
    hand : graspgmm.hands.base.Hand
    ep : graspgmm.moving.Episode
        Recorded (``ep.path``).
    tick : float
        Seconds per tick (for the captions).
    velocity : ndarray, shape (3,)
    closed : ndarray, shape (n_all,)
        Joints after closing.
    grasped, criteria : bool
        The lift test's verdict, and whether the three criteria held.
    n_frames, size : int
        Approach frames and their side (pixels).

    Returns
    -------
    list of PIL.Image.Image
        ``n_frames`` approach frames (fewer for a short episode) and the closed hand.
    """
    from PIL import Image, ImageDraw

    from graspgmm.sim.render import render_view

    path = ep.path
    n_obj = 7
    center = np.asarray(scene.obj.center_of_mass, dtype=float)
    com = path[:, :3] + Rotation.from_quat(path[:, 3:n_obj]).apply(center)
    pts = np.vstack([com, ep.hand_pose[None, :3]])
    mid = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    extent = float(np.max(np.linalg.norm(pts - mid, axis=1)))
    extent += scene.obj.characteristic_radius + _HAND_ROOM
    dist = extent / math.tan(math.radians(_FOV_DEG / 2))
    eye = mid + dist * _camera_direction(np.asarray(velocity, dtype=float))
    up = np.array([0.0, 0, 1])
    lo, hi = hand.output_limits()

    def shot(obj_pose, palm, joints, caption):
        scene.set_palm_pose(palm)
        scene.set_joints(hand.check_joints(joints))
        img = render_view(
            scene,
            _in_frame(obj_pose, eye),
            _in_frame(obj_pose, mid),
            _in_frame(obj_pose, obj_pose[:3] + up),
            size,
            fov=_FOV_DEG,
            far=dist + 4 * extent,
        )
        im = Image.fromarray(img)
        ImageDraw.Draw(im).text((4, 3), caption, fill=(20, 20, 20))
        return im

    frames = []
    for k in np.unique(np.linspace(0, ep.ticks, n_frames).round().astype(int)):
        r = path[k]
        palm = _pose_in_frame(r[:n_obj], r[n_obj : 2 * n_obj])
        open_q = hand.pregrasp_joints(np.clip(r[2 * n_obj :], lo, hi))
        frames.append(shot(r[:n_obj], palm, open_q, f"replan 1 kHz  t = {k * tick:.2f} s"))
    verdict = (
        "held in the lift test"
        if grasped
        else ("dropped in the lift test" if criteria else "not a grasp")
    )
    frames.append(shot(ep.object_pose, ep.palm_in_object, closed, f"closed: {verdict}"))
    return frames


def write_gif(path: Path, frames: list, seconds: float) -> None:
    """The frames as a looping GIF at about real time, the last frame held."""
    from graspgmm.outputs import atomic_path

    step = max(20, round(1e3 * seconds / max(1, len(frames) - 2)))
    durations = [step] * (len(frames) - 1) + [round(1e3 * _CLOSED_SECONDS)]
    with atomic_path(path) as tmp:
        frames[0].save(
            tmp,
            format="GIF",
            save_all=True,
            append_images=frames[1:],
            duration=durations,
            loop=0,
            optimize=True,
        )


def write_strip(path: Path, frames: list, n: int = 6) -> None:
    """Six frames side by side: five of the approach and the closed hand."""
    from PIL import Image

    from graspgmm.outputs import atomic_path

    pick = [*np.linspace(0, len(frames) - 2, n - 1).round().astype(int), len(frames) - 1]
    w, h = frames[0].size
    gap = 4
    strip = Image.new("RGB", (n * w + (n - 1) * gap, h), (255, 255, 255))
    for j, i in enumerate(pick):
        strip.paste(frames[i], (j * (w + gap), 0))
    with atomic_path(path) as tmp:
        strip.save(tmp, format="PNG", optimize=True)


def plot_latency(path: Path, episodes: list, tick: float, stats: dict, motion: str) -> None:
    """Plan latency against the episode's time, every call of every trial, with the median,
    p99 and max lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from graspgmm.outputs import atomic_path

    fig, ax = plt.subplots(figsize=(7.0, 3.6), dpi=110)
    for e in episodes:
        ax.plot(e.plan_ticks * tick, e.plan_ns / 1e3, ".", ms=1.5, alpha=0.35, color="tab:blue")
    for key, colour, style in (("p50", "black", "-"), ("p99", "tab:orange", "--")):
        ax.axhline(stats[key], color=colour, ls=style, lw=1.2, label=f"{key} {stats[key]:.1f} µs")
    ax.axhline(stats["max"], color="tab:red", ls=":", lw=1.2, label=f"max {stats['max']:.0f} µs")
    ax.axhline(1e3, color="grey", lw=0.8, label="1 ms tick")
    ax.set_yscale("log")
    ax.set_xlabel("time in the episode (s)")
    ax.set_ylabel("plan call (µs, through Python)")
    ax.set_title(f"Planner.plan every 1 ms tick, {len(episodes)} {motion} trials")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)


_LABELS = {"1kHz": "replan at 1 kHz", "10Hz": "replan at 10 Hz", "once": "plan once at t = 0"}


def report(doc: dict) -> str:
    """``moving.md``: the figures of ``moving.json``."""
    c, st, tm = doc["controller"], doc["strategies"], doc["timings"]["strategies"]
    lines = [
        f"# graspgmm demo --moving: {doc['hand']} hand, {doc['object']}, {doc['motion']}",
        "",
        f"{doc['trials']} trials, seed {doc['seed']}, model `{doc['model']}` "
        f"(K = {doc['components']}, σ = {doc['sigma']:.3g}).",
        "",
        "The object moves on its prescribed path; the planner is called with the world poses of "
        f"the hand and the object every {1e3 * c['tick_s']:.0f} ms tick (1 kHz), every 100 ticks "
        "(10 Hz) or once at t = 0, and the open palm follows the latest planned grasp at most "
        f"{c['max_linear_speed_m_s']} m/s and {math.degrees(c['max_angular_speed_rad_s']):.0f}°/s. "
        f"After {c['min_seconds']} s, once the palm has stayed within "
        f"{1e3 * c['track_position_tol_m']:.0f} mm and "
        f"{math.degrees(c['track_angle_tol_rad']):.0f}° of its target for {c['hold_ticks']} ticks "
        f"(or at {c['max_seconds']} s), the object stops, the fingers close and the lift test "
        f"({doc['lift_mass_kg']} kg) decides.",
        "",
        "| strategy | grasped (lift) | 95% CI | three criteria | position error (mm), median / max "
        "| angle error (°), median / max | closing time (s), median | plans "
        "| approach hit the object |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, label in _LABELS.items():
        s = st[name]
        ci = s["grasped_ci95"]
        lines.append(
            f"| {label} | {s['grasped']}/{s['trials']} | {100 * ci[0]:.0f}–{100 * ci[1]:.0f}% "
            f"| {s['success']}/{s['trials']} | {s['position_error_mm']['median']:.1f} / "
            f"{s['position_error_mm']['max']:.1f} | {s['angle_error_deg']['median']:.1f} / "
            f"{s['angle_error_deg']['max']:.1f} | {s['closing_time_s']['median']:.2f} "
            f"| {s['plans']} | {s['approach_collisions']}/{s['trials']} |"
        )
    lines += [
        "",
        "The error is between the palm and the latest planned grasp, both in the object frame, "
        "at closing: how far the object has moved since the plan the hand follows. The approach "
        "is kinematic; *approach hit the object* counts the trials whose open hand, checked by "
        "the core's geometry check at every tick, penetrated the object by more than "
        f"{1e3 * doc['max_penetration_m']:.0f} mm somewhere on the way (a real arm on that path "
        "would have pushed it).",
        "",
        "Plan latency per call (`Planner.plan` through Python, `time.perf_counter_ns`, wall "
        "clock; the loop runs in simulated time, as fast as it can):",
        "",
        "| strategy | calls | median (µs) | p99 (µs) | max (µs) | over 1 ms |",
        "|---|---|---|---|---|---|",
    ]
    for name, label in _LABELS.items():
        t = tm[name]
        lines.append(
            f"| {label} | {st[name]['plans']} | {t['plan_us']['p50']:.1f} | "
            f"{t['plan_us']['p99']:.1f} | {t['plan_us']['max']:.0f} | {t['over_1ms']} |"
        )
    lines += [
        "",
        "![trial 0, replanning at 1 kHz](moving.gif)",
        "",
        "![frames of trial 0](moving_frames.png)",
        "",
        "![plan latency](moving_latency.png)",
        "",
        f"Wall clock: loop {doc['timings']['seconds']['loop']:.1f} s, judge "
        f"{doc['timings']['seconds']['judge']:.1f} s, render "
        f"{doc['timings']['seconds']['render']:.1f} s.",
        "",
    ]
    return "\n".join(lines)
