"""The Live tab: source and replay controls, the engine's state, timings, the error plot, STOP.

Every control is shared by all connected browsers (viser syncs server-side GUI state), so an
action in one page shows in the others.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import viser
import viser.uplot

from console.command_queue import QueuedEvent
from console.panels.replay_panel import ReplayControls, recording_choices, recording_html
from console.scene import giver_in_view
from console.session import HISTORY_HANDOVERS, HandoverRecord, LiveSession, TickResult
from console.sources.frame_sources import FrameSource, OscSource, ReplaySource, SimulatedSource, parse_osc_spec, replay_source
from console.sources.multi_source import MultiPersonSource
from estimators.engine import Estimate
from estimators.io.recordings import list_recordings
from estimators.otp.intent import HandoverState

PLOT_PHASES = np.linspace(0.0, 1.0, 21)
SOURCE_CHOICES = ("simulated givers", "NI mate (OSC)", "replay a recording", "simulated people with requests (several)")
PLOT_COLORS = ("green", "#6a6", "#8a8", "#aba", "#ccc")
TIMING_STAGES = (
    "static",
    "intent",
    "mixture",
    "dynamic",
    "integration",
)  # the stages `Engine.step` times (its "frame" mapping is negligible)
# The read-out's rows of stages: every stage on every tick, so that the panel keeps its height
# (one line of whichever stages ran wrapped to two or three lines at 4 Hz and moved everything below).
STAGE_ROWS = (TIMING_STAGES[:3], TIMING_STAGES[3:])
SLOW_READOUT_HZ = 4.0  # engine timings and cleaning counts


class LivePanel:
    """Controls and read-outs of the live session.

    Args:
        gui: where to build (a tab of the server's GUI).
        session: the live session.
        replay_folders: (label, folder) pairs whose recordings can be replayed.
        guard: wraps a callback so an error reaches the clicking client as a notification.
        on_source: called with the new source after the operator switched (e.g. to pick a model).
    """

    def __init__(
        self,
        gui: viser.GuiApi,
        session: LiveSession,
        replay_folders: list[tuple[str, Path]],
        guard: Callable[[Callable[..., None]], Callable[..., None]],
        on_source: Callable[[FrameSource], None] | None = None,
    ) -> None:
        self.session = session
        self.replay_folders = replay_folders
        self.on_source = on_source
        self._choices: dict[str, Path] = {}
        self._stop = gui.add_button(
            "STOP ARM", color="red", icon=viser.Icon.HAND_STOP, hint="Holds the simulated arm where it is until Resume."
        )
        row = gui.add_button_group("Arm", ("Resume", "Home"))
        self._notice = gui.add_markdown("")
        with gui.add_folder("Source"):
            self._source_kind = gui.add_dropdown("Source", SOURCE_CHOICES, initial_value=_kind_label(session.source))
            self._osc = gui.add_text("OSC host:port", initial_value="127.0.0.1:7000")
            self._replay_file = gui.add_dropdown("Recording", ("(none found)",))  # listed by `_show_source` below
            self._apply = gui.add_button("Use this source")
            self._source_label = gui.add_html("")
            self.replay = ReplayControls(gui, session, guard)
            self._playback = gui.add_markdown("")
        with gui.add_folder("Engine"):
            self._model = gui.add_markdown(f"Model: **{session.model.name}**")
            self._state = gui.add_text("Handover", initial_value="idle", disabled=True)
            self._phase = gui.add_text("Phase / lambda", initial_value="0.00 / 0.00", disabled=True)
            self._basis = gui.add_markdown("")
            self._people = gui.add_text("People / giver", initial_value="0 / -", disabled=True)
            self._response = gui.add_text("Last response", initial_value="-", disabled=True)
            self._timing = gui.add_markdown("")
            self._cleaning = gui.add_text("Cleaning", initial_value="-", disabled=True)
        with gui.add_folder("OTP error vs phase"):
            self._plot = gui.add_uplot(
                (PLOT_PHASES,) + tuple(np.full_like(PLOT_PHASES, np.nan) for _ in range(HISTORY_HANDOVERS)),
                (viser.uplot.Series(label="phase"),)
                + tuple(
                    viser.uplot.Series(
                        label="last (m)" if k == 0 else f"-{k}", stroke=PLOT_COLORS[k], width=2.5 if k == 0 else 1.2
                    )
                    for k in range(HISTORY_HANDOVERS)
                ),
                scales={"x": viser.uplot.Scale(time=False, auto=True), "y": viser.uplot.Scale(auto=True)},
                axes=(
                    viser.uplot.Axis(label="phase (0 start, 1 hand stopped)"),
                    viser.uplot.Axis(label="error (m)"),
                ),
                title="integrated OTP error: distance from where the hand stopped",
                aspect=1.5,
            )
        self._plotted = 0
        self._slow_at = -1e9
        self._basis_kind: tuple[object, ...] | None = None

        @self._stop.on_click
        @guard
        def _(_: QueuedEvent) -> None:
            session.stop_arm()

        @row.on_click
        @guard
        def _(event: QueuedEvent) -> None:
            session.resume_arm() if event.value == "Resume" else session.reset_arm()

        @self._apply.on_click
        @guard
        def _(_: QueuedEvent) -> None:
            self._switch_source()

        @self._replay_file.on_update
        @guard
        def _(event: QueuedEvent) -> None:
            path = self._choices.get(event.value)
            self._replay_file.hint = str(path) if path is not None else None

        self._show_source()

    def _replay_choices(self) -> tuple[str, ...]:
        self._choices = recording_choices(self.replay_folders, list_recordings)
        playing = self._replayed_path()
        if playing is not None and self._label_of(playing) is None:  # started from elsewhere (`--source replay:FILE`)
            self._choices[f"{playing.stem} ({playing.parent.name})"] = playing
        return tuple(self._choices)

    def _replayed_path(self) -> Path | None:
        src = self.session.source
        return src.path if isinstance(src, ReplaySource) else None

    def _label_of(self, path: Path) -> str | None:
        target = path.resolve()
        return next((label for label, p in self._choices.items() if p.resolve() == target), None)

    def refresh_replay_choices(self) -> None:
        self._replay_file.options = self._replay_choices() or ("(none found)",)

    def _show_source(self) -> None:
        src = self.session.source
        self._source_label.content = recording_html(src) if isinstance(src, ReplaySource) else f"Now: <b>{src.label}</b>"
        self.refresh_replay_choices()  # with the file playing, and without one from elsewhere that no longer plays
        playing = self._replayed_path()
        if playing is not None:  # the list shows what plays, so that "Use this source" replays it again
            self._replay_file.value = self._label_of(playing) or self._replay_file.value
        self._plotted = -1  # the new source's (empty) history is drawn on the next update

    def _switch_source(self) -> None:
        kind = self._source_kind.value
        if kind == SOURCE_CHOICES[0]:
            source: FrameSource = SimulatedSource()
        elif kind == SOURCE_CHOICES[3]:
            source = MultiPersonSource()  # `--source sim-multi`: SYNTHETIC people for the Queue tab
        elif kind == SOURCE_CHOICES[1]:
            host, port = parse_osc_spec(f"osc:{self._osc.value.strip()}")
            try:
                source = OscSource(host, port)
            except OSError as err:
                raise ValueError(f"OSC: cannot listen on {host}:{port} ({err.strerror or err})") from err
        else:
            path = self._choices.get(self._replay_file.value)
            if path is None:
                raise ValueError("replay: no recording selected")
            source = replay_source(path, self.session.operator_pose, speed=1.0, loop=self.replay.loop.value)
        self.session.set_source(source)
        self._show_source()
        if self.on_source is not None:
            self.on_source(source)

    def update(self, r: TickResult, loop_hz: float) -> None:
        """Refresh the read-outs from one tick."""
        e = r.estimate
        self._notice.content = f"**{r.notice}**" if r.notice else ""
        state = "no giver" if e is None else e.state.value + (" (direct feedback)" if e.direct_feedback else "")
        in_view = giver_in_view(r)
        if e is not None and not in_view:
            # Without a giver the engine is not stepped and its last estimate stays; the scene no
            # longer draws it (`SceneView._draw_estimate`), and the read-out says it is the last.
            state = f"no giver in view (last: {state})"
        self._state.value = state + ("; ARM STOPPED" if r.arm_stopped else "")
        self._phase.value = "-" if e is None or not in_view else f"{e.phase:.2f} / {e.lam:.2f}"
        self._people.value = f"{len(r.bodies)} / {r.giver_id if r.giver_id is not None else '-'}"
        now = time.monotonic()
        slow = now - self._slow_at >= 1.0 / SLOW_READOUT_HZ  # numbers that change every tick: a few times a second is readable
        # What the estimate rests on: its shares at the slow rate, a change of kind (the giver
        # out of view, a handover starting or ending) at once, as the state read-out shows it.
        shown = e if in_view else None
        kind = None if shown is None else (shown.state, shown.direct_feedback, shown.gate is None)
        if slow or kind != self._basis_kind:
            self._basis_kind = kind
            self._basis.content = f"Integrated OTP from: {estimate_basis(shown)}"
        if slow:
            self._slow_at = now
            rows = stage_rows(e.timings_ms if e is not None else {})
            self._timing.content = "  \n".join(
                (
                    f"Engine {r.engine_ms:.2f} ms this tick:",
                    *rows,
                    f"Loop {loop_hz:.0f} Hz, frames in {r.frames_in}, dropped {self.session.frames_dropped_total}",
                )
            )
            c = self.session.cleaning_totals
            self._cleaning.value = (
                f"{c.glitches} glitches, {c.rejected_jumps} held jumps, {c.held_joints} held joints, {c.lost_bodies} lost bodies"
            )
        self._model.content = f"Model: **{self.session.model.name}**"
        src = self.session.source
        replay_line = self.replay.update()  # also hides the replay controls for other sources
        if isinstance(src, ReplaySource):
            self._playback.content = replay_line
        elif isinstance(src, OscSource):
            st = src.stats
            self._playback.content = (
                f"OSC: {st.frames} frames, {st.rejected_total} rejected messages, {st.dropped_frames} dropped"
            )
        else:
            self._playback.content = ""
        self._update_history()

    def _update_history(self) -> None:
        records: list[HandoverRecord] = list(self.session.history)
        if self.session.handovers_total == self._plotted:
            return
        self._plotted = self.session.handovers_total
        if not records:  # a new source: nothing from the old one stays
            self._plot.data = (PLOT_PHASES,) + tuple(np.full_like(PLOT_PHASES, np.nan) for _ in range(HISTORY_HANDOVERS))
            self._response.value = "-"
            return
        last = records[-1]
        curves = [np.full_like(PLOT_PHASES, np.nan) for _ in range(HISTORY_HANDOVERS)]
        for k, rec in enumerate(reversed(records[-HISTORY_HANDOVERS:])):
            if len(rec.phases) >= 2:
                order = np.argsort(rec.phases)
                curves[k] = np.interp(PLOT_PHASES, rec.phases[order], rec.errors[order])
        self._plot.data = (PLOT_PHASES, *curves)
        self._response.value = (
            f"{last.response_time:.2f} s (giver's reach {last.reach_duration:.2f} s)"
            if last.response_time is not None
            else "did not settle before the next handover"
        ) + (" - clamped" if last.clamped else "")


def _kind_label(source: object) -> str:
    if isinstance(source, MultiPersonSource):
        return SOURCE_CHOICES[3]
    kind = getattr(source, "kind", "sim")
    return {"sim": SOURCE_CHOICES[0], "osc": SOURCE_CHOICES[1], "replay": SOURCE_CHOICES[2]}.get(kind, SOURCE_CHOICES[0])


def estimate_basis(e: Estimate | None) -> str:
    """What the integrated OTP of an estimate rests on, in words, e.g. "taught reaches 3% ·
    model-free 17% · arriving hand 80% · novelty 0.12 m" (the novelty: the observed path's
    distance from the nearest taught reach), or "-"."""
    if e is None:
        return "-"
    if e.direct_feedback:
        return "the hand, where it stopped (direct feedback)"
    if e.gate is not None:
        learned, free, hand = e.gate.weights.shares
        novelty = e.gate.weights.novelty
        tail = f" · novelty {novelty:.2f} m" if math.isfinite(novelty) else ""
        return f"taught reaches {learned:.0%} · model-free {free:.0%} · arriving hand {hand:.0%}{tail}"
    if e.active:
        return f"the static and dynamic OTP blended by lambda {e.lam:.2f}"
    if e.state is HandoverState.ENDED:
        return "the handover's last estimate (ended)"
    return "the static OTP (no handover in progress)" if e.static_otp is not None else "-"


def stage_rows(timings: dict[str, float]) -> tuple[str, ...]:
    """The engine's per-stage milliseconds of one estimate in `STAGE_ROWS`, every stage named and
    "–" where it did not run, e.g. ("static – · intent 0.02 · mixture 0.21", "dynamic 0.31 · integration 0.04")."""
    return tuple(" · ".join(f"{k} {timings[k]:.2f}" if k in timings else f"{k} –" for k in row) for row in STAGE_ROWS)


__all__ = [
    "LivePanel",
    "PLOT_COLORS",
    "PLOT_PHASES",
    "SLOW_READOUT_HZ",
    "SOURCE_CHOICES",
    "STAGE_ROWS",
    "TIMING_STAGES",
    "estimate_basis",
    "stage_rows",
]
