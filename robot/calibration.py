"""Sensor calibration: the Kinect's pose in Baxter's base frame from handover end points.

At the end of every kinesthetic demonstration the gripper holds the object next to the
giver's hand. With the hand `p_i` seen in the sensor frame and the gripper pose
`(R_i, g_i)` from forward kinematics, the unknowns are the sensor pose `(R, t)` and a
constant hand-to-gripper offset `o` expressed in the gripper frame:

    R p_i + t = g_i + R_i o        for every demonstration i

solved by nonlinear least squares (scipy) over a rotation vector, t and o, started from
the nominal chest mount and from seeded random rotations to avoid local minima.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from robot.transforms import Pose

# Nominal Kinect on Baxter's chest: sensor z (away) -> robot x (forward), sensor x -> robot y
# (left), sensor y (up) -> robot z (up). Columns are the sensor axes in the robot frame.
NOMINAL_SENSOR_ROTATION = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


@dataclass(frozen=True)
class CalibrationResult:
    """A fitted sensor pose.

    Attributes:
        sensor_pose: maps sensor-frame points into the robot base frame.
        hand_offset_gripper: hand position relative to the gripper, in the gripper frame, shape (3,).
        residuals: per-demonstration distance between the mapped hand and gripper + offset, shape (n,).
    """

    sensor_pose: Pose
    hand_offset_gripper: np.ndarray
    residuals: np.ndarray

    @property
    def mean_residual(self) -> float:
        return float(np.mean(self.residuals))

    @property
    def max_residual(self) -> float:
        return float(np.max(self.residuals))


def _residuals(x: np.ndarray, hands: np.ndarray, grip_pos: np.ndarray, grip_rot: np.ndarray) -> np.ndarray:
    rot = Rotation.from_rotvec(x[:3]).as_matrix()
    predicted = hands @ rot.T + x[3:6]
    target = grip_pos + np.einsum("nij,j->ni", grip_rot, x[6:9])
    return (predicted - target).ravel()


def calibrate_sensor_pose(
    hands_sensor: np.ndarray, gripper_poses: np.ndarray, n_random_starts: int = 16, seed: int = 0
) -> CalibrationResult:
    """Fit the sensor pose from matched end points.

    Parameters
    ----------
    hands_sensor : array, shape (n, 3)
        Giver's hand at each demonstration's end, sensor frame.
    gripper_poses : array, shape (n, 4, 4)
        Gripper pose at the same moments, robot base frame.
    n_random_starts : int
        Seeded random initial rotations tried besides the nominal mount.
    seed : int
        Seed of those starts.

    Returns
    -------
    CalibrationResult
    """
    hands = np.asarray(hands_sensor, dtype=float)
    poses = np.asarray(gripper_poses, dtype=float)
    if hands.ndim != 2 or hands.shape[1] != 3 or poses.shape != (hands.shape[0], 4, 4):
        raise ValueError(f"expected hands (n, 3) and gripper poses (n, 4, 4), got {hands.shape} and {poses.shape}")
    if hands.shape[0] < 4:
        raise ValueError(f"calibration needs at least 4 demonstrations with robot joints, got {hands.shape[0]}")
    if not (np.all(np.isfinite(hands)) and np.all(np.isfinite(poses))):
        raise ValueError("calibration input contains NaN or inf")
    grip_pos, grip_rot = poses[:, :3, 3], poses[:, :3, :3]
    starts = [Rotation.from_matrix(NOMINAL_SENSOR_ROTATION)]
    starts += list(Rotation.random(n_random_starts, random_state=seed))
    best = None
    for start in starts:
        rot0 = start.as_matrix()
        t0 = grip_pos.mean(axis=0) - rot0 @ hands.mean(axis=0)
        fit = least_squares(_residuals, np.r_[start.as_rotvec(), t0, np.zeros(3)], args=(hands, grip_pos, grip_rot), method="lm")
        if best is None or fit.cost < best.cost:
            best = fit
    assert best is not None
    rot = Rotation.from_rotvec(best.x[:3]).as_matrix()
    residuals = np.linalg.norm(_residuals(best.x, hands, grip_pos, grip_rot).reshape(-1, 3), axis=1)
    return CalibrationResult(Pose.from_rotation_translation(rot, best.x[3:6]), best.x[6:9].copy(), residuals)


__all__ = ["CalibrationResult", "NOMINAL_SENSOR_ROTATION", "calibrate_sensor_pose"]
