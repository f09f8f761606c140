"""The console in a real browser: what is drawn, the Record -> Train -> Use workflow, two clients.

One console (simulated givers, collision meshes) and one headless Chromium serve the whole
module; the tests click through the page with Playwright and check the result on the page,
on disk and in the app. What the 3-D scene shows is judged from screenshot pixels: a WebGL
canvas cannot be read back.

`HANDOVER_UPDATE_SCREENSHOT=1` also rewrites `docs/console.png` (the README image) from a
console with Baxter's visual meshes.
"""

from __future__ import annotations

import contextlib
import functools
import itertools
import os
import re
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, free_port

playwright_api = pytest.importorskip("playwright.sync_api")
if not Path("/usr/bin/chromium").exists():
    pytest.skip("the browser tests need /usr/bin/chromium (.ci/run installs it)", allow_module_level=True)


from browser_support import (  # noqa: E402
    CHROMIUM,
    CHROMIUM_ARGS,
    LOAD_TIMEOUT_MS,
    VIEWPORT,
    close_notifications,
    eroded,
    frozen_when,
    giver_in_view,
    mid_handover,
    open_console,
    project,
    row_input,
    saturated_pixels_of_hue,
    scene_area,
    screenshot,
    tab,
    wait_for_scene,
)

from console.app import ConsoleApp  # noqa: E402
from console.scene import LAYER_LABELS  # noqa: E402
from console.session import TickResult  # noqa: E402
from console.sources.frame_sources import SimulatedSource  # noqa: E402
from estimators.io.model_folder import load_model  # noqa: E402
from estimators.io.recordings import read_recording  # noqa: E402
from robot.kinematics import ArmKinematics  # noqa: E402

expect = playwright_api.expect
Page = playwright_api.Page

OTHER_VIEWPORT = {"width": 800, "height": 600}
README_VIEWPORT = {"width": 1600, "height": 900}
GIVER_RGB = (230, 60, 60)
OTP_RGB = {"static": (40, 110, 255), "dynamic": (255, 140, 0), "integrated": (20, 190, 60)}
LABEL_W_PX, LABEL_H_PX = 95, 16  # an OTP label's drawn box, about
MARKER_GAP_PX = 14
BODY_JOINTS = ("head", "neck", "torso", "left_hip", "right_hip")
ARM_FRAMES = ("upper_shoulder", "upper_elbow", "upper_forearm", "wrist", "gripper")
ARM_CLEAR_PX = 22  # markers this near the projected arm may be hidden by it
UPDATE_SCREENSHOT = os.environ.get("HANDOVER_UPDATE_SCREENSHOT") == "1"


# ---------------------------------------------------------------------- fixtures


def _console(tmp: Path, light: bool, default_model: bool = False) -> ConsoleApp:
    """A console on the simulated givers: with the shipped model, or (`default_model`) the one `handover console` picks."""
    app = ConsoleApp(
        SimulatedSource(seed=0), None if default_model else load_model(), port=free_port(), light=light,
        recordings_dir=tmp / "recordings", models_dir=tmp / "models",
    )  # fmt: skip
    app.start()
    return app


@pytest.fixture(scope="module")
def folders(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """A scratch folder; XDG_DATA_HOME points into it so nothing touches the real home."""
    tmp = tmp_path_factory.mktemp("console_browser")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("XDG_DATA_HOME", str(tmp / "xdg"))
        yield tmp


@pytest.fixture(scope="module")
def app(folders: Path) -> Iterator[ConsoleApp]:
    console = _console(folders, light=True)
    try:
        yield console
    finally:
        console.close()


@pytest.fixture(scope="module")
def page(browser: object, app: ConsoleApp) -> Iterator[Page]:
    """The operator's page, with the 3-D scene drawn."""
    p = open_console(browser, app)
    wait_for_scene(p)
    yield p
    p.context.close()


@pytest.fixture(scope="module")
def other_page(playwright: object, app: ConsoleApp) -> Iterator[Page]:
    """A second client: another operator's browser, smaller.

    Its own browser process: one software GPU process drawing both pages stalls them for
    tens of seconds. (Its 3-D canvas cannot simply be hidden: the viser client applies the
    server's messages from its render loop.)
    """
    b = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)  # type: ignore[attr-defined]
    try:
        p = open_console(b, app, OTHER_VIEWPORT)
        p.screenshot(timeout=LOAD_TIMEOUT_MS)  # waits out the first (slow) WebGL frame
        yield p
    finally:
        b.close()


