"""A replayed handover drives the Baxter stand-in through the console session over real ROS 1.

The stand-in (`robot.ros.baxter_standin`, a subprocess) plays the robot's side and checks every
JointCommand it receives against the URDF limits; everything on the console's side is the
real code path: `LiveSession` -> `ReachDriver` -> `RosBaxterArm` -> rospy -> TCPROS on
127.0.0.1. Also: the Baxter messages' MD5 sums are Baxter's, and both arms satisfy `Arm`.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from conftest import DEMOS  # noqa: E402
from machine_load import CpuWatch  # noqa: E402
from ros_fixtures import Node, read_report, requires_ros, wait_for  # noqa: E402

from console.commands.ros_bench import replan_latencies  # noqa: E402
from console.session import LiveSession  # noqa: E402
from estimators.evaluation.response_time import _holding_frames  # noqa: E402
from estimators.geometry.frames import BodiesFrame, Frame, frames_of  # noqa: E402
from estimators.io.model_folder import load_model  # noqa: E402
from estimators.io.recordings import read_recording  # noqa: E402
from robot.arm import Arm  # noqa: E402
from robot.kinematics import ArmKinematics  # noqa: E402
from robot.simulated_arm import SimulatedArm  # noqa: E402

MODEL = load_model()
TICK_S = 1.0 / 30.0


class FramesSource:
    """Robot-frame frames delivered on the console's clock (a replay with the giver holding after)."""

    kind = "replay"
    label = "replay (test)"

    def __init__(self, frames: list[Frame]) -> None:
        start = frames[0].t
        self.frames = [Frame(f.t - start, f.joints, f.points, f.frame) for f in frames]
        self.t0: float | None = None
        self.next = 0

    def poll(self, now: float) -> list[BodiesFrame]:
        self.t0 = now if self.t0 is None else self.t0
        out = []
        while self.next < len(self.frames) and self.frames[self.next].t <= now - self.t0:
            f = self.frames[self.next]
            out.append(BodiesFrame(f.t, {1: f.joints}, f.frame))
            self.next += 1
        return out

    def close(self) -> None:
        pass

    @property
    def done(self) -> bool:
        return self.next >= len(self.frames)


def demo_frames(name: str = "demo_03.csv", hold_s: float = 3.0) -> list[Frame]:
    rec = read_recording(DEMOS / name)
    frames = list(frames_of(rec, MODEL.sensor_pose))
    return frames + _holding_frames(frames[-1], hold_s)


@requires_ros
def test_baxter_message_md5s_are_baxters() -> None:
    from robot.ros.baxter_msgs import baxter_messages

    m = baxter_messages()
    # `rosmsg md5` of baxter_core_msgs on a Baxter SDK install (as in rosserial / roslisp builds).
    assert m.JointCommand._md5sum == "19bfec8434dd568ab3c633d187c36f2e"
    assert m.AssemblyState._md5sum == "356d9dd237ce73b2667da9235f541933"
    assert m.EndEffectorCommand._md5sum == "c003234e90416f2ca02ac7837c42cbb7"
    assert m.EndEffectorState._md5sum == "ade777f069d738595bc19e246b8ec7a0"
    assert m.JointCommand._type == "baxter_core_msgs/JointCommand"
    assert (m.JointCommand.POSITION_MODE, m.EndEffectorCommand.CMD_GO) == (1, "go")
    assert m.AssemblyState().__slots__ == ["ready", "enabled", "stopped", "error", "estop_button", "estop_source"]


def test_simulated_arm_is_an_arm() -> None:
    arm = SimulatedArm(ArmKinematics("right"))
    assert isinstance(arm, Arm)
    assert arm.joint_names == tuple(f"right_{s}" for s in ("s0", "s1", "e0", "e1", "w0", "w1", "w2"))
    assert np.all(arm.limits.lower < arm.limits.upper) and arm.limits.acceleration == 6.0
    assert not arm.status().holding
    arm.stop()
    assert arm.status().holding and "Resume" in arm.status().message


def _run_session(session: LiveSession, source: FramesSource, until, on_tick=None, timeout: float = 120.0) -> list:  # noqa: ANN001
    """Tick the session at 30 Hz (as the console's loop does) until `until()`; returns the results."""
    results = []
    period = TICK_S
    next_t = time.perf_counter()
    end = next_t + timeout
    while time.perf_counter() < end and not until():
        now = time.perf_counter()
        r = session.tick(now, period)
        results.append(r)
        if on_tick is not None:
            on_tick(r)
        next_t += period
        time.sleep(max(0.0, next_t - time.perf_counter()))
    return results


