"""A real Baxter limb as an `robot.arm.Arm`, through ROS 1 (Rethink's SDK topics).

What it does on the robot's topics:
- reads `/robot/joint_states` (the limb's 7 joints by name) and `/robot/state` (AssemblyState:
  enabled, stopped, error, e-stop button and source);
- enables the robot through `/robot/set_super_enable` (std_msgs/Bool) at start and on Resume,
  after `/robot/set_super_reset` when an e-stop was released;
- commands the limb with `JointCommand` in POSITION_MODE on `/robot/limb/<arm>/joint_command`
  at 100 Hz, from its own thread (Baxter holds where it is when commands stop for 0.2 s);
- closes / opens the gripper on `/robot/end_effector/<arm>_gripper/command` (the electric
  gripper's `go` command with a position, as baxter_interface does), with the id the gripper
  reports on its `state` topic.

Every command passes through the same limit checks as the simulated arm: the commanded
setpoint IS a `SimulatedArm` stepped at 10 ms (position limits with braking, URDF speed limits,
the acceleration limit), so consecutive commands never differ by more than the speed limit
times 10 ms. A new trajectory changes the setpoint's course at once, within those limits: its
first command goes out when it arrives (at least half a period after the one before, as after
a late tick), not at the next 10 ms tick, and the 10 ms grid restarts there.

Holds: the operator's STOP brakes the setpoint to rest and holds it (commands go on). A fault
holds the arm and latches until the operator resumes: e-stop / robot disabled / robot error
(nothing is commanded), no joint states for `JOINT_STATE_TIMEOUT_S` (nothing is commanded),
the ROS master lost (the setpoint brakes and holds: topics still flow peer to peer). Resume
re-enables the robot where needed and re-syncs the setpoint with the measured joints.
"""

from __future__ import annotations

import json
import os
import sys
import threading
import time
from collections import deque

import numpy as np

from robot.arm import ArmState, ArmStatus, JointLimits, JointTrajectory
from robot.kinematics import ArmKinematics
from robot.ros.baxter_msgs import baxter_messages
from robot.ros.node import MasterWatch, ensure_node
from robot.simulated_arm import DEFAULT_ACCELERATION_LIMIT, SimulatedArm

COMMAND_RATE_HZ = 100.0
JOINT_STATE_TIMEOUT_S = 0.5
ROBOT_STATE_TIMEOUT_S = 1.0
ENABLE_RETRY_S = 1.0
GRIPPER_CLOSED, GRIPPER_OPEN = 0.0, 100.0  # % of travel (EndEffectorState.POSITION_*)
ESTOP_SOURCES = {
    0: "none",
    1: "the e-stop button",
    2: "an unknown source",
    3: "a joint fault",
    4: "a lapse of the brain heartbeat",
}
GIL_SWITCH_S = 0.001
COMMAND_THREAD_NICE = -10  # needs CAP_SYS_NICE (root); without it the thread keeps the default
MIN_COMMAND_GAP_S = 0.005  # a new trajectory's first command waits at least this after the last one
PUBLISH_LOG = 20000  # commands remembered for latency measurements (~200 s)


