"""The console as an operator uses it, in a real browser (Playwright + headless Chromium).

Legend and layer toggles (judged from screenshot pixels), labels of coinciding OTP markers,
scrubbing a replay, a choice kept through a panel refresh before its tick, recording on intent (one file per handover), the fair training comparison,
and the access token of a console bound beyond loopback. All traffic goes to 127.0.0.1.
"""

from __future__ import annotations

import re
import shutil
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from conftest import DEMOS, KINECT_STUDY, free_port

playwright_api = pytest.importorskip("playwright.sync_api")
if not Path("/usr/bin/chromium").exists():
    pytest.skip("the browser tests need /usr/bin/chromium (.ci/run installs it)", allow_module_level=True)

import websockets  # noqa: E402
import websockets.sync.client  # noqa: E402
from browser_support import (  # noqa: E402
    LOAD_TIMEOUT_MS,
    VIEWPORT,
    close_notifications,
    frozen_when,
    mid_handover,
    open_console,
    project,
    row_input,
    scene_area,
    screenshot,
    tab,
    wait_for_scene,
)

from console.app import ConsoleApp  # noqa: E402
from console.scene import LAYER_LABELS, LAYERS, OTP_KINDS  # noqa: E402
from console.session import TickResult  # noqa: E402
from console.sources.frame_sources import SimulatedSource, replay_source  # noqa: E402
from estimators.geometry.frames import frames_of  # noqa: E402
from estimators.io.model_folder import load_model  # noqa: E402
from estimators.io.recordings import list_recordings, read_otp_table, read_recording  # noqa: E402

expect = playwright_api.expect
Page = playwright_api.Page
STUDY = KINECT_STUDY / "subject01_collaborative.csv"
CHANGED_PX = 40  # a toggled layer changes at least this many pixels of the 3-D view
PIXEL_DIFF = 12  # a pixel counts as changed when a channel moved by more than this


# ---------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def folders(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    tmp = tmp_path_factory.mktemp("console_operator")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("XDG_DATA_HOME", str(tmp / "xdg"))
        yield tmp


@pytest.fixture(scope="module")
def app(folders: Path) -> Iterator[ConsoleApp]:
    """The console on its defaults: simulated givers and the model chosen for them."""
    console = ConsoleApp(
        SimulatedSource(seed=0),
        None,
        port=free_port(),
        light=True,
        recordings_dir=folders / "recordings",
        models_dir=folders / "models",
    )
    console.start()
    try:
        yield console
    finally:
        console.close()


_OPEN_PAGES: list[Page] = []


@pytest.fixture(scope="module")
def page(browser: object, app: ConsoleApp) -> Iterator[Page]:
    p = open_console(browser, app)
    wait_for_scene(p)
    _OPEN_PAGES.append(p)
    yield p
    p.context.close()


def _blank_the_operator_page() -> None:
    """One software GPU process drawing two consoles stalls both: the module's page goes blank."""
    for p in _OPEN_PAGES:
        p.goto("about:blank")


def _changed_pixels(a: np.ndarray, b: np.ndarray) -> int:
    return int((np.abs(a - b).max(axis=-1) > PIXEL_DIFF).sum())


def _checkbox(page: Page, label: str) -> object:
    return row_input(page, label)


def _everything_drawn(r: TickResult) -> bool:
    """Mid-handover, with the giver frame, both paths and the uncertainty ellipsoids to draw."""
    e = r.estimate
    return (
        mid_handover(r)
        and e is not None
        and e.giver_frame is not None
        and e.hand_path is not None
        and len(e.hand_path) > 1
        and r.planned_gripper_path is not None
        and e.integrated_cov is not None
    )


