"""A simulated Baxter arm that follows commanded joint trajectories within its limits.

Each `step(dt)` moves the joints toward the commanded trajectory's reference at the current
time with a feed-forward velocity plus a proportional correction, limited per joint by the
URDF velocity limit (scaled by `speed_scale`) and by an acceleration limit, then clips into
the URDF position limits (the arm brakes in time never to hit one). A new command replaces the old one
at once, but the arm's velocity can only change at the acceleration limit, so re-planning
never makes the arm jump. `stop()` is an operator stop: the arm decelerates to rest at the
acceleration limit and holds until `resume()`; `pause()` freezes the command's clock.
"""

from __future__ import annotations

import numpy as np

from robot.arm import ArmState, ArmStatus, JointLimits, JointTrajectory
from robot.kinematics import ArmKinematics

# Baxter's joints accept far higher accelerations; this keeps commanded motion smooth.
DEFAULT_ACCELERATION_LIMIT = 6.0  # rad/s^2
POSITION_GAIN = 8.0  # 1/s: pulls the arm back onto the reference after a limit or re-plan


class SimulatedArm:
    """A position-controlled arm with Baxter's limits (an `robot.arm.Arm`).

    Args:
        kinematics: the arm's kinematics (limits, FK).
        q0: initial joints (7,); default the neutral elbow-down pose.
        speed_scale: fraction of the URDF velocity limits the controller may use (0, 1].
        acceleration_limit: rad/s^2 per joint.
    """

    def __init__(
        self,
        kinematics: ArmKinematics,
        q0: np.ndarray | None = None,
        speed_scale: float = 1.0,
        acceleration_limit: float = DEFAULT_ACCELERATION_LIMIT,
    ) -> None:
        if not 0.0 < speed_scale <= 1.0:
            raise ValueError(f"speed_scale: expected a fraction in (0, 1], got {speed_scale}")
        self.kin = kinematics
        self.joint_names = kinematics.joint_names
        self.velocity_limit = kinematics.velocity_limit * speed_scale
        self.acceleration_limit = float(acceleration_limit)
        self.limits = JointLimits(
            kinematics.lower.copy(), kinematics.upper.copy(), self.velocity_limit.copy(), self.acceleration_limit
        )
        self.gripper_closed = False
        self._home = kinematics.clip(kinematics.neutral if q0 is None else np.asarray(q0, dtype=float))
        self.reset()

    def reset(self, q: np.ndarray | None = None) -> None:
        """Back to rest at `q` (default the initial pose) with no command, not stopped."""
        q0 = self._home if q is None else self.kin.clip(np.asarray(q, dtype=float))
        self.state = ArmState(0.0, q0.copy(), np.zeros(7))
        self.trajectory: JointTrajectory | None = None
        self.stopped = False
        self.paused = False
        self._pause_offset = 0.0

    def command(self, trajectory: JointTrajectory) -> None:
        """Follow `trajectory` (replaces any previous command; ignored while stopped)."""
        if self.stopped:
            return
        # Every commanded point is clipped into the position limits before it can be followed.
        self.trajectory = JointTrajectory(trajectory.times, np.clip(trajectory.q, self.kin.lower, self.kin.upper))
        self._pause_offset = 0.0

    def hold(self) -> None:
        """Hold the current position (a trajectory of one point)."""
        self.trajectory = JointTrajectory(np.array([self.state.t]), self.state.q[None, :].copy())

    def stop(self) -> None:
        """Operator stop: decelerate to rest and hold until `resume()`."""
        self.stopped = True
        self.trajectory = None

    def resume(self) -> None:
        self.stopped = False
        self.hold()

    def pause(self, paused: bool = True) -> None:
        """Freeze (or unfreeze) the command's clock: the arm holds where the reference is."""
        self.paused = paused

    def step(self, dt: float) -> ArmState:
        """Advance the arm by dt seconds and return its state."""
        if not (np.isfinite(dt) and dt > 0):
            return self.state
        s = self.state
        if self.paused:
            self._pause_offset += dt
        if self.stopped or self.trajectory is None:
            desired = np.zeros(7)
        else:
            q_ref, qd_ref = self.trajectory.sample(s.t + dt - self._pause_offset)
            if self.paused:
                qd_ref = np.zeros(7)
            err = q_ref - s.q
            desired = qd_ref + POSITION_GAIN * err
            # Brake in time: never faster than what the acceleration limit can stop within the error.
            cap = np.abs(qd_ref) + np.sqrt(2.0 * self.acceleration_limit * np.abs(err))
            desired = np.clip(desired, -cap, cap)
        desired = np.clip(desired, -self.velocity_limit, self.velocity_limit)
        # Never approach a position limit faster than the arm can stop before it.
        room_up = np.maximum(self.kin.upper - s.q, 0.0)
        room_down = np.maximum(s.q - self.kin.lower, 0.0)
        desired = np.minimum(desired, self._braking_speed(room_up, dt))
        desired = np.maximum(desired, -self._braking_speed(room_down, dt))
        max_change = self.acceleration_limit * dt
        qd = np.clip(desired, s.qd - max_change, s.qd + max_change)
        qd = np.clip(qd, -self.velocity_limit, self.velocity_limit)
        # The braking cap makes this clip a no-op up to rounding; the velocity reported is the
        # motion actually made, so it never jumps.
        q = np.clip(s.q + qd * dt, self.kin.lower, self.kin.upper)
        qd = (q - s.q) / dt
        self.state = ArmState(s.t + dt, q, qd)
        return self.state

    def _braking_speed(self, room: np.ndarray, dt: float) -> np.ndarray:
        """Largest speed (7,) from which steps of dt, slowing by accel * dt each, stop within `room`."""
        # Braking curve of a reduced deceleration (80% of the limit): the spare 20% absorbs the
        # discretisation, so the arm stops at a limit without ever exceeding the acceleration limit.
        a = 0.8 * self.acceleration_limit
        return -0.5 * a * dt + np.sqrt((0.5 * a * dt) ** 2 + 2.0 * a * room)

    def status(self) -> ArmStatus:
        message = "arm stopped by the operator: press Resume to continue" if self.stopped else ""
        return ArmStatus(stopped=self.stopped, gripper_closed=self.gripper_closed, message=message)

    def set_gripper(self, closed: bool) -> None:
        self.gripper_closed = bool(closed)

    def close(self) -> None:
        pass

    def gripper_position(self) -> np.ndarray:
        """Gripper position (3,) in the robot base frame."""
        return self.kin.position(self.state.q)

    def gripper_pose(self) -> np.ndarray:
        """Gripper pose (4, 4) in the robot base frame."""
        return self.kin.forward(self.state.q)


__all__ = ["DEFAULT_ACCELERATION_LIMIT", "POSITION_GAIN", "SimulatedArm"]
