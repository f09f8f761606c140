"""Recordings turned into training demonstrations: the reach segment, new samples only, giver frame.

Each demonstration keeps the rows from reach onset to arrival (see reach_segments) that carry
a new measurement, with its phase `(t - t_onset) / (t_arrival - t_onset)`, the hand (and grasp
points) in the giver frame fixed at onset, and the robot arm joints when recorded.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimators.geometry.frames import recording_in_robot_frame, seconds_of, shoulder_midpoint
from estimators.geometry.giver_frame import GiverFrame, giver_frame_from_rest_hand, giver_frame_from_shoulders, robot_frame
from estimators.io.recordings import Recording
from estimators.learning.reach_segments import ReachSegment, before_withdrawal, find_reach, new_sample_mask
from estimators.sensing.skeleton_labels import other_side, positions_mirrored, swap_sides
from robot.transforms import Pose

MIN_REACH_SAMPLES = 3


@dataclass(frozen=True)
class Demonstration:
    """One reach, ready for learning.

    Attributes:
        name: recording name.
        phase: shape (m,), 0 at onset, 1 at arrival.
        duration: onset-to-arrival time (s).
        hand_giver: shape (m, 3), the handing hand in the giver frame.
        hand_robot: shape (m, 3), the same in the robot frame.
        grasp_giver: shape (m, 6) or None.
        arm: shape (m, 7) robot joints or None.
        giver_frame: the frame at onset.
        rest_joints: robot-frame joints averaged before onset, name -> (3,) (for static features).
        final_hand: shape (3,), the hand's final position (robot frame).
        hand: the handing hand, "right" or "left".
        arm_name: the robot arm of `arm`, "right" or "left" (None without robot joints).
    """

    name: str
    phase: np.ndarray
    duration: float
    hand_giver: np.ndarray
    hand_robot: np.ndarray
    grasp_giver: np.ndarray | None
    arm: np.ndarray | None
    giver_frame: GiverFrame
    rest_joints: dict[str, np.ndarray]
    final_hand: np.ndarray
    hand: str = "right"
    arm_name: str | None = None


def giver_frame_at_onset(positions: dict[str, np.ndarray], hand: str, onset: int) -> GiverFrame:
    """Giver frame from shoulders averaged up to onset, else from the hand's first tracked position."""
    ls, rs = positions.get("left_shoulder"), positions.get("right_shoulder")
    if ls is not None and rs is not None:
        both = np.all(np.isfinite(ls[: onset + 1]), axis=1) & np.all(np.isfinite(rs[: onset + 1]), axis=1)
        if np.any(both):
            return giver_frame_from_shoulders(np.median(ls[: onset + 1][both], axis=0), np.median(rs[: onset + 1][both], axis=0))
    h = positions[f"{hand}_hand"]
    first = h[np.flatnonzero(np.all(np.isfinite(h), axis=1))[0]]
    return giver_frame_from_rest_hand(first, hand)


def choose_hand(rec: Recording) -> str:
    """The giver's handing hand: the sidecar's, else the hand that travels further."""
    if rec.meta.giver_hand is not None:
        return rec.meta.giver_hand
    best, travel = "right", -1.0
    for hand in ("right", "left"):
        h = rec.joints.get(f"{hand}_hand")
        if h is None:
            continue
        ok = np.all(np.isfinite(h), axis=1)
        dist = float(np.ptp(h[ok], axis=0).sum()) if ok.sum() > 1 else 0.0
        if dist > travel:
            best, travel = hand, dist
    return best


def demonstration_from_recording(
    rec: Recording, sensor_pose: Pose | None = None, frame_mode: str = "giver"
) -> Demonstration | None:
    """The reach of a recording as a Demonstration; None when the reach is too short to learn from.

    Args:
        frame_mode: "giver" (user-adaptive frame) or "robot" (the thesis' baseline).
    """
    hand_name = choose_hand(rec)
    positions = recording_in_robot_frame(rec, sensor_pose)
    if positions_mirrored(positions, rec.meta.skeleton_labels or "auto"):
        # Learn from the person's own sides (the ipromps tracker labels them as in a mirror).
        positions, hand_name = swap_sides(positions), other_side(hand_name)
    if f"{hand_name}_hand" not in positions:
        return None
    hand = before_withdrawal(positions[f"{hand_name}_hand"], shoulder_midpoint(positions))  # the OTP, not the rest after it
    seg: ReachSegment = find_reach(hand)
    times = seconds_of(rec)
    arm = rec.arm_trajectory()
    grasp = None
    if "grasp1" in positions and "grasp2" in positions:
        grasp = np.hstack([positions["grasp1"], positions["grasp2"]])
    rows = np.arange(seg.onset, seg.arrival + 1)
    # A row is a sample when the hand changed: the hand is what is observed live, and a
    # repeated hand value is stale (the arm may still have moved in such rows).
    keep = rows[new_sample_mask(hand[rows]) & np.all(np.isfinite(hand[rows]), axis=1)]
    duration = float(times[seg.arrival] - times[seg.onset])
    if keep.size < MIN_REACH_SAMPLES or duration <= 0:
        return None
    frame = robot_frame() if frame_mode == "robot" else giver_frame_at_onset(positions, hand_name, seg.onset)
    grasp_giver = None
    if grasp is not None:
        grasp_giver = np.hstack([frame.to_giver(grasp[keep, :3]), frame.to_giver(grasp[keep, 3:])])
    rest = {
        k: np.nanmedian(v[: seg.onset + 1], axis=0)
        for k, v in positions.items()
        if k in rec.joints and np.any(np.isfinite(v[: seg.onset + 1]))
    }
    final = hand[np.flatnonzero(np.all(np.isfinite(hand), axis=1))[-1]]
    return Demonstration(
        rec.name,
        (times[keep] - times[seg.onset]) / duration,
        duration,
        frame.to_giver(hand[keep]),
        hand[keep],
        grasp_giver,
        None if arm is None else arm[keep],
        frame,
        rest,
        final,
        hand_name,
        rec.arm if arm is not None else None,
    )


__all__ = ["Demonstration", "MIN_REACH_SAMPLES", "choose_hand", "demonstration_from_recording", "giver_frame_at_onset"]
