"""The console starts, serves its page and runs its loop (the browser tests are in test_console_browser.py)."""

from __future__ import annotations

import time
import urllib.request
from pathlib import Path

from conftest import DEMOS, free_port

from console.app import ConsoleApp
from console.sources.frame_sources import replay_source
from estimators.io.model_folder import load_model


def test_console_serves_and_steps_the_engine(tmp_path: Path) -> None:
    model = load_model()
    port = free_port()
    app = ConsoleApp(
        replay_source(DEMOS / "demo_01.csv", model.sensor_pose),
        model,
        "127.0.0.1",
        port,
        light=True,
        recordings_dir=tmp_path / "rec",
        models_dir=tmp_path / "models",
    )
    app.start()
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as page:
            assert page.status == 200 and b"<html" in page.read().lower()
        deadline = time.monotonic() + 20
        while app.last_result.t is None or app.last_result.t < 3.0:  # the replay's clock has advanced 3 s
            assert time.monotonic() < deadline, "the console loop did not advance"
            time.sleep(0.1)
        assert app.last_result.estimate is not None
        assert app.session.kin.within_limits(app.session.arm.state.q)
        assert app.loop_hz > 10.0
    finally:
        app.close()
