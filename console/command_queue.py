"""The operator's actions, queued by viser's callbacks and run by the console's tick, in order.

A GUI callback must not touch the session: the tick owns it (`console.app`). So a callback only
queues its command, and the command runs at the start of the next tick. The command must then
see the widget's value as the operator left it, not as it is at that tick: the panels' refresh
writes some widgets from the session on every tick (a replay's time slider, the Set-up tab's
choices), and a refresh that came between the operator's choice and the command would turn the
choice back before it was applied.

`CommandQueue.guarded` therefore reads the value at the event, in a coroutine callback: viser
awaits those on its event loop right after it stored the browser's value, and the tick runs on
that loop too, so nothing can change the widget in between (a plain callback runs later, in
viser's thread pool, after a tick may have run).
"""

from __future__ import annotations

import dataclasses
import functools
import queue
from collections.abc import Callable, Coroutine
from typing import Any


@dataclasses.dataclass(frozen=True)
class QueuedEvent:
    """A GUI event as it was when it happened, handed to a command that runs at a later tick.

    Attributes:
        client: the browser that made it, or None when our own code set the widget.
        target: the widget (a viser handle).
        value: the widget's value at the event: a button group's clicked button, a slider's
            number, a dropdown's choice; a transform gizmo's (position (3,), wxyz (4,)).
    """

    client: Any
    target: Any
    value: Any


def value_at_event(target: object) -> object:
    """What `target` holds now: its `value`, or a gizmo's (position, wxyz) copies; None for neither."""
    if hasattr(target, "value"):
        return target.value
    if hasattr(target, "position") and hasattr(target, "wxyz"):
        return tuple(float(v) for v in target.position), tuple(float(v) for v in target.wxyz)
    return None


Command = Callable[[], None]
Report = Callable[[Any, BaseException], None]


class CommandQueue:
    """Commands of GUI callbacks and other threads, run oldest first by `apply` (the tick).

    Args:
        report: called with (client, error) when a command raises; client is None for a
            command posted by code (tell every browser).
    """

    def __init__(self, report: Report) -> None:
        self._report = report
        self._commands: queue.SimpleQueue[tuple[Command, Any]] = queue.SimpleQueue()

    def guarded(self, callback: Callable[[QueuedEvent], None]) -> Callable[[Any], Coroutine[Any, Any, None]]:
        """A viser callback that queues `callback(QueuedEvent)` for the next tick.

        The returned callback is a coroutine function, so viser runs it on its event loop at the
        event (see the module docstring); a set by our own code schedules it on that loop too.
        """

        @functools.wraps(callback)
        async def on_event_loop(event: Any) -> None:
            target = getattr(event, "target", None)
            queued = QueuedEvent(getattr(event, "client", None), target, value_at_event(target))
            self._commands.put((functools.partial(callback, queued), queued.client))

        return on_event_loop

    def post(self, command: Command) -> None:
        """Run `command` at the start of the next tick (any thread may call this)."""
        self._commands.put((command, None))

    def apply(self) -> int:
        """Run the queued commands, oldest first; one that fails is reported and the rest still run. Returns how many ran."""
        ran = 0
        while True:
            try:
                command, client = self._commands.get_nowait()
            except queue.Empty:
                return ran
            ran += 1
            try:
                command()
            except Exception as err:  # a GUI action must never fail silently
                self._report(client, err)


__all__ = ["CommandQueue", "QueuedEvent", "value_at_event"]
