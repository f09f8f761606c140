"""The Queue tab and the collaboration read-out in a real browser, with three SYNTHETIC simulated people.

One console (`sim-multi` source: three people who each hold a hand out with a request) and
one headless Chromium. The queue is held from the start so all three requests wait while the
page loads; the test then reorders through the page, releases the queue and checks that the
person moved to the front is served, marked in the scene (a cyan beacon, judged from the
screenshot's pixels), and that collaboration estimates are shown.
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from conftest import free_port

playwright_api = pytest.importorskip("playwright.sync_api")
if not Path("/usr/bin/chromium").exists():
    pytest.skip("the browser tests need /usr/bin/chromium (.ci/run installs it)", allow_module_level=True)

from browser_support import (  # noqa: E402
    VIEWPORT,
    frozen_when,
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
from console.people.multi_person import BEACON_ABOVE_HEAD_M, SERVED_RGB  # noqa: E402
from console.sources.multi_source import MultiPersonSource  # noqa: E402
from estimators.io.model_folder import load_model  # noqa: E402

expect = playwright_api.expect


@pytest.fixture(scope="module")
def app(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ConsoleApp]:
    tmp = tmp_path_factory.mktemp("queue_browser")
    # People give up after PATIENCE_S; a slow machine can take longer than that to load the page.
    source = MultiPersonSource(seed=0, max_people=3, first_people=3, mean_gap_s=1e9, patience_s=3600.0)
    console = ConsoleApp(
        source, load_model(), port=free_port(), light=True, recordings_dir=tmp / "recordings", models_dir=tmp / "models"
    )
    console.multi.panel.hold(True)  # all three requests wait while the page loads
    console.start()
    try:
        yield console
    finally:
        console.close()


@pytest.fixture(scope="module")
def page(app: ConsoleApp, browser: object) -> Iterator[object]:
    p = open_console(browser, app)
    wait_for_scene(p)
    yield p
    p.context.close()


def _waiting(app: ConsoleApp) -> list[int]:
    return sorted(p.uid for p in app.multi.queue.view().people if p.status == "waiting")


def test_queue_reorder_serves_the_chosen_person_and_marks_them(app: ConsoleApp, page: object) -> None:
    deadline = time.monotonic() + 30.0
    while _waiting(app) != [1, 2, 3]:
        assert time.monotonic() < deadline, f"three requests expected, waiting: {_waiting(app)}"
        time.sleep(0.2)
    tab(page, "Queue")
    for uid in (1, 2, 3):
        expect(page.get_by_role("cell", name=f"P{uid}", exact=True)).to_be_visible(timeout=15_000)
    expect(page.get_by_role("columnheader", name="collaboration")).to_be_visible()  # the estimate beside each waiting person
    expect(page.get_by_role("cell", name="collab ? (no handover yet)").first).to_be_visible()
    order = app.multi.queue.view().order
    expect(page.get_by_text(f"Planned order: {' → '.join(f'P{u}' for u in order)}")).to_be_visible(timeout=15_000)

    # The operator moves the scheduler's last choice to the front.
    last = order[-1]
    row_input(page, "Person").click()
    page.get_by_role("option", name=f"P{last}", exact=True).click()
    page.get_by_role("button", name="Move to front", exact=True).click()
    expect(page.get_by_text(re.compile(rf"Planned order: P{last} →"))).to_be_visible(timeout=15_000)
    expect(page.get_by_role("cell", name="waiting (moved to front)")).to_be_visible()
    assert app.multi.queue.view().order[0] == last

    # Released, the queue serves that person first.
    page.get_by_text("Hold the queue", exact=True).click()
    expect(page.get_by_text(re.compile(rf"Serving: P{last} \("))).to_be_visible(timeout=15_000)
    assert app.multi.queue.view().serving == last

    # ... and the scene marks them: the cyan beacon above their head.
    def serving_in_view(r: object) -> bool:
        view = app.multi.queue.view()
        return view.serving == last and "head" in r.bodies.get(last, {})  # type: ignore[attr-defined]

    with frozen_when(app, serving_in_view, timeout_s=20.0) as tick:
        page.wait_for_timeout(1_500)
        rgb = scene_area(page, screenshot(page))
        beacon = tick.bodies[last]["head"] + np.array([0.0, 0.0, BEACON_ABOVE_HEAD_M])
        uv = project(app, beacon[None, :], VIEWPORT["width"], VIEWPORT["height"])[0]
    u, v = int(round(uv[0])), int(round(uv[1]))
    near = rgb[max(0, v - 45) : v + 46, max(0, u - 45) : u + 46]  # the 7 cm ball is ~50 px across here
    far = saturated_pixels_of_hue(rgb, SERVED_RGB) - saturated_pixels_of_hue(near, SERVED_RGB)
    assert saturated_pixels_of_hue(near, SERVED_RGB) >= 300, f"no cyan beacon drawn at {uv} over the served person"
    assert far < 40, f"cyan pixels elsewhere in the scene: {far}"


def test_collaboration_estimates_are_shown(app: ConsoleApp, page: object) -> None:
    deadline = time.monotonic() + 40.0
    while app.multi.collaboration.handovers == 0:  # at least one handover finished
        assert time.monotonic() < deadline, "no handover finished"
        time.sleep(0.3)
    tab(page, "Live")
    estimate = re.compile(r"P\d+: collab \d\.\d\d ± \d\.\d\d \(\d+\)")
    expect(page.get_by_text(estimate).first).to_be_visible(timeout=20_000)
    expect(page.get_by_text("Cue history (newest first):")).to_be_visible()
    uid, est = next((u, e) for u, e in app.multi.collaboration.estimates().items() if e.n_handovers)
    expect(page.get_by_text(f"P{uid}: {est.label()}")).to_be_visible(timeout=10_000)
    # The Queue tab lists who was served and how long they waited.
    tab(page, "Queue")
    expect(page.get_by_text(re.compile(r"P\d+ served \(to (give|take)\), waited \d+\.\d s")).first).to_be_visible(timeout=20_000)


def test_live_tab_switches_to_the_simulated_people(app: ConsoleApp, page: object) -> None:
    """The Live tab's source list offers `sim-multi`: away to the simulated givers and back, through the page."""
    tab(page, "Live")
    assert (
        row_input(page, "Source").input_value() == "simulated people with requests (several)"
    )  # the console started with sim-multi
    row_input(page, "Source").click()
    page.get_by_role("option", name="simulated givers", exact=True).click()
    page.get_by_role("button", name="Use this source").click()
    expect(page.get_by_text("Now: simulated givers")).to_be_visible(timeout=15_000)
    assert not isinstance(app.session.source, MultiPersonSource) and not app.multi.queue.drives_arm  # nobody asks to be served

    row_input(page, "Source").click()
    page.get_by_role("option", name="simulated people with requests (several)", exact=True).click()
    page.get_by_role("button", name="Use this source").click()
    expect(page.get_by_text(f"Now: {MultiPersonSource.label}")).to_be_visible(timeout=15_000)
    assert isinstance(app.session.source, MultiPersonSource) and app.multi.queue.drives_arm
    tab(page, "Queue")
    expect(row_input(page, "Arm serves the queue")).to_be_checked(timeout=10_000)
    hold = row_input(page, "Hold the queue")
    if hold.is_checked():  # held by the fixture when this test runs alone
        hold.uncheck()
    # The new source's people raise their hands and the queue serves them.
    expect(page.get_by_text(re.compile(r"Serving: P\d+ \("))).to_be_visible(timeout=30_000)