@pytest.fixture()
def standin(roscore):  # noqa: ANN001, ANN201
    import rospy
    from std_msgs.msg import Bool, String

    node = Node(roscore, "robot.ros.baxter_standin", "--master", roscore.uri, ready="baxter_standin: ready")
    report_pub = rospy.Publisher("/standin/report", String, queue_size=1)
    estop_pub = rospy.Publisher("/standin/estop", Bool, queue_size=1)
    wait_for(
        lambda: report_pub.get_num_connections() > 0 and estop_pub.get_num_connections() > 0, 30, "the stand-in's subscriptions"
    )
    node.report_pub, node.estop_pub = report_pub, estop_pub  # type: ignore[attr-defined]
    yield node
    node.stop()
    report_pub.unregister()
    estop_pub.unregister()


def _ros_session(roscore, frames: list[Frame]) -> tuple[LiveSession, FramesSource]:  # noqa: ANN001
    from robot.ros.baxter_arm import ros_arm_factory

    source = FramesSource(frames)
    session = LiveSession(source, MODEL, arm_factory=ros_arm_factory(roscore.uri))
    wait_for(lambda: not session.arm.status().fault, 30, "Baxter enabled and streaming")
    return session, source


@requires_ros
def test_replayed_handover_drives_the_standin(roscore, standin, tmp_path) -> None:  # noqa: ANN001
    session, source = _ros_session(roscore, demo_frames())
    arm = session.arm
    serial_entered: dict[int, float] = {}
    plans = []

    def on_tick(r) -> None:  # noqa: ANN001
        s = arm.command_serial  # type: ignore[attr-defined]
        if s not in serial_entered and r.entered_at is not None:
            serial_entered[s] = r.entered_at
        if session.driver.plan is not None and (not plans or plans[-1] is not session.driver.plan):
            plans.append(session.driver.plan)

    watch = CpuWatch()  # timing is judged only if the test had its CPU
    results = _run_session(session, source, until=lambda: source.done and session.handovers_total >= 1, on_tick=on_tick)
    time.sleep(0.5)
    arm.close()  # no more commands: the report then holds every one published
    time.sleep(0.2)
    report = read_report(standin.report_pub, tmp_path / "report.json")
    limb = report["limbs"]["right"]
    final_plan = plans[-1]
    publish_log = list(arm.publish_log)  # type: ignore[attr-defined]

    assert any(r.estimate is not None and r.estimate.active for r in results), "the replay should start a handover"
    notices = sorted({r.notice for r in results if r.notice})
    assert session.handovers_total == 1 and session.history[-1].response_time is not None, (
        f"the handover ends with the gripper settled at the OTP; notices: {notices}"
    )
    print(f"\nresponse time {session.history[-1].response_time:.2f} s (giver's reach {session.history[-1].reach_duration:.2f} s)")
    # Every command the robot received was within the URDF position, speed and acceleration limits.
    assert report["violation_count"] == 0, report["violations"]
    times = np.array(limb["times"])
    rate = (len(times) - 1) / (times[-1] - times[0])
    per_second = np.diff(np.searchsorted(times, np.arange(times[0], times[-1], 1.0)))
    judged = not watch.starved()
    print(
        f"\ncommands: {len(times)} at {rate:.2f} Hz over {times[-1] - times[0]:.1f} s; per 1-s window min {per_second.min()} max {per_second.max()} ({watch.describe()}{'' if judged else ': timing not judged'})"
    )
    # Never faster than 100 Hz (each command steps the setpoint by a nominal 10 ms); 100 +- 5 Hz
    # unless other jobs or the VM's host take the cores (a starved process sends fewer).
    assert rate <= 105.0
    assert rate >= 95.0 or not judged
    # The stand-in's joints reach the final plan's joint target (the integrated OTP's IK solution).
    q_final = np.array(limb["q"])
    err = np.abs(q_final - final_plan.q[-1])
    print(
        f"final joint error to the target: max {err.max():.4f} rad; gripper {np.linalg.norm(session.kin.position(q_final) - final_plan.gripper_target) * 100:.2f} cm from its target"
    )
    assert err.max() < 0.01
    # The gripper was closed at the OTP (EndEffectorCommand go, position 0).
    closes = [g for g in report["gripper_commands"] if g["side"] == "right" and g["args"].get("position") == 0.0]
    assert closes and report["limbs"]["right"]["gripper_position"] == 0.0
    # Frame-to-command latency: a frame enters the pipeline -> the first command of the plan it
    # caused arrives at the stand-in (CLOCK_MONOTONIC is shared by the processes).
    replans = replan_latencies(serial_entered, publish_log, limb)
    assert not replans.lost, (
        f"serials {replans.lost}: published, never received; {len(publish_log)} published, {len(limb['times'])} received"
    )
    lat = replans.received_ms
    print(
        f"frame-to-command latency over {lat.size} re-plans: p50 {np.percentile(lat, 50):.2f} ms, p99 {np.percentile(lat, 99):.2f} ms, max {lat.max():.2f} ms"
    )
    assert lat.size >= 5
    # A re-plan reaches the robot within the console tick that made it (it neither waits for the
    # next frame nor queues behind older commands). The p99 target (< 20 ms) is a speed target:
    # `handover bench --ros` measures it over many re-plans; one replay's 18 give only its max.
    assert np.median(lat) < TICK_S * 1e3 or not judged


