"""``graspgmm view`` in a browser, as a person uses it: headless Chromium opens the page, types a
query pose into the panel's inputs or drags an arrow of the hand's gizmo with the mouse, and
the page must show the planner's grasp for the pose it shows, drawn next to the object.

Needs Debian's chromium and chromium-driver (scripts/install-system-deps.sh installs them); a
missing browser fails the test rather than skipping it.
"""

from __future__ import annotations

import io
import itertools
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass

import numpy as np
import pytest
from PIL import Image
from scipy.spatial.transform import Rotation
from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.actions.action_builder import ActionBuilder
from selenium.webdriver.common.by import By
from selenium.webdriver.common.keys import Keys
from selenium.webdriver.support import expected_conditions as ec
from selenium.webdriver.support.ui import WebDriverWait

import graspgmm
from graspgmm.view import COLORS, OBJECT_COLOR, GraspViewer, plan_status
from graspgmm.view.shapes import format_pose, xyzw

pytestmark = pytest.mark.slow

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
#: The typed query: 14 cm above the cylinder's centre, palm turned down, yawed 30 degrees.
TYPED = {"x (m)": 0.01, "y (m)": 0.02, "z (m)": 0.14, "roll (deg)": 180, "pitch (deg)": 0,
         "yaw (deg)": 30}  # fmt: skip


@pytest.fixture(scope="module")
def page_url(tiny_cylinder_model):
    """``graspgmm view MODEL --port 0`` running as a subprocess: the real command."""
    argv = [sys.executable, "-m", "graspgmm", "view", str(tiny_cylinder_model), "--port", "0"]
    with subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) as proc:
        try:
            line = ""
            while "graspgmm view: serving" not in line:
                line = proc.stdout.readline()
                assert line, proc.stderr.read()
            yield line.split(" at ")[1].split()[0]
            proc.send_signal(signal.SIGINT)
            proc.communicate(timeout=30)
            assert proc.returncode == 0
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()


@pytest.fixture(scope="module")
def browser():
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in (
        "--headless=new",
        "--no-sandbox",
        "--disable-dev-shm-usage",
        # WebGL in software: the CI machines have no GPU.
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        "--window-size=1280,860",
    ):
        options.add_argument(arg)
    # The driver's path given: Selenium Manager never runs (it would download a driver).
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    try:
        yield driver
    finally:
        driver.quit()


def _input(driver, label: str):
    """The panel's input labelled ``label``: the input in the label's row."""
    row = "ancestor::div[contains(@class, 'mantine-Flex-root')][1]"
    return driver.find_element(By.XPATH, f"//label[normalize-space()='{label}']/{row}//input")


def _numbers(text: str) -> np.ndarray:
    try:
        return np.array([float(v) for v in text.split()])
    except ValueError:
        return np.zeros(0)


def _type(driver, label: str, value: float | str) -> None:
    el = _input(driver, label)
    el.click()
    el.send_keys(Keys.CONTROL, "a")
    el.send_keys(str(value))
    el.send_keys(Keys.ENTER)


def _type_pose(driver, values: dict) -> None:
    """Types each value, then retypes any field the page has reset since: the server's echo
    of an earlier field's change can arrive while a later field is being typed, and it carries
    that field's old value. A person types slower than the echo; the test checks instead."""

    def held(label: str, value: float) -> bool:
        got = _numbers(_input(driver, label).get_property("value"))
        if got.size != 1:
            return False
        diff = got[0] - float(value)
        if "deg" in label:  # -180 and 180 are one angle
            diff = (diff + 180.0) % 360.0 - 180.0
        return abs(diff) < 1e-4

    for label, value in values.items():
        _type(driver, label, value)
    for _ in range(5):
        time.sleep(1.0)  # the echoes of the typed fields arrive
        wrong = {k: v for k, v in values.items() if not held(k, v)}
        if not wrong:
            return
        for label, value in wrong.items():
            _type(driver, label, value)