# ---------------------------------------------------------------------- page helpers


def _bold_status(page: Page, prefix: str, name: str) -> object:
    """The visible markdown paragraph reading `prefix **name** …`."""
    return (
        page.locator("p >> visible=true")
        .filter(has_text=re.compile(rf"^\s*{re.escape(prefix)}\s*{re.escape(name)}(?!\w)"))
        .filter(has=page.locator("strong", has_text=name))
    )


@contextlib.contextmanager
def paused_rendering(page: Page) -> Iterator[None]:
    """Freeze the page (no script, no drawing; messages wait) and wake it up again."""
    cdp = page.context.new_cdp_session(page)
    cdp.send("Page.enable")
    cdp.send("Page.setWebLifecycleState", {"state": "frozen"})
    try:
        yield
    finally:
        cdp.send("Page.setWebLifecycleState", {"state": "active"})
        cdp.detach()


def robot_blob_pixels(rgb: np.ndarray) -> int:
    """Pixels inside solid patches of shaded light gray: Baxter's collision meshes (light mode)."""
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    spread = np.maximum(np.maximum(abs(r - g), abs(g - b)), abs(r - b))
    gray = (spread < 14) & (r >= 140) & (r <= 215)  # lit mesh faces; the white floor and shadow are lighter
    return int(eroded(gray, 9).sum())


def near_color_pixels(rgb: np.ndarray, color: tuple[int, int, int], tol: int = 40) -> int:
    return int(np.all(np.abs(rgb - np.array(color)) < tol, axis=-1).sum())


def marker_pixels(rgb: np.ndarray, uv: np.ndarray, color: tuple[int, int, int], radius: int = 7) -> int:
    """Pixels of the marker colour's hue within `radius` of the projected point `uv`."""
    u, v = int(round(uv[0])), int(round(uv[1]))
    patch = rgb[max(0, v - radius) : v + radius + 1, max(0, u - radius) : u + radius + 1]
    return saturated_pixels_of_hue(patch, color) if patch.size else 0


def _markers_apart(r: TickResult) -> bool:
    """Well into a handover, static and dynamic OTP at least 5 cm apart (the integrated lies between them).

    With the synthetic-givers model the three estimates agree within a few cm (the markers then
    overlap, as they should); the picture needs a moment where at least two are told apart.
    """
    if not mid_handover(r) or r.estimate is None or r.estimate.phase < 0.25:
        return False
    e = r.estimate
    return float(np.linalg.norm(np.asarray(e.static_otp) - np.asarray(e.dynamic_otp))) > 0.05


@functools.cache
def _arm_chain(arm: str) -> tuple[ArmKinematics, ...]:
    """Kinematics of points along the simulated arm, shoulder to gripper."""
    return tuple(ArmKinematics(arm, tip_frame=f"{arm}_{f}") for f in ARM_FRAMES)  # type: ignore[arg-type]


def _distance_to_polyline(point: np.ndarray, line: np.ndarray) -> float:
    """Distance (px) of a 2-D point to the polyline through `line` (k, 2)."""
    best = float("inf")
    for a, b in itertools.pairwise(line):
        ab = b - a
        t = float(np.clip(np.dot(point - a, ab) / max(float(np.dot(ab, ab)), 1e-9), 0.0, 1.0))
        best = min(best, float(np.linalg.norm(point - (a + t * ab))))
    return best


