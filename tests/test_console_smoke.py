"""The console starts, serves its page and runs the engine loop (browser tests come with the console issue)."""

from __future__ import annotations

import socket
import time
import urllib.request

from conftest import DEMOS
from console.app import ConsoleApp
from console.sources import replay_source, simulated_source
from estimators.model_folder import load_model


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_console_serves_and_steps_the_engine() -> None:
    model = load_model()
    port = _free_port()
    app = ConsoleApp(replay_source(DEMOS / "demo_01.csv", model.sensor_pose), model, "127.0.0.1", port, light=True)
    app.start()
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as page:
            assert page.status == 200 and b"<html" in page.read().lower()
        deadline = time.monotonic() + 15
        while app.engine._last_t is None or app.engine._last_t < 3.0:  # the replay's clock has advanced 3 s
            assert time.monotonic() < deadline, "the console loop did not advance"
            time.sleep(0.1)
        assert app._state.value.split(" ")[0] in ("idle", "active", "ended")
        assert app.kin.within_limits(app.arm.state.q)
    finally:
        app.close()


def test_simulated_source_is_labelled_synthetic() -> None:
    source = simulated_source(load_model().sensor_pose, n_givers=2)
    assert "synthetic" in source.label
    frames = source.frames_until(1.0)
    assert frames and frames[-1].t >= 1.0 and frames[0].frame == "robot"