class RosBaxterArm:
    """One Baxter limb over ROS 1.

    Args:
        kinematics: the limb's kinematics (names, URDF limits, FK).
        home: the home joints (7,) (`reset()` goes there).
        master_uri: the ROS master (the robot's, e.g. http://011502P0001.local:11311).
        acceleration_limit: rad/s^2, as the simulated arm's.
        enable: enable the robot at start (through /robot/set_super_enable).
    """

    def __init__(
        self,
        kinematics: ArmKinematics,
        home: np.ndarray,
        master_uri: str,
        acceleration_limit: float = DEFAULT_ACCELERATION_LIMIT,
        enable: bool = True,
    ) -> None:
        ensure_node(master_uri)
        import rospy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool, Empty

        self._rospy = rospy
        self._msgs = baxter_messages()
        self.kin = kinematics
        self.side = kinematics.arm
        self.master_uri = master_uri
        self.joint_names = kinematics.joint_names
        self._home = kinematics.clip(np.asarray(home, dtype=float))
        self._shaper = SimulatedArm(kinematics, self._home, acceleration_limit=acceleration_limit)
        self.limits: JointLimits = self._shaper.limits
        self.period = 1.0 / COMMAND_RATE_HZ
        self._lock = threading.RLock()
        self._q = self._home.copy()
        self._qd = np.zeros(7)
        self._joints_at: float | None = None  # perf_counter of the last joint state
        self._robot_state = None
        self._robot_state_at: float | None = None
        self._gripper_id: int | None = None
        self._gripper_closed = False
        self._gripper_sequence = 0
        self.stopped = False
        self._running_ok = False  # commanding; False while a fault holds the arm
        self._latched = ""  # the fault that holds the arm until resume()
        self._resume_requested = enable  # the start counts as a resume
        self._last_enable = -1e9
        self._master_back = False
        self.command_serial = 0  # +1 per accepted trajectory (latency measurements)
        self.publish_log: deque[tuple[float, int, tuple[float, ...]]] = deque(maxlen=PUBLISH_LOG)
        self.commands_sent = 0
        self._cmd = self._msgs.JointCommand(mode=self._msgs.JointCommand.POSITION_MODE, names=list(self.joint_names), command=[])
        self._pub_cmd = rospy.Publisher(
            f"/robot/limb/{self.side}/joint_command", self._msgs.JointCommand, queue_size=100, tcp_nodelay=True
        )  # 1 s: nothing dropped when a thread is starved
        self._pub_enable = rospy.Publisher("/robot/set_super_enable", Bool, queue_size=1, latch=False)
        self._pub_reset = rospy.Publisher("/robot/set_super_reset", Empty, queue_size=1)
        self._pub_gripper = rospy.Publisher(
            f"/robot/end_effector/{self.side}_gripper/command", self._msgs.EndEffectorCommand, queue_size=2
        )
        self._Bool, self._Empty = Bool, Empty
        self._subs = [
            rospy.Subscriber("/robot/joint_states", JointState, self._on_joints, queue_size=1, tcp_nodelay=True),
            rospy.Subscriber("/robot/state", self._msgs.AssemblyState, self._on_robot_state, queue_size=1),
            rospy.Subscriber(
                f"/robot/end_effector/{self.side}_gripper/state",
                self._msgs.EndEffectorState,
                self._on_gripper_state,
                queue_size=1,
            ),
        ]
        self._index: dict[str, int] = {n: i for i, n in enumerate(self.joint_names)}
        self._watch = MasterWatch(master_uri, self._on_master_change)
        self._alive = True
        self._replanned = threading.Event()  # set by command / hold / stop: publish now
        # The command thread shares the GIL with the console's loop: by default a waiting thread
        # gets it only after 5 ms, half a command period.
        sys.setswitchinterval(min(sys.getswitchinterval(), GIL_SWITCH_S))
        self._thread = threading.Thread(target=self._loop, name=f"baxter-{self.side}-commands", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ ROS callbacks
    def _on_joints(self, msg) -> None:  # noqa: ANN001 (sensor_msgs/JointState)
        q = self._q.copy()
        qd = self._qd.copy()
        found = 0
        for k, name in enumerate(msg.name):
            i = self._index.get(name)
            if i is None or k >= len(msg.position):
                continue
            q[i] = msg.position[k]
            if k < len(msg.velocity):
                qd[i] = msg.velocity[k]
            found += 1
        if found < 7 or not np.all(np.isfinite(q)):
            return  # another publisher of the topic (the grippers), or a broken message
        with self._lock:
            self._q, self._qd = q, np.nan_to_num(qd)
            self._joints_at = time.perf_counter()

    def _on_robot_state(self, msg) -> None:  # noqa: ANN001 (AssemblyState)
        with self._lock:
            self._robot_state = msg
            self._robot_state_at = time.perf_counter()

    def _on_gripper_state(self, msg) -> None:  # noqa: ANN001 (EndEffectorState)
        with self._lock:
            self._gripper_id = int(msg.id)

    def _on_master_change(self, up: bool) -> None:
        with self._lock:
            self._master_back = up

    # ------------------------------------------------------------------ faults
    def _problem(self, now: float) -> str:
        """Why the arm must not be commanded right now ("" when nothing is wrong)."""
        if not self._watch.up:
            return f"ROS master at {self.master_uri} unreachable"
        if self._joints_at is None:
            return "no /robot/joint_states from the robot yet"
        age = now - self._joints_at
        if age > JOINT_STATE_TIMEOUT_S:
            return f"no /robot/joint_states for {age:.1f} s"
        s = self._robot_state
        if s is None or self._robot_state_at is None or now - self._robot_state_at > ROBOT_STATE_TIMEOUT_S:
            return "no /robot/state from the robot"
        if s.stopped:
            button = {1: "pressed", 3: "released"}.get(int(s.estop_button), "")
            return f"robot e-stopped by {ESTOP_SOURCES.get(int(s.estop_source), 'an unknown source')}" + (
                f" (button {button})" if button else ""
            )
        if s.error:
            return "the robot reports an error"
        if not s.enabled:
            return "robot disabled"
        return ""

    def _update_faults(self, now: float) -> None:
        problem = self._problem(now)
        if self._running_ok and problem:
            self._running_ok = False
            self._latched = problem
            self._resume_requested = False
            self._shaper.stop()  # master lost: the setpoint brakes and holds
        elif not self._running_ok and self._resume_requested:
            if not problem:
                self._running_ok, self._latched = True, ""
                self._resync()
            elif problem == "robot disabled" and now - self._last_enable > ENABLE_RETRY_S:
                self._pub_enable.publish(self._Bool(data=True))
                self._last_enable = now

    def _resync(self) -> None:
        """Setpoint := measured joints, at rest, holding (no jump when commands start again)."""
        s = self._shaper
        s.stopped = False
        s.state = ArmState(s.state.t, self.kin.clip(self._q.copy()), np.zeros(7))
        s.hold()

    # ------------------------------------------------------------------ the 100 Hz loop
    def _loop(self) -> None:
        _raise_thread_priority()
        next_t = time.perf_counter()
        while self._alive and not self._rospy.is_shutdown():
            next_t += self.period
            with self._lock:
                now = time.perf_counter()
                self._update_faults(now)
                # A lost master leaves connections up: keep sending the braking / held setpoint.
                braking = not self._running_ok and self._latched.startswith("ROS master") and self._joints_at is not None
                if self._running_ok or braking:
                    # Always a nominal 10 ms step: commanded speed stays within the limits even
                    # when this thread runs late (the setpoint then moves a little slower).
                    state = self._shaper.step(self.period)
                    self._cmd.command = state.q.tolist()
                    self.publish_log.append((time.perf_counter(), self.command_serial, tuple(self._cmd.command)))
                    self._pub_cmd.publish(self._cmd)
                    self.commands_sent += 1
            sent_at = time.perf_counter()
            delay = next_t - sent_at
            if delay > 0:
                if self._replanned.wait(delay):
                    # A new trajectory (or a hold): its first step goes out now rather than up to
                    # 10 ms later; no sooner than half a period after the last command.
                    self._replanned.clear()
                    time.sleep(max(0.0, sent_at + MIN_COMMAND_GAP_S - time.perf_counter()))
                    next_t = time.perf_counter()  # the 10 ms grid restarts at this command
            elif delay < -5 * self.period:
                next_t = time.perf_counter()  # stalled (a suspended process): do not burst

    # ------------------------------------------------------------------ the Arm protocol
    @property
    def state(self) -> ArmState:
        with self._lock:
            return ArmState(self._shaper.state.t, self._q.copy(), self._qd.copy())

    def command(self, trajectory: JointTrajectory) -> None:
        with self._lock:
            if self.stopped or not self._running_ok:
                return
            self._shaper.command(trajectory)
            self.command_serial += 1
            self._replanned.set()

    def hold(self) -> None:
        with self._lock:
            self._shaper.hold()
            self.command_serial += 1
            self._replanned.set()

    def stop(self) -> None:
        with self._lock:
            self.stopped = True
            self._shaper.stop()
            self._replanned.set()

    def resume(self) -> None:
        """Clear the stop and any latched fault; ValueError (one line) if the robot cannot go on yet."""
        with self._lock:
            s = self._robot_state
            if s is not None and s.stopped and int(s.estop_button) == 1:
                raise ValueError("Baxter's e-stop button is pressed: release it on the robot, then press Resume")
            if not self._watch.up:
                raise ValueError(
                    f"ROS master at {self.master_uri} still unreachable: start it (or the robot) again, then press Resume"
                )
            if self._joints_at is None or time.perf_counter() - self._joints_at > JOINT_STATE_TIMEOUT_S:
                raise ValueError("no /robot/joint_states from the robot: check the robot and the network, then press Resume")
            self.stopped = False
            if s is not None and s.stopped:
                self._pub_reset.publish(self._Empty())  # a released e-stop needs a reset before enabling
            if self._running_ok:
                self._resync()
            else:
                self._resume_requested = True
                self._last_enable = -1e9

    def reset(self, q: np.ndarray | None = None) -> None:
        """Move home (or to `q`) within the limits; a real arm cannot jump."""
        goal = self._home if q is None else self.kin.clip(np.asarray(q, dtype=float))
        with self._lock:
            q0 = self._q.copy()
            n = 30
            s = np.linspace(0.0, 1.0, n)
            ramp = 10 * s**3 - 15 * s**4 + 6 * s**5
            q_traj = q0 + ramp[:, None] * (goal - q0)
            steps = np.abs(np.diff(q_traj, axis=0)) / (0.9 * self.limits.velocity)
            duration = max(1.5, 1.6 * float(np.sum(np.max(steps, axis=1))))
            t = self._shaper.state.t
            self.command(JointTrajectory(t + np.linspace(0.0, duration, n), q_traj))

    def step(self, dt: float) -> ArmState:
        return self.state

    def status(self) -> ArmStatus:
        with self._lock:
            now = time.perf_counter()
            problem = self._problem(now)
            connected = self._joints_at is not None and now - self._joints_at <= JOINT_STATE_TIMEOUT_S
            enabled = bool(self._robot_state is not None and self._robot_state.enabled)
            if self._running_ok:
                fault, message = "", ("arm stopped by the operator: press Resume to continue" if self.stopped else "")
            elif self._latched:
                fault = self._latched
                if problem:
                    message = f"Baxter holding: {problem}" + (
                        "" if problem == "robot disabled" and self._resume_requested else "; press Resume when it is cleared"
                    )
                else:
                    message = f"Baxter holding after: {self._latched}; now clear, press Resume to continue"
            else:
                fault = problem or "starting"
                message = f"Baxter not commanded yet: {fault}" + (
                    " (enabling)" if problem == "robot disabled" and self._resume_requested else ""
                )
            return ArmStatus(connected, enabled, self.stopped, fault, self._gripper_closed, message)

    def set_gripper(self, closed: bool) -> None:
        with self._lock:
            if bool(closed) == self._gripper_closed:
                return
            self._gripper_closed = bool(closed)
            if self._gripper_id is None or not self._running_ok:
                return  # no gripper reported (or holding): nothing to command
            self._gripper_sequence += 1
            position = GRIPPER_CLOSED if closed else GRIPPER_OPEN
            cmd = self._msgs.EndEffectorCommand(
                id=self._gripper_id,
                command=self._msgs.EndEffectorCommand.CMD_GO,
                args=json.dumps({"position": position}),
                sender="handover_console",
                sequence=self._gripper_sequence,
            )
            self._pub_gripper.publish(cmd)

    def gripper_position(self) -> np.ndarray:
        return self.kin.position(self.state.q)

    def close(self) -> None:
        self._alive = False
        self._replanned.set()
        self._watch.close()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=1.0)
        for sub in self._subs:
            sub.unregister()
        for pub in (self._pub_cmd, self._pub_enable, self._pub_reset, self._pub_gripper):
            pub.unregister()


def _raise_thread_priority() -> None:
    """Give the calling thread a higher CPU priority (Linux: per-thread nice), if allowed."""
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), COMMAND_THREAD_NICE)
    except (OSError, AttributeError):
        pass  # an unprivileged user: the default priority


def ros_arm_factory(master_uri: str):  # noqa: ANN201 (an ArmFactory)
    """An `ArmFactory` for `console.session.LiveSession` that drives Baxter through `master_uri`."""

    def make(kinematics: ArmKinematics, home: np.ndarray) -> RosBaxterArm:
        return RosBaxterArm(kinematics, home, master_uri)

    return make


__all__ = [
    "COMMAND_RATE_HZ",
    "COMMAND_THREAD_NICE",
    "ENABLE_RETRY_S",
    "ESTOP_SOURCES",
    "GIL_SWITCH_S",
    "JOINT_STATE_TIMEOUT_S",
    "PUBLISH_LOG",
    "ROBOT_STATE_TIMEOUT_S",
    "RosBaxterArm",
    "ros_arm_factory",
]