# ---------------------------------------------------------------------- legend and layers
def test_legend_and_each_layer_toggle_changes_the_drawing(app: ConsoleApp, page: Page) -> None:
    legend = page.locator(".handover-legend")
    expect(legend).to_have_count(len(LAYERS))
    for kind in OTP_KINDS:
        expect(page.locator('.handover-legend[data-layer="otp"]')).to_contain_text(kind)
    expect(page.locator('.handover-legend[data-layer="skeletons"]')).to_contain_text("giver")

    tab(page, "Live")
    with frozen_when(app, _everything_drawn, timeout_s=120.0):
        page.wait_for_timeout(1_500)
        close_notifications(page, "Software WebGL", appear_ms=0)
        for layer in LAYERS:
            box = _checkbox(page, LAYER_LABELS[layer])
            before = scene_area(page, screenshot(page))
            box.uncheck()
            deadline = time.monotonic() + 10
            while app.scene.layer_visible(layer):
                assert time.monotonic() < deadline, f"{layer}: the click did not reach the console"
                time.sleep(0.05)
            page.wait_for_timeout(1_200)
            hidden = scene_area(page, screenshot(page))
            box.check()
            page.wait_for_timeout(1_200)
            shown = scene_area(page, screenshot(page))
            off, on = _changed_pixels(before, hidden), _changed_pixels(hidden, shown)
            assert off >= CHANGED_PX and on >= CHANGED_PX, f"{layer}: {off} px changed when hidden, {on} px when shown again"
            assert app.scene.layer_visible(layer)


def test_labels_of_coinciding_markers_do_not_overlap(app: ConsoleApp, page: Page) -> None:
    """The three OTP markers put on one point: each label's drawn box (from pixels) is apart."""
    tab(page, "Live")
    with frozen_when(app, mid_handover, timeout_s=120.0) as tick:
        assert tick.estimate is not None
        point = tuple(float(v) for v in tick.estimate.integrated_otp)  # type: ignore[union-attr]
        for kind in OTP_KINDS:
            app.scene._markers[kind].position = point
            app.scene._markers[kind].visible = True
        app.scene._clamp_label.visible = False
        quiet = ("ellipsoids", "paths", "giver_frame")  # translucent ellipsoids flicker in draw order between frames
        for layer in quiet:
            app.scene.set_layer(layer, False)

        def only(kinds: tuple[str, ...]) -> np.ndarray:
            for k in OTP_KINDS:
                app.scene.labels[k].visible = k in kinds
            page.wait_for_timeout(1_500)
            return scene_area(page, screenshot(page))

        close_notifications(page, "Software WebGL", appear_ms=0)
        size = page.viewport_size or VIEWPORT
        u, v = (int(round(c)) for c in project(app, np.array([point]), size["width"], size["height"])[0])
        # Only the labels' neighbourhood is compared (a label is ~100 x 16 px at its marker).
        x0, y0 = max(0, u - 170), max(0, v - 70)
        boxes = {}
        for kind in OTP_KINDS:
            before = only(())[y0 : v + 70, x0 : u + 170]
            single = only((kind,))[y0 : v + 70, x0 : u + 170]
            after = only(())[y0 : v + 70, x0 : u + 170]
            # Changed against both label-less pictures; what flickers between those two (software
            # rendering under load) is not the label.
            diff = (
                (np.abs(single - before).max(axis=-1) > 40)
                & (np.abs(single - after).max(axis=-1) > 40)
                & ~(np.abs(after - before).max(axis=-1) > 40)
            )
            ys, xs = np.nonzero(diff)
            assert len(xs) > 50, f"{kind} label not drawn near its marker ({len(xs)} px)"
            boxes[kind] = (x0 + xs.min(), y0 + ys.min(), x0 + xs.max(), y0 + ys.max())
            assert xs.max() - xs.min() < 200 and ys.max() - ys.min() < 40, f"{kind}: {boxes[kind]} is not one label"
        for k in OTP_KINDS:
            app.scene.labels[k].visible = True
        for layer in quiet:
            app.scene.set_layer(layer, True)
    for i, a in enumerate(OTP_KINDS):
        for b in OTP_KINDS[i + 1 :]:
            (ax0, ay0, ax1, ay1), (bx0, by0, bx1, by1) = boxes[a], boxes[b]
            overlap_x = min(ax1, bx1) - max(ax0, bx0)
            overlap_y = min(ay1, by1) - max(ay0, by0)
            assert overlap_x <= 1 or overlap_y <= 1, f"labels {a} {boxes[a]} and {b} {boxes[b]} overlap"


