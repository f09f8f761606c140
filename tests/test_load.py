"""Load: 8 websocket clients on the console for 2 minutes with a 30 Hz source of 2 people.

The clients speak viser's websocket protocol directly (a subprotocol naming the version, then
binary messages), as a browser would, without rendering. Like browsers they run in a process of
their own (this file run as a script), so the console's memory is measured without theirs: with
the 8 clients on threads of the console's process, their receive buffers alone fragmented
glibc's heaps by ~27 MB over 10 minutes (free chunks in their thread arenas), while the console
by itself grew 2.5 MB. Checked: every client keeps receiving scene updates (no starvation), the
console loop keeps its rate, the console's memory grows < 20 MB after the warm-up, viser's
replay buffer (what a newly opened page is sent) does not grow, and frame drops are reported.
`HANDOVER_SOAK=1` runs the same for 10 minutes.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import viser
from test_console_smoke import free_port
from websockets.sync.client import connect

from console.app import ConsoleApp
from console.sources.frame_sources import SimulatedSource
from console.viser_internals import broadcast_buffer_size
from estimators.io.model_folder import load_model

N_CLIENTS = 8
SECONDS = 600.0 if os.environ.get("HANDOVER_SOAK") == "1" else 120.0
WARM_UP_S = 15.0


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status")


def _client(url: str, stop: threading.Event, arrivals: list[float]) -> None:
    with connect(url, subprotocols=[f"viser-v{viser.__version__}"], max_size=None, open_timeout=20) as ws:  # type: ignore[list-item]
        while not stop.is_set():
            try:
                ws.recv(timeout=1.0)
            except TimeoutError:
                continue
            arrivals.append(time.monotonic())


def run_clients(url: str, n: int, out: Path) -> None:
    """The clients' process: `n` clients until a line (or EOF) on stdin, then their arrival times (JSON) to `out`."""
    stop = threading.Event()
    arrivals: list[list[float]] = [[] for _ in range(n)]
    threads = [threading.Thread(target=_client, args=(url, stop, arrivals[k]), daemon=True) for k in range(n)]
    for t in threads:
        t.start()
    sys.stdin.readline()
    stop.set()
    for t in threads:
        t.join(timeout=5.0)
    out.write_text(json.dumps(arrivals))  # time.monotonic() is the same clock in both processes


def test_eight_clients_for_two_minutes(tmp_path: Path) -> None:
    port = free_port()
    app = ConsoleApp(
        SimulatedSource(seed=5),
        load_model(),
        "127.0.0.1",
        port,
        light=True,
        recordings_dir=tmp_path / "r",
        models_dir=tmp_path / "m",
    )
    app.start()
    arrivals_file = tmp_path / "arrivals.json"
    clients = subprocess.Popen(
        [sys.executable, __file__, f"ws://127.0.0.1:{port}", str(N_CLIENTS), str(arrivals_file)], stdin=subprocess.PIPE, text=True
    )
    assert clients.stdin is not None
    try:
        time.sleep(WARM_UP_S)
        assert clients.poll() is None, "the clients' process ended early"
        rss_start, t_start = rss_mb(), time.monotonic()
        buffer_start = broadcast_buffer_size(app.server)
        hz: list[float] = []
        people: set[int] = set()
        while time.monotonic() - t_start < SECONDS:
            time.sleep(1.0)
            hz.append(app.loop_hz)
            people.add(len(app.last_result.bodies))
        rss_end = rss_mb()
        t_end = time.monotonic()
        buffer_end = broadcast_buffer_size(app.server)
        clients.stdin.write("stop\n")
        clients.stdin.close()
        clients.wait(timeout=30.0)
    finally:
        if clients.poll() is None:
            clients.kill()
            clients.wait()
        app.close()
    assert clients.returncode == 0, "the clients' process failed"
    arrivals: list[list[float]] = json.loads(arrivals_file.read_text())
    assert len(arrivals) == N_CLIENTS
    rates, gaps = [], []
    for times in arrivals:
        window = np.array([t for t in times if t_start <= t <= t_end])
        assert len(window) > 2, "a client received nothing"
        rates.append(len(window) / (t_end - t_start))
        gaps.append(float(np.max(np.diff(window))))
    print(
        f"\n{N_CLIENTS} clients, {SECONDS:.0f} s: messages/s per client min {min(rates):.1f} max {max(rates):.1f}; "
        f"longest gap {max(gaps) * 1e3:.0f} ms; loop {np.median(hz):.1f} Hz (min {min(hz):.1f}); "
        f"frames dropped {app.session.frames_dropped_total}; RSS {rss_start:.1f} -> {rss_end:.1f} MB "
        f"({app.heap_trimmer.trims} heap trims); replay buffer {buffer_start} -> {buffer_end} messages; people in view {sorted(people)}"
    )
    assert max(people) >= 2  # the source really had two people
    assert min(rates) >= 20.0  # nobody starves: scene updates at the loop's rate
    assert max(gaps) < 3.0  # a loaded CI machine stalls a thread for about a second at worst
    assert np.median(hz) >= 20.0
    assert rss_end - rss_start < 20.0
    if buffer_start is not None and buffer_end is not None:
        # New people come and go all the time; their skeletons must not pile up messages.
        assert buffer_end - buffer_start < 20


if __name__ == "__main__":
    run_clients(sys.argv[1], int(sys.argv[2]), Path(sys.argv[3]))
