"""The sensor pose in use: the shipped default, and end-point pairs for calibrating it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from estimators.io.files import atomic_write_text
from estimators.io.recordings import Recording
from robot.transforms import Pose

if TYPE_CHECKING:  # Pinocchio and scipy.optimize load only for calibration, not to read a pose
    from robot.calibration import CalibrationResult
    from robot.kinematics import ArmKinematics

STATIC_DIR = Path(__file__).resolve().parents[2] / "static"  # the shipped data package beside estimators/
DEFAULT_SENSOR_POSE_FILE = STATIC_DIR / "sensor_pose.json"


def load_sensor_pose(path: str | Path) -> Pose:
    """Read `{"sensor_pose": {...}}` (or a bare pose object) from a JSON file.

    Raises:
        ValueError: naming the file and the field that is wrong.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"{path}: cannot read a sensor pose ({err})") from None
    pose_data = data.get("sensor_pose", data) if isinstance(data, dict) else data
    try:
        return Pose.from_json(pose_data)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None


def default_sensor_pose() -> Pose:
    """The project's default sensor pose (fitted on the shipped demonstrations)."""
    return load_sensor_pose(DEFAULT_SENSOR_POSE_FILE)


def sensor_pose_of(rec: Recording) -> Pose:
    """The sidecar's sensor pose, else the project default."""
    return rec.meta.sensor_pose if rec.meta.sensor_pose is not None else default_sensor_pose()


def final_hand_index(hand: np.ndarray) -> int:
    """Index of the last row where the hand (n, 3) is tracked; -1 if never."""
    finite = np.flatnonzero(np.all(np.isfinite(hand), axis=1))
    return int(finite[-1]) if finite.size else -1


def handover_end_pairs(recordings: list[Recording], hand: str = "right_hand") -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Hand (sensor frame) and gripper pose (base frame) at the end of each demonstration.

    Only recordings with all 7 arm joints and a tracked hand contribute.

    Returns:
        (hands (n, 3), gripper poses (n, 4, 4), names of the recordings used).
    """
    hands, poses, names = [], [], []
    from robot.kinematics import ArmKinematics

    kin: dict[str, ArmKinematics] = {}
    for rec in recordings:
        traj, arm, h = rec.arm_trajectory(), rec.arm, rec.joints.get(hand)
        if traj is None or arm is None or h is None:
            continue
        i = final_hand_index(h)
        if i < 0 or not np.all(np.isfinite(traj[i])):
            continue
        kin.setdefault(arm, ArmKinematics(arm))
        hands.append(h[i])
        poses.append(kin[arm].forward(traj[i]))
        names.append(rec.name)
    return np.array(hands).reshape(-1, 3), np.array(poses).reshape(-1, 4, 4), names


def save_calibration(result: CalibrationResult, path: str | Path, used: list[str]) -> None:
    """Write a calibration as JSON (atomically), in the sidecar's `sensor_pose` layout."""
    data = {
        "sensor_pose": result.sensor_pose.to_json(),
        "hand_offset_gripper": [float(v) for v in result.hand_offset_gripper],
        "mean_residual_m": result.mean_residual,
        "max_residual_m": result.max_residual,
        "recordings": used,
    }
    atomic_write_text(Path(path), json.dumps(data, indent=2) + "\n")


def default_hand_offset_gripper() -> np.ndarray:
    """Hand position relative to the gripper at a handover's end, in the gripper frame (3,).

    Fitted with the default sensor pose; the object sits between the giver's hand and the gripper.
    """
    data = json.loads(DEFAULT_SENSOR_POSE_FILE.read_text(encoding="utf-8"))
    offset = np.asarray(data.get("hand_offset_gripper", [0.0, 0.0, 0.0]), dtype=float)
    if offset.shape != (3,) or not np.all(np.isfinite(offset)) or np.linalg.norm(offset) > 0.5:
        raise ValueError(f"{DEFAULT_SENSOR_POSE_FILE}: field 'hand_offset_gripper': expected 3 finite numbers under 0.5 m")
    return offset


__all__ = [
    "DEFAULT_SENSOR_POSE_FILE",
    "STATIC_DIR",
    "default_hand_offset_gripper",
    "default_sensor_pose",
    "final_hand_index",
    "handover_end_pairs",
    "load_sensor_pose",
    "save_calibration",
    "sensor_pose_of",
]
