"""Replay controls of the Live tab: play / pause / step / restart, speed, loop, a time slider to
scrub, and a timeline of the recording's handover events.

The timeline (an SVG) shows the annotated OTP times when a `NAME_otp.csv` lies beside the
recording (blue ticks), the handover starts (green) and ends (red) the engine detected while
playing, and where the playback is (black line). It is redrawn at most TIMELINE_HZ times a
second, and the slider follows the playback unless someone has just moved it.
"""

from __future__ import annotations

import html
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import viser

from console.command_queue import QueuedEvent
from console.session import LiveSession
from console.sources.frame_sources import SPEED_RANGE, ReplaySource, annotated_otp_times

TIMELINE_HZ = 2.0
SLIDER_QUIET_S = 1.5  # after a user moved the slider, the playback does not move it for this long
TIMELINE_W, TIMELINE_H = 300, 46
COLOR_OTP, COLOR_START, COLOR_END = "#2868ff", "#14a03c", "#d23c3c"


def timeline_svg(length_s: float, position_s: float, otp_times: np.ndarray, events: list[tuple[str, float]]) -> str:
    """The timeline as inline SVG: annotated OTPs, detected starts / ends, the playhead.

    Args:
        length_s: the replay's length (s).
        position_s: where the playback is (s).
        otp_times: shape (k,), annotated OTP times (s).
        events: ("start" | "end", time s) detected so far.
    """
    scale = (TIMELINE_W - 10) / max(length_s, 1e-6)

    def x(t: float) -> float:
        return 5.0 + min(max(t, 0.0), length_s) * scale

    parts = [f'<line x1="5" y1="30" x2="{TIMELINE_W - 5}" y2="30" stroke="#999" stroke-width="1"/>']
    for t in otp_times:
        parts.append(
            f'<line class="otp" x1="{x(t):.1f}" y1="4" x2="{x(t):.1f}" y2="16" stroke="{COLOR_OTP}" stroke-width="2"><title>annotated OTP at {t:.1f} s</title></line>'
        )
    for kind, t in events:
        color, y = (COLOR_START, 20) if kind == "start" else (COLOR_END, 28)
        parts.append(
            f'<rect class="{kind}" x="{x(t) - 2:.1f}" y="{y}" width="4" height="8" fill="{color}"><title>handover {kind} at {t:.1f} s</title></rect>'
        )
    parts.append(
        f'<line class="playhead" x1="{x(position_s):.1f}" y1="2" x2="{x(position_s):.1f}" y2="40" stroke="#000" stroke-width="1.5"/>'
    )
    for t in np.linspace(0.0, length_s, 5):
        parts.append(f'<text x="{x(t):.1f}" y="45" font-size="7" text-anchor="middle" fill="#666">{t:.0f} s</text>')
    n_start = sum(k == "start" for k, _ in events)
    caption = (
        f'<div style="font-size:0.75em"><span style="color:{COLOR_OTP}">▮</span> annotated OTP ({len(otp_times)}) '
        f'<span style="color:{COLOR_START}">▮</span> detected start ({n_start}) <span style="color:{COLOR_END}">▮</span> end</div>'
    )
    svg = f'<svg class="handover-timeline" viewBox="0 0 {TIMELINE_W} {TIMELINE_H}" width="100%" xmlns="http://www.w3.org/2000/svg">{"".join(parts)}</svg>'
    return svg + caption


def recording_html(source: ReplaySource) -> str:
    """The recording by name, with its folder on hover."""
    if source.path is None:
        return f"Now: <b>{html.escape(source.label)}</b>"
    folder = html.escape(str(source.path.parent))
    return f'Now: replay of <b title="{folder}" class="handover-recording">{html.escape(source.path.stem)}</b> <span style="font-size:0.75em;color:#777">({html.escape(source.path.parent.name)})</span>'


