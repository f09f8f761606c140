"""The console's command queue: a command sees the widget as the operator left it, in order, and a failure is told to its client."""

from __future__ import annotations

import asyncio
import inspect
import time
from collections.abc import Iterator

import pytest
import viser

from console.command_queue import CommandQueue, QueuedEvent, value_at_event


@pytest.fixture(scope="module")
def server() -> Iterator[viser.ViserServer]:
    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield srv
    srv.stop()


def _event(target: object, client: object = None) -> viser.GuiEvent:
    """viser's event for `target`; `client` a stand-in name, which the queue only hands to the report."""
    return viser.GuiEvent(client=client, client_id=None, target=target)


def test_the_callback_is_a_coroutine_function_so_viser_runs_it_on_its_loop_at_the_event() -> None:
    # viser awaits a coroutine callback inside its handler of the browser's message, right after
    # storing the value; a plain one goes to its thread pool and may run after a tick.
    queued = CommandQueue(lambda client, err: None).guarded(lambda event: None)
    assert inspect.iscoroutinefunction(queued)


def test_a_command_sees_the_value_at_the_event_not_at_the_tick(server: viser.ViserServer) -> None:
    commands = CommandQueue(lambda client, err: None)
    slider = server.gui.add_slider("speed", min=0.25, max=4.0, step=0.25, initial_value=1.0)
    choice = server.gui.add_dropdown("input", ("cleaned", "tracked"), initial_value="cleaned")
    seen: list[object] = []
    on_slider = commands.guarded(lambda event: seen.append(event.value))
    on_choice = commands.guarded(lambda event: seen.append(event.value))

    slider._impl.value, choice._impl.value = 2.5, "tracked"  # what viser stores from the browser before the callback
    asyncio.run(on_slider(_event(slider, client="browser-1")))
    asyncio.run(on_choice(_event(choice, client="browser-1")))
    slider._impl.value, choice._impl.value = 1.0, "cleaned"  # a panel refresh before the tick
    assert seen == []  # nothing runs before the tick
    assert commands.apply() == 2
    assert seen == [2.5, "tracked"]
    assert commands.apply() == 0


def test_a_set_by_code_reaches_the_command_through_viser(server: viser.ViserServer) -> None:
    commands = CommandQueue(lambda client, err: None)
    box = server.gui.add_checkbox("hold", initial_value=False)
    seen: list[QueuedEvent] = []
    box.on_update(commands.guarded(seen.append))
    box.value = True  # viser schedules the coroutine on its event loop
    deadline = time.monotonic() + 5.0
    while commands.apply() == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert len(seen) == 1
    assert seen[0].value is True and seen[0].client is None and seen[0].target is box


def test_commands_run_in_order_and_a_failure_is_told_to_its_client_while_the_rest_run(server: viser.ViserServer) -> None:
    reports: list[tuple[object, str]] = []
    commands = CommandQueue(lambda client, err: reports.append((client, str(err))))
    ran: list[str] = []
    button = server.gui.add_button("Go")

    def fails(event: QueuedEvent) -> None:
        raise ValueError("replay controls: the source is not a replay")

    commands.post(lambda: ran.append("posted first"))
    asyncio.run(commands.guarded(fails)(_event(button, client="browser-2")))
    asyncio.run(commands.guarded(lambda event: ran.append("clicked"))(_event(button, client="browser-3")))
    commands.post(lambda: 1 / 0)  # a failing command posted by code
    commands.post(lambda: ran.append("posted last"))
    assert commands.apply() == 5
    assert ran == ["posted first", "clicked", "posted last"]
    assert reports == [("browser-2", "replay controls: the source is not a replay"), (None, "division by zero")]


def test_a_gizmo_is_read_as_copies_of_its_position_and_orientation(server: viser.ViserServer) -> None:
    gizmo = server.scene.add_transform_controls("/handle", position=(0.1, 0.2, 0.3), wxyz=(1.0, 0.0, 0.0, 0.0))
    value = value_at_event(gizmo)
    gizmo.position = (0.5, 0.5, 0.5)
    assert value == ((0.1, 0.2, 0.3), (1.0, 0.0, 0.0, 0.0))
    assert value_at_event(object()) is None
