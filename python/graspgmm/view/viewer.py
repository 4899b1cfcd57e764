"""The live grasp viewer: a viser page with the object, the query hand and the planned grasp.

:class:`GraspViewer` serves the page; every move of a gizmo, a typed pose or a σ change re-plans
with :meth:`graspgmm.Planner.plan` and redraws the planned hand in the colour of its geometry
check. Viser runs callbacks on its own threads, so the state is guarded by one lock and a
callback's error is shown in the panel instead of escaping into viser.
"""

from __future__ import annotations

import errno
import os
import socket
import threading
import time
import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import viser

import graspgmm
from graspgmm.poses import mean_grasps
from graspgmm.view.shapes import (
    IDENTITY,
    compose,
    format_pose,
    hull_mesh,
    merge_meshes,
    open_outputs,
    pose_from_rpy_deg,
    rpy_deg_of,
    wxyz,
    xyzw,
)

__all__ = [
    "COLORS",
    "GHOST_COLOR",
    "OBJECT_COLOR",
    "QUERY_COLOR",
    "GraspViewer",
    "ViewError",
    "ViewedPlan",
    "plan_status",
]

#: Planned-hand colour (RGB) by the geometry check's verdict (:func:`plan_status`).
COLORS: dict[str, tuple[int, int, int]] = {
    "free": (40, 180, 70),
    "fallback": (240, 160, 20),
    "colliding": (215, 40, 40),
    "unchecked": (150, 150, 150),
}
#: The object's colour (RGB): a blue none of the verdicts uses.
OBJECT_COLOR = (60, 110, 225)
#: The open hand at the query pose: light grey, translucent.
QUERY_COLOR = (190, 190, 190)
#: The component means' ghost hands: violet, translucent.
GHOST_COLOR = (150, 100, 210)

_POSITION_STEP = 0.001  # m: the arrows of the panel's position inputs step millimetres
_ANGLE_STEP = 0.1  # degrees


class ViewError(ValueError):
    """The viewer cannot start: a model it cannot show, or a port it cannot serve on."""


def plan_status(grasp: graspgmm.Grasp) -> str:
    """The verdict a planned grasp is coloured by.

    Returns
    -------
    str
        ``"colliding"`` when the check found the placement penetrating; ``"fallback"`` when it
        is collision-free but came from another component than the nearest or from a later
        try; ``"free"`` when the paper's plan itself is collision-free; ``"unchecked"``
        without a check.
    """
    if grasp.collision_free is None:
        return "unchecked"
    if not grasp.collision_free:
        return "colliding"
    if grasp.attempts > 1 or grasp.component != grasp.nearest_component:
        return "fallback"
    return "free"


@dataclass(frozen=True)
class ViewedPlan:
    """The grasp on display and what it was planned from.

    Attributes
    ----------
    hand_pose : ndarray, shape (7,)
        Query palm pose, world frame.
    object_pose : ndarray, shape (7,)
        Object pose, world frame.
    sigma : float
        The planner's σ.
    grasp : graspgmm.Grasp
        ``Planner(model, sigma).plan(hand_pose, object_pose)``.
    plan_us : float
        Wall time of that call in microseconds (Python call included).
    status : str
        :func:`plan_status` of the grasp.
    """

    hand_pose: np.ndarray
    object_pose: np.ndarray
    sigma: float
    grasp: graspgmm.Grasp
    plan_us: float
    status: str


def _check_port(host: str, port: int) -> None:
    # Viser moves on to the next free port silently; a user who asked for one must get it.
    # Port 0 still checks the host (an unknown name, an address not of this machine).
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as exc:
            hint = (
                "is another viewer running there? choose another port with --port"
                if exc.errno == errno.EADDRINUSE
                else "check --host"
            )
            raise ViewError(
                f"cannot serve on {host}:{port} ({exc.strerror or exc}): {hint}"
            ) from None


def _load(model: graspgmm.GmmModel | str | os.PathLike) -> graspgmm.GmmModel:
    if isinstance(model, graspgmm.GmmModel):
        return model
    path = Path(model)
    if not path.is_file():
        raise ViewError(f"{path}: no such model file")
    return graspgmm.GmmModel.load(path)