class ReplayControls:
    """The replay part of the Live tab.

    Args:
        gui: where to build (inside the Live tab's Source folder).
        session: the live session (its source may or may not be a replay).
        guard: wraps a callback so an error reaches the clicking client as a notification.
    """

    def __init__(
        self,
        gui: viser.GuiApi,
        session: LiveSession,
        guard: Callable[[Callable[..., None]], Callable[..., None]],
    ) -> None:
        self.session = session
        self._buttons = gui.add_button_group("Replay", ("Play", "Pause", "Step", "Restart"))
        self.speed = gui.add_slider("Speed", min=SPEED_RANGE[0], max=SPEED_RANGE[1], step=0.1, initial_value=1.0)
        self.loop = gui.add_checkbox("Loop", initial_value=True)
        self.time = gui.add_slider(
            "Time (s)", min=0.0, max=1.0, step=0.1, initial_value=0.0, hint="Drag to scrub through the recording."
        )
        self._playback = gui.add_markdown("")
        self._timeline = gui.add_html("")
        self._otp_times = np.zeros(0)
        self._source: object = None
        self._user_moved_at = -1e9
        self._drawn_at = -1e9
        self._drawn_key: tuple[object, ...] = ()

        @self._buttons.on_click
        @guard
        def _(event: QueuedEvent) -> None:
            src = self._replay()
            {"Play": src.play, "Pause": src.pause, "Step": src.step, "Restart": src.restart}[event.value]()

        @self.speed.on_update
        @guard
        def _(event: QueuedEvent) -> None:
            if isinstance(session.source, ReplaySource):
                session.source.set_speed(float(event.value))

        @self.loop.on_update
        @guard
        def _(event: QueuedEvent) -> None:
            if isinstance(session.source, ReplaySource):
                session.source.set_loop(bool(event.value))

        @self.time.on_update
        @guard
        def _(event: QueuedEvent) -> None:
            if event.client is None:
                return  # the playback moved it (below), not a person
            # The playback leaves the slider alone for a while: it would move it back as the operator drags.
            self._user_moved_at = time.monotonic()
            self._replay().seek(float(event.value))

    def _replay(self) -> ReplaySource:
        src = self.session.source
        if not isinstance(src, ReplaySource):
            raise ValueError("replay controls: the source is not a replay")
        return src

    def source_changed(self, source: object) -> None:
        """A new source: reset the speed, the slider and the timeline to it."""
        self._source = source
        self._drawn_key = ()
        replay = isinstance(source, ReplaySource)
        for handle in (self._buttons, self.speed, self.loop, self.time, self._timeline):
            handle.visible = replay
        if not replay:
            self._otp_times = np.zeros(0)
            self._timeline.content = ""
            return
        assert isinstance(source, ReplaySource)
        self.speed.value = source.state.speed
        self.loop.value = source.state.loop
        # The value first: a browser that saw the old (longer) recording's position above the new
        # max would clamp it and send that back as a seek to the new recording's end.
        self.time.value = 0.0
        self.time.max = max(round(source.length_s, 1), 0.1)
        try:
            self._otp_times = annotated_otp_times(source.path) if len(source.recordings) == 1 else np.zeros(0)
        except Exception:  # a malformed table must not stop the replay: it is just not drawn
            self._otp_times = np.zeros(0)

    def update(self) -> str:
        """Follow the playback (called every tick); returns the playback line."""
        src = self.session.source
        if src is not self._source:
            self.source_changed(src)
        if not isinstance(src, ReplaySource):
            return ""
        s = src.state
        now = time.monotonic()
        if now - self._drawn_at >= 1.0 / TIMELINE_HZ:
            self._drawn_at = now
            if now - self._user_moved_at > SLIDER_QUIET_S:
                self.time.value = round(min(s.position_s, self.time.max), 1)
            events = list(self.session.events)
            key = (round(s.position_s, 1), len(events))
            if key != self._drawn_key:
                self._drawn_key = key
                self._timeline.content = timeline_svg(s.length_s, s.position_s, self._otp_times, events)
        state = "playing" if s.playing else "finished" if s.finished else "paused"
        return f"{state} {s.position_s:.1f} / {s.length_s:.1f} s at {s.speed:.1f}x"


def recording_choices(folders: list[tuple[str, Path]], list_recordings: Callable[[Path], list[Path]]) -> dict[str, Path]:
    """Dropdown label -> recording path, labels "name (folder label)"."""
    out: dict[str, Path] = {}
    for label, folder in folders:
        if folder.is_dir():
            for p in list_recordings(folder):
                out[f"{p.stem} ({label})"] = p
    return out


__all__ = ["ReplayControls", "recording_choices", "recording_html", "timeline_svg"]
