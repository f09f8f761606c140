"""Benchmark of the running console: update rate seen by a browser, pipeline latency, loop rate.

Starts the console on the simulated source (light meshes unless told otherwise) on a free
port, connects `browsers` headless Chromium pages (Playwright, `/usr/bin/chromium` with
SwiftShader WebGL; each in its own browser process, as two operators' machines would be),
waits until the scenes have loaded, and then measures on the first page for `seconds`:

- **updates reaching the browser**: every websocket frame the page receives. viser sends a
  window of messages per frame (`[8 B raw size][8 B zstd size][zstd msgpack][binary]`); the
  frames are decoded to count messages and to find the ones that re-pose the 3-D scene.
  Frames sent within `BATCH_GAP_S` of each other (by the server's send stamp in each frame)
  form one update batch; one console tick normally is one batch.
- **pipeline latency**: `ConsoleApp.latencies_ms`, a frame entering the pipeline until its
  markers were handed to viser (source poll -> cleaning -> engine -> reach -> scene), sampled
  on every tick that had a new frame.
- **delivery lag**: the server's send stamp of each frame until Playwright's Python side saw
  it (same machine, same monotonic clock); an upper bound of the wire's share, as it includes
  the browser -> Playwright relay.
- **loop rate**: ticks per second of the console loop (target `CONSOLE_RATE_HZ`).
- **first-minute download**: bytes the first page received in its first 60 s (HTTP response
  bodies and headers as Playwright reports them, plus every websocket frame).

The browsers stand in for the operators' own machines, but here they share the console's two
cores and draw WebGL in software (SwiftShader), which costs far more CPU than the console. With
`nice_browsers` (the default; `--no-nice-browsers` to turn it off) they run at nice
BROWSER_NICE, so they take what the console leaves; the second page is smaller
(OTHER_VIEWPORT, a laptop). The table says which.

`handover bench --console` calls `run_console_bench`; `python -m console.commands.console_bench`
prints the table.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import socket
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from console.commands.common import plural

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
VIEWPORT = {"width": 1400, "height": 850}
OTHER_VIEWPORT = {"width": 800, "height": 600}
BROWSER_NICE = 10
BATCH_GAP_S = 0.004  # websocket frames sent closer together than this are one update batch
TARGET_UPDATE_HZ = 25.0
TARGET_LATENCY_MS = 30.0
DOWNLOAD_WINDOW_S = 60.0
LOAD_TIMEOUT_S = 90.0
# Messages that re-pose or re-shape the 3-D scene (as opposed to GUI read-outs).
SCENE_UPDATE_TYPES = frozenset({
    "SceneNodeUpdateMessage", "SetPositionMessage", "SetOrientationMessage", "SetSceneNodeVisibilityMessage",
    "PointCloudMessage", "LineSegmentsMessage", "RemoveSceneNodeMessage",
})  # fmt: skip


@dataclass(frozen=True)
class WsFrame:
    """One websocket frame received by the page.

    Attributes:
        received: `time.perf_counter()` when Playwright's Python side saw it (s).
        sent: the server's send stamp inside the frame (s, same clock), or nan.
        n_bytes: frame size.
        n_messages: viser messages in the frame (0 when it could not be decoded).
        scene: the frame re-poses something in the 3-D scene.
    """

    received: float
    sent: float
    n_bytes: int
    n_messages: int
    scene: bool


def decode_frame(payload: bytes | str, received: float) -> WsFrame:
    """A `WsFrame` from one binary websocket payload in viser's wire format (never raises)."""
    if isinstance(payload, str):
        return WsFrame(received, float("nan"), len(payload), 0, False)
    try:
        import msgspec
        import zstandard

        raw_size = int.from_bytes(payload[0:8], "little")
        packed = int.from_bytes(payload[8:16], "little")
        inner = zstandard.ZstdDecompressor().decompress(payload[16 : 16 + packed], max_output_size=raw_size)
        body = msgspec.msgpack.decode(inner)
        messages = body.get("messages", ())
        types = {m.get("type", "") for m in messages if isinstance(m, dict)}
        scene = bool(types & SCENE_UPDATE_TYPES)
        return WsFrame(received, float(body.get("timestampSec", float("nan"))), len(payload), len(messages), scene)
    except Exception:  # an unknown format must not break the count
        return WsFrame(received, float("nan"), len(payload), 0, False)


