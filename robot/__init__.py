"""Baxter model, kinematics, simulated arm and sensor calibration (no UI)."""

from __future__ import annotations

from robot.transforms import Pose, check_quaternion_wxyz, matrix_from_quaternion_wxyz, quaternion_wxyz_from_matrix

__all__ = [
    "Pose",
    "check_quaternion_wxyz",
    "matrix_from_quaternion_wxyz",
    "quaternion_wxyz_from_matrix",
]