def legible_markers(
    console: ConsoleApp,
    width: int,
    height: int,
    scene_right: int,
    also: Callable[[TickResult], bool] = mid_handover,
    for_readme: bool = False,
) -> Callable[[TickResult], bool]:
    """A tick predicate: `also`, and in the clients' view each OTP marker is inside the 3-D area,
    `MARKER_GAP_PX` from the others, clear of the simulated arm and of the other markers' labels (and with
    `for_readme`, the labels clear of each other and the giver right of the markers, not
    in front of Baxter)."""

    def wanted(r: TickResult) -> bool:
        if not also(r) or r.estimate is None:
            return False
        e = r.estimate
        otps = [np.asarray(e.static_otp), np.asarray(e.dynamic_otp), np.asarray(e.integrated_otp)]
        kinds = ("static", "dynamic", "integrated")
        slots = dict(console.scene.label_slot)  # set by this tick's drawing
        anchors = [p + np.array([0.0, 0.0, slots[k][1]]) for p, k in zip(otps, kinds)]
        uv = project(console, np.array(otps + anchors), width, height)
        marker = uv[:3]
        boxes = [_label_box(slots[k][0], a) for k, a in zip(kinds, uv[3:])]
        arm = project(console, np.array([k.position(r.arm_q) for k in _arm_chain(console.session.kin.arm)]), width, height)
        if any(_distance_to_polyline(m, arm) < ARM_CLEAR_PX for m in marker):
            return False  # possibly behind the simulated arm
        if for_readme:  # the giver's body (not the reaching arm) right of the markers, clear of Baxter
            joints = r.bodies.get(r.giver_id, {}) if r.giver_id is not None else {}
            body = [joints[n] for n in BODY_JOINTS if n in joints]
            if len(body) < 3 or project(console, np.array(body), width, height)[:, 0].min() < marker[:, 0].max():
                return False
        for i in range(3):
            if not (10 <= marker[i][0] < scene_right - 10 and 10 <= marker[i][1] < height - 10):
                return False
            for j in range(3):
                if i == j:
                    continue
                if np.linalg.norm(marker[i] - marker[j]) < MARKER_GAP_PX and not (for_readme and 2 in (i, j)):
                    return False  # (for the README the integrated marker may overlap the others: it lies between them)
                x0, y0, x1, y1 = boxes[j]
                if x0 - 6 <= marker[i][0] <= x1 + 6 and y0 - 6 <= marker[i][1] <= y1 + 6:
                    return False  # under marker j's label
                if for_readme and min(boxes[i][2], x1) > max(boxes[i][0], x0) and min(boxes[i][3], y1) > max(boxes[i][1], y0):
                    return False  # the labels of markers near each other would touch
        return True

    return wanted


def _label_box(anchor: str, uv: np.ndarray) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1) in pixels of a label anchored at `uv` ("bottom-left": up and right of it, ...)."""
    vertical, horizontal = anchor.split("-")
    x0 = uv[0] if horizontal == "left" else uv[0] - LABEL_W_PX
    y0 = uv[1] - LABEL_H_PX if vertical == "bottom" else uv[1]
    return (float(x0), float(y0), float(x0 + LABEL_W_PX), float(y0 + LABEL_H_PX))


def _toggle_layer(app: ConsoleApp, page: Page, layer: str, visible: bool) -> None:
    """Tick or untick a layer's box in the legend, as an operator would, until the console has it."""
    box = row_input(page, LAYER_LABELS[layer])
    if visible:
        box.check()
    else:
        box.uncheck()
    deadline = time.monotonic() + 10
    while app.scene.layer_visible(layer) is not visible:
        assert time.monotonic() < deadline, f"the {layer} toggle did not reach the console"
        time.sleep(0.05)


# ---------------------------------------------------------------------- tests
def test_scene_draws_baxter_and_the_giver(app: ConsoleApp, page: Page, tmp_path: Path) -> None:
    tab(page, "Live")
    # The translucent 2-sigma ellipsoids (the static OTP's is half a metre across) tint whatever
    # lies behind them: the operator's layer toggle hides them while Baxter's gray is counted.
    _toggle_layer(app, page, "ellipsoids", visible=False)
    with frozen_when(app, giver_in_view) as tick:
        # The page has the frozen tick once its read-out shows it.
        expect(row_input(page, "People / giver")).to_have_value(f"{len(tick.bodies)} / {tick.giver_id}", timeout=60_000)
        # The scene is still while frozen; a software renderer on a busy machine may take a
        # while to draw Baxter's meshes (they arrive after the first frames).
        deadline = time.monotonic() + 45
        while True:
            page.wait_for_timeout(500)
            rgb = scene_area(page, screenshot(page, tmp_path / "scene.png"))
            robot = robot_blob_pixels(rgb)
            if robot >= 5_000 or time.monotonic() > deadline:
                break
    _toggle_layer(app, page, "ellipsoids", visible=True)  # shown again for the tests that follow
    red = near_color_pixels(rgb, GIVER_RGB)
    assert robot >= 5_000, f"Baxter's light-gray meshes not drawn: {robot} px of solid gray (the view: {tmp_path / 'scene.png'})"
    assert red >= 150, f"the giver's red skeleton not drawn: {red} px near {GIVER_RGB}"


