"""STOP ARM, the robot's e-stop and a killed roscore each leave Baxter holding, the console running
and a clear message shown; Resume goes on without restarting anything.

The console session ticks in its own thread at 30 Hz (as the console's loop does) while a
replayed demonstration drives the Baxter stand-in over real ROS 1 on 127.0.0.1.
"""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from ros_fixtures import read_report, requires_ros, wait_for  # noqa: E402
from test_ros_arm import MODEL, FramesSource, demo_frames, standin  # noqa: E402, F401

from console.session import LiveSession, TickResult  # noqa: E402
from estimators.otp.intent import HandoverState  # noqa: E402

pytestmark = requires_ros
HOLD_STILL_RAD = 1e-3  # joints that moved less than this in 0.5 s are holding


class SessionLoop:
    """The session ticked at 30 Hz in a thread; every tick's result and any exception are kept."""

    def __init__(self, session: LiveSession) -> None:
        self.session = session
        self.last: TickResult | None = None
        self.errors: list[BaseException] = []
        self.ticks = 0
        self._running = True
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        period = 1.0 / 30.0
        next_t = time.perf_counter()
        while self._running:
            try:
                self.last = self.session.tick(time.perf_counter(), period)
                self.ticks += 1
            except BaseException as err:  # the console's loop must never see one
                self.errors.append(err)
            next_t += period
            time.sleep(max(0.0, next_t - time.perf_counter()))

    def notice(self) -> str:
        return self.last.notice if self.last is not None else ""

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=3.0)
        self.session.arm.close()


def _start(roscore) -> SessionLoop:  # noqa: ANN001
    from robot.ros.baxter_arm import ros_arm_factory

    session = LiveSession(FramesSource(demo_frames(hold_s=60.0)), MODEL, arm_factory=ros_arm_factory(roscore.uri))
    wait_for(lambda: not session.arm.status().fault, 20, "Baxter enabled and streaming")
    loop = SessionLoop(session)
    # Mid-reach: the handover is active and the arm moves (generous timeouts: a loaded CI machine).
    wait_for(
        lambda: loop.last is not None and loop.last.estimate is not None and loop.last.estimate.state is HandoverState.ACTIVE,
        40,
        "a handover",
    )
    wait_for(lambda: float(np.max(np.abs(session.arm.state.qd))) > 0.05, 30, "the arm reaching")
    return loop


def _holding(loop: SessionLoop, settle_s: float = 0.6) -> float:
    """Largest joint motion (rad) over 0.5 s once `settle_s` passed (the arm brakes first)."""
    time.sleep(settle_s)
    q0 = loop.session.arm.state.q
    time.sleep(0.5)
    return float(np.max(np.abs(loop.session.arm.state.q - q0)))


def _reaches_target(loop: SessionLoop, timeout: float = 40.0) -> None:
    session = loop.session
    wait_for(
        lambda: session.driver.plan is not None and float(np.max(np.abs(session.arm.state.q - session.driver.plan.q[-1]))) < 0.01,
        timeout,
        "the arm at its target",
    )


def test_stop_arm_holds_and_resume_goes_on(roscore, standin, tmp_path) -> None:  # noqa: ANN001
    loop = _start(roscore)
    try:
        speed = float(np.max(np.abs(loop.session.arm.state.qd)))
        loop.session.stop_arm()
        moved = _holding(loop)
        print(f"\nSTOP ARM at {speed:.2f} rad/s (fastest joint): held, {moved:.1e} rad of motion over 0.5 s after 0.6 s")
        assert moved < HOLD_STILL_RAD, f"the arm moved {moved} rad while stopped"
        assert loop.notice() == "arm stopped by the operator: press Resume to continue"
        assert loop.last is not None and loop.last.arm_stopped
        sent = loop.session.arm.commands_sent  # type: ignore[attr-defined]
        time.sleep(0.3)
        assert loop.session.arm.commands_sent > sent, "STOP holds by commanding the held joints"  # type: ignore[attr-defined]
        loop.session.resume_arm()
        _reaches_target(loop)
        assert loop.notice() != "arm stopped by the operator: press Resume to continue"
        report = read_report(standin.report_pub, tmp_path / "r.json")
        assert report["violation_count"] == 0, report["violations"]
        assert not loop.errors
    finally:
        loop.close()