# ---------------------------------------------------------------------- replay
def test_scrubbing_the_replay_moves_time_and_hand(app: ConsoleApp, page: Page) -> None:
    tab(page, "Live")
    row_input(page, "Source").click()
    page.get_by_role("option", name="replay a recording").click()
    row_input(page, "Recording").click()
    page.get_by_role("option", name=f"{STUDY.stem} (Kinect study)").click()
    page.get_by_role("button", name="Use this source").click()
    expect(page.locator(".handover-recording", has_text=STUDY.stem)).to_be_visible(timeout=15_000)
    assert page.locator(".handover-recording").get_attribute("title") == str(STUDY.parent)  # the folder, on hover
    n_otp = len(read_otp_table(STUDY.with_name(f"{STUDY.stem}_otp.csv"))[0])
    expect(page.locator(".handover-timeline line.otp")).to_have_count(n_otp, timeout=10_000)
    page.get_by_role("button", name="Pause").click()
    page.wait_for_timeout(500)

    rec = read_recording(STUDY)
    frames = list(frames_of(rec, rec.meta.sensor_pose or app.session.sensor_pose))
    t0 = frames[0].t
    times = np.array([f.t - t0 for f in frames])
    raw = np.array([f.joints.get("right_hand", np.full(3, np.nan)) for f in frames])

    def steady(t: float) -> bool:  # the real stream glitches; compare where the hand rests
        window = raw[(times > t - 0.7) & (times <= t)]
        return len(window) > 10 and bool(np.all(np.isfinite(window))) and float(np.ptp(window, axis=0).max()) < 0.03

    rests = [t for t in np.arange(5.0, 60.0, 0.5) if steady(t)]
    first = rests[0]
    second = next(t for t in rests if np.linalg.norm(raw[times <= t][-1] - raw[times <= first][-1]) > 0.15)
    hands = []
    for target in (second, first):  # backwards too
        time_box = row_input(page, "Time (s)")
        time_box.fill(f"{target:g}")
        time_box.press("Enter")
        expect(page.get_by_text(re.compile(rf"paused {target:.1f} / "))).to_be_visible(timeout=15_000)
        page.wait_for_timeout(1_000)  # a few ticks after the jump: its frames are in
        hand = app.last_result.bodies.get(1, {}).get("right_hand")
        assert hand is not None, "no hand after the scrub"
        expected = next(f for f in reversed(frames) if f.t - t0 <= target + 1e-6).joints["right_hand"]
        assert np.linalg.norm(hand - expected) < 0.05, f"at {target} s the hand is {hand}, the recording's {expected}"
        hands.append(hand)
    assert np.linalg.norm(hands[0] - hands[1]) > 0.05, "scrubbing did not move the hand"


# ---------------------------------------------------------------------- recording
def test_recording_on_intent_gives_one_file_per_handover(app: ConsoleApp, page: Page, folders: Path) -> None:
    tab(page, "Live")
    row_input(page, "Source").click()
    page.get_by_role("option", name="simulated givers").click()
    page.get_by_role("button", name="Use this source").click()
    expect(page.get_by_text("Now: simulated givers")).to_be_visible(timeout=15_000)
    tab(page, "Record")
    folder = folders / "recordings"
    before = set(list_recordings(folder)) if folder.is_dir() else set()
    starts = app.session.starts_total
    _checkbox(page, "Start on handover intent").check()
    deadline = time.monotonic() + 150
    while len(app.record.saved_names) < 3:
        assert time.monotonic() < deadline, f"3 handovers not recorded in 150 s: {app.record.saved_names}"
        time.sleep(0.5)
    _checkbox(page, "Start on handover intent").uncheck()
    if app.record.recorder.recording:
        page.get_by_role("button", name="Discard").click()
    app.record.recorder.wait_saved(10)
    new = sorted(set(list_recordings(folder)) - before)
    assert app.record.saved_names[:3] == ["take", "take-2", "take-3"] and {p.stem for p in new} >= {"take", "take-2", "take-3"}, (
        app.record.saved_names,
        new,
    )
    new = [folder / f"{n}.csv" for n in app.record.saved_names[:3]]
    assert app.session.starts_total - starts >= 3 and app.loop_errors == 0
    for path in new[:3]:
        rec = read_recording(path)
        assert rec.n_rows >= 20 and rec.arm_trajectory() is not None
    expect(page.locator(".mantine-Notification-root", has_text="Console loop error")).to_have_count(0)


