"""The Record tab: kinesthetic teaching with the simulated arm, saved as recordings.

The operator turns on teaching, drags the gripper's handle (position IK from the arm's current
joints, so the elbow stays where it is: elbow-down when it starts elbow-down) while the giver
streams from the chosen source, and starts / stops a recording by hand or on the engine's
handover intent. Files go to the recordings folder (`--recordings`), atomically, in the
recording format; the list below shows every recording there with a preview in the scene.
"""

from __future__ import annotations

import queue
from collections.abc import Callable
from pathlib import Path

import numpy as np
import viser

from console.command_queue import QueuedEvent
from console.session import LiveSession, TickResult
from console.storage.recorder import DEFAULT_NAME, DemonstrationRecorder, RecordingSummary
from estimators.geometry.sensor_pose import default_sensor_pose

AUTO_STOP_AFTER_END_S = 1.0  # keep recording this long after the handover ended (the arm settles)
LIST_LIMIT = 30


class RecordPanel:
    """Teaching, recording and the list of recordings.

    Args:
        server: the viser server (the gizmo and the preview live in its scene).
        gui: where to build (a tab).
        session: the live session.
        folder: where recordings are saved.
        guard: wraps a callback so an error reaches the clicking client as a notification.
        on_saved: called after a recording was saved (e.g. to refresh the Train tab).
    """

    def __init__(
        self,
        server: viser.ViserServer,
        gui: viser.GuiApi,
        session: LiveSession,
        folder: Path,
        guard: Callable[[Callable[..., None]], Callable[..., None]],
        on_saved: Callable[[], None] | None = None,
    ) -> None:
        self.server = server
        self.session = session
        self.recorder = DemonstrationRecorder(folder, session.sensor_pose, session.kin.arm)
        self.on_saved = on_saved
        self._auto_stop_at: float | None = None
        gui.add_markdown(f"Recordings are saved to `{folder}`.")
        self._teach = gui.add_checkbox(
            "Teach (drag the gripper)", initial_value=False, hint="The arm follows the gizmo; the engine still estimates."
        )
        self._name = gui.add_text(
            "Name",
            initial_value=DEFAULT_NAME,
            hint=f"Letters, digits, - _ . ; a name in use gets the next number ({DEFAULT_NAME}-2, {DEFAULT_NAME}-3, ...)",
        )
        self._auto = gui.add_checkbox(
            "Start on handover intent",
            initial_value=False,
            hint=f"One file per handover: starts when a handover starts, stops {AUTO_STOP_AFTER_END_S:g} s after it ends.",
        )
        self._buttons = gui.add_button_group("Recording", ("Start", "Stop", "Discard"))
        self._status = gui.add_markdown("Not recording.")
        with gui.add_folder("Recordings"):
            self._list = gui.add_markdown("")
            self._preview_choice = gui.add_dropdown("Preview", ("(none)",))
        self._gizmo = server.scene.add_transform_controls("/teach_handle", scale=0.22, disable_rotations=True, visible=False)
        self._preview = server.scene.add_line_segments(
            "/preview", np.zeros((1, 2, 3), np.float32), (120, 60, 200), thickness=0.01, visible=False
        )
        self._summaries: list[RecordingSummary] = []
        # Saves finished on the recorder's writer thread, shown by the next tick (the GUI has one owner).
        self._saves_done: queue.SimpleQueue[tuple[RecordingSummary | None, str | None]] = queue.SimpleQueue()
        self.saved_names: list[str] = []  # saved in this session, oldest first
        self._starts_seen, self._ends_seen = session.starts_total, session.ends_total
        self.refresh_list()

        @self._teach.on_update
        @guard
        def _(event: QueuedEvent) -> None:
            session.set_teaching(bool(event.value))
            self._gizmo.position = tuple(float(v) for v in session.arm.gripper_position())
            self._gizmo.visible = bool(event.value)

        @self._gizmo.on_update
        @guard
        def _(_: object) -> None:
            self._follow_gizmo()

        @self._buttons.on_click
        @guard
        def _(event: QueuedEvent) -> None:
            self._button(event.value)

        @self._preview_choice.on_update
        @guard
        def _(event: QueuedEvent) -> None:
            self._show_preview(event.value)

    # ------------------------------------------------------------------ actions
    def _button(self, action: str) -> None:
        if action == "Start":
            self.start()
        elif action == "Stop":
            self.stop()
        else:
            self.recorder.discard()
            self._status.content = "Discarded."

    def start(self) -> str:
        name = self._name.value.strip() or None
        self.recorder.sensor_pose = self.session.sensor_pose  # the set-up in use now goes in the sidecar
        chosen = self.recorder.start(name, source=self.session.source.label, giver_hand=self.session.giver_hand)  # type: ignore[arg-type]  # LiveSession.giver_hand holds 'right', 'left' or None
        self._status.content = f"Recording **{chosen}** …"
        return chosen

    def stop(self) -> str:
        """Stop; the file is written on the recorder's writer thread (the loop never waits for the disk)."""
        self._auto_stop_at = None
        name = self.recorder.stop_in_background(lambda summary, error: self._saves_done.put((summary, error)))
        self._status.content = f"Saving **{name}** …"
        return name

    def _show_saves(self) -> None:
        """Saves the writer thread finished since the last tick."""
        while True:
            try:
                summary, error = self._saves_done.get_nowait()
            except queue.Empty:
                return
            self._saved(summary, error)

    def _saved(self, summary: RecordingSummary | None, error: str | None) -> None:
        """One finished save (or failed one), on the tick's thread."""
        if summary is None:
            self._status.content = f"Could not save: {error} (press Stop to retry, or Discard)"
            return
        self.saved_names.append(summary.name)
        if not self.recorder.recording:
            self._status.content = f"Saved **{summary.name}**: {summary.n_rows} rows, {summary.duration_s:.1f} s."
        self.refresh_list()
        if self.on_saved is not None:
            self.on_saved()

    def _follow_gizmo(self) -> None:
        target = np.array(self._gizmo.position, dtype=float)
        kin = self.session.kin
        result = kin.inverse(target, self.session.arm.state.q, tolerance=1e-3, restarts=0)
        self.session.teach_to(result.q)
        if not result.success:
            self._status.content = f"Out of reach by {result.position_error * 100:.0f} cm: the arm goes as near as it can."

    # ------------------------------------------------------------------ each tick
    def update(self, r: TickResult) -> None:
        """Record this tick's frames; apply the automatic start / stop; show finished saves."""
        self._show_saves()
        starts, ends = self.session.starts_total, self.session.ends_total
        started, ended = starts > self._starts_seen, ends > self._ends_seen
        self._starts_seen, self._ends_seen = starts, ends
        if self._auto.value:
            if started:
                if self.recorder.recording and self._auto_stop_at is not None:
                    self.stop()  # the next handover began before the last one's tail was in: one file each
                if not self.recorder.recording:
                    self.start()
            if ended and self.recorder.recording:
                self._auto_stop_at = (r.t or 0.0) + AUTO_STOP_AFTER_END_S
        if self.recorder.recording:
            for frame in r.raw_giver:
                self.recorder.add(frame, r.arm_q)
            self._status.content = (
                f"Recording **{self.recorder.name}**: {self.recorder.n_rows} rows, {self.recorder.elapsed:.1f} s"
            )
            if self._auto_stop_at is not None and r.t is not None and r.t >= self._auto_stop_at:
                self.stop()
        elif self.recorder.last_error:
            self._status.content = f"Could not save: {self.recorder.last_error}"

    # ------------------------------------------------------------------ list and preview
    def refresh_list(self) -> None:
        self._summaries = self.recorder.list()
        rows = ["| name | rows | s | robot |", "|---|---|---|---|"]
        for s in self._summaries[:LIST_LIMIT]:
            if s.error:
                rows.append(f"| {s.name} | unreadable: {s.error} | | |")
            else:
                rows.append(f"| {s.name} | {s.n_rows} | {s.duration_s:.1f} | {'yes' if s.has_robot_joints else 'no'} |")
        more = len(self._summaries) - LIST_LIMIT
        self._list.content = ("\n".join(rows) if self._summaries else "No recordings yet.") + (
            f"\n\n… and {more} more" if more > 0 else ""
        )
        self._preview_choice.options = ("(none)",) + tuple(s.name for s in self._summaries if not s.error)

    @property
    def summaries(self) -> list[RecordingSummary]:
        return list(self._summaries)

    def _show_preview(self, name: str) -> None:
        match = next((s for s in self._summaries if s.name == name), None)
        if match is None or len(match.preview) < 2:
            self._preview.visible = False
            return
        pose = match.sensor_pose or default_sensor_pose()
        path = pose.apply(match.preview).astype(np.float32)
        segs = np.stack([path[:-1], path[1:]], axis=1)
        self._preview.points = segs
        self._preview.colors = np.broadcast_to(np.array((120, 60, 200), np.uint8), segs.shape).copy()
        self._preview.visible = True


__all__ = ["AUTO_STOP_AFTER_END_S", "LIST_LIMIT", "RecordPanel"]