def test_estop_holds_until_released_and_resumed(roscore, standin, tmp_path) -> None:  # noqa: ANN001
    from std_msgs.msg import Bool

    loop = _start(roscore)
    try:
        t_press = time.perf_counter()
        standin.estop_pub.publish(Bool(data=True))
        wait_for(lambda: "e-stopped" in loop.notice(), 5.0, "the e-stop message")
        t_seen = time.perf_counter()
        print(f"\ne-stop pressed -> message shown in the console session: {(t_seen - t_press) * 1e3:.0f} ms")
        assert (
            loop.notice()
            == "Baxter holding: robot e-stopped by the e-stop button (button pressed); press Resume when it is cleared"
        )
        assert _holding(loop, 0.2) < HOLD_STILL_RAD
        with pytest.raises(ValueError, match="e-stop button is pressed"):
            loop.session.resume_arm()
        # The message shows once the arm's thread latched the e-stop: nothing is published after
        # it, and the robot receives nothing more.
        late = [t for t, _, _ in loop.session.arm.publish_log if t > t_seen]  # type: ignore[attr-defined]
        assert not late, f"{len(late)} commands published after the e-stop was shown"
        received = len(read_report(standin.report_pub, tmp_path / "r0.json")["limbs"]["right"]["times"])
        time.sleep(0.5)
        report = read_report(standin.report_pub, tmp_path / "r1.json")
        assert len(report["limbs"]["right"]["times"]) == received, "commands reached the e-stopped robot"
        standin.estop_pub.publish(Bool(data=False))  # released on the robot
        wait_for(lambda: "button released" in loop.notice(), 5.0, "the release")
        loop.session.resume_arm()  # reset + enable, then the reach goes on
        wait_for(lambda: not loop.session.arm.status().fault, 15.0, "Baxter enabled again")
        _reaches_target(loop)
        report = read_report(standin.report_pub, tmp_path / "r2.json")
        assert report["violation_count"] == 0, report["violations"]
        assert report["enabled"] and not report["stopped"]
        assert [e for _, e in report["events"]][-2:] == ["reset -> stopped False", "enable True -> enabled True"]
        assert not loop.errors
    finally:
        loop.close()


def test_killed_roscore_holds_and_resumes_without_restart(roscore, standin, tmp_path) -> None:  # noqa: ANN001
    import xmlrpc.client

    loop = _start(roscore)
    try:
        t_kill = time.perf_counter()
        roscore.kill()
        wait_for(lambda: "unreachable" in loop.notice(), 5.0, "the master-lost message")
        print(f"\nroscore killed -> message: {(time.perf_counter() - t_kill) * 1e3:.0f} ms")
        assert loop.notice() == f"Baxter holding: ROS master at {roscore.uri} unreachable; press Resume when it is cleared"
        assert _holding(loop) < HOLD_STILL_RAD
        ticks = loop.ticks
        time.sleep(0.5)
        assert loop.ticks > ticks + 10 and not loop.errors, "the console keeps running without a master"
        with pytest.raises(ValueError, match="still unreachable"):
            loop.session.resume_arm()
        t_start = time.perf_counter()
        roscore.start()
        wait_for(lambda: "now clear" in loop.notice(), 20.0, "the master back")
        print(f"roscore started again -> 'now clear' message {(time.perf_counter() - t_start):.1f} s after the restart began")

        # The console's node registered again with the new master (new nodes can find it).
        def registered() -> bool:
            pubs, subs, _ = xmlrpc.client.ServerProxy(roscore.uri).getSystemState("/test")[2]
            return "/robot/limb/right/joint_command" in {t for t, _ in pubs} and "/robot/joint_states" in {t for t, _ in subs}

        wait_for(registered, 15.0, "the arm's topics registered again")
        loop.session.resume_arm()
        _reaches_target(loop)
        report = read_report(standin.report_pub, tmp_path / "r.json")
        assert report["violation_count"] == 0, report["violations"]
        assert not loop.errors
    finally:
        loop.close()
