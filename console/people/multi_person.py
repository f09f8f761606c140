"""Several people in the console: collaboration estimates, the one-to-many queue, their scene marks.

`MultiPersonConsole(app, live_tab, tabs)` wires it all into a running `ConsoleApp` with hooks
only: it adds a "Collaboration" folder to the Live tab (each person's estimate and the cue
history of the last handovers), a Queue tab (`console.panels.queue_panel`), scene marks (a label
beside every person: who they are, what they wait for, their collaboration estimate; a cyan
beacon over the person being served; the policy's shift of the reach), and sets the session's
`serve_target` and `reach_policy` hooks. It runs as one of the app's tick listeners, on the
console's loop thread.
"""

from __future__ import annotations

import time

import numpy as np
import viser

from console.panels.queue_panel import QueuePanel, person_label
from console.people.collaboration_live import CollaborationTracker
from console.people.queue_state import PersonState, QueueManager, QueueView
from console.session import TickResult
from estimators.collaboration.estimate import CollaborationEstimate
from estimators.planning.reach import CollaborationShift

MAX_MARKS = 6
SERVED_RGB = (0, 190, 255)
LABEL_ABOVE_HEAD_M = 0.22
BEACON_ABOVE_HEAD_M = 0.42
WANTS_SHORT = {"give": "wants to give", "take": "wants to take"}
DRAW_EVERY = 3  # ticks: the marks and panels refresh at 10 Hz (every client gets each update)
MOVE_M = 0.01  # a label follows its person once they moved this far