# ---------------------------------------------------------------------- set-up
def test_the_engine_input_is_chosen_in_the_set_up_tab(app: ConsoleApp, page: Page) -> None:
    tab(page, "Set-up")
    expect(row_input(page, "Engine input")).to_have_value("cleaned")  # the console's default
    engine = app.session.engine
    try:
        row_input(page, "Engine input").click()
        page.get_by_role("option", name="tracked").click()
        deadline = time.monotonic() + 30
        while app.session.engine_input != "tracked":
            assert time.monotonic() < deadline, "the choice did not reach the session"
            time.sleep(0.1)
        assert app.session.engine is not engine  # started afresh on the new input
        expect(row_input(page, "Engine input")).to_have_value("tracked")
    finally:
        app.session.set_engine_input("cleaned")
    expect(row_input(page, "Engine input")).to_have_value("cleaned")  # the panel follows the session (each tick)


def test_a_choice_survives_a_panel_refresh_before_the_tick_applies_it(app: ConsoleApp, page: Page) -> None:
    # The race CI found on 077fe0d: the panels write some widgets from the session on every tick,
    # and one that came between the browser's choice and the tick applying it turned the choice
    # back. Here the ticks hold their commands until such a write has happened.
    tab(page, "Set-up")
    dropdown = app.setup.engine_input
    commands = app._commands
    apply = commands.apply
    release = threading.Event()
    # An instance attribute over the method: the ticks run no command until the test releases them.
    commands.apply = lambda: apply() if release.is_set() else 0
    try:
        row_input(page, "Engine input").click()
        page.get_by_role("option", name="tracked").click()
        deadline = time.monotonic() + 30
        while dropdown.value != "tracked":
            assert time.monotonic() < deadline, "the browser's choice did not reach the server"
            time.sleep(0.05)
        written = threading.Event()

        def refresh_writes_back() -> None:  # on viser's event loop, as a tick's refresh writes it
            dropdown.value = "cleaned"
            written.set()

        app.server.get_event_loop().call_soon_threadsafe(refresh_writes_back)
        assert written.wait(10)
        assert app.session.engine_input == "cleaned"  # nothing applied yet
        release.set()
        deadline = time.monotonic() + 30
        while app.session.engine_input != "tracked":
            assert time.monotonic() < deadline, "the operator's choice was lost to the refresh"
            time.sleep(0.1)
        expect(row_input(page, "Engine input")).to_have_value("tracked")  # the panel follows the session
    finally:
        del commands.apply  # the class's method again
        app.session.set_engine_input("cleaned")
    expect(row_input(page, "Engine input")).to_have_value("cleaned")


# ---------------------------------------------------------------------- training comparison
def test_training_compares_both_models_under_the_same_protocol(browser: object, folders: Path) -> None:
    mine = folders / "compare" / "recordings"
    mine.mkdir(parents=True)
    for p in sorted(DEMOS.glob("demo_*.csv"))[:6]:
        shutil.copy(p, mine / p.name)
    _blank_the_operator_page()
    console = ConsoleApp(
        replay_source(DEMOS / "demo_01.csv", load_model().sensor_pose),
        None,
        port=free_port(),
        light=True,
        recordings_dir=mine,
        models_dir=folders / "compare" / "models",
    )
    console.start()
    try:
        p = open_console(browser, console)
        tab(p, "Train")
        expect(row_input(p, "Models")).to_have_value(re.compile(r"^shipped .*\u2190 in use$"))  # the list marks the model in use
        row_input(p, "Model name").fill("fair")
        p.wait_for_timeout(300)
        p.get_by_role("button", name="Train", exact=True).click()
        deadline = time.monotonic() + 180
        while console.train.job is None or not console.train.job.done:
            assert time.monotonic() < deadline, "training did not finish in 180 s"
            time.sleep(0.5)
        result = console.train.job.result
        assert console.train.job.error is None and result is not None
        protocol = p.get_by_text(re.compile(r"Both models scored the same way: leave-one-out over the same 6 recordings"))
        expect(protocol).to_be_visible(timeout=15_000)
        table = p.locator("table >> visible=true").filter(has_text="integrated")
        expect(table.get_by_role("cell", name="new: fair", exact=True).first).to_be_visible()
        expect(table.get_by_role("cell", name=f"current: {load_model().name}", exact=True).first).to_be_visible()
        assert result.current_in_sample == 6 and result.n_scored == 6
        # Both rows are leave-one-out: the current model's errors are of the same order as the new one's
        # (in-sample it looked three times better).
        new, cur = result.new_rows[0].median_error_m, result.current_rows[0].median_error_m
        assert all(np.isfinite(new)) and all(np.isfinite(cur))
        assert 0.33 < cur[0] / new[0] < 3.0, (new, cur)
        p.context.close()
    finally:
        console.close()


