"""`handover bench --ros`: frame-to-command latency and command stream against a Baxter stand-in.

Starts a roscore on a free loopback port and the Baxter stand-in (`robot.ros.baxter_standin`,
Baxter's topics and URDF limit checks), then replays a shipped demonstration in a loop through
the console's session (the shipped model, the ROS arm) on the console's 30 Hz tick. Per
re-plan it measures the time from the frames entering the pipeline to the plan's first command
published, and to that command received by the stand-in (CLOCK_MONOTONIC is shared by the
processes). 12 s of replay give about 13 re-plans: their p99 is their maximum, hence this
benchmark. Reported with the command rate, the limit violations the stand-in saw and the
load average, as the other benchmarks are.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from console.session import LiveSession
from console.sources.frame_sources import replay_source
from estimators.geometry.sensor_pose import STATIC_DIR
from estimators.io.model_folder import load_model
from robot.ros.environment import require_ros

TICK_S = 1.0 / 30.0  # the console loop's period
TARGET_P99_MS = 20.0  # frame-to-command, received by the robot
DEFAULT_DEMO = "demo_03.csv"


def run_ros_bench(seconds: float = 60.0, demo: str = DEFAULT_DEMO) -> dict[str, float]:
    """Replay `demo` (a shipped demonstration) for `seconds` against the stand-in; the measures by name."""
    require_ros()
    if shutil.which("roscore") is None:
        raise RuntimeError("bench --ros: roscore not found (install ROS 1: ros-core)")
    import rospy
    from std_msgs.msg import String

    from robot.ros.baxter_arm import ros_arm_factory
    from robot.ros.local_master import Node, Roscore, free_loopback_port, read_report
    from robot.ros.node import ensure_node

    home = Path(tempfile.mkdtemp(prefix="handover-ros-bench-"))
    core = Roscore(free_loopback_port(), home)
    core.start()
    standin = None
    try:
        os.environ.update({"ROS_MASTER_URI": core.uri, "ROS_IP": "127.0.0.1", "ROS_HOME": str(home)})
        ensure_node(core.uri, "handover_bench")
        standin = Node(core, "robot.ros.baxter_standin", "--master", core.uri, ready="baxter_standin: ready")
        report_pub = rospy.Publisher("/standin/report", String, queue_size=1)
        _wait(lambda: report_pub.get_num_connections() > 0, 30, "the stand-in's report topic")
        model = load_model()
        source = replay_source(STATIC_DIR / "demonstrations" / demo, model.sensor_pose, loop=True)
        session = LiveSession(source, model, arm_factory=ros_arm_factory(core.uri))
        arm = session.arm
        _wait(lambda: not arm.status().fault, 30, "Baxter (the stand-in) enabled and streaming")
        entered: dict[int, float] = {}
        load_before = os.getloadavg()[0]
        next_t = time.perf_counter()
        end = next_t + seconds
        while time.perf_counter() < end:
            result = session.tick(time.perf_counter(), TICK_S)
            serial = arm.command_serial  # type: ignore[attr-defined]
            if serial not in entered and result.entered_at is not None:
                entered[serial] = result.entered_at
            next_t += TICK_S
            time.sleep(max(0.0, next_t - time.perf_counter()))
        load = max(load_before, os.getloadavg()[0])
        arm.close()  # no more commands: the report then holds every one published
        time.sleep(0.2)
        report = read_report(report_pub, home / "report.json")
        return _measures(entered, list(arm.publish_log), report, seconds, load)  # type: ignore[attr-defined]
    finally:
        if standin is not None:
            standin.stop()
        core.kill()
        shutil.rmtree(home, ignore_errors=True)


@dataclass(frozen=True)
class ReplanLatencies:
    """Per re-plan (in the order the plans were made), milliseconds from its frames entering the pipeline.

    Attributes:
        published_ms: shape (n,), to the plan's first command published.
        received_ms: shape (n,), to that command received by the robot.
        lost: the plans (command serials) whose first command was published but never received.
    """

    published_ms: np.ndarray
    received_ms: np.ndarray
    lost: tuple[int, ...]


def replan_latencies(entered: dict[int, float], publish_log: list, limb: dict) -> ReplanLatencies:
    """Match each plan's first published command (the arm's `publish_log`) to its arrival in the stand-in's report.

    Args:
        entered: command serial -> perf_counter time its frames entered the pipeline (serial 0,
            the start, is skipped).
        publish_log: the arm's (perf_counter time, serial, command values) per command sent.
        limb: the stand-in's report for the limb ("times" and "values" of every command received).
    """
    arrivals: dict[tuple[float, ...], list[float]] = {}
    for t, v in zip(limb["times"], limb["values"]):
        arrivals.setdefault(tuple(v), []).append(t)
    first_pub: dict[int, tuple[float, tuple[float, ...]]] = {}
    for t_pub, serial, values in publish_log:
        first_pub.setdefault(serial, (t_pub, values))
    to_pub, to_robot, lost = [], [], []
    for serial, t_in in entered.items():
        if serial == 0 or serial not in first_pub:
            continue
        t_pub, values = first_pub[serial]
        got = [t for t in arrivals.get(values, []) if t >= t_pub - 1e-6]
        if not got:
            lost.append(serial)
            continue
        to_pub.append((t_pub - t_in) * 1e3)
        to_robot.append((got[0] - t_in) * 1e3)
    return ReplanLatencies(np.asarray(to_pub), np.asarray(to_robot), tuple(lost))


def _measures(entered: dict[int, float], publish_log: list, report: dict, seconds: float, load: float) -> dict[str, float]:
    limb = report["limbs"]["right"]
    replans = replan_latencies(entered, publish_log, limb)
    if not replans.received_ms.size:
        raise RuntimeError("bench --ros: no re-plan reached the stand-in (did a handover start?)")
    times = np.asarray(limb["times"])
    lat, pub = replans.received_ms, replans.published_ms
    return {
        "replans": float(lat.size),
        "seconds": seconds,
        **{f"latency_ms_p{q}": float(np.percentile(lat, q)) for q in (50, 90, 99)},
        "latency_ms_max": float(lat.max()),
        "published_ms_p50": float(np.percentile(pub, 50)),
        "published_ms_p99": float(np.percentile(pub, 99)),
        "commands": float(times.size),
        "command_rate_hz": float((times.size - 1) / (times[-1] - times[0])),
        "violations": float(report["violation_count"]),
        "load_average": load,
        "cores": float(os.cpu_count() or 1),
    }


def _wait(predicate, timeout: float, what: str) -> None:  # noqa: ANN001
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise RuntimeError(f"bench --ros: timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(0.02)


def format_ros_bench(r: dict[str, float]) -> str:
    """The result of `run_ros_bench` as a Markdown table."""
    met = "met" if r["latency_ms_p99"] < TARGET_P99_MS else "NOT met"
    rows = [
        ("re-plans measured", f"{r['replans']:.0f} over {r['seconds']:.0f} s of replay"),
        (
            "frame in -> first command received by the robot",
            f"p50 {r['latency_ms_p50']:.2f} ms, p90 {r['latency_ms_p90']:.2f}, p99 {r['latency_ms_p99']:.2f} (target < {TARGET_P99_MS:.0f}: {met}), max {r['latency_ms_max']:.2f}",
        ),
        ("frame in -> first command published", f"p50 {r['published_ms_p50']:.2f} ms, p99 {r['published_ms_p99']:.2f}"),
        (
            "command stream",
            f"{r['commands']:.0f} commands at {r['command_rate_hz']:.2f} Hz, {r['violations']:.0f} limit violations",
        ),
        ("load average (1 min)", f"{r['load_average']:.2f} on {r['cores']:.0f} cores"),
    ]
    return "\n".join(["| measure | value |", "|---|---|"] + [f"| {a} | {b} |" for a, b in rows])


__all__ = ["TARGET_P99_MS", "ReplanLatencies", "format_ros_bench", "replan_latencies", "run_ros_bench"]
