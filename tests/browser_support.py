"""What the browser tests share: launching headless Chromium, opening the console, reading the page.

The tests drive a real browser (Playwright + /usr/bin/chromium, software WebGL) against a
console on a loopback port. What the 3-D scene shows is judged from screenshot pixels: a WebGL
canvas cannot be read back.
"""

from __future__ import annotations

import contextlib
import io
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
from PIL import Image
from playwright.sync_api import Error as PlaywrightError
from playwright.sync_api import Page, expect
from viser import transforms as viser_tf

from console.app import ConsoleApp
from console.commands.console_bench import CHROMIUM, CHROMIUM_ARGS  # the one definition (the console benchmark's browsers)
from console.session import TickResult

VIEWPORT = {"width": 1400, "height": 850}
LOAD_TIMEOUT_MS = 90_000  # page, GUI and the first software-rendered WebGL frame


def open_console(browser: object, app: ConsoleApp, viewport: dict[str, int] = VIEWPORT) -> Page:
    """A new page with the console's GUI loaded."""
    page = browser.new_context(viewport=viewport).new_page()  # type: ignore[attr-defined]
    # Software WebGL draws about one frame a second here, and slower under CI load: Playwright's
    # actionability checks (stable, receives events) wait on those frames.
    page.set_default_timeout(60_000)
    page.goto(f"http://127.0.0.1:{app.server.get_port()}/", timeout=LOAD_TIMEOUT_MS)
    page.get_by_role("button", name="STOP ARM").wait_for(timeout=LOAD_TIMEOUT_MS)
    return page


def close_notifications(page: Page, text: str, appear_ms: int = 3_000) -> None:
    """Close the notifications containing `text` (the software-WebGL warning covers the scene)."""
    notes = page.locator(".mantine-Notification-root", has_text=text)
    if appear_ms > 0:  # (a Playwright timeout of 0 means none)
        with contextlib.suppress(PlaywrightError):
            notes.first.wait_for(timeout=appear_ms)
    # A click from script: the page may be too busy drawing for Playwright's actionability checks.
    notes.evaluate_all("nodes => nodes.forEach(n => n.querySelector('button')?.click())")
    with contextlib.suppress(PlaywrightError):
        expect(notes).to_have_count(0, timeout=5_000)


def row_input(page: Page, label: str) -> object:
    """The visible input of the GUI row labelled `label` (viser's labels are not tied to their inputs)."""
    return page.locator(
        f'xpath=//label[normalize-space(.)="{label}"]/ancestor::div[contains(@class, "mantine-Flex-root")][1]//input >> visible=true'
    )


def tab(page: Page, name: str) -> None:
    page.get_by_role("tab", name=name).click()


def screenshot(page: Page, path: Path | None = None) -> np.ndarray:
    """The page as RGB pixels, shape (height, width, 3)."""
    png = page.screenshot(path=str(path) if path else None, timeout=LOAD_TIMEOUT_MS)
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(np.int16)


def scene_area(page: Page, rgb: np.ndarray) -> np.ndarray:
    """The pixels of the 3-D view left of the GUI panel."""
    box = page.get_by_text("handover console", exact=True).first.bounding_box()
    right = int(box["x"]) - 40 if box else int(0.7 * rgb.shape[1])
    return rgb[:, :right]


def eroded(mask: np.ndarray, k: int) -> np.ndarray:
    """Pixels whose whole k x k neighbourhood is in `mask` (thin grid lines and text vanish)."""
    c = np.pad(mask.astype(np.int32).cumsum(0).cumsum(1), ((1, 0), (1, 0)))
    return (c[k:, k:] - c[:-k, k:] - c[k:, :-k] + c[:-k, :-k]) == k * k


def solid_pixels(rgb: np.ndarray) -> int:
    """Pixels inside solid patches darker than the floor: drawn meshes of any colour."""
    return int(eroded(rgb.max(axis=-1) <= 215, 9).sum())


def hue_deg(rgb: np.ndarray) -> np.ndarray:
    """Hue in degrees of RGB pixels (..., 3)."""
    r, g, b = (rgb[..., i].astype(float) for i in range(3))
    return np.degrees(np.arctan2(np.sqrt(3.0) * (g - b), 2.0 * r - g - b)) % 360.0