def batches_of(stamps: np.ndarray, gap_s: float = BATCH_GAP_S) -> int:
    """Number of groups in sorted times `stamps` (n,) separated by more than `gap_s`."""
    stamps = np.sort(stamps[np.isfinite(stamps)])
    if not len(stamps):
        return 0
    return int(1 + np.sum(np.diff(stamps) > gap_s))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _percentiles(values: list[float]) -> dict[str, float]:
    if not values:
        return {"median": float("nan"), "p90": float("nan"), "p99": float("nan"), "max": float("nan")}
    a = np.asarray(values, dtype=float)
    return {
        "median": float(np.median(a)),
        "p90": float(np.percentile(a, 90)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
    }


def _nice_chromium(folder: Path) -> str:
    """A launcher that starts Chromium at nice BROWSER_NICE (Playwright takes any executable).

    Run as root, Chromium sets its own threads' nice as they change work (its thread pool's
    foreground workers back to 0, its compositor to -8), so a renice from outside held only until
    the next change: 3 launches in 40 had such a thread at 0 or -8 just after `renice_browsers`. Without
    CAP_SYS_NICE (util-linux's `setpriv` drops it) the kernel refuses those raises, and every
    thread stays at BROWSER_NICE or lower priority; Chromium goes on without them.
    """
    script = folder / "chromium-nice"
    setpriv = shutil.which("setpriv")
    drop = f"{setpriv} --bounding-set -sys_nice " if setpriv and os.geteuid() == 0 else ""
    script.write_text(f'#!/bin/sh\nexec {drop}nice -n {BROWSER_NICE} {CHROMIUM} "$@"\n')
    script.chmod(0o755)
    return str(script)


def _descendants(pid: int) -> list[int]:
    """Process ids below `pid` (Linux /proc; empty elsewhere)."""
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError, ValueError, IndexError):
            fields = stat.read_text().rsplit(")", 1)[1].split()
            children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    out, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            out.append(child)
            todo.append(child)
    return out


def renice_browsers(nice: int = BROWSER_NICE) -> int:
    """Set every thread of this process's Chromium descendants, and their scheduler groups, to `nice`.

    Returns the threads changed. Chromium raises its GPU and compositor threads' priority when
    it may (as root), so starting it under `nice` alone is not enough. And each Chromium calls
    `setsid`: with the kernel's autogroup scheduling (`/proc/sys/kernel/sched_autogroup_enabled`)
    every session is a scheduler group of its own, and a thread's nice only ranks it inside its
    group; across groups the CPU is shared by the group's nice (`/proc/PID/autogroup`). Without
    that each browser took as much CPU as the whole console process.
    """
    changed = 0
    for pid in _descendants(os.getpid()):
        try:
            if "chrom" not in Path(f"/proc/{pid}/comm").read_text():
                continue
            tasks = [int(t.name) for t in Path(f"/proc/{pid}/task").iterdir()]
        except OSError:
            continue
        for tid in tasks:
            with contextlib.suppress(OSError):
                os.setpriority(os.PRIO_PROCESS, tid, nice)
                changed += 1
        with contextlib.suppress(OSError):  # a kernel without autogroup scheduling has no such file
            Path(f"/proc/{pid}/autogroup").write_text(str(nice))
    return changed


