"""The `Arm` seam: what the console's session and the reach driver need from a robot arm.

Two arms implement it: `robot.simulated_arm.SimulatedArm` (the default, in-process) and
`robot.ros.baxter_arm.RosBaxterArm` (a Baxter driven through ROS 1). Plans are made on the
arm's own clock (`state.t`, seconds); a target is commanded as a one-point trajectory.
Every arm keeps what it is sent within `limits` (position, speed, acceleration).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class JointTrajectory:
    """A time-parameterised joint trajectory.

    Attributes:
        times: shape (n,), increasing, seconds (absolute, on the arm's clock).
        q: shape (n, 7), radians.
    """

    times: np.ndarray
    q: np.ndarray

    def __post_init__(self) -> None:
        if self.times.ndim != 1 or self.q.shape != (self.times.shape[0], 7) or self.times.shape[0] < 1:
            raise ValueError(f"trajectory: expected times (n,) and q (n, 7), got {self.times.shape} and {self.q.shape}")
        if not (np.all(np.isfinite(self.times)) and np.all(np.isfinite(self.q))):
            raise ValueError("trajectory: times and joints must be finite")
        if np.any(np.diff(self.times) <= 0):
            raise ValueError("trajectory: times must increase")

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Reference position (7,) and velocity (7,) at time t (held constant outside the span)."""
        times, q = self.times, self.q
        if t <= times[0] or times.shape[0] == 1:
            return q[0].copy(), np.zeros(7)
        if t >= times[-1]:
            return q[-1].copy(), np.zeros(7)
        i = int(np.searchsorted(times, t, side="right")) - 1
        span = times[i + 1] - times[i]
        a = (t - times[i]) / span
        return q[i] + a * (q[i + 1] - q[i]), (q[i + 1] - q[i]) / span


@dataclass
class ArmState:
    """Joint positions and velocities (7,) each, and the arm's clock (s)."""

    t: float
    q: np.ndarray
    qd: np.ndarray


@dataclass(frozen=True)
class JointLimits:
    """One arm's limits, per joint in `Arm.joint_names` order.

    Attributes:
        lower, upper: shape (7,), position limits (rad, from the URDF).
        velocity: shape (7,), speed limits (rad/s, the URDF's, possibly scaled down).
        acceleration: rad/s^2, the same for every joint.
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: float


@dataclass(frozen=True)
class ArmStatus:
    """What the operator must know about the arm.

    Attributes:
        connected: the arm's joints are being measured (always True for the simulation).
        enabled: the robot's motors are enabled (always True for the simulation).
        stopped: the operator's STOP holds the arm until `resume()`.
        fault: why the arm holds on its own (e-stop, robot disabled, ROS master lost, joint
            states stale), or "" when none; nothing new is commanded while set.
        gripper_closed: the gripper was last commanded closed.
        message: one line for the operator ("" when all is well).
    """

    connected: bool = True
    enabled: bool = True
    stopped: bool = False
    fault: str = ""
    gripper_closed: bool = False
    message: str = ""

    @property
    def holding(self) -> bool:
        """The arm holds where it is (operator stop or a fault)."""
        return self.stopped or bool(self.fault)


@runtime_checkable
class Arm(Protocol):
    """A 7-joint arm the session drives (Baxter's limb, URDF joint names)."""

    joint_names: tuple[str, ...]
    limits: JointLimits

    @property
    def state(self) -> ArmState:
        """Measured joints (7,), velocities (7,) and the arm's clock (s)."""
        ...

    def command(self, trajectory: JointTrajectory) -> None:
        """Follow `trajectory` (replaces the previous one; ignored while stopped or faulted)."""
        ...

    def hold(self) -> None:
        """Hold the current joints (a one-point trajectory)."""
        ...

    def stop(self) -> None:
        """Operator stop: brake to rest within the limits and hold until `resume()`."""
        ...

    def resume(self) -> None:
        """Clear the operator stop (and re-enable a robot that can be); the arm holds where it is."""
        ...

    def reset(self, q: np.ndarray | None = None) -> None:
        """Go to `q` (7,) (default the arm's home); the simulation jumps there, a robot moves there."""
        ...

    def step(self, dt: float) -> ArmState:
        """Advance by `dt` seconds (the simulation integrates; a robot refreshes its state)."""
        ...

    def status(self) -> ArmStatus:
        """Connection, enable, stop and fault state, with a message for the operator."""
        ...

    def set_gripper(self, closed: bool) -> None:
        """Close (take the object) or open the gripper."""
        ...

    def gripper_position(self) -> np.ndarray:
        """Gripper position (3,) in the robot base frame."""
        ...

    def close(self) -> None:
        """Release the arm's resources (threads, connections)."""
        ...


__all__ = ["Arm", "ArmState", "ArmStatus", "JointLimits", "JointTrajectory"]
