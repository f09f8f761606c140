"""GUI callbacks fired from several threads while the console loop runs (issue 14, threads).

Viser runs a button's callbacks on the thread that sets its value (and a browser's clicks on
its thread pool); here four threads click the console's buttons at random for a few seconds,
all four press Train at the same moment, and checkboxes change on viser's event loop as a
browser's would. Checked afterwards: no exception on any thread and no loop error, every
failed action was one an operator may meet (said to the client), exactly one training job,
the Train tab's tick boxes match the recordings on disk, the arm is finite and within its
limits, and the loop kept ticking.
"""

from __future__ import annotations

import random
import re
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from test_console_smoke import free_port

import console.app
import console.panels.train_panel
from console.app import ConsoleApp
from console.sources.frame_sources import SimulatedSource
from console.storage.training_job import TrainingJob
from estimators.io.model_folder import load_model

CLICKING_S = 6.0
N_THREADS = 4
# What an operator may be told when clicking at random (anything else is a defect).
EXPECTED_REFUSALS = re.compile(
    r"already running|not recording|no frames were recorded|already recording|is not saved yet|"
    r"teach: turn on teaching mode first|replay controls: the source is not a replay|no newly trained model yet"
)


@pytest.fixture()
def app(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[ConsoleApp]:
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    console_app = ConsoleApp(
        SimulatedSource(seed=2),
        load_model(),
        port=free_port(),
        light=True,
        recordings_dir=tmp_path / "rec",
        models_dir=tmp_path / "models",
    )
    console_app.start()
    try:
        yield console_app
    finally:
        job = console_app.train.job
        if job is not None:
            job.cancel()
            job.wait(30.0)
        console_app.close()


def _on_event_loop(app: ConsoleApp, handle: object, value: object) -> None:
    """Set a GUI value as a browser's update does: on viser's event loop."""
    app.server.get_event_loop().call_soon_threadsafe(setattr, handle, "value", value)


class _Ticks:
    """Counts the console's ticks (a tick listener, called on the tick's thread)."""

    def __init__(self, app: ConsoleApp) -> None:
        self.n = 0
        app.tick_listeners.append(self)

    def __call__(self, _: object) -> None:
        self.n += 1

    def wait(self, more: int) -> None:
        target, deadline = self.n + more, time.monotonic() + 20.0
        while self.n < target:
            assert time.monotonic() < deadline, "the console loop stopped ticking"
            time.sleep(0.01)


def test_gui_callbacks_from_several_threads_leave_the_console_consistent(
    app: ConsoleApp, monkeypatch: pytest.MonkeyPatch
) -> None:
    refusals: list[str] = []
    monkeypatch.setattr(console.app, "notify_error", lambda client, server, title, err: refusals.append(f"{title}: {err}"))
    started: list[TrainingJob] = []

    class CountedJob(TrainingJob):
        def start(self) -> TrainingJob:
            started.append(self)
            return super().start()

    monkeypatch.setattr(console.panels.train_panel, "TrainingJob", CountedJob)
    thread_errors: list[str] = []
    monkeypatch.setattr(
        threading,
        "excepthook",
        lambda args: thread_errors.append(f"{args.thread.name}: {args.exc_type.__name__}: {args.exc_value}"),
    )
    _on_event_loop(app, app.train._use_shipped, True)  # enough recordings to train on
    _on_event_loop(app, app.record._auto, True)  # recordings start and stop on the loop too
    ticks = _Ticks(app)
    ticks.wait(5)

    live, record, train = app.live, app.record, app.train
    clicks = [
        lambda: setattr(live._stop, "value", True),
        lambda: setattr(record._buttons, "value", "Start"),
        lambda: setattr(record._buttons, "value", "Stop"),
        lambda: setattr(record._buttons, "value", "Discard"),
        lambda: setattr(live.replay._buttons, "value", "Step"),
        lambda: setattr(train._use_new, "value", True),
        lambda: app.post(train.refresh_recordings),
    ]
    rare = [  # a model load or a source switch (~0.2 s each on the tick): once per thread
        lambda: setattr(train._use_selected, "value", True),
        lambda: setattr(live._apply, "value", True),
    ]
    toggles = [app.scene_panel.toggles[k] for k in list(app.scene_panel.toggles)[:3]] + [record._teach]
    at_train = threading.Barrier(N_THREADS)

    def operator(k: int) -> None:
        rng = random.Random(k)
        trained = False
        t_end = time.monotonic() + CLICKING_S
        rare_at = sorted(t_end - CLICKING_S * rng.random() for _ in rare)
        pending = list(rare)
        while time.monotonic() < t_end:
            if pending and time.monotonic() > rare_at[len(rare) - len(pending)]:
                pending.pop()()
            if not trained and time.monotonic() > t_end - CLICKING_S / 2:
                at_train.wait()  # every thread presses Train at the same moment
                train._train.value = True
                trained = True
            rng.choice(clicks)()
            if rng.random() < 0.2:
                box = rng.choice(toggles)
                _on_event_loop(app, box, rng.random() < 0.5)
            time.sleep(rng.uniform(0.005, 0.05))

    ticks_before = ticks.n

    def on_disk_now() -> list[str]:
        return sorted(p.stem for p in Path(record.recorder.folder).glob("*.csv"))

    operators = [threading.Thread(target=operator, args=(k,), name=f"operator-{k}") for k in range(N_THREADS)]
    for t in operators:
        t.start()
    for t in operators:
        t.join()
    clicking_ticks = ticks.n - ticks_before
    _on_event_loop(app, record._auto, False)
    record._buttons.value = "Stop"
    ticks.wait(5)
    assert record.recorder.wait_saved(10.0)
    ticks.wait(5)  # finished saves reach the Train tab on a tick
    app.post(train.refresh_recordings)
    ticks.wait(3)

    print(
        f"clicking: {clicking_ticks} ticks in {CLICKING_S} s, {len(refusals)} refused actions, {len(on_disk_now())} recordings saved"
    )
    assert not thread_errors, thread_errors
    assert app.loop_errors == 0
    unexpected = [r for r in refusals if not EXPECTED_REFUSALS.search(r)]
    assert not unexpected, unexpected
    assert len(started) == 1, f"{len(started)} training jobs started"
    assert sum("already running" in r for r in refusals) >= N_THREADS - 1
    on_disk = on_disk_now()
    assert sorted(train._picks) == sorted(train._paths) == on_disk
    q = app.session.arm.state.q
    kin = app.session.kin
    assert np.all(np.isfinite(q)) and kin.within_limits(q, atol=1e-6)
    assert clicking_ticks >= CLICKING_S, (
        f"{clicking_ticks} ticks in {CLICKING_S} s of clicking: the loop stalled"
    )  # liveness (the rate depends on the machine's load)