def _hue_sat(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hue (degrees) and saturation of RGB pixels, shapes (h, w)."""
    px = rgb.astype(float) / 255.0
    hi, lo = px.max(axis=-1), px.min(axis=-1)
    delta = np.where(hi > lo, hi - lo, 1.0)
    r, g, b = np.moveaxis(px, -1, 0)
    hue = np.select(
        [hi == r, hi == g], [(g - b) / delta % 6, (b - r) / delta + 2], (r - g) / delta + 4
    )
    return 60.0 * hue, np.where(hi > 0, (hi - lo) / np.maximum(hi, 1e-9), 0.0)


def _mask(rgb: np.ndarray, color: tuple[int, int, int]) -> np.ndarray:
    """Pixels of a shaded surface of ``color``: its hue within 15 degrees, clearly coloured.

    Light and shade change a surface's brightness and wash it towards white, not its hue.
    """
    hue, sat = _hue_sat(rgb)
    ref_hue, _ = _hue_sat(np.array([[color]], dtype=np.uint8))
    diff = np.abs((hue - ref_hue[0, 0] + 180) % 360 - 180)
    return (diff < 15) & (sat > 0.25) & (rgb.max(axis=-1) > 50)


def test_typed_pose_shows_the_planners_grasp(
    browser, page_url, tiny_cylinder_model, tmp_path
) -> None:
    wait = WebDriverWait(browser, 90, poll_frequency=0.2)
    browser.get(page_url)
    wait.until(ec.presence_of_element_located((By.TAG_NAME, "canvas")))
    wait.until(lambda d: _numbers(_input(d, "planned pose").get_property("value")).size == 7)
    before = _input(browser, "planned pose").get_property("value")

    _type_pose(browser, TYPED)

    # The same poses, computed here: scipy's roll-pitch-yaw and the planner on them.
    rpy = [TYPED[k] for k in ("roll (deg)", "pitch (deg)", "yaw (deg)")]
    hand = np.r_[TYPED["x (m)"], TYPED["y (m)"], TYPED["z (m)"]]
    hand = np.r_[hand, Rotation.from_euler("xyz", rpy, degrees=True).as_quat()]
    grasp = graspgmm.Planner.load(tiny_cylinder_model).plan(hand, [0, 0, 0, 0, 0, 0, 1])
    expected = grasp.hand_pose

    def shown(d) -> bool:
        got = _numbers(_input(d, "planned pose").get_property("value"))
        return got.size == 7 and np.allclose(got, expected, rtol=0, atol=1e-6)

    wait.until(shown)  # fails after 90 s when the page never shows the expected plan
    assert before != _input(browser, "planned pose").get_property("value")
    query = _numbers(_input(browser, "query pose").get_property("value"))
    np.testing.assert_allclose(query[:3], hand[:3], atol=1e-6)
    assert abs(abs(np.dot(query[3:], hand[3:])) - 1) < 1e-5  # q and -q: one rotation
    joints = _numbers(_input(browser, "joints").get_property("value"))
    np.testing.assert_allclose(joints, grasp.joints, atol=1e-4)

    # The screenshot: the canvas shows the object and the planned hand in its verdict's colour.
    status = plan_status(grasp)
    assert status == "free", "the typed query is chosen to be planned collision-free"
    time.sleep(1.0)  # let the renderer draw the last mesh update
    canvas = browser.find_element(By.TAG_NAME, "canvas")
    png = canvas.screenshot_as_png
    (tmp_path / "canvas.png").write_bytes(png)  # to look at when this fails
    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
    # The 3D view only: the panel (its coloured verdict text) floats over the canvas's right.
    panel_left = browser.find_element(By.XPATH, "//label[normalize-space()='x (m)']").rect["x"]
    rgb = rgb[:, : max(int(panel_left - canvas.rect["x"]) - 40, 100)]
    assert rgb.std() > 10, f"blank canvas: {tmp_path / 'canvas.png'}"
    n_object = int(_mask(rgb, OBJECT_COLOR).sum())
    n_hand = int(_mask(rgb, COLORS[status]).sum())
    others = max(
        int(_mask(rgb, c).sum()) for k, c in COLORS.items() if k not in (status, "unchecked")
    )
    seen = (n_object, n_hand, others, str(tmp_path / "canvas.png"))
    assert n_object > 4000 and n_hand > 4000, seen
    assert n_hand > 5 * others, seen  # drawn in its verdict's colour, not another's


def test_a_refused_pose_shows_an_error_and_the_page_keeps_working(
    browser, page_url, tiny_cylinder_model
) -> None:
    wait = WebDriverWait(browser, 90, poll_frequency=0.2)
    browser.get(page_url)
    wait.until(lambda d: _numbers(_input(d, "planned pose").get_property("value")).size == 7)
    error = "//*[text()[contains(., 'QueryError')]]"

    _type(browser, "x (m)", "2000000")  # beyond the planner's 1e6 m bound
    wait.until(lambda d: any(e.is_displayed() for e in d.find_elements(By.XPATH, error)))

    # The server survived the callback's error: the next pose is planned as before.
    _type_pose(browser, TYPED)
    rpy = [TYPED[k] for k in ("roll (deg)", "pitch (deg)", "yaw (deg)")]
    hand = np.r_[0.01, 0.02, 0.14, Rotation.from_euler("xyz", rpy, degrees=True).as_quat()]
    expected = (
        graspgmm.Planner.load(tiny_cylinder_model).plan(hand, [0, 0, 0, 0, 0, 0, 1]).hand_pose
    )
    wait.until(
        lambda d: np.allclose(
            _numbers(_input(d, "planned pose").get_property("value")), expected, atol=1e-6
        )
    )
    assert not any(e.is_displayed() for e in browser.find_elements(By.XPATH, error))


# ---------------------------------------------------------------- dragging the gizmo
# Viser's transform controls are drei's PivotControls. In units of the gizmo's scale, an axis
# arrow is picked on a cylinder of radius 0.07 from its origin to 1 along its axis; the plane
# sliders are squares over [0.13, 0.355]^2 of their planes and the rotators quarter arcs of
# radius 0.65 from one axis to the next, picked within 5 px. A hovered handle turns yellow.
HOVER_COLOR = (255, 255, 64)
PLANES = ((0, 1), (2, 0), (1, 2))  # the sliders' and rotators' (dir1, dir2)
DRAG_PX = 40  # how far the mouse drags the arrow, in 8 steps


def _frame(ctl) -> tuple[np.ndarray, np.ndarray, float]:
    """A transform control's origin (3,), unit axes as rows (3, 3) and scale (m)."""
    axes = Rotation.from_quat(xyzw(ctl.wxyz)).as_matrix().T
    return np.asarray(ctl.position, float), axes, float(ctl.scale)


@dataclass(frozen=True)
class _Camera:
    """The browser's camera as viser reports it: OpenCV frame (x right, y down, z ahead),
    pixels of the canvas's drawing buffer."""

    position: np.ndarray  # (3,), world
    rotation: np.ndarray  # (3, 3), camera to world
    focal: float
    size: np.ndarray  # (2,): width, height

    @classmethod
    def of(cls, viewer) -> _Camera | None:
        """The one connected page's camera; None before the page reported it."""
        clients = list(viewer.server.get_clients().values())
        if len(clients) != 1:
            return None
        cam = clients[0].camera
        try:
            _ = cam.update_timestamp  # viser asserts that the page has sent its camera
        except AssertionError:
            return None
        size = np.array([cam.image_width, cam.image_height], float)
        rotation = Rotation.from_quat(xyzw(cam.wxyz)).as_matrix()
        return cls(cam.position.copy(), rotation, size[1] / 2 / np.tan(cam.fov / 2), size)

    def project(self, points) -> np.ndarray:
        """Pixels (n, 2) of world points (n, 3) in front of the camera."""
        pc = (np.atleast_2d(points) - self.position) @ self.rotation
        assert np.all(pc[:, 2] > 0), "a gizmo point behind the camera"
        return self.focal * pc[:, :2] / pc[:, 2:] + self.size / 2

    def ray(self, pixel) -> tuple[np.ndarray, np.ndarray]:
        """The ray (origin (3,), unit direction (3,)) through a pixel (2,)."""
        d = self.rotation @ np.r_[(np.asarray(pixel) - self.size / 2) / self.focal, 1.0]
        return self.position, d / np.linalg.norm(d)

    def px_per_m(self, point) -> float:
        return self.focal / float(((np.asarray(point) - self.position) @ self.rotation)[2])


def _on_axis(origin, axis, ray) -> float:
    """Where along the line ``origin + k axis`` (unit axis) a ray passes closest: drei's
    arrow follows the pointer so."""
    o, r = ray
    b, w = float(axis @ r), origin - o
    return (b * float(r @ w) - float(axis @ w)) / (1.0 - b * b)


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    t = np.clip(np.dot(p - a, b - a) / max(np.dot(b - a, b - a), 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(p - a - t * (b - a)))


def _polyline_distance(p: np.ndarray, pts: np.ndarray) -> float:
    return min(_segment_distance(p, a, b) for a, b in itertools.pairwise(pts))


def _quad_distance(p: np.ndarray, quad: np.ndarray) -> float:
    """Distance to a convex quadrilateral (4, 2), 0 inside it."""
    edges, rel = np.roll(quad, -1, axis=0) - quad, p - quad
    cross = edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0]
    if np.all(cross >= 0) or np.all(cross <= 0):
        return 0.0
    return _polyline_distance(p, np.vstack([quad, quad[:1]]))


def _clearance(cam: _Camera, p: np.ndarray, ctl, skip: int | None = None) -> float:
    """Pixels from ``p`` to the nearest pickable handle of a gizmo but its arrow ``skip``
    (negative inside one)."""
    origin, axes, s = _frame(ctl)
    axes = axes * s
    gaps = [
        _segment_distance(p, *cam.project([origin, origin + axes[k]]))
        - 0.07 * s * cam.px_per_m(origin)
        for k in range(3)
        if k != skip
    ]
    square = [(0.13, 0.13), (0.355, 0.13), (0.355, 0.355), (0.13, 0.355)]
    theta = np.linspace(0, np.pi / 2, 33)
    for i, j in PLANES:
        gaps.append(
            _quad_distance(p, cam.project([origin + u * axes[i] + v * axes[j] for u, v in square]))
        )
        arc = origin + 0.65 * (np.outer(np.cos(theta), axes[i]) + np.outer(np.sin(theta), axes[j]))
        gaps.append(_polyline_distance(p, cam.project(arc)) - 5.0)
    return min(gaps)


def _grab_point(cam: _Camera, query_ctl, object_ctl) -> tuple[int, np.ndarray, float]:
    """Where to grab the query gizmo: the point on one of its arrows farthest on screen from
    every other handle of both gizmos. Returns the axis, the pixel (2,) and the clearance."""
    origin, axes, s = _frame(query_ctl)
    best = (0, np.zeros(2), -np.inf)
    for k in range(3):
        tail, tip = cam.project([origin, origin + s * axes[k]])
        if np.linalg.norm(tip - tail) < 30:  # seen end-on: dragging along it is ill-posed
            continue
        for t in np.linspace(0.45, 0.9, 19):
            p = tail + t * (tip - tail)
            gap = min(_clearance(cam, p, query_ctl, skip=k), _clearance(cam, p, object_ctl))
            if gap > best[2]:
                best = (k, p, gap)
    return best


def _hovered(rgb: np.ndarray, unlit: np.ndarray, seg: np.ndarray) -> bool:
    """The arrow on the screen segment ``seg`` (2, 2) is drawn in the hover colour, and
    nothing away from it is, counting only pixels not of that colour in ``unlit`` (the
    screenshot before: the page's corner axes have a yellow dot)."""
    lit = _mask(rgb, HOVER_COLOR) & ~_mask(unlit, HOVER_COLOR)
    pixels = np.argwhere(lit)[:, ::-1].astype(float)  # (x, y)
    if len(pixels) < 15:
        return False
    return np.mean([_segment_distance(p, *seg) < 12 for p in pixels]) > 0.9


def _screenshot(driver) -> np.ndarray:
    """The viewport's pixels, shape (h, w, 3)."""
    png = driver.get_screenshot_as_png()
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


@pytest.fixture
def viewer(tiny_cylinder_model):
    """The viewer in this process: the test reads the page's camera from its server."""
    with GraspViewer(tiny_cylinder_model, port=0) as v:
        yield v


def test_dragging_an_arrow_of_the_gizmo_moves_the_query_and_replans(
    browser, viewer, tiny_cylinder_model
) -> None:
    wait = WebDriverWait(browser, 90, poll_frequency=0.2)
    browser.get(viewer.url)
    wait.until(lambda d: _numbers(_input(d, "planned pose").get_property("value")).size == 7)
    cam = wait.until(lambda _: _Camera.of(viewer))
    canvas = browser.find_element(By.TAG_NAME, "canvas")
    corner = np.array([canvas.rect["x"], canvas.rect["y"]], float)
    css = canvas.rect["width"] / cam.size[0]  # viewport px per buffer px

    def viewport(pixel) -> tuple[int, int]:
        x, y = np.round(corner + css * np.asarray(pixel)).astype(int)
        return int(x), int(y)

    query_ctl = viewer.server.scene.get_handle_by_name("/query")
    object_ctl = viewer.server.scene.get_handle_by_name("/object")
    axis, grab, gap = _grab_point(cam, query_ctl, object_ctl)
    assert gap > 6, f"no arrow of the query gizmo is clear of the other handles ({gap:.1f} px)"
    origin, axes, scale = _frame(query_ctl)
    tail, tip = cam.project([origin, origin + scale * axes[axis]])
    step = (tip - tail) / np.linalg.norm(tip - tail) * DRAG_PX / 8
    start = viewport(grab)
    under = "return document.elementFromPoint(arguments[0], arguments[1]).tagName"
    assert browser.execute_script(under, *start) == "CANVAS", f"the panel covers {start}"

    # Hover first, as a person does: the arrow lights up once the page has picked it. Each
    # try moves the pointer a pixel, so that the page gets a fresh pointer event.
    seg = corner + css * np.array([tail, tip])
    unlit, tries = _screenshot(browser), [0]

    def lit(d) -> bool:
        tries[0] += 1
        hover = ActionBuilder(d)
        hover.pointer_action.move_to_location(start[0] + tries[0] % 2, start[1])
        hover.perform()
        return _hovered(_screenshot(d), unlit, seg)

    wait.until(lit)

    phases: list[str] = []
    ended = threading.Event()

    def seen(event) -> None:  # viser's threads may run these out of order
        phases.append(event.phase)
        if event.phase == "end":
            ended.set()

    query_ctl.on_update(seen)
    before = _numbers(_input(browser, "query pose").get_property("value"))
    end = viewport(grab + 8 * step)
    drag = ActionBuilder(browser)
    drag.pointer_action.move_to_location(*start)
    drag.pointer_action.pointer_down()
    for k in range(1, 9):
        drag.pointer_action.move_to_location(*viewport(grab + k * step))
    drag.pointer_action.pointer_up()
    drag.perform()
    assert ended.wait(90), f"the server saw no end of a drag (phases: {phases})"
    assert "start" in phases and "update" in phases, phases
    # Viser sets the handle's pose before it fires a message's callbacks: the final pose.
    final = format_pose(np.r_[query_ctl.position, xyzw(query_ctl.wxyz)])

    # The page shows the final pose, and the planner's grasp for the pose it shows.
    planner = graspgmm.Planner.load(tiny_cylinder_model)

    def shown(d) -> tuple[np.ndarray] | bool:
        text = _input(d, "query pose").get_property("value")
        if text != final:
            return False
        query = _numbers(text)
        planned = _numbers(_input(d, "planned pose").get_property("value"))
        expected = planner.plan(query, [0, 0, 0, 0, 0, 0, 1]).hand_pose
        # Both are printed to 1e-6, and the query planned here is rounded so: 2e-6 of slack.
        return (query,) if np.allclose(planned, expected, rtol=0, atol=2e-6) else False

    (query,) = wait.until(shown)  # fails after 90 s when the page never shows that plan
    after = _Camera.of(viewer)  # the drag moved the gizmo, not the view
    assert np.allclose(after.position, cam.position) and np.allclose(after.rotation, cam.rotation)

    # The query moved along the dragged arrow, as far as the pointer went along it.
    direction = Rotation.from_quat(before[3:]).as_matrix()[:, axis]
    moved = query[:3] - before[:3]
    along = float(moved @ direction)
    pointed = [
        _on_axis(before[:3], direction, cam.ray((np.r_[p] - corner) / css)) for p in (start, end)
    ]
    expected_move = pointed[1] - pointed[0]
    assert expected_move > 0.01, expected_move  # the drag is worth a centimetre or more
    # The pick point lies on the arrow's pick cylinder, a few mm off its axis: 15 %.
    assert abs(along - expected_move) < 0.15 * expected_move, (along, expected_move)
    assert np.linalg.norm(moved - along * direction) < 0.02 * along, (moved, direction)
    assert abs(abs(np.dot(query[3:], before[3:])) - 1) < 1e-6  # an arrow does not rotate