def _object_mesh(model: graspgmm.GmmModel) -> tuple[np.ndarray, np.ndarray, str]:
    """The object's mesh when the metadata names a built-in whose bounds match the model's
    hulls (a dataset's scale is not in the model), else the union of the hulls."""
    hulls = [np.asarray(h, dtype=float) for h in model.geometry["object"]["hulls"]]
    pts = np.concatenate(hulls)
    name = str(model.metadata.get("object", ""))
    from graspgmm.objects import BUILTIN_OBJECTS, load_object

    if name in BUILTIN_OBJECTS:
        mesh = load_object(name).mesh
        bounds = np.array([pts.min(axis=0), pts.max(axis=0)])
        tol = 1e-3 + 0.02 * float(np.ptp(pts, axis=0).max())
        if np.allclose(mesh.bounds, bounds, atol=tol):
            return np.asarray(mesh.vertices, float), np.asarray(mesh.faces), f"mesh ({name})"
    v, f = merge_meshes([hull_mesh(h) for h in hulls])
    return v, f, f"collision hulls ({len(hulls)})"


def _transform(pose: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    q = pose[3:] / np.linalg.norm(pose[3:])
    u, w = q[:3], q[3]
    t = 2.0 * np.cross(u, vertices)
    return vertices + w * t + np.cross(u, t) + pose[:3]


class GraspViewer:
    """A live 3D page of a model's planner: drag the hand, watch the grasp.

    The page shows the object (at a draggable pose), the open hand at the query pose (a
    draggable 6-DoF gizmo), and the planned grasp, re-planned at every move and coloured by
    :func:`plan_status` (:data:`COLORS`). The panel shows the plan's figures, the query pose as
    numbers that can be typed, a σ slider and the component means as ghost hands.

    Parameters
    ----------
    model : GmmModel or path
        A pose model with geometry (``graspgmm fit`` writes it).
    port : int
        TCP port; 0 takes a free one (see :attr:`url`).
    host : str
        Interface to bind (``"0.0.0.0"`` serves other machines too).
    sigma : float, optional
        The planner's σ; default the model's own (``metadata["planner_sigma"]``, else 1).
    hand_pose, object_pose : array_like, shape (7,), optional
        The first query and object pose (world frame); by default the object at the origin
        and the hand 1.3 times as far out as the component mean highest above it (+z).

    Raises
    ------
    ViewError
        Missing file, a model without geometry or orientation encoding, a busy port.
    graspgmm.ConfigError
        A bad ``sigma``.

    Examples
    --------
    >>> with GraspViewer("model.json", port=8080) as v:      # doctest: +SKIP
    ...     plan = v.set_query([0.0, 0.0, 0.15, 1, 0, 0, 0])
    ...     plan.grasp.hand_pose, plan.status
    """

    def __init__(
        self,
        model: graspgmm.GmmModel | str | os.PathLike,
        *,
        port: int = 8080,
        host: str = "127.0.0.1",
        sigma: float | None = None,
        hand_pose: Sequence[float] | None = None,
        object_pose: Sequence[float] | None = None,
    ) -> None:
        model = _load(model)
        if model.geometry is None:
            raise ViewError(
                "the model has no geometry (hand and object shapes) to show: refit it with "
                "`graspgmm fit`, which writes it (without --no-geometry)"
            )
        if model.orientation_encoding is None:
            raise ViewError("the model has no orientation encoding: its queries are no poses")
        self._model = model
        self._planner = graspgmm.Planner(model, sigma)  # ConfigError for a bad sigma
        self._lock = threading.RLock()
        self._syncing = False
        self._last: ViewedPlan | None = None
        self._extra_hands: dict[str, viser.MeshHandle] = {}
        self._ghosts: list[viser.MeshHandle] = []
        self._means, self._mean_outputs = mean_grasps(model)
        self._link_meshes = self._build_link_meshes()
        self._open = open_outputs(model)
        obj_v, obj_f, self._object_kind = _object_mesh(model)

        self._object_pose = (
            IDENTITY.copy() if object_pose is None else self._pose(object_pose, "object_pose")
        )
        if hand_pose is None:  # a grasp from above is the one a person sees best
            k = int(np.argmax(self._means[:, 2]))
            start = self._means[k].copy()
            start[:3] *= 1.3
            hand_pose = compose(self._object_pose, start)
        self._hand_pose = self._pose(hand_pose, "hand_pose")

        _check_port(host, port)
        self._server = viser.ViserServer(host=host, port=port, label="graspgmm view", verbose=False)
        if port != 0 and self._server.get_port() != port:  # lost a race for the port
            self._server.stop()
            raise ViewError(f"cannot serve on {host}:{port}: the port was taken meanwhile")
        self._host = host
        try:
            self._build_scene(obj_v, obj_f)
            self._build_panel()
            with self._lock:
                self._replan_or_report()
        except BaseException:
            self._server.stop()
            raise

    # ---------------------------------------------------------------- public API

    @property
    def url(self) -> str:
        """The page's address, e.g. ``http://127.0.0.1:8080``."""
        host = "localhost" if self._host in ("0.0.0.0", "::", "") else self._host
        return f"http://{host}:{self._server.get_port()}"

    @property
    def port(self) -> int:
        """The TCP port served on."""
        return int(self._server.get_port())

    @property
    def server(self) -> viser.ViserServer:
        """The viser server, for adding scene nodes of one's own."""
        return self._server

    @property
    def planner(self) -> graspgmm.Planner:
        """The planner at the current σ."""
        with self._lock:
            return self._planner

    @property
    def last_plan(self) -> ViewedPlan | None:
        """The displayed grasp and its inputs; None when no plan succeeded yet."""
        with self._lock:
            return self._last

    @property
    def hand_pose(self) -> np.ndarray:
        """The query palm pose (world frame), shape (7,)."""
        with self._lock:
            return self._hand_pose.copy()

    @property
    def object_pose(self) -> np.ndarray:
        """The object pose (world frame), shape (7,)."""
        with self._lock:
            return self._object_pose.copy()

    @property
    def plan_mesh(self) -> viser.MeshHandle:
        """The planned hand's mesh on the page (its ``color`` is the verdict's)."""
        with self._lock:
            return self._plan_mesh

    def set_query(self, hand_pose: Sequence[float], *, replan: bool = True) -> ViewedPlan | None:
        """Move the query hand (gizmo and panel) to ``hand_pose`` (7,) in the world and re-plan.

        Parameters
        ----------
        hand_pose : array_like, shape (7,)
        replan : bool
            False only moves the hand (a caller that plans and draws on its own).

        Returns
        -------
        ViewedPlan or None
            The new :attr:`last_plan`; None when ``replan`` is False.

        Raises
        ------
        graspgmm.QueryError
            A pose the planner refuses (the display keeps the previous plan).
        """
        pose = self._pose(hand_pose, "hand_pose")
        with self._lock:
            plan = self._plan(pose, self._object_pose) if replan else None  # may refuse it
            self._hand_pose = pose
            self._place(self._query_ctl, pose)
            self._sync_numbers()
            if plan is not None:
                self._draw(plan)
            return plan

    def set_object_pose(
        self, object_pose: Sequence[float], *, replan: bool = True
    ) -> ViewedPlan | None:
        """Move the object (and its gizmo) to ``object_pose`` (7,) in the world and re-plan
        (parameters, returns and errors as for :meth:`set_query`)."""
        pose = self._pose(object_pose, "object_pose")
        with self._lock:
            plan = self._plan(self._hand_pose, pose) if replan else None
            self._object_pose = pose
            self._place(self._object_ctl, pose)
            if plan is not None:
                self._draw(plan)
            return plan

    def set_sigma(self, sigma: float) -> ViewedPlan:
        """Rebuild the planner with ``sigma`` (the slider follows) and re-plan.

        Raises
        ------
        graspgmm.ConfigError
            A σ that is not positive and finite.
        """
        planner = graspgmm.Planner(self._model, sigma)
        with self._lock:
            self._planner = planner
            self._syncing = True
            try:
                self._sigma.value = float(min(max(sigma, self._sigma.min), self._sigma.max))
            finally:
                self._syncing = False
            return self._replan()

    def show_ghosts(self, on: bool = True) -> int:
        """Show (or hide) the component means as translucent hands; returns how many show."""
        with self._lock:
            self._ghost_box.value = bool(on)  # its callback draws them, synchronously
            self._set_ghosts(bool(on))
            return len(self._ghosts)

    def show_hand(
        self,
        name: str,
        palm_pose: Sequence[float],
        outputs: Sequence[float],
        color: tuple[int, int, int] = COLORS["free"],
        opacity: float | None = None,
    ) -> None:
        """Draw (or move) an extra hand ``name``: the palm at ``palm_pose`` (7,), world frame,
        with model outputs ``outputs`` (n_outputs,), e.g. a controller's current hand."""
        vertices, faces = self._hand_mesh(np.asarray(palm_pose, float), outputs)
        with self._lock:
            self._extra_hands[name] = self._server.scene.add_mesh_simple(
                f"/hands/{name}", vertices, faces, color=color, opacity=opacity, side="double"
            )

    def remove_hand(self, name: str) -> None:
        """Remove an extra hand drawn by :meth:`show_hand` (nothing when there is none)."""
        with self._lock:
            handle = self._extra_hands.pop(name, None)
            if handle is not None:
                handle.remove()

    def close(self) -> None:
        """Stop the server (the port is free afterwards)."""
        self._server.stop()

    def __enter__(self) -> GraspViewer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---------------------------------------------------------------- geometry

    @staticmethod
    def _pose(pose: Sequence[float], what: str) -> np.ndarray:
        p = np.asarray(pose, dtype=float)
        if p.shape != (7,) or not np.all(np.isfinite(p)):
            raise graspgmm.QueryError(f"{what} must be 7 finite numbers (x, y, z, qx, qy, qz, qw)")
        norm = float(np.linalg.norm(p[3:]))
        if abs(norm - 1.0) > graspgmm.QUATERNION_NORM_TOLERANCE:
            raise graspgmm.QueryError(f"{what}: quaternion norm {norm:g} is not 1")
        return p

    def _build_link_meshes(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        links = self._model.geometry["hand"]["links"]
        out = {}
        for link in links:
            hulls = [hull_mesh(np.asarray(h, float)) for h in link["hulls"]]
            out[link["name"]] = merge_meshes(hulls)
        return out

    def _hand_mesh(self, palm_pose: np.ndarray, outputs) -> tuple[np.ndarray, np.ndarray]:
        """The hand's link hulls as one mesh, placed by the core's forward kinematics, in the
        frame ``palm_pose`` is given in."""
        poses = self._planner.link_poses(palm_pose, np.asarray(outputs, float))
        parts = []
        for name, pose in zip(self._planner.link_names, poses, strict=True):
            v, f = self._link_meshes[name]
            if len(v):
                parts.append((_transform(pose, v), f))
        return merge_meshes(parts)

    # ---------------------------------------------------------------- page

    def _build_scene(self, obj_v: np.ndarray, obj_f: np.ndarray) -> None:
        scene = self._server.scene
        scene.set_up_direction("+z")
        radius = float(np.linalg.norm(obj_v - obj_v.mean(axis=0), axis=1).max())
        reach = max(radius, float(np.linalg.norm(self._means[:, :3], axis=1).max()))
        c = self._object_pose[:3]
        self._server.initial_camera.position = tuple(c + np.array([2.0, -2.6, 1.3]) * reach)
        self._server.initial_camera.look_at = tuple(float(v) for v in self._object_pose[:3])
        floor = float(_transform(self._object_pose, obj_v)[:, 2].min())
        scene.add_grid(
            "/grid",
            width=4 * reach,
            height=4 * reach,
            cell_size=0.01,
            section_size=0.05,
            position=(0.0, 0.0, floor),
        )
        self._object_ctl = scene.add_transform_controls(
            "/object", scale=max(0.08, 1.2 * radius), opacity=0.6
        )
        self._place(self._object_ctl, self._object_pose)
        scene.add_mesh_simple("/object/mesh", obj_v, obj_f, color=OBJECT_COLOR, side="double")
        self._query_ctl = scene.add_transform_controls("/query", scale=max(0.06, 0.8 * radius))
        self._place(self._query_ctl, self._hand_pose)
        qv, qf = self._hand_mesh(IDENTITY, self._open)
        scene.add_mesh_simple("/query/hand", qv, qf, color=QUERY_COLOR, opacity=0.45, side="double")
        self._plan_mesh: viser.MeshHandle | None = None
        self._object_ctl.on_update(self._guarded(self._on_object_drag))
        self._query_ctl.on_update(self._guarded(self._on_query_drag))

    def _build_panel(self) -> None:
        gui = self._server.gui
        m = self._model
        gui.add_markdown(
            f"**{m.metadata.get('hand', '?')}** on **{m.metadata.get('object', '?')}**, "
            f"K = {m.n_components}; object: {self._object_kind}. Drag the hand's gizmo (or "
            "type its pose) and the object's; the planned hand is "
            "<span style='color:#28b446'>free</span>, "
            "<span style='color:#f0a014'>fallback</span> or "
            "<span style='color:#d72828'>colliding</span>."
        )
        self._status = gui.add_markdown("")
        self._error = gui.add_markdown("", visible=False)
        with gui.add_folder("plan"):
            self._stats = gui.add_markdown("")
            self._planned = gui.add_text("planned pose", "", disabled=True)
            self._joints = gui.add_text("joints", "", disabled=True)
        with gui.add_folder("query pose"):
            self._query_text = gui.add_text("query pose", "", disabled=True)
            self._numbers = [
                gui.add_number(f"{a} (m)", 0.0, step=_POSITION_STEP) for a in "xyz"
            ] + [
                gui.add_number(f"{a} (deg)", 0.0, step=_ANGLE_STEP)
                for a in ("roll", "pitch", "yaw")
            ]
        default = float(self._planner.sigma)
        self._sigma = gui.add_slider("σ", 0.05, max(3.0, 2 * default), 0.05, default)
        self._ghost_box = gui.add_checkbox("component means (ghosts)", False)
        for n in self._numbers:
            n.on_update(self._guarded(self._on_numbers))
        self._sigma.on_update(self._guarded(self._on_sigma))
        self._ghost_box.on_update(self._guarded(self._on_ghosts))
        self._sync_numbers()

    @staticmethod
    def _place(handle, pose: np.ndarray) -> None:
        handle.position = tuple(float(v) for v in pose[:3])
        handle.wxyz = wxyz(pose[3:])

    def _sync_numbers(self) -> None:
        """The panel's pose numbers from the query pose, without their callbacks re-planning."""
        self._syncing = True
        try:
            # Rounded to what the inputs show (0.1 mm, 0.01 deg): typing into one of them
            # then plans on the pose the panel shows.
            xyz = np.round(self._hand_pose[:3], 4)
            rpy = np.round(rpy_deg_of(self._hand_pose), 2)
            for n, v in zip(self._numbers, np.r_[xyz, rpy], strict=True):
                n.value = float(v)
            self._query_text.value = format_pose(self._hand_pose)
        finally:
            self._syncing = False

    # ---------------------------------------------------------------- callbacks

    def _guarded(self, fn):
        """A viser callback that never raises: an error shows in the panel instead."""

        def callback(event) -> None:
            try:
                with self._lock:
                    fn(event)
            except Exception as exc:  # the server must outlive any bad input or bug
                self._show_error(f"{type(exc).__name__}: {exc}")
                traceback.print_exc()
            # Send the redraw now rather than with the next message window.
            self._server.flush()

        return callback

    def _on_query_drag(self, event) -> None:
        ctl = event.target
        self._hand_pose = np.r_[np.asarray(ctl.position, float), xyzw(ctl.wxyz)]
        self._sync_numbers()
        self._replan_or_report()

    def _on_object_drag(self, event) -> None:
        ctl = event.target
        self._object_pose = np.r_[np.asarray(ctl.position, float), xyzw(ctl.wxyz)]
        self._replan_or_report()

    def _on_numbers(self, _event) -> None:
        if self._syncing:
            return
        values = [float(n.value) for n in self._numbers]
        self._hand_pose = pose_from_rpy_deg(values[:3], values[3:])
        self._place(self._query_ctl, self._hand_pose)
        self._query_text.value = format_pose(self._hand_pose)
        self._replan_or_report()

    def _on_sigma(self, _event) -> None:
        if self._syncing:
            return
        self._planner = graspgmm.Planner(self._model, float(self._sigma.value))
        self._replan_or_report()

    def _on_ghosts(self, _event) -> None:
        self._set_ghosts(bool(self._ghost_box.value))

    # ---------------------------------------------------------------- drawing

    def _set_ghosts(self, on: bool) -> None:
        if on and not self._ghosts:
            for k, (pose, out) in enumerate(zip(self._means, self._mean_outputs, strict=True)):
                v, f = self._hand_mesh(pose, out)  # in the object frame: they move with it
                self._ghosts.append(
                    self._server.scene.add_mesh_simple(
                        f"/object/ghosts/{k}",
                        v,
                        f,
                        color=GHOST_COLOR,
                        opacity=0.25,
                        side="double",
                        cast_shadow=False,
                    )
                )
        elif not on:
            for g in self._ghosts:
                g.remove()
            self._ghosts = []

    def _show_error(self, message: str) -> None:
        self._error.content = f"<span style='color:#d72828'>**error:** {message}</span>"
        self._error.visible = True

    def _replan_or_report(self) -> None:
        try:
            self._replan()
        except graspgmm.GraspGmmError as exc:
            self._show_error(f"{type(exc).__name__}: {exc}")

    def _replan(self) -> ViewedPlan:
        plan = self._plan(self._hand_pose, self._object_pose)
        self._draw(plan)
        return plan

    def _plan(self, hand: np.ndarray, obj: np.ndarray) -> ViewedPlan:
        hand, obj = hand.copy(), obj.copy()
        t0 = time.perf_counter_ns()
        grasp = self._planner.plan(hand, obj)
        plan_us = (time.perf_counter_ns() - t0) / 1e3
        return ViewedPlan(hand, obj, float(self._planner.sigma), grasp, plan_us, plan_status(grasp))

    def _draw(self, plan: ViewedPlan) -> None:
        vertices, faces = self._hand_mesh(plan.grasp.hand_pose, plan.grasp.joints)
        self._plan_mesh = self._server.scene.add_mesh_simple(
            "/plan", vertices, faces, color=COLORS[plan.status], side="double"
        )
        self._show(plan)
        self._last = plan

    def _show(self, p: ViewedPlan) -> None:
        g = p.grasp
        r, gr, b = COLORS[p.status]
        self._status.content = (
            f"<span style='color:rgb({r},{gr},{b})'>**{p.status}**</span> (σ = {p.sigma:g})"
        )
        clearance = "n/a" if not g.checked else f"{g.clearance * 1e3:.2f} mm"
        self._stats.content = "  \n".join(
            [
                f"nearest component: **{g.nearest_component}** (used: {g.component})",
                f"Mahalanobis distance: **{g.mahalanobis:.3f}**",
                f"membership: **{g.membership:.4g}**",
                f"projected: **{'yes' if g.projected else 'no'}**",
                f"attempts: **{g.attempts}**",
                f"collision free: **{g.collision_free}**",
                f"clearance: **{clearance}**",
                f"plan time: **{p.plan_us:.1f} µs**",
            ]
        )
        self._planned.value = format_pose(g.hand_pose)
        self._joints.value = " ".join(f"{v:.4f}" for v in g.joints)
        self._error.visible = False