def run_console_bench(
    seconds: float = 20.0, light: bool = True, seed: int = 0, browsers: int = 2, nice_browsers: bool = True
) -> dict[str, Any]:
    """Run the console with `browsers` headless browser clients for `seconds` and measure it.

    Args:
        seconds: length of the measured window (after the pages have loaded).
        light: Baxter's collision meshes (fast page load) instead of the visual meshes.
        seed: the simulated givers' seed.
        browsers: pages connected (each in its own Chromium); the first one is measured.
        nice_browsers: run the browsers at nice BROWSER_NICE (they stand in for other machines).

    Returns:
        A flat dict: ``seconds`` (measured window), ``ws_frames_per_s``, ``messages_per_s``,
        ``scene_frames_per_s`` (frames that re-pose the 3-D scene), ``update_batches_per_s``,
        ``kbytes_per_s``, ``latency_ms_median`` / ``_p90`` / ``_p99`` / ``_max`` (pipeline),
        ``delivery_ms_median`` / ``_p90`` / ``_p99`` / ``_max`` (server send -> Playwright),
        ``loop_hz`` (ticks counted over the window), ``app_loop_hz`` (`ConsoleApp.loop_hz` at
        the end), ``ticks``, ``latency_samples``, ``page_load_s``, ``target_update_hz``,
        ``meets_target`` (batches/s >= TARGET_UPDATE_HZ), ``light``, ``cpu_count``, ``browsers``,
        ``first_minute_mb`` (what the first page downloaded in its first DOWNLOAD_WINDOW_S),
        ``load_average`` (1-minute, before and after).

    Raises:
        RuntimeError: when Chromium is missing or the page does not load.
    """
    if not Path(CHROMIUM).exists():
        raise RuntimeError(f"console bench: {CHROMIUM} not found (install Chromium)")
    from playwright.sync_api import sync_playwright

    from console.app import ConsoleApp
    from console.sources.frame_sources import SimulatedSource

    with tempfile.TemporaryDirectory(prefix="console-bench-") as tmp:
        load_before = os.getloadavg()[0]
        app = ConsoleApp(
            SimulatedSource(seed=seed), None, port=_free_port(), light=light,
            recordings_dir=Path(tmp) / "recordings", models_dir=Path(tmp) / "models",
        )  # fmt: skip
        frames: list[WsFrame] = []
        ticks: list[float] = []
        latencies: list[float] = []
        measuring = threading.Event()
        lock = threading.Lock()

        def on_tick(result: Any) -> None:
            if not measuring.is_set():
                return
            with lock:
                ticks.append(time.monotonic())
                if result.entered_at is not None and app.latencies_ms:
                    latencies.append(float(app.latencies_ms[-1]))

        app.tick_listeners.append(on_tick)
        app.start()
        try:
            with sync_playwright() as pw:
                executable = _nice_chromium(Path(tmp)) if nice_browsers else CHROMIUM
                opened = [pw.chromium.launch(executable_path=executable, args=CHROMIUM_ARGS) for _ in range(max(1, browsers))]
                downloaded: list[tuple[float, int]] = []  # (perf_counter, bytes) of the first page
                try:
                    page = opened[0].new_page(viewport=VIEWPORT)

                    def on_frame(payload: bytes | str) -> None:
                        downloaded.append((time.perf_counter(), len(payload)))
                        if measuring.is_set():
                            frames.append(decode_frame(payload, time.perf_counter()))

                    def on_request(request: Any) -> None:
                        with contextlib.suppress(Exception):  # sizes of a request that failed are unknown
                            sizes = request.sizes()
                            downloaded.append(
                                (time.perf_counter(), int(sizes["responseBodySize"]) + int(sizes["responseHeadersSize"]))
                            )

                    page.on("websocket", lambda ws: ws.on("framereceived", on_frame))
                    page.on("requestfinished", on_request)
                    url = f"http://127.0.0.1:{app.server.get_port()}/"
                    t0 = time.perf_counter()
                    page.goto(url, timeout=LOAD_TIMEOUT_S * 1e3)
                    page.get_by_text("STOP ARM").first.wait_for(timeout=LOAD_TIMEOUT_S * 1e3)
                    # The first WebGL frame is slow in software: one screenshot waits for it.
                    page.screenshot(timeout=LOAD_TIMEOUT_S * 1e3)
                    page_load_s = time.perf_counter() - t0
                    others = []
                    for b in opened[1:]:
                        other = b.new_page(viewport=OTHER_VIEWPORT)
                        other.goto(url, timeout=LOAD_TIMEOUT_S * 1e3)
                        other.get_by_text("STOP ARM").first.wait_for(timeout=LOAD_TIMEOUT_S * 1e3)
                        other.screenshot(timeout=LOAD_TIMEOUT_S * 1e3)
                        others.append(other)
                    reniced = renice_browsers() if nice_browsers else 0
                    measuring.set()
                    start = time.perf_counter()
                    # Playwright delivers events only while it is driven: wait in small steps.
                    while time.perf_counter() - start < seconds:
                        page.wait_for_timeout(100)
                    measuring.clear()
                    window = time.perf_counter() - start
                    while time.perf_counter() - t0 < DOWNLOAD_WINDOW_S:
                        page.wait_for_timeout(200)
                    first_minute = sum(n for t, n in downloaded if t - t0 <= DOWNLOAD_WINDOW_S)
                finally:
                    for b in opened:
                        b.close()
            app_loop_hz = app.loop_hz
        finally:
            app.close()

    sent = np.array([f.sent for f in frames], dtype=float)
    delivery = [1e3 * (f.received - f.sent) for f in frames if np.isfinite(f.sent)]
    lat = _percentiles(latencies)
    dlv = _percentiles(delivery)
    batches = batches_of(sent)
    loop_hz = (len(ticks) - 1) / (ticks[-1] - ticks[0]) if len(ticks) > 2 and ticks[-1] > ticks[0] else 0.0
    return {
        "seconds": window,
        "ws_frames": len(frames),
        "ws_frames_per_s": len(frames) / window,
        "messages_per_s": sum(f.n_messages for f in frames) / window,
        "scene_frames_per_s": sum(f.scene for f in frames) / window,
        "update_batches_per_s": batches / window,
        "kbytes_per_s": sum(f.n_bytes for f in frames) / window / 1e3,
        **{f"latency_ms_{k}": v for k, v in lat.items()},
        **{f"delivery_ms_{k}": v for k, v in dlv.items()},
        "loop_hz": loop_hz,
        "app_loop_hz": app_loop_hz,
        "ticks": len(ticks),
        "latency_samples": len(latencies),
        "page_load_s": page_load_s,
        "target_update_hz": TARGET_UPDATE_HZ,
        "meets_target": batches / window >= TARGET_UPDATE_HZ,
        "light": light,
        "cpu_count": os.cpu_count() or 0,
        "browsers": max(1, browsers),
        "nice_browsers": nice_browsers,
        "reniced_threads": reniced,
        "first_minute_mb": first_minute / 1e6,
        "load_average": (load_before, os.getloadavg()[0]),
        "meets_latency_target": lat["median"] < TARGET_LATENCY_MS,
    }