def saturated_pixels_of_hue(rgb: np.ndarray, color: tuple[int, int, int], tol_deg: float = 20.0) -> int:
    """Pixels of `rgb` (..., 3) that are clearly coloured with the hue of `color`."""
    hi, lo = rgb.max(axis=-1), rgb.min(axis=-1)
    saturated = (hi > 60) & (hi - lo > 0.45 * hi)
    diff = np.abs((hue_deg(rgb) - hue_deg(np.array(color)) + 180.0) % 360.0 - 180.0)
    return int((saturated & (diff < tol_deg)).sum())


def project(app: ConsoleApp, points: np.ndarray, width: int, height: int) -> np.ndarray:
    """Pixel (u, v) of world points (n, 3) as the clients' camera shows them, shape (n, 2)."""
    for client in app.server.get_clients().values():
        with contextlib.suppress(AssertionError):  # a camera the client has not reported yet
            cam = client.camera
            rotation = viser_tf.SO3(np.asarray(cam.wxyz)).as_matrix()  # OpenCV camera: +z ahead, +y down
            fov, position = float(cam.fov), np.asarray(cam.position)
            break
    else:
        raise AssertionError("no client reported its camera")
    p_cam = (np.asarray(points, dtype=float) - position) @ rotation
    focal = 0.5 * height / np.tan(0.5 * fov)
    return np.stack([0.5 * width + focal * p_cam[:, 0] / p_cam[:, 2], 0.5 * height + focal * p_cam[:, 1] / p_cam[:, 2]], axis=1)


@contextlib.contextmanager
def frozen_when(app: ConsoleApp, wanted: Callable[[TickResult], bool], timeout_s: float = 60.0) -> Iterator[TickResult]:
    """Hold the console loop right after the first tick for which `wanted(result)` is true.

    The scene then stays exactly as that tick drew it (a software-rendered screenshot takes
    seconds; a handover lasts about one), while the server still answers the page and the
    page's clicks still reach the console (`ConsoleApp.hold_ticks`).
    """
    hit = threading.Event()
    seen: list[TickResult] = []

    def listener(result: TickResult) -> None:
        try:
            ok = not hit.is_set() and wanted(result)
        except Exception:  # e.g. no camera reported yet: not this tick (and no error notification)
            ok = False
        if ok:
            seen.append(result)
            app.hold_ticks(True)  # from the next tick on (a listener must not block: it runs on viser's event loop)
            hit.set()

    app.tick_listeners.append(listener)
    try:
        assert hit.wait(timeout_s), "the console never reached the wanted state"
        yield seen[0]
    finally:
        app.hold_ticks(False)
        app.tick_listeners.remove(listener)


def giver_in_view(r: TickResult) -> bool:
    return r.giver_id is not None and len(r.bodies.get(r.giver_id, {})) >= 9


def mid_handover(r: TickResult) -> bool:
    e = r.estimate
    if e is None or e.state.value != "active" or not giver_in_view(r) or not 0.2 <= e.phase <= 0.8:
        return False
    otps = (e.static_otp, e.dynamic_otp, e.integrated_otp)
    return (
        all(p is not None and np.all(np.isfinite(p)) for p in otps) and float(np.linalg.norm(e.static_otp - e.dynamic_otp)) > 0.04
    )


def wait_for_scene(page: Page, timeout_s: float = 90.0) -> None:
    """Screenshots until Baxter is drawn (the first software WebGL frame and a fade-in take a while)."""
    deadline = time.monotonic() + timeout_s
    while solid_pixels(scene_area(page, screenshot(page))) < 5_000:
        assert time.monotonic() < deadline, f"the 3-D scene was not drawn within {timeout_s:.0f} s"
        page.wait_for_timeout(500)
    page.wait_for_timeout(1_000)  # the scene fades in
    close_notifications(page, "Software WebGL")  # it covers part of the scene


__all__ = [
    "CHROMIUM",
    "CHROMIUM_ARGS",
    "LOAD_TIMEOUT_MS",
    "VIEWPORT",
    "close_notifications",
    "eroded",
    "frozen_when",
    "giver_in_view",
    "hue_deg",
    "mid_handover",
    "open_console",
    "project",
    "row_input",
    "saturated_pixels_of_hue",
    "scene_area",
    "screenshot",
    "solid_pixels",
    "tab",
    "wait_for_scene",
]
