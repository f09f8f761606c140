"""One tracker frame, and recordings turned into streams of frames in the robot base frame."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field

import numpy as np

from estimators.geometry.sensor_pose import sensor_pose_of
from estimators.io.recordings import Recording
from robot.transforms import Pose

# Rows of the kinesthetic demonstrations carry no timestamps. Their reaches last a median of
# 228 rows (onset to arrival, 25 demonstrations) while the timed reaches of the same study
# last a median of 1.89 s, so one row is taken as 1.89 / 228 = 8.3 ms (about 120 Hz polling).
SECONDS_PER_SAMPLE = 1.891531 / 228.0


@dataclass(frozen=True)
class Frame:
    """One skeleton frame.

    Attributes:
        t: time in seconds.
        joints: joint name -> position, shape (3,); NaN or missing when untracked.
        points: "object" / "grasp1" / "grasp2" -> position, shape (3,).
        frame: "sensor" (Kinect camera space) or "robot" (Baxter's base frame).
    """

    t: float
    joints: dict[str, np.ndarray] = field(default_factory=dict)
    points: dict[str, np.ndarray] = field(default_factory=dict)
    frame: str = "sensor"

    def in_robot_frame(self, sensor_pose: Pose) -> Frame:
        """This frame with every position mapped into the robot base frame (lost joints NaN)."""
        if self.frame == "robot":
            return self
        return Frame(
            self.t,
            {k: sensor_pose.apply(tracked_or_nan(v)) for k, v in self.joints.items()},
            {k: sensor_pose.apply(tracked_or_nan(v)) for k, v in self.points.items()},
            "robot",
        )


def tracked_or_nan(positions: np.ndarray) -> np.ndarray:
    """Positions with the tracker's placeholder for a lost joint, exactly (0, 0, 0) in its own
    frame (OpenNI trackers report it so, ipromps holds 482 such hand samples: the sensor's own
    origin, or the robot's base, where no body can be), made NaN like any other untracked sample.

    Args:
        positions: shape (3,) or (n, 3).
    Returns:
        the same shape; the input itself when nothing is a placeholder.
    """
    a = np.asarray(positions, dtype=float)
    if a.ndim == 1:  # one joint of a live frame: plain floats (np.any costs 5x more on a 3-vector)
        return np.full(3, np.nan) if a.shape == (3,) and a.tolist() == [0.0, 0.0, 0.0] else a
    lost = ~a.any(axis=-1)
    if not lost.any():
        return a
    out = a.copy()
    out[lost] = np.nan
    return out


def seconds_of(rec: Recording) -> np.ndarray:
    """Recording times in seconds, shape (n,): `t` as is, `sample` rows scaled by SECONDS_PER_SAMPLE."""
    return rec.times * SECONDS_PER_SAMPLE if rec.time_column == "sample" else rec.times.astype(float)


def recording_in_robot_frame(rec: Recording, sensor_pose: Pose | None = None) -> dict[str, np.ndarray]:
    """Joints and points of a recording mapped into the robot base frame.

    Returns:
        name -> positions, shape (n, 3) (skeleton joints and object / grasp points).
    """
    pose = sensor_pose if sensor_pose is not None else sensor_pose_of(rec)
    out = {k: pose.apply(tracked_or_nan(v)) for k, v in rec.joints.items()}
    out.update({k: pose.apply(tracked_or_nan(v)) for k, v in rec.points.items()})
    return out


def frames_of(rec: Recording, sensor_pose: Pose | None = None) -> Iterator[Frame]:
    """The recording as a stream of robot-frame frames (times in seconds), one per row."""
    positions = recording_in_robot_frame(rec, sensor_pose)
    times = seconds_of(rec)
    joint_names = [k for k in positions if k in rec.joints]
    point_names = [k for k in positions if k in rec.points]
    for i, t in enumerate(times):
        yield Frame(float(t), {k: positions[k][i] for k in joint_names}, {k: positions[k][i] for k in point_names}, "robot")


# A recording holds one person: the tracker user id its rows get as a `BodiesFrame` (the
# console's replay, `handover predict --clean`).
RECORDED_BODY_ID = 1


@dataclass(frozen=True)
class BodiesFrame:
    """Every person the tracker reports at one instant (what live sources deliver).

    Attributes:
        t: time in seconds.
        bodies: tracker user id -> (joint name -> position, shape (3,)); a joint missing or
            NaN is untracked in this frame.
        frame: "sensor" (Kinect camera space) or "robot" (Baxter's base frame).
    """

    t: float
    bodies: dict[int, dict[str, np.ndarray]] = field(default_factory=dict)
    frame: str = "sensor"

    def in_robot_frame(self, sensor_pose: Pose) -> BodiesFrame:
        """This frame with every body mapped into the robot base frame."""
        if self.frame == "robot":
            return self
        return BodiesFrame(
            self.t,
            {uid: {k: sensor_pose.apply(tracked_or_nan(v)) for k, v in joints.items()} for uid, joints in self.bodies.items()},
            "robot",
        )

    def body(self, uid: int) -> Frame:
        """One person as a single-giver `Frame` (what the engine takes)."""
        return Frame(self.t, dict(self.bodies.get(uid, {})), {}, self.frame)


def validated_joints(joints: Mapping[str, object], max_coordinate_m: float) -> dict[str, np.ndarray]:
    """The joints whose value is three finite numbers within `max_coordinate_m`, as float copies (3,).

    Any other value counts as untracked and is left out: the skeleton cleaner's validation
    (`CleaningSettings.max_coordinate_m`), without the rest of its cleaning.
    """
    out: dict[str, np.ndarray] = {}
    for name, value in joints.items():
        try:
            a = np.array(value, dtype=float)
        except (TypeError, ValueError):
            continue
        if a.shape == (3,) and bool(np.all(np.abs(a) < max_coordinate_m)):  # False for NaN / inf too
            out[name] = a
    return out


def shoulder_midpoint(positions: dict[str, np.ndarray]) -> np.ndarray | None:
    """The shoulder midpoint per row (n, 3) from a recording's positions, or None without both shoulders."""
    if "left_shoulder" not in positions or "right_shoulder" not in positions:
        return None
    return 0.5 * (positions["left_shoulder"] + positions["right_shoulder"])


__all__ = [
    "RECORDED_BODY_ID",
    "BodiesFrame",
    "Frame",
    "SECONDS_PER_SAMPLE",
    "frames_of",
    "recording_in_robot_frame",
    "seconds_of",
    "shoulder_midpoint",
    "tracked_or_nan",
    "validated_joints",
]
