"""The giver frame (user-adaptive): origin between the shoulders, x horizontal toward the robot, z up.

Dynamic models are learned and conditioned in this frame, so a model taught with the giver
in one place holds wherever the giver stands. The robot is at the origin of its base frame.

Recordings without shoulders (the shipped kinesthetic set has only the right hand) use an
approximation: the shoulder midpoint is taken `SHOULDER_ABOVE_REST_HAND` above the hand's
rest position and `SHOULDER_MIDLINE_OFFSET` toward the body's midline, the giver facing the
robot. Both are adult averages (hand hanging beside the hip: the wrist is ~0.45 m below the
shoulder line; half the shoulder width ~0.18 m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SHOULDER_ABOVE_REST_HAND = 0.45
SHOULDER_MIDLINE_OFFSET = 0.18
UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class GiverFrame:
    """A giver frame in the robot base frame.

    Attributes:
        origin: shape (3,), the shoulder midpoint (or its approximation).
        rotation: shape (3, 3), columns are the giver axes (toward robot, left, up) in robot coordinates.
        approximate: True when the origin was approximated from the hand alone.
    """

    origin: np.ndarray
    rotation: np.ndarray
    approximate: bool = False

    def to_giver(self, points: np.ndarray) -> np.ndarray:
        """Robot-frame points (..., 3) -> giver-frame points (..., 3)."""
        return (np.asarray(points, dtype=float) - self.origin) @ self.rotation

    def to_robot(self, points: np.ndarray) -> np.ndarray:
        """Giver-frame points (..., 3) -> robot-frame points (..., 3)."""
        return np.asarray(points, dtype=float) @ self.rotation.T + self.origin

    def covariance_to_robot(self, cov: np.ndarray) -> np.ndarray:
        """A giver-frame covariance (3, 3) expressed in robot axes."""
        return self.rotation @ cov @ self.rotation.T

    @property
    def yaw(self) -> float:
        """Heading of the giver's x axis about the robot's vertical axis (rad)."""
        return float(np.arctan2(self.rotation[1, 0], self.rotation[0, 0]))


def robot_frame() -> GiverFrame:
    """The robot base frame itself, for the thesis' baseline (models learned in the robot frame)."""
    return GiverFrame(np.zeros(3), np.eye(3), approximate=False)


def rotation_toward_robot(origin: np.ndarray) -> np.ndarray:
    """Giver axes (3, 3) for a giver at `origin` facing the robot's origin horizontally."""
    toward = -np.array([origin[0], origin[1], 0.0])
    norm = float(np.linalg.norm(toward))
    x_axis = toward / norm if norm > 1e-6 else np.array([-1.0, 0.0, 0.0])
    # UP x x_axis, the same products as np.cross (whose generality costs 30 us a call here)
    y_axis = np.array([0.0 * x_axis[2] - 1.0 * x_axis[1], 1.0 * x_axis[0] - 0.0 * x_axis[2], 0.0 * x_axis[1] - 0.0 * x_axis[0]])
    return np.column_stack([x_axis, y_axis, UP])


def giver_frame_from_shoulders(left_shoulder: np.ndarray, right_shoulder: np.ndarray) -> GiverFrame:
    """Giver frame from the two shoulders (robot frame, shape (3,) each)."""
    origin = 0.5 * (np.asarray(left_shoulder, dtype=float) + np.asarray(right_shoulder, dtype=float))
    return GiverFrame(origin, rotation_toward_robot(origin), approximate=False)


def giver_frame_from_rest_hand(rest_hand: np.ndarray, hand: str = "right") -> GiverFrame:
    """Approximate giver frame from the handing hand at rest (robot frame, shape (3,))."""
    rest = np.asarray(rest_hand, dtype=float)
    rotation = rotation_toward_robot(rest)
    giver_left = rotation[:, 1]
    # The right hand hangs on the giver's right: the midline is toward the giver's left.
    toward_midline = giver_left if hand == "right" else -giver_left
    origin = rest + SHOULDER_ABOVE_REST_HAND * UP + SHOULDER_MIDLINE_OFFSET * toward_midline
    return GiverFrame(origin, rotation_toward_robot(origin), approximate=True)


def giver_frame_of(joints: dict[str, np.ndarray], hand: str = "right") -> GiverFrame | None:
    """Giver frame from one frame's joints (robot frame): shoulders if tracked, else the hand.

    Returns:
        None when neither the shoulders nor the handing hand are tracked.
    """
    ls, rs = joints.get("left_shoulder"), joints.get("right_shoulder")
    if ls is not None and rs is not None and np.all(np.isfinite(ls)) and np.all(np.isfinite(rs)):
        return giver_frame_from_shoulders(ls, rs)
    h = joints.get(f"{hand}_hand")
    if h is not None and np.all(np.isfinite(h)):
        return giver_frame_from_rest_hand(h, hand)
    return None


__all__ = [
    "GiverFrame",
    "SHOULDER_ABOVE_REST_HAND",
    "SHOULDER_MIDLINE_OFFSET",
    "UP",
    "giver_frame_from_rest_hand",
    "giver_frame_from_shoulders",
    "giver_frame_of",
    "robot_frame",
    "rotation_toward_robot",
]
