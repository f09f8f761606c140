"""The Queue tab: who waits, for what, since when, the planned order; reorder, skip, done.

The order shown is the scheduler's (`estimators.planning.scheduler`: minimises the weighted waiting plus
the robot's total time), with the people the operator moved to the front ahead of it. Every
control acts through `console.people.queue_state.QueueManager` (its own lock), so any connected
browser can use it.
"""

from __future__ import annotations

from collections.abc import Callable

import viser

from console.command_queue import QueuedEvent
from console.people.queue_state import QueueManager, QueueView
from estimators.collaboration.estimate import CollaborationEstimate

NOBODY = "(nobody waiting)"
WANTS = {"give": "to give", "take": "to take"}


def person_label(uid: int) -> str:
    return f"P{uid}"


class QueuePanel:
    """Controls and read-outs of the one-to-many queue.

    Args:
        gui: where to build (a tab of the server's GUI).
        queue: the queue.
        guard: wraps a callback so an error reaches the clicking client as a notification.
    """

    def __init__(
        self,
        gui: viser.GuiApi,
        queue: QueueManager,
        guard: Callable[[Callable[..., None]], Callable[..., None]],
    ) -> None:
        self.queue = queue
        self._drive = gui.add_checkbox(
            "Arm serves the queue",
            initial_value=queue.drives_arm,
            hint="On: the arm goes to the person being served. Off: the queue only advises; the arm follows the engine's giver.",
        )
        self._hold = gui.add_checkbox(
            "Hold the queue", initial_value=False, hint="The current handover finishes; nobody new is served until unchecked."
        )
        self._serving = gui.add_markdown("Serving: nobody")
        self._table = gui.add_markdown("No requests yet.")
        self._person = gui.add_dropdown("Person", (NOBODY,))
        self._actions = gui.add_button_group("Queue action", ("Move to front", "Skip", "Give / take"))
        self._done = gui.add_button("Current handover done", hint="Marks the person being served as served now.")
        self._served = gui.add_markdown("")
        self._options: tuple[str, ...] = (NOBODY,)
        self._last_text = ""

        @self._actions.on_click
        @guard
        def _(event: QueuedEvent) -> None:
            uid = self._selected()
            if event.value == "Move to front":
                queue.move_first(uid)
            elif event.value == "Skip":
                queue.skip(uid)
            else:
                p = next((p for p in queue.view().people if p.uid == uid), None)
                queue.set_kind(uid, "take" if p is not None and p.kind == "give" else "give")

        @self._drive.on_update
        @guard
        def _(event: QueuedEvent) -> None:
            queue.drives_arm = bool(event.value)

        @self._hold.on_update
        @guard
        def _(event: QueuedEvent) -> None:
            queue.set_paused(bool(event.value))

        @self._done.on_click
        @guard
        def _(_: QueuedEvent) -> None:
            queue.done()

    def hold(self, on: bool) -> None:
        """Hold (or release) the queue, as the checkbox does."""
        self._hold.value = bool(on)
        self.queue.set_paused(bool(on))

    def _selected(self) -> int:
        value = self._person.value
        if not value.startswith("P"):
            raise ValueError("queue: choose a waiting person first")
        return int(value[1:])

    def set_drives_arm(self, on: bool) -> None:
        """Set "Arm serves the queue" (the queue and the checkbox shown in every browser)."""
        self.queue.drives_arm = on
        self._drive.value = on

    def update(self, view: QueueView, estimates: dict[int, CollaborationEstimate]) -> None:
        """Refresh from one tick's queue view."""
        now = view.now
        waiting = {p.uid: p for p in view.people if p.status in ("waiting", "serving")}
        rank = {uid: k + 1 for k, uid in enumerate(view.order)}
        lines = ["| person | wants | waiting | status | planned | collaboration |", "|---|---|---|---|---|---|"]
        for p in sorted(waiting.values(), key=lambda p: (p.status != "serving", rank.get(p.uid, 99), p.uid)):
            status = (
                "**being served**"
                if p.status == "serving"
                else ("waiting (moved to front)" if p.uid in view.pinned else "waiting")
            )
            planned = "now" if p.status == "serving" else str(rank.get(p.uid, "-"))
            est = estimates.get(p.uid)
            wait = p.wait_s(now)
            lines.append(
                f"| {person_label(p.uid)} | {WANTS.get(p.kind or '', '?')} | {wait:.1f} s | {status} | {planned} | {est.label() if est else '-'} |"
                + (" (out of reach: clamped)" if p.clamped else "")
            )
        text = "\n".join(lines) if waiting else "No requests: nobody is holding a hand out."
        if view.serving is not None and view.serve_ends is not None:
            s = next((p for p in view.people if p.uid == view.serving), None)
            serving = f"Serving: **{person_label(view.serving)}** ({WANTS.get(s.kind or '', '?') if s else '?'}), done in {max(view.serve_ends - now, 0.0):.1f} s"
        else:
            serving = "Serving: nobody" + (" (queue held by the operator)" if view.paused else "")
        order = " → ".join(person_label(u) for u in view.order) or "-"
        how = [f"{view.plan_method} search"] if view.plan_method else []
        if view.arrival_rate_hz > 0:
            how.append(f"counting new requests at {60.0 * view.arrival_rate_hz:.1f} a minute")
        text += f"\n\nPlanned order: {order}" + (f" ({', '.join(how)})" if how else "")
        if text != self._last_text:
            self._table.content = text
            self._last_text = text
        if self._serving.content != serving:
            self._serving.content = serving
        served = "  \n".join(
            f"{person_label(u)} served ({WANTS.get(k, k)}), waited {w:.1f} s" for u, k, w in reversed(view.served)
        )
        served_text = f"Recently served:  \n{served}" if served else ""
        if self._served.content != served_text:
            self._served.content = served_text
        options = tuple(person_label(u) for u in sorted(waiting)) or (NOBODY,)
        if options != self._options:
            self._person.options = options
            self._options = options


__all__ = ["QueuePanel", "person_label"]
