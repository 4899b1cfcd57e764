"""Write docs/img/viewer.png: the ``graspgmm view`` page in headless Chromium.

Usage::

    python3 scripts/viewer_screenshot.py MODEL [--out docs/img/viewer.png] [--ghosts]

MODEL is a model with geometry (``graspgmm fit``; ``make demo`` writes demo-out/model.json).
Without MODEL, a tiny Barrett/cylinder model is generated and fitted first (about 20 s). The
page is served in this process (:class:`graspgmm.view.GraspViewer`) and photographed with
Debian's chromium and chromedriver (WebGL in software, SwiftShader).
"""

from __future__ import annotations

import argparse
import io
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from PIL import Image
from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By
from selenium.webdriver.support.ui import WebDriverWait

from graspgmm.cli import main as cli
from graspgmm.view import GraspViewer
from graspgmm.view.shapes import pose_from_rpy_deg


def _tiny_model(folder: Path) -> Path:
    data, model = folder / "cyl.npz", folder / "cyl.json"
    gen = ["generate", "--hand", "barrett", "--object", "cylinder", "--candidates", "300"]
    if cli([*gen, "--out", str(data), "--seed", "1", "--no-progress"]) != 0:
        sys.exit("generate failed")
    if cli(["fit", str(data), "--out", str(model), "--components", "6", "--no-progress"]) != 0:
        sys.exit("fit failed")
    return model


def _browser(width: int, height: int) -> webdriver.Chrome:
    options = webdriver.ChromeOptions()
    options.binary_location = "/usr/bin/chromium"
    for arg in (
        "--headless=new",
        "--no-sandbox",
        "--disable-dev-shm-usage",
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        f"--window-size={width},{height}",
    ):
        options.add_argument(arg)
    return webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)


def _dismiss_notifications(driver) -> None:
    # Viser warns about software WebGL in a toast; a screenshot for the docs should not show it.
    for b in driver.find_elements(By.CSS_SELECTOR, ".mantine-Notification-root button"):
        try:
            b.click()
        except Exception:  # a toast that closed itself meanwhile
            pass


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model", nargs="?", type=Path, help="model with geometry")
    ap.add_argument("--out", type=Path, default=Path("docs/img/viewer.png"))
    ap.add_argument("--ghosts", action="store_true", help="show the component means too")
    ap.add_argument("--size", default="1280x1000", help="window size WxH (default 1280x1000)")
    args = ap.parse_args()
    width, height = (int(v) for v in args.size.split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        model = args.model or _tiny_model(Path(tmp))
        # Palm down 14 cm above the object's centre, yawed 30 degrees.
        hand = pose_from_rpy_deg([0.01, 0.02, 0.14], [180.0, 0.0, 30.0])
        with GraspViewer(model, port=0, hand_pose=hand) as viewer:
            if args.ghosts:
                viewer.show_ghosts(True)
            plan = viewer.last_plan
            driver = _browser(width, height)
            try:
                driver.get(viewer.url)
                WebDriverWait(driver, 90).until(
                    lambda d: (
                        d.find_elements(By.TAG_NAME, "canvas")
                        and d.find_elements(By.XPATH, "//label[normalize-space()='planned pose']")
                    )
                )
                time.sleep(4.0)  # software WebGL draws a frame in about a second
                _dismiss_notifications(driver)
                time.sleep(2.0)
                png = driver.get_screenshot_as_png()
            finally:
                driver.quit()
    image = Image.open(io.BytesIO(png)).convert("RGB")
    if np.asarray(image).std() < 10:
        sys.exit("the page came out blank")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    # 256 colours keep the page's flat colours and shading, at a fifth of the full PNG's size.
    image.quantize(colors=256, method=Image.Quantize.FASTOCTREE).save(args.out, optimize=True)
    print(
        f"{args.out}: {image.width}x{image.height}, {args.out.stat().st_size // 1024} KB; "
        f"plan {plan.status}, {plan.plan_us:.1f} us"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
