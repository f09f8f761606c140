"""The operator console: a viser server with the live scene and the Live / Record / Train tabs.

Threads: one owner for the session, the panels and every viser handle. A metronome thread
(`CONSOLE_RATE_HZ`) hands each tick to viser's own event-loop thread (`server.get_event_loop()`),
which applies the operator's queued commands, ticks the `LiveSession` (source -> cleaning ->
engine -> reach -> simulated arm), draws the result and updates the panels. GUI callbacks
only enqueue: every one is wrapped by `guarded` (`console.command_queue`), which reads the widget's
value at the event and queues the command for the next tick, where an error reaches the client
that clicked as a notification. Other threads
(the recorder's writer, a training job) hand results over through `post` or are polled.
Writing to viser from its event-loop thread also keeps viser's `asyncio.Event` from being set
from a foreign thread while the loop waits on it (a race that raised "deque mutated during
iteration" in the middle of a tick). Every 10 s the tick also hands the heap's free pages back
to the OS (`console.memory_trim`).
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import functools
import io
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Coroutine
from pathlib import Path
from typing import Any

import viser

from console.access import access_urls, check_token, is_loopback, new_token, serve_with_token
from console.command_queue import CommandQueue, QueuedEvent
from console.memory_trim import HeapTrimmer
from console.panels.arm_readout import ArmReadout
from console.panels.live_panel import LivePanel
from console.panels.record_panel import RecordPanel
from console.panels.scene_panel import ScenePanel
from console.panels.setup_panel import SetupPanel
from console.panels.train_panel import TrainPanel
from console.people.multi_person import MultiPersonConsole
from console.scene import CAMERA_LOOK_AT, CAMERA_POSITION, SceneView
from console.session import ArmFactory, LiveSession, TickResult
from console.sources.frame_sources import FrameSource
from console.sources.sim_model import is_sim_model, sim_model
from console.storage.model_store import ModelStore
from console.storage.user_folders import default_models_dir, default_recordings_dir
from estimators.geometry.sensor_pose import STATIC_DIR
from estimators.io.model_folder import HandoverModel, load_model

CONSOLE_RATE_HZ = 30.0
LATENCY_WINDOW = 300  # ticks kept for the latency / rate statistics
LOOP_ERROR_REPEAT_S = 30.0  # the same loop error is shown again at most this often
TICK_WAIT_S = 10.0  # the metronome gives up on a tick the event loop has not run by then (server stopped)
# The simulated arm advances by the time that passed since the last tick, at most this much: a
# stalled tick neither freezes its clock nor makes it jump along the plan in one step.
MAX_ARM_STEP_S = 0.1


def notify_error(client: viser.ClientHandle | None, server: viser.ViserServer, title: str, err: BaseException) -> None:
    """Show `err` as a red notification to `client` (or to every client when None)."""
    message = str(err) or type(err).__name__
    clients = [client] if client is not None else list(server.get_clients().values())
    for c in clients:
        c.add_notification(title, message, color="red", auto_close_seconds=12.0)


class ConsoleApp:
    """The running console.

    Args:
        source: where frames come from.
        model: the models in use at start; None: the default for the source (the shipped
            model, or for the simulated givers a model trained on other SYNTHETIC givers,
            `console.sources.sim_model`), switched with the source while the operator keeps the default.
        host, port: where the web page is served.
        light: draw Baxter's collision meshes (~19k faces) instead of its ~12 MB visuals.
        recordings_dir: where demonstrations recorded in the console are saved (default: the
            user data folder, `console.storage.user_folders`).
        models_dir: where models trained in the console are saved (same default).
        arm_factory: builds the arm to drive (default: the simulated arm; `console.session`).
        arm_side: the limb to drive (default: the model's arm).
        token: access token every browser must present (`console.access`); default: none on
            a loopback address, a new random one on any other.
        engine_input: what the engine reads of the giver (`console.session.ENGINE_INPUTS`).
    """

    def __init__(
        self,
        source: FrameSource,
        model: HandoverModel | None = None,
        host: str = "127.0.0.1",
        port: int = 8080,
        light: bool = False,
        recordings_dir: Path | None = None,
        models_dir: Path | None = None,
        token: str | None = None,
        arm_factory: ArmFactory | None = None,
        arm_side: str | None = None,
        engine_input: str = "cleaned",
    ) -> None:
        self.auto_model = model is None  # the model follows the source until the operator picks one
        self.session = LiveSession(
            source,
            model if model is not None else default_model_for(source),
            arm_factory=arm_factory,
            arm_side=arm_side,
            engine_input=engine_input,
        )
        self.token = check_token(token) if token is not None else (None if is_loopback(host) else new_token())
        # viser's own banner shows a URL without the token: run_console prints the right ones.
        with serve_with_token(self.token) as wrapped, contextlib.redirect_stdout(io.StringIO()):
            self.server = viser.ViserServer(host=host, port=port, label="handover console", verbose=False)
        if self.token is not None and not wrapped[0]:
            self.server.stop()
            raise RuntimeError("the access token could not be installed in this viser version; refusing to serve without it")
        self.urls = access_urls(host, self.server.get_port(), self.token)
        self.server.gui.configure_theme(control_width="large", dark_mode=False, show_logo=False)
        self.scene = SceneView(self.server, self.session.kin, self.session.sensor_pose, light)
        self.scene.set_arm(self.session.arm.state.q)
        self.server.initial_camera.position = CAMERA_POSITION
        self.server.initial_camera.look_at = CAMERA_LOOK_AT
        self._running = True
        self._ticks_held = False  # `hold_ticks`: the session and the drawing stand still, commands still apply
        self.loop_errors = 0
        # Commands of GUI callbacks and other threads, applied at the start of the next tick; a
        # failing one is told to its client, or to every client for one posted by code.
        self._commands = CommandQueue(lambda client, err: notify_error(client, self.server, "Action failed", err))
        self._tick_times: deque[float] = deque(maxlen=LATENCY_WINDOW)
        self._view_at = -1e9
        self.heap_trimmer = HeapTrimmer()  # glibc keeps freed chunks: RSS would creep (console.memory_trim)
        self.latencies_ms: deque[float] = deque(maxlen=LATENCY_WINDOW)  # frame in -> markers sent
        self.last_result: TickResult = self.session.last
        self.tick_listeners: list[Callable[[TickResult], None]] = []
        recordings = recordings_dir if recordings_dir is not None else default_recordings_dir()
        models = models_dir if models_dir is not None else default_models_dir()
        self.scene_panel = ScenePanel(self.server.gui, self.scene, self.guarded)
        tabs = self.server.gui.add_tab_group()
        live_tab = tabs.add_tab("Live", viser.Icon.PLAYER_PLAY)
        with live_tab:
            folders = [
                ("shipped demonstrations", STATIC_DIR / "demonstrations"),
                ("Kinect study", STATIC_DIR / "kinect_study"),
                ("my recordings", recordings),
            ]
            self.live = LivePanel(self.server.gui, self.session, folders, self.guarded, on_source=self._source_switched)
            with self.server.gui.add_folder("Arm and frames", expand_by_default=False):
                self.arm_readout = ArmReadout(self.server.gui, self.session)
        store = ModelStore(models)
        with tabs.add_tab("Set-up", viser.Icon.ADJUSTMENTS):
            self.setup = SetupPanel(
                self.server,
                self.server.gui,
                self.session,
                self.scene,
                store,
                self.guarded,
                on_model_saved=lambda: self.train.refresh_models(),
            )
        with tabs.add_tab("Record", viser.Icon.PLAYER_RECORD):
            self.record = RecordPanel(
                self.server, self.server.gui, self.session, recordings, self.guarded, on_saved=self._recording_saved
            )
        with tabs.add_tab("Train", viser.Icon.BARBELL):
            self.train = TrainPanel(self.server.gui, self.session, recordings, STATIC_DIR / "demonstrations", store, self.guarded)
        if is_sim_model(self.session.model):
            self.train.extra_models[self.session.model.name] = self.session.model
            self.train.refresh_models()
        self.tabs = tabs
        self.multi = MultiPersonConsole(self, live_tab, tabs)  # collaboration estimates, the queue tab, people marks
        self._thread = threading.Thread(target=self._loop, name="console-loop", daemon=True)

    # ------------------------------------------------------------------ errors
    def guarded(self, callback: Callable[[QueuedEvent], None]) -> Callable[[Any], Coroutine[Any, Any, None]]:
        """A viser callback that queues `callback` for the console's tick, with the widget's value read at the event
        (`QueuedEvent.value`) and any exception shown to the client that triggered it."""
        return self._commands.guarded(callback)

    def post(self, command: Callable[[], None]) -> None:
        """Run `command` at the start of the next tick, on the thread that owns the session and the GUI (any thread may call this)."""
        self._commands.post(command)

    def _source_switched(self, source: FrameSource) -> None:
        """Keep the default model matched to the source, unless the operator chose one."""
        self.multi.source_switched(source)  # the simulated people are served by the arm, a real tracker's only advised
        if self.train.operator_chose or not (self.auto_model or is_sim_model(self.session.model)):
            return
        if is_sim_model(self.session.model) == (source.kind == "sim"):
            return  # already the right one
        wanted = default_model_for(source)
        if is_sim_model(wanted):
            self.train.extra_models[wanted.name] = wanted
        self.train.use_model(wanted)

    def _recording_saved(self) -> None:
        """After a recording was saved (called by the Record tab's tick)."""
        self.train.refresh_recordings()
        self.live.refresh_replay_choices()

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        self._thread.start()

    def hold_ticks(self, held: bool) -> None:
        """Freeze (True) or go on (False): while held, the session is not ticked and nothing is
        redrawn, but queued commands still apply and the server answers every page (tests
        photograph a frozen scene with it; a tick listener may call it)."""
        self._ticks_held = bool(held)

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=3.0)
        self.session.source.close()
        self.session.arm.close()
        self.server.stop()

    @property
    def loop_hz(self) -> float:
        """Ticks per second over the recent window."""
        times = list(self._tick_times)
        return (len(times) - 1) / (times[-1] - times[0]) if len(times) > 2 and times[-1] > times[0] else 0.0

    def _loop(self) -> None:
        period = 1.0 / CONSOLE_RATE_HZ
        reported: dict[str, float] = {}  # error text -> when it was last shown
        event_loop = self.server.get_event_loop()
        due = time.monotonic()  # when the next tick is due
        last_full: float | None = None  # when the last full tick started (None while ticks are held)
        while self._running:
            tick = time.monotonic()
            full = not self._ticks_held
            dt = arm_step_s(last_full, tick, period)
            last_full = tick if full else None
            done: concurrent.futures.Future[None] = concurrent.futures.Future()
            try:
                event_loop.call_soon_threadsafe(self._tick_on_owner, tick, dt, done, full)
            except RuntimeError:  # the server's event loop is closed: the console is shutting down
                return
            try:
                done.result(timeout=TICK_WAIT_S)
            except concurrent.futures.TimeoutError:
                if not self._running:
                    return
            except Exception as err:  # never let one bad frame kill the console
                self._report_loop_error(err, reported, tick)
            now = time.monotonic()
            due = next_tick_due(due, now, period)
            time.sleep(max(0.0, due - now))

    def _tick_on_owner(self, now: float, dt: float, done: concurrent.futures.Future[None], full: bool = True) -> None:
        """One tick on viser's event-loop thread (the owner of the session and the GUI); only the commands when not `full`."""
        if not done.set_running_or_notify_cancel():
            return
        try:
            self._commands.apply()
            if full:
                self._tick(now, dt)
                self.heap_trimmer.maybe_trim(now)
        except Exception as err:
            done.set_exception(err)
        else:
            done.set_result(None)

    def _report_loop_error(self, err: Exception, reported: dict[str, float], now: float) -> None:
        """Print and notify an error of the loop, at most once every LOOP_ERROR_REPEAT_S per message."""
        self.loop_errors += 1
        key = f"{type(err).__name__}: {err}"
        if now - reported.get(key, -1e9) < LOOP_ERROR_REPEAT_S:
            return
        reported[key] = now
        traceback.print_exc()
        self.post(
            functools.partial(notify_error, None, self.server, "Console loop error", err)
        )  # viser is written by the tick's thread only

    def _follow_view(self, now: float) -> None:
        """Once a second: the OTP labels' sides follow the first browser's camera."""
        if now - self._view_at < 1.0:
            return
        self._view_at = now
        for client in self.server.get_clients().values():
            with contextlib.suppress(AssertionError, AttributeError):  # a camera the client has not reported yet
                self.scene.set_view(client.camera.wxyz)
                return

    def _tick(self, now: float, dt: float) -> None:
        self._follow_view(now)
        result = self.session.tick(now, dt)
        self.scene.draw(result)
        if result.entered_at is not None:
            self.latencies_ms.append((time.perf_counter() - result.entered_at) * 1e3)
        self._tick_times.append(now)
        self.last_result = result
        self.live.update(result, self.loop_hz)
        self.arm_readout.update(result)
        self.setup.refresh()
        self.record.update(result)
        self.train.update()
        for listener in self.tick_listeners:
            listener(result)


def arm_step_s(last: float | None, now: float, period: float) -> float:
    """Seconds the arm advances on the tick at `now` after the one at `last` (None: no tick before, or ticks were held).

    The time that passed, at most `MAX_ARM_STEP_S`; one `period` for the first tick.
    """
    if last is None:
        return period
    return min(max(now - last, 0.0), MAX_ARM_STEP_S)


def next_tick_due(due: float, now: float, period: float) -> float:
    """When the tick after the one that was `due` is due, at `now` (all s, one clock).

    Ticks keep to a fixed grid, so one late tick does not slow the rate: the next one starts at
    once and the one after is on the grid again. More than a period behind, the grid restarts at
    `now` (no burst of catch-up ticks after a stall).
    """
    due += period
    return now if now - due > period else due


def default_model_for(source: FrameSource) -> HandoverModel:
    """The shipped model, or for the simulated givers the model trained on SYNTHETIC givers."""
    return sim_model() if source.kind == "sim" else load_model()


def run_console(app: ConsoleApp) -> None:
    """Serve until interrupted."""
    app.start()
    also = f"; on this machine also {app.urls[1]}" if len(app.urls) > 1 else ""
    needs = " (the token is needed" if app.token is not None else " ("
    print(f"handover console: open {app.urls[0]}{needs}{'; ' if app.token else ''}Ctrl+C to quit{also})", flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        app.close()


__all__ = [
    "CONSOLE_RATE_HZ",
    "MAX_ARM_STEP_S",
    "ConsoleApp",
    "arm_step_s",
    "default_model_for",
    "next_tick_due",
    "notify_error",
    "run_console",
]