# ---------------------------------------------------------------------- access token
def test_console_on_all_interfaces_needs_its_token(browser: object, folders: Path) -> None:
    """Bound to 0.0.0.0, reached only through 127.0.0.1."""
    _blank_the_operator_page()
    console = ConsoleApp(
        SimulatedSource(seed=1),
        load_model(),
        host="0.0.0.0",
        port=free_port(),
        light=True,
        recordings_dir=folders / "tok" / "r",
        models_dir=folders / "tok" / "m",
    )
    console.start()
    port = console.server.get_port()
    base = f"http://127.0.0.1:{port}/"
    try:
        assert console.token and any(u.endswith(f"?token={console.token}") for u in console.urls)
        for url in (base, f"{base}?token=wrong-token-123"):
            ctx = browser.new_context(viewport=VIEWPORT)  # type: ignore[attr-defined]
            p = ctx.new_page()
            response = p.goto(url, timeout=LOAD_TIMEOUT_MS)
            assert response is not None and response.status == 403
            expect(p.locator("body")).to_contain_text("needs its access token")
            assert console.token not in p.content()
            p.wait_for_timeout(1_500)
            assert p.get_by_role("button", name="STOP ARM").count() == 0 and p.locator("canvas").count() == 0
            # The websocket, opened from the page itself: refused.
            closed = p.evaluate(
                f"""() => new Promise(done => {{
                    const ws = new WebSocket("ws://127.0.0.1:{port}/", ["viser-v{websockets_protocol_version()}"]);
                    ws.onopen = () => done("open");
                    ws.onclose = e => done("closed " + e.code);
                }})"""
            )
            assert closed.startswith("closed"), closed
            ctx.close()
        assert not console.server.get_clients()

        def raw_ws(headers: dict[str, str]) -> str:
            try:
                with websockets.sync.client.connect(
                    f"ws://127.0.0.1:{port}/",
                    subprotocols=[f"viser-v{websockets_protocol_version()}"],
                    additional_headers=headers,
                    open_timeout=10,
                ) as ws:  # type: ignore[list-item]
                    ws.recv(timeout=10)
                    return "open"
            except websockets.InvalidStatus as err:
                return f"refused {err.response.status_code}"

        assert raw_ws({}) == "refused 403"
        assert raw_ws({"Cookie": "handover_console_token=nope"}) == "refused 403"
        assert raw_ws({"Cookie": f"handover_console_token={console.token}"}) == "open"

        # With the token: the whole console.
        p = browser.new_context(viewport=VIEWPORT).new_page()  # type: ignore[attr-defined]
        p.goto(f"{base}?token={console.token}", timeout=LOAD_TIMEOUT_MS)
        p.get_by_role("button", name="STOP ARM").wait_for(timeout=LOAD_TIMEOUT_MS)
        p.get_by_role("button", name="STOP ARM").click()
        deadline = time.monotonic() + 15
        while not console.session.last.arm_stopped:
            assert time.monotonic() < deadline, "STOP ARM did not reach the console"
            time.sleep(0.1)
        assert len(console.server.get_clients()) == 1
        p.context.close()
    finally:
        console.close()


def websockets_protocol_version() -> str:
    import viser

    return viser.__version__
