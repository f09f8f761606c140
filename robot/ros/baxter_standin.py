"""A Baxter stand-in: a small rospy node that plays the robot's side of Rethink's SDK topics.

For tests and for dry runs of `handover console --robot ros` without a robot:

    python -m robot.ros.baxter_standin --master http://127.0.0.1:11311

It subscribes to `/robot/limb/{left,right}/joint_command` (JointCommand), moves each limb
toward its newest POSITION_MODE command at Baxter's URDF joint speed limits (and holds after
0.2 s without commands, as Baxter does), publishes `/robot/joint_states` at 100 Hz and
`/robot/state` (AssemblyState) at 50 Hz, answers `/robot/set_super_enable` (Bool) and
`/robot/set_super_reset` (Empty) and the grippers' EndEffectorCommand (`go` with a position,
`grip`, `release`), publishing each gripper's EndEffectorState. It boots disabled, as Baxter
does. `/standin/estop` (Bool) presses (True) or releases (False) its e-stop.

It also checks every command it receives — joint names, mode, finite values, the URDF position
limits, the speed limits between consecutive commands (10 ms apart at 100 Hz) and the
acceleration limit — and keeps a report (commands' arrival times and values, violations),
written as JSON on `/standin/report` (String: the path) and at exit (`--report FILE`).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np

from robot.baxter import arm_joint_names, check_arm
from robot.kinematics import ArmKinematics
from robot.ros.baxter_msgs import baxter_messages
from robot.ros.node import MasterWatch, ensure_node
from robot.simulated_arm import DEFAULT_ACCELERATION_LIMIT

RATE_HZ = 100.0
COMMAND_TIMEOUT_S = 0.2  # Baxter's default joint_command_timeout
NOMINAL_DT = 0.01  # commands are expected 10 ms apart
# Within Baxter's command timeout, commands form one stream: each must be within a 10 ms speed
# step of the one before (the sender steps its setpoint 10 ms per command even when late);
# after a longer gap the next command is checked against where the arm is.
STREAM_GAP_S = COMMAND_TIMEOUT_S
GRIPPER_ID = 65538  # Baxter's electric gripper
MAX_VIOLATIONS_KEPT = 20


class _Limb:
    def __init__(self, side: str, q0: np.ndarray, accel: float) -> None:
        arm = check_arm(side)
        kin = ArmKinematics(arm)
        self.side = side
        self.names = arm_joint_names(arm)
        self.lower, self.upper, self.vmax = kin.lower, kin.upper, kin.velocity_limit
        self.accel = accel
        self.q = np.clip(q0, self.lower, self.upper)
        self.qd = np.zeros(7)
        self.target: np.ndarray | None = None
        self.last_command_at = -1e9
        self.prev: list[tuple[float, np.ndarray]] = []  # the last two commands of this stream
        self.times: list[float] = []
        self.values: list[list[float]] = []
        self.gripper_position = 100.0


class BaxterStandIn:
    """The stand-in's state and callbacks (one per process)."""

    def __init__(self, q0: dict[str, np.ndarray], accel: float = DEFAULT_ACCELERATION_LIMIT, master_uri: str = "") -> None:
        import rospy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool, Empty, String

        self.rospy = rospy
        self.msgs = baxter_messages()
        self.lock = threading.Lock()
        self.limbs = {side: _Limb(side, q0[side], accel) for side in ("left", "right")}
        self.enabled = False
        self.stopped = False
        self.estop_button = 0
        self.violations: list[str] = []
        self.violation_count = 0
        self.commands_while_stopped = 0
        self.commands_while_disabled = 0
        self.events: list[tuple[float, str]] = []
        self.gripper_commands: list[dict[str, object]] = []
        self.JointState = JointState
        self.pub_joints = rospy.Publisher("/robot/joint_states", JointState, queue_size=1, tcp_nodelay=True)
        self.pub_state = rospy.Publisher("/robot/state", self.msgs.AssemblyState, queue_size=1)
        self.pub_grippers = {
            s: rospy.Publisher(f"/robot/end_effector/{s}_gripper/state", self.msgs.EndEffectorState, queue_size=1)
            for s in self.limbs
        }
        for side in self.limbs:
            rospy.Subscriber(
                f"/robot/limb/{side}/joint_command",
                self.msgs.JointCommand,
                self._on_command,
                callback_args=side,
                queue_size=None,
                tcp_nodelay=True,
            )  # never drop one: each is checked
            rospy.Subscriber(
                f"/robot/end_effector/{side}_gripper/command",
                self.msgs.EndEffectorCommand,
                self._on_gripper,
                callback_args=side,
                queue_size=10,
            )
        rospy.Subscriber("/robot/set_super_enable", Bool, self._on_enable, queue_size=10)
        rospy.Subscriber("/robot/set_super_reset", Empty, self._on_reset, queue_size=10)
        rospy.Subscriber("/standin/estop", Bool, self._on_estop, queue_size=10)
        rospy.Subscriber("/standin/report", String, self._on_report, queue_size=10)
        self.watch = MasterWatch(master_uri) if master_uri else None  # re-registers after a master restart

    # ------------------------------------------------------------------ checks
    def _violation(self, text: str) -> None:
        self.violation_count += 1
        if len(self.violations) < MAX_VIOLATIONS_KEPT:
            self.violations.append(text)

    def _check(self, limb: _Limb, now: float, msg) -> np.ndarray | None:  # noqa: ANN001
        n = len(self.violations)
        if msg.mode != self.msgs.JointCommand.POSITION_MODE:
            self._violation(f"{limb.side}: mode {msg.mode}, expected POSITION_MODE")
        if tuple(msg.names) != limb.names or len(msg.command) != 7:
            self._violation(f"{limb.side}: names {list(msg.names)} with {len(msg.command)} values, expected {list(limb.names)}")
            return None
        q = np.asarray(msg.command, dtype=float)
        if not np.all(np.isfinite(q)):
            self._violation(f"{limb.side}: non-finite command {q.tolist()}")
            return None
        tol = 1e-9
        if np.any(q < limb.lower - tol) or np.any(q > limb.upper + tol):
            self._violation(f"{limb.side}: command {q.tolist()} outside the URDF position limits")
        if limb.prev and now - limb.prev[-1][0] <= STREAM_GAP_S:
            ref = limb.prev[-1][1]
        else:
            limb.prev = []
            ref = limb.q  # a new stream starts from where the arm is
        step = np.abs(q - ref)
        if np.any(step > limb.vmax * NOMINAL_DT * (1 + 1e-6) + tol):
            j = int(np.argmax(step / limb.vmax))
            self._violation(
                f"{limb.side}: joint {limb.names[j]} moved {step[j]:.5f} rad in one command, speed limit allows {limb.vmax[j] * NOMINAL_DT:.5f}"
            )
        if len(limb.prev) == 2:
            dd = np.abs((q - limb.prev[1][1]) - (limb.prev[1][1] - limb.prev[0][1]))
            if np.any(dd > limb.accel * NOMINAL_DT**2 * (1 + 1e-6) + tol):
                j = int(np.argmax(dd))
                self._violation(
                    f"{limb.side}: joint {limb.names[j]} accelerated {dd[j] / NOMINAL_DT**2:.2f} rad/s^2, limit {limb.accel:.2f}"
                )
        limb.prev = (limb.prev + [(now, q)])[-2:]
        return q if len(self.violations) == n else None

    # ------------------------------------------------------------------ callbacks
    def _on_command(self, msg, side: str) -> None:  # noqa: ANN001
        now = time.perf_counter()
        with self.lock:
            limb = self.limbs[side]
            limb.times.append(now)
            limb.values.append(list(msg.command))
            q = self._check(limb, now, msg)
            if self.stopped:
                self.commands_while_stopped += 1
                return
            if not self.enabled:
                self.commands_while_disabled += 1
                return
            if q is not None:
                limb.target = q
                limb.last_command_at = now

    def _on_gripper(self, msg, side: str) -> None:  # noqa: ANN001
        with self.lock:
            try:
                args = json.loads(msg.args) if msg.args else {}
            except ValueError:
                args = {}
            self.gripper_commands.append(
                {"t": time.perf_counter(), "side": side, "id": int(msg.id), "command": msg.command, "args": args}
            )
            if int(msg.id) != GRIPPER_ID or self.stopped or not self.enabled:
                return
            if msg.command == self.msgs.EndEffectorCommand.CMD_GO and "position" in args:
                self.limbs[side].gripper_position = float(np.clip(float(args["position"]), 0.0, 100.0))
            elif msg.command == self.msgs.EndEffectorCommand.CMD_GRIP:
                self.limbs[side].gripper_position = 0.0
            elif msg.command == self.msgs.EndEffectorCommand.CMD_RELEASE:
                self.limbs[side].gripper_position = 100.0

    def _on_enable(self, msg) -> None:  # noqa: ANN001
        with self.lock:
            if msg.data and not self.stopped:
                self.enabled = True
            elif not msg.data:
                self.enabled = False
            self.events.append((time.perf_counter(), f"enable {bool(msg.data)} -> enabled {self.enabled}"))

    def _on_reset(self, _msg) -> None:  # noqa: ANN001
        with self.lock:
            if self.stopped and self.estop_button != 1:
                self.stopped, self.estop_button = False, 0
            self.events.append((time.perf_counter(), f"reset -> stopped {self.stopped}"))

    def _on_estop(self, msg) -> None:  # noqa: ANN001
        with self.lock:
            if msg.data:
                self.stopped, self.enabled, self.estop_button = True, False, 1
                for limb in self.limbs.values():
                    limb.target, limb.qd = None, np.zeros(7)
            elif self.estop_button == 1:
                self.estop_button = 3  # released; still stopped until reset
            self.events.append((time.perf_counter(), f"estop {bool(msg.data)}"))

    def _on_report(self, msg) -> None:  # noqa: ANN001
        self.write_report(Path(msg.data))

    # ------------------------------------------------------------------ the robot's loop
    def step(self, dt: float) -> None:
        now = time.perf_counter()
        with self.lock:
            for limb in self.limbs.values():
                if limb.target is not None and now - limb.last_command_at > COMMAND_TIMEOUT_S:
                    limb.target = None  # Baxter's command timeout: hold where it is
                if limb.target is None or self.stopped or not self.enabled:
                    limb.qd = np.zeros(7)
                    continue
                move = np.clip(limb.target - limb.q, -limb.vmax * dt, limb.vmax * dt)
                limb.q = np.clip(limb.q + move, limb.lower, limb.upper)
                limb.qd = move / dt
            names, q, qd = ["head_pan"], [0.0], [0.0]
            for side in ("left", "right"):
                names += list(self.limbs[side].names)
                q += self.limbs[side].q.tolist()
                qd += self.limbs[side].qd.tolist()
            names.append("torso_t0")
            q.append(0.0)
            qd.append(0.0)
            enabled, stopped, button = self.enabled, self.stopped, self.estop_button
        js = self.JointState(name=names, position=q, velocity=qd, effort=[0.0] * len(q))
        js.header.stamp = self.rospy.Time.now()
        self.pub_joints.publish(js)
        self._ticks = getattr(self, "_ticks", 0) + 1
        if self._ticks % 2 == 0:
            A = self.msgs.AssemblyState
            self.pub_state.publish(
                A(
                    ready=enabled,
                    enabled=enabled,
                    stopped=stopped,
                    error=False,
                    estop_button=button,
                    estop_source=A.ESTOP_SOURCE_USER if stopped else A.ESTOP_SOURCE_NONE,
                )
            )
        if self._ticks % 10 == 0:
            for side, pub in self.pub_grippers.items():
                E = self.msgs.EndEffectorState
                pos = self.limbs[side].gripper_position
                pub.publish(
                    E(
                        id=GRIPPER_ID,
                        enabled=int(enabled),
                        calibrated=1,
                        ready=int(enabled),
                        moving=0,
                        gripping=int(pos < 50.0),
                        position=pos,
                        force=30.0,
                    )
                )

    def report(self) -> dict[str, object]:
        with self.lock:
            return {
                "violation_count": self.violation_count,
                "violations": list(self.violations),
                "commands_while_stopped": self.commands_while_stopped,
                "commands_while_disabled": self.commands_while_disabled,
                "enabled": self.enabled,
                "stopped": self.stopped,
                "events": list(self.events),
                "gripper_commands": list(self.gripper_commands),
                "limbs": {
                    s: {
                        "q": limb.q.tolist(),
                        "times": list(limb.times),
                        "values": list(limb.values),
                        "gripper_position": limb.gripper_position,
                    }
                    for s, limb in self.limbs.items()
                },
            }

    def write_report(self, path: Path) -> None:
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(self.report()), encoding="utf-8")
        os.replace(tmp, path)  # the reader never sees half a report


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m robot.ros.baxter_standin",
        description="A Baxter stand-in node (the robot's side of the SDK topics) for tests and dry runs.",
    )
    p.add_argument(
        "--master",
        default=os.environ.get("ROS_MASTER_URI", "http://127.0.0.1:11311"),
        help="ROS master URI (default $ROS_MASTER_URI or http://127.0.0.1:11311)",
    )
    p.add_argument("--q0", default="", help='JSON {"left": [7 joints], "right": [7 joints]} (default: the neutral pose)')
    p.add_argument("--report", default="", metavar="FILE", help="write the command report here at exit")
    args = p.parse_args(argv)
    neutral = np.array([0.0, -0.55, 0.0, 1.28, 0.0, 0.26, 0.0])
    given = json.loads(args.q0) if args.q0 else {}
    q0 = {s: np.asarray(given.get(s, neutral), dtype=float) for s in ("left", "right")}
    try:
        ensure_node(args.master, "baxter_standin")
    except ValueError as err:
        print(f"baxter_standin: {err}", file=sys.stderr)
        return 2
    node = BaxterStandIn(q0, master_uri=args.master)
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    signal.signal(signal.SIGINT, lambda *_: done.set())
    print("baxter_standin: ready", flush=True)
    period = 1.0 / RATE_HZ
    next_t = time.perf_counter()
    while not done.is_set():
        next_t += period
        node.step(period)
        delay = next_t - time.perf_counter()
        if delay > 0:
            done.wait(delay)
        elif delay < -5 * period:
            next_t = time.perf_counter()
    if args.report:
        node.write_report(Path(args.report))
    node.rospy.signal_shutdown("stand-in finished")
    return 0


if __name__ == "__main__":
    sys.exit(main())


__all__ = [
    "BaxterStandIn",
    "COMMAND_TIMEOUT_S",
    "GRIPPER_ID",
    "MAX_VIOLATIONS_KEPT",
    "NOMINAL_DT",
    "RATE_HZ",
    "STREAM_GAP_S",
    "main",
]