def test_gui_error_is_a_notification_to_that_client(app: ConsoleApp, page: Page, other_page: Page) -> None:
    assert len(app.train.chosen_recordings()) < 3
    tab(page, "Train")
    page.get_by_role("button", name="Train", exact=True).click()
    note = page.locator(".mantine-Notification-root", has_text="needs at least 3")
    expect(note).to_be_visible(timeout=15_000)
    expect(note).to_contain_text("Action failed")
    other_page.wait_for_timeout(1_000)
    assert other_page.locator(".mantine-Notification-root", has_text="needs at least 3").count() == 0, (
        "the error went to the other client too"
    )
    close_notifications(page, "needs at least 3")


def test_record_train_and_use_the_new_model(app: ConsoleApp, page: Page, other_page: Page, folders: Path) -> None:
    recording, model = "browser_demo", "browser_model"
    watcher = other_page  # a second operator, connected before the recording exists
    tab(watcher, "Record")
    expect(watcher.get_by_text("No recordings yet.")).to_be_visible()

    # Record: a named recording of a few seconds with the giver in view.
    tab(page, "Record")
    row_input(page, "Name").fill(recording)
    expect(row_input(watcher, "Name")).to_have_value(recording)  # the value reached the server
    deadline = time.monotonic() + 60
    while not giver_in_view(app.last_result):
        assert time.monotonic() < deadline, "no simulated giver came into view"
        time.sleep(0.1)
    page.get_by_role("button", name="Start", exact=True).click()
    expect(_bold_status(page, "Recording", recording)).to_be_visible(timeout=10_000)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and (app.record.recorder.n_rows < 60 or app.record.recorder.elapsed < 3.0):
        page.wait_for_timeout(250)
    page.get_by_role("button", name="Stop", exact=True).click()
    expect(_bold_status(page, "Saved", recording)).to_be_visible(timeout=15_000)
    path = folders / "recordings" / f"{recording}.csv"
    assert path.is_file()
    rec = read_recording(path)
    assert rec.n_rows >= 30 and rec.arm_trajectory() is not None

    # The other client sees it in its list of recordings.
    expect(watcher.get_by_role("cell", name=recording, exact=True)).to_be_visible(timeout=10_000)
    watcher.goto("about:blank")  # its WebGL rendering would slow the training below

    # Train on it plus the shipped demonstrations, then switch the engine to the result.
    tab(page, "Train")
    row_input(page, "Include shipped demonstrations (25)").check()
    row_input(page, "Model name").fill(model)
    page.wait_for_timeout(300)
    page.get_by_role("button", name="Train", exact=True).click()
    expect(page.get_by_text(re.compile(r"Training on 26 recordings|\(\d+ %\)"))).to_be_visible(timeout=15_000)
    with paused_rendering(page):  # the software renderer would take a CPU from the training
        deadline = time.monotonic() + 150
        while app.train.job is None or not app.train.job.done:
            assert time.monotonic() < deadline, "training did not finish in 150 s"
            time.sleep(0.5)
    assert app.train.job.error is None, f"training failed: {app.train.job.error}"
    assert app.train.job.result is not None and app.train.job.result.n_recordings == 26
    expect(_bold_status(page, "Saved", model)).to_be_visible(timeout=15_000)
    use_new = page.get_by_role("button", name="Use the new model")
    expect(use_new).to_be_enabled(timeout=10_000)
    use_new.click()
    expect(_bold_status(page, "In use:", model)).to_be_visible(timeout=15_000)
    assert app.session.model.name == model
    saved = [p for p in (folders / "models").iterdir() if p.is_dir() and p.name.startswith(f"{model}-")]
    assert len(saved) == 1 and (saved[0] / "model.json").is_file(), f"model folder: {saved}"
    assert load_model(saved[0]).name == model

    # And back to the shipped model, picked from the list.
    shipped = load_model().name
    row_input(page, "Models").click()
    page.get_by_role("option", name=re.compile(rf"^{re.escape(shipped)} \d{{4}}-")).click()  # its name, then its date
    page.get_by_role("button", name="Use the selected model").click()
    expect(_bold_status(page, "In use:", shipped)).to_be_visible(timeout=15_000)
    assert app.session.model.name == shipped