@requires_ros
def test_handover_console_command_drives_the_standin(roscore, standin, tmp_path) -> None:  # noqa: ANN001
    """`handover console --robot ros:URI --source replay:FILE` as a user runs it (subprocess, loopback)."""
    import os
    import signal
    import subprocess

    import rospy
    from ros_fixtures import free_port, loopback_env
    from std_msgs.msg import String

    states: list[str] = []
    sub = rospy.Subscriber("/handover/state", String, lambda m: states.append(m.data), queue_size=100)
    handover = Path(sys.executable).with_name("handover")
    log = open(tmp_path / "console.log", "wb")
    proc = subprocess.Popen(
        [str(handover), "console", "--robot", f"ros:{roscore.uri}", "--arm", "right", "--source", f"replay:{DEMOS / 'demo_03.csv'}", "--port", str(free_port()), "--light"],
        env=loopback_env(roscore.uri, roscore.ros_home), stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
    )  # fmt: skip
    try:
        wait_for(lambda: "active" in states, 60, "the console's handover state on /handover/state")
        wait_for(
            lambda: len(read_report(standin.report_pub, tmp_path / "report.json")["limbs"]["right"]["times"]) > 100,
            60,
            "100 commands at the stand-in",
        )
        report = read_report(standin.report_pub, tmp_path / "report.json")
        assert report["enabled"]
        assert report["violation_count"] == 0, report["violations"]
    finally:
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl+C
        code = proc.wait(timeout=20)
        sub.unregister()
        log.close()
    output = (tmp_path / "console.log").read_text(errors="replace")
    assert code == 0, output[-3000:]
    assert "handover console: open http://127.0.0.1:" in output


@requires_ros
def test_ros_bench_measures_latency_over_many_replans(tmp_path: Path) -> None:
    """`handover bench --ros` (its own roscore and stand-in, in a process of its own: rospy allows one master per process)."""
    import json
    import subprocess

    out = tmp_path / "bench"
    watch = CpuWatch()
    run = subprocess.run(
        [sys.executable, "-m", "console.cli", "bench", "--ros", "--ros-seconds", "12", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    print(run.stdout)
    r = json.loads((out / "ros_bench.json").read_text(encoding="utf-8"))
    assert "frame in -> first command received by the robot" in (out / "ros_bench.md").read_text(encoding="utf-8")
    # 9 measured (13 before session 24: demo_03's handover ended on a 0.25 s silence of the
    # tracker at 5.9 s, the target jumped to the hand's last seen position and back when the reach
    # resumed; 18 before session 13: a hand slowing mid-reach, 0.34 m short of where the learned
    # estimate puts the OTP, no longer pulls the estimate, so it moves, and re-plans, less).
    # A starved bench ticks less often, and re-plans less; it must still re-plan.
    judged = not watch.starved()
    assert r["replans"] >= (7 if judged else 1), f"12 s of replay hold at least one reach's re-plans ({watch.describe()})"
    assert r["violations"] == 0
    assert r["latency_ms_p50"] <= r["latency_ms_p90"] <= r["latency_ms_p99"] <= r["latency_ms_max"]
    assert 0.0 < r["published_ms_p50"] < r["latency_ms_p50"]  # received after it was published
    assert r["command_rate_hz"] <= 105.0
    assert r["command_rate_hz"] >= 95.0 or not judged, watch.describe()
