"""``graspgmm view`` in a browser, as a person uses it: headless Chromium opens the page, types a
query pose into the panel's inputs, and the page must show the planner's grasp for it, drawn
next to the object.

Needs Debian's chromium and chromium-driver (scripts/install-system-deps.sh installs them); a
missing browser fails the test rather than skipping it.
"""

from __future__ import annotations

import io
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from PIL import Image
from scipy.spatial.transform import Rotation
from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By
from selenium.webdriver.common.keys import Keys
from selenium.webdriver.support import expected_conditions as ec
from selenium.webdriver.support.ui import WebDriverWait

import graspgmm
from graspgmm.view import COLORS, OBJECT_COLOR, plan_status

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

    for label, value in TYPED.items():
        _type(browser, label, value)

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
    for label, value in TYPED.items():
        _type(browser, label, value)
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