class MultiPersonConsole:
    """The hooks above, for one app (see the module docstring)."""

    def __init__(self, app: object, live_tab: viser.GuiTabHandle, tabs: viser.GuiTabGroupHandle) -> None:
        self.app = app
        session = app.session  # type: ignore[attr-defined]  # app is the ConsoleApp, typed object so console.people does not import console.app
        server: viser.ViserServer = app.server  # type: ignore[attr-defined]  # app is the ConsoleApp (see above)
        self.server = server
        self.session = session
        self.collaboration = CollaborationTracker()
        self.queue = QueueManager(
            session.planner,
            hint=lambda uid: self._hint(uid),
            on_served=lambda uid: self._served(uid),
            on_handover=lambda uid, kind, t, otp: self._handover(uid, kind, t, otp),
        )
        # The simulated people are there to be served; with a real tracker the operator opts in.
        self.queue.drives_arm = callable(getattr(session.source, "request_hint", None))
        with live_tab:
            with server.gui.add_folder("Collaboration"):
                self._estimates_md = server.gui.add_markdown("No people tracked.")
                self._cues_md = server.gui.add_markdown("")
        with tabs.add_tab("Queue", viser.Icon.USERS):
            self.panel = QueuePanel(server.gui, self.queue, app.guarded)  # type: ignore[attr-defined]  # app is the ConsoleApp (see above)
        scene = server.scene
        # Centred over the head (hanging below LABEL_ABOVE_HEAD_M, under the beacon): a label that
        # ran to the right from the head went under the panel for the bystander at the view's right.
        self._labels = [
            scene.add_label(f"/people_marks/label{k}", "", position=(0.0, 0.0, 0.0), anchor="top-center", visible=False)
            for k in range(MAX_MARKS)
        ]
        self._beacon = scene.add_icosphere("/people_marks/served", radius=0.07, color=SERVED_RGB, visible=False)
        self._policy_label = scene.add_label("/people_marks/policy", "", position=(0.0, 0.0, 0.0), visible=False)
        self._last_handovers = -1
        self._last_texts: list[str] = [""] * MAX_MARKS
        self._last_positions: list[np.ndarray | None] = [None] * MAX_MARKS
        self._ticks = 0
        self._beacon_at: np.ndarray | None = None
        session.serve_target = self.queue.serve_target
        session.reach_policy = self.collaboration.reach_policy
        app.tick_listeners.append(self.on_tick)  # type: ignore[attr-defined]  # app is the ConsoleApp (see above)

    def source_switched(self, source: object) -> None:
        """The operator switched sources: the arm serves the queue of simulated people, else it only advises."""
        self.panel.set_drives_arm(callable(getattr(source, "request_hint", None)))

    # ------------------------------------------------------------------ source feedback
    def _hint(self, uid: int) -> str | None:
        hint = getattr(self.session.source, "request_hint", None)
        return hint(uid) if callable(hint) else None

    def _served(self, uid: int) -> None:
        served = getattr(self.session.source, "served", None)
        if callable(served):
            served(uid)

    def _handover(self, uid: int, kind: str, t_since: float, otp: np.ndarray) -> None:
        # A giver's served request is one of their handovers; the queue's clock is the console's,
        # the tracker's is the frames': the hand arrived about when the request started.
        if kind == "give":
            t = self.session.last.t
            if t is not None:
                self.collaboration.handover_ended(uid, float(t) - max(self.queue.now - t_since, 0.0), otp)

    # ------------------------------------------------------------------ the tick
    def on_tick(self, r: TickResult) -> None:
        self.collaboration.observe(r.t, r.bodies, r.giver_id, r.estimate)
        view = self.queue.update(
            self.queue_clock(), r.bodies, r.giver_id if r.estimate is not None and r.estimate.state.value == "active" else None
        )
        self._ticks += 1
        if self._ticks % DRAW_EVERY:
            return
        estimates = self.collaboration.estimates()
        self.panel.update(view, estimates)
        self._draw_marks(r, view, estimates)
        self._update_live(estimates)

    def queue_clock(self) -> float:
        """The queue's clock: the console's (waiting times are the operator's wall-clock seconds)."""
        return time.monotonic()

    def _draw_marks(self, r: TickResult, view: QueueView, estimates: dict[int, CollaborationEstimate]) -> None:
        """Update the marks; only what changed is sent, in one batch (none when nothing did)."""
        states = {p.uid: p for p in view.people}
        changes: list[tuple[object, str, object]] = []  # (handle, attribute, value)

        def put(handle: object, attr: str, value: object) -> None:
            if attr != "position" and getattr(handle, attr) == value:
                return
            changes.append((handle, attr, value))

        people = list(r.bodies.items())[:MAX_MARKS]
        for k, label in enumerate(self._labels):
            if k >= len(people) or "head" not in people[k][1]:
                put(label, "visible", False)
                continue
            uid, joints = people[k]
            text = self._label_text(uid, r.giver_id, states.get(uid), view.now, estimates.get(uid))
            if text != self._last_texts[k]:
                changes.append((label, "text", text))
                self._last_texts[k] = text
            at = joints["head"] + np.array([0.0, 0.0, LABEL_ABOVE_HEAD_M])
            last = self._last_positions[k]
            if last is None or float(np.linalg.norm(at - last)) > MOVE_M:
                put(label, "position", tuple(float(v) for v in at))
                self._last_positions[k] = at
            put(label, "visible", True)
        served = r.bodies.get(view.serving) if view.serving is not None else None
        put(self._beacon, "visible", served is not None and "head" in served)
        if served is not None and "head" in served:
            at = served["head"] + np.array([0.0, 0.0, BEACON_ABOVE_HEAD_M])
            if self._beacon_at is None or float(np.linalg.norm(at - self._beacon_at)) > MOVE_M:
                put(self._beacon, "position", tuple(float(v) for v in at))
                self._beacon_at = at
        shift = self.session.policy_shift
        show = (
            isinstance(shift, CollaborationShift)
            and shift.shift_m > 0.005
            and r.estimate is not None
            and r.estimate.state.value == "active"
        )
        put(self._policy_label, "visible", bool(show))
        if show:
            assert isinstance(shift, CollaborationShift)
            put(self._policy_label, "text", f"reach {100 * shift.shift_m:.0f} cm further toward the giver (less collaborative)")
            put(self._policy_label, "position", tuple(float(v) for v in shift.target + np.array([0.0, 0.0, -0.12])))
        if changes:
            with self.server.atomic():
                for handle, attr, value in changes:
                    setattr(handle, attr, value)

    @staticmethod
    def _label_text(uid: int, giver_id: int | None, p: PersonState | None, now: float, est: CollaborationEstimate | None) -> str:
        """A person's mark: id, request and its waiting time, collaboration estimate."""
        parts = [person_label(uid) + (" (giver)" if uid == giver_id else "")]
        if p is not None and p.status == "serving":
            parts.append("BEING SERVED")
        elif p is not None and p.status == "waiting":
            parts.append(f"{WANTS_SHORT.get(p.kind or '', 'waiting')} {p.wait_s(now):.0f} s")
        elif p is not None and p.status == "served":
            parts.append("served")
        parts.append(est.label() if est is not None else "collab ?")
        return " · ".join(parts)

    def _update_live(self, estimates: dict[int, CollaborationEstimate]) -> None:
        if self.collaboration.handovers == self._last_handovers and estimates.keys() == getattr(self, "_shown_people", set()):
            return
        self._last_handovers = self.collaboration.handovers
        self._shown_people = set(estimates.keys())
        rows = [f"{person_label(uid)}: **{e.label()}**" for uid, e in sorted(estimates.items())]
        self._estimates_md.content = (
            ("Estimate per person (P(collaborative) ± SD, handovers):  \n" + "  \n".join(rows)) if rows else "No people tracked."
        )
        history = list(self.collaboration.history)
        if not history:
            self._cues_md.content = "Cue history: no finished handover yet."
            return
        lines = [
            "| person | height vs shoulders | share of distance | reach | peak speed | rest before | since last | P(collab.) | estimate |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for h in reversed(history):
            c = h.cues
            lines.append(
                f"| {person_label(h.uid)} | {c.height_shoulder_m:+.2f} m | {c.reach_share:.2f} | {c.duration_s:.2f} s | {c.peak_speed_mps:.2f} m/s | "
                f"{c.pause_s:.2f} s | {'-' if np.isnan(c.interval_s) else f'{c.interval_s:.1f} s'} | {h.p_handover:.2f} | {h.estimate.probability:.2f} ± {h.estimate.sd:.2f} |"
            )
        self._cues_md.content = "Cue history (newest first):\n\n" + "\n".join(lines)


__all__ = ["MultiPersonConsole"]