def format_console_bench(r: dict[str, Any]) -> str:
    """The result of `run_console_bench` as a Markdown table."""
    rows = [
        (
            "measured window",
            f"{r['seconds']:.1f} s with {plural(r['browsers'], 'browser')} connected{' (at nice ' + str(BROWSER_NICE) + ')' if r['nice_browsers'] else ''} ({'collision' if r['light'] else 'visual'} meshes, {r['cpu_count']} CPUs, load average {r['load_average'][0]:.1f} before / {r['load_average'][1]:.1f} after; page load {r['page_load_s']:.1f} s)",
        ),
        (
            "update batches reaching the browser",
            f"{r['update_batches_per_s']:.1f} /s (target >= {r['target_update_hz']:.0f}: {'met' if r['meets_target'] else 'NOT met'})",
        ),
        ("websocket frames / scene frames", f"{r['ws_frames_per_s']:.1f} /s / {r['scene_frames_per_s']:.1f} /s"),
        ("viser messages", f"{r['messages_per_s']:.0f} /s ({r['kbytes_per_s']:.1f} kB/s)"),
        (
            "pipeline latency (frame in -> markers sent)",
            f"median {r['latency_ms_median']:.2f} ms (target < {TARGET_LATENCY_MS:.0f}: {'met' if r['meets_latency_target'] else 'NOT met'}), p90 {r['latency_ms_p90']:.2f}, p99 {r['latency_ms_p99']:.2f}, max {r['latency_ms_max']:.2f} ({r['latency_samples']} ticks)",
        ),
        (
            "delivery (server send -> Playwright)",
            f"median {r['delivery_ms_median']:.2f} ms, p90 {r['delivery_ms_p90']:.2f}, p99 {r['delivery_ms_p99']:.2f}",
        ),
        (
            "console loop",
            f"{r['loop_hz']:.1f} Hz over the window (target >= {TARGET_UPDATE_HZ:.0f}; {r['ticks']} ticks; ConsoleApp.loop_hz {r['app_loop_hz']:.1f})",
        ),
        ("first page's download in its first minute", f"{r['first_minute_mb']:.2f} MB"),
    ]
    lines = ["| measure | value |", "|---|---|"] + [f"| {a} | {b} |" for a, b in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m console.commands.console_bench",
        description="Benchmark the running console with one headless Chromium client.",
    )
    parser.add_argument("--seconds", type=float, default=20.0, help="length of the measured window (default 20)")
    parser.add_argument("--full", action="store_true", help="Baxter's visual meshes (~12 MB) instead of the collision meshes")
    parser.add_argument("--browsers", type=int, default=2, help="browsers connected (default 2)")
    parser.add_argument("--no-nice-browsers", action="store_true", help="run the browsers at normal priority")
    args = parser.parse_args(argv)
    if args.seconds <= 0:
        print("console bench: --seconds must be positive", file=sys.stderr)
        return 2
    try:
        result = run_console_bench(
            args.seconds, light=not args.full, browsers=args.browsers, nice_browsers=not args.no_nice_browsers
        )
    except RuntimeError as err:
        print(f"console bench: {err}", file=sys.stderr)
        return 1
    print(format_console_bench(result))
    return 0


__all__ = ["WsFrame", "batches_of", "decode_frame", "format_console_bench", "main", "run_console_bench"]

if __name__ == "__main__":
    raise SystemExit(main())