def _shoot_mid_handover(
    console: ConsoleApp,
    p: Page,
    out: Path,
    also: Callable[[TickResult], bool] = mid_handover,
    for_readme: bool = False,
    attempts: int = 4,
) -> None:
    """Freeze `console` mid-handover, screenshot `p` to `out`, and check that the three OTP
    markers show where they project and that the giver's skeleton is drawn.

    A marker can be hidden behind Baxter's arm from this view: then the next handover is tried.
    """
    tab(p, "Live")
    size = p.viewport_size or VIEWPORT
    box = p.get_by_text("handover console", exact=True).first.bounding_box()
    wanted = legible_markers(
        console, size["width"], size["height"], int(box["x"]) - 40 if box else size["width"], also, for_readme
    )
    failures: list[str] = []
    for _ in range(attempts):
        with frozen_when(console, wanted, timeout_s=300.0 if for_readme else 120.0) as tick:
            # The page has drawn the frozen tick once its read-outs show it (a slow client lags behind).
            expect(row_input(p, "Handover")).to_have_value(re.compile(r"^active"), timeout=90_000)
            e = tick.estimate
            assert e is not None
            expect(row_input(p, "Phase / lambda")).to_have_value(f"{e.phase:.2f} / {e.lam:.2f}", timeout=90_000)
            p.wait_for_timeout(1_000)
            close_notifications(p, "Software WebGL", appear_ms=0)
            rgb = screenshot(p, out)
        assert out.is_file() and out.stat().st_size > 10_000
        assert near_color_pixels(scene_area(p, rgb), GIVER_RGB) >= 150, "the giver's skeleton is not drawn"
        otps = {"static": e.static_otp, "dynamic": e.dynamic_otp, "integrated": e.integrated_otp}
        uv = project(console, np.array([otps[k] for k in OTP_RGB]), rgb.shape[1], rgb.shape[0])
        found = {kind: marker_pixels(rgb, uv[i], color) for i, (kind, color) in enumerate(OTP_RGB.items())}
        # A marker within MARKER_GAP_PX of another may be covered by it (the estimates agree).
        apart = [all(np.linalg.norm(uv[i] - uv[j]) >= MARKER_GAP_PX for j in range(3) if j != i) for i in range(3)]
        if all(n >= 4 or not ok for n, ok in zip(found.values(), apart)) and sum(n >= 4 for n in found.values()) >= 2:
            return
        failures.append(f"phase {e.phase:.2f}: {found} px of their colour at {uv.round().astype(int).tolist()}")
        # Wait for the next handover (this one's legible ticks would show the same occlusion).
        deadline = time.monotonic() + 30
        while (
            console.last_result.estimate is not None
            and console.last_result.estimate.state.value == "active"
            and time.monotonic() < deadline
        ):
            time.sleep(0.1)
    raise AssertionError("OTP markers not drawn where they project: " + "; ".join(failures))


def test_screenshot_mid_handover(app: ConsoleApp, browser: object, page: Page, folders: Path, tmp_path: Path) -> None:
    """A screenshot with Baxter, the giver and the three OTP markers; on request also the README image."""
    _shoot_mid_handover(app, page, tmp_path / "console.png")
    if not UPDATE_SCREENSHOT:
        return
    # The README image: Baxter's visual meshes and the shipped model, from a fresh console
    # (the first page leaves, so the software renderer draws one page only).
    page.goto("about:blank")
    readme_app = _console(folders / "readme", light=False, default_model=True)
    try:
        p = open_console(browser, readme_app, README_VIEWPORT)
        wait_for_scene(p, timeout_s=150.0)
        _shoot_mid_handover(readme_app, p, REPO / "docs" / "console.png", _markers_apart, for_readme=True)
        p.context.close()
    finally:
        readme_app.close()
