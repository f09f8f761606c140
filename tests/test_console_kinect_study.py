"""Replaying the shipped Kinect study streams in the console (a real browser picks each one)
detects at least 90 % of their annotated handovers.

Each stream is replayed once at 4x through the whole console pipeline (its sidecar's sensor
pose and giver hand, skeleton cleaning, engine). An annotated OTP at time T counts as detected
when a handover start was detected between T - MATCH_BEFORE_S and T + MATCH_AFTER_S (a
handover starts before the object reaches the transfer point); each detected start matches
one annotation at most. The handovers counted are those `handover eval accuracy` scores:
annotations picked twice for one handover (within `SAME_HANDOVER_S`: 8 of the 84) count once,
and a reach never seen (the hand within 10 cm of the OTP for the 3 s before it: 2) is not
counted. Measured on 2026-12-16: 74 of 74, with 232 starts in all (the window is generous: the
strict offline count, a start within 30% of the reach, is 62 of 74, and nearly a third of the
idle frames are active; issue 13).
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from conftest import KINECT_STUDY, free_port

playwright_api = pytest.importorskip("playwright.sync_api")
if not Path("/usr/bin/chromium").exists():
    pytest.skip("the browser tests need /usr/bin/chromium (.ci/run installs it)", allow_module_level=True)

from browser_support import (  # noqa: E402
    CHROMIUM,
    CHROMIUM_ARGS,
    open_console,
    row_input,
    tab,
)

from console.app import ConsoleApp  # noqa: E402
from console.sources.frame_sources import ReplaySource, annotated_otp_times, replay_source  # noqa: E402
from estimators.evaluation.annotated_streams import scored_handovers  # noqa: E402
from estimators.geometry.sensor_pose import default_sensor_pose  # noqa: E402
from estimators.io.model_folder import load_model  # noqa: E402
from estimators.io.recordings import list_recordings, read_otp_table, read_recording  # noqa: E402

expect = playwright_api.expect
STREAMS = [p for p in list_recordings(KINECT_STUDY) if p.with_name(f"{p.stem}_otp.csv").is_file()]
MATCH_BEFORE_S, MATCH_AFTER_S = 4.0, 0.5
SPEED = 4.0
REQUIRED = 0.9


def matched(otp_times: np.ndarray, starts: list[float]) -> int:
    """Annotated OTPs with a detected start in [T - MATCH_BEFORE_S, T + MATCH_AFTER_S], one start each."""
    free = sorted(starts)
    hits = 0
    for t in sorted(otp_times):
        match = next((s for s in free if t - MATCH_BEFORE_S <= s <= t + MATCH_AFTER_S), None)
        if match is not None:
            free.remove(match)
            hits += 1
    return hits


@pytest.fixture(scope="module")
def console(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ConsoleApp]:
    tmp = tmp_path_factory.mktemp("kinect_study")
    app = ConsoleApp(
        replay_source(STREAMS[0], default_sensor_pose()),
        None,
        port=free_port(),
        light=True,
        recordings_dir=tmp / "r",
        models_dir=tmp / "m",
    )
    app.start()
    try:
        yield app
    finally:
        app.close()


def test_kinect_study_replays_detect_most_annotated_handovers(console: ConsoleApp) -> None:
    assert len(STREAMS) >= 2, f"no Kinect study streams with annotations in {KINECT_STUDY}"
    with playwright_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            page = open_console(browser, console)
            tab(page, "Live")
            report = []
            total = found = 0
            for stream in STREAMS:
                if row_input(page, "Source").input_value() != "replay a recording":
                    row_input(page, "Source").click()
                    page.get_by_role("option", name="replay a recording").click()
                row_input(page, "Recording").click()
                page.get_by_role("option", name=f"{stream.stem} (Kinect study)").click()
                page.keyboard.press("Escape")
                old = console.session.source
                page.get_by_role("button", name="Use this source").click()
                deadline = time.monotonic() + 20
                while console.session.source is old:
                    assert time.monotonic() < deadline, "the source was not switched"
                    page.wait_for_timeout(200)
                expect(page.locator(".handover-recording", has_text=stream.stem)).to_be_visible(timeout=15_000)
                source = console.session.source
                assert isinstance(source, ReplaySource) and source.path == stream
                deadline = time.monotonic() + 20
                while console.live.replay._source is not source:  # the loop has taken it into the replay controls
                    assert time.monotonic() < deadline, "the replay controls did not follow the new source"
                    page.wait_for_timeout(200)
                row_input(page, "Loop").uncheck()
                speed = row_input(page, "Speed").last
                speed.fill(f"{SPEED:g}")
                speed.press("Enter")
                deadline = time.monotonic() + 20
                while source.state.loop or source.state.speed != SPEED:
                    assert time.monotonic() < deadline, f"loop / speed did not reach the replay: {source.state}"
                    page.wait_for_timeout(200)
                page.get_by_role("button", name="Restart").click()
                before = len(console.session.events)  # what was detected before the restart at 1x
                expect(page.get_by_text(re.compile(rf"playing .* at {SPEED:.1f}x"))).to_be_visible(timeout=15_000)
                deadline = time.monotonic() + source.length_s / SPEED * 3 + 60
                while not source.state.finished:
                    assert time.monotonic() < deadline, f"{stream.name}: the replay did not finish"
                    page.wait_for_timeout(500)
                page.wait_for_timeout(500)
                events = list(console.session.events)
                starts = [t for kind, t in events[before:] if kind == "start"]
                otps = annotated_otp_times(stream)
                t_table, xyz = read_otp_table(stream.with_name(f"{stream.stem}_otp.csv"))
                otps = otps[scored_handovers(read_recording(stream), t_table, xyz, load_model())]
                hits = matched(otps, starts)
                drawn = sum(kind == "start" for kind, _ in events)
                expect(page.locator(".handover-timeline rect.start")).to_have_count(drawn, timeout=10_000)
                report.append(f"{stream.stem}: {hits} of {len(otps)} annotated handovers detected ({len(starts)} starts)")
                total, found = total + len(otps), found + hits
            print("\n".join(report))
            assert found >= REQUIRED * total, f"{found} of {total} annotated handovers detected: " + "; ".join(report)
            for line in report:  # and in each stream
                hits, n = map(int, re.findall(r"(\d+) of (\d+)", line)[0])
                assert hits >= REQUIRED * n, line
        finally:
            browser.close()
