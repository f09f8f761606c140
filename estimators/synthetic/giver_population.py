"""SYNTHETIC giver population: where givers stand, their body dimensions and their OTPs.

The statistics of the thesis' 20-subject handover study (see `estimators.synthetic.synthetic_giver`
for the sources of every number); the motions of a handover are made there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from estimators.otp.static_features import check_hand
from robot.baxter import floor_z

Hand = Literal["right", "left"]

# --- study geometry (thesis line 178; angles from the author's ICRAplot.m, see module doc)
STUDY_DISTANCE_M = 1.16
STUDY_DISTANCE_HALF_RANGE_M = 0.20
STUDY_POSITIONS: dict[str, tuple[float, float]] = {
    "A": (STUDY_DISTANCE_M, math.radians(-40.0)),
    "B": (STUDY_DISTANCE_M, 0.0),
    "C": (STUDY_DISTANCE_M, math.radians(30.0)),
}
DISTANCE_STD_M = 0.08  # how far a giver stands from the box centre (truncated to +/- 20 cm)
ANGLE_STD_RAD = 0.04  # ~2.3 deg: the box is about 0.4 m wide at 1.16 m
FACING_STD_RAD = 0.05  # givers face the robot, give or take 3 deg

# --- anthropometry (Drillis & Contini ratios of stature H)
HEIGHT_MEAN_M = 1.68
HEIGHT_STD_M = 0.09
HEIGHT_RANGE_M = (1.41, 1.95)  # symmetric about the mean, so the mean stays 1.68 m
EYE_HEIGHT_RATIO = 0.936
SHOULDER_HEIGHT_RATIO = 0.818
HIP_HEIGHT_RATIO = 0.530
UPPER_ARM_RATIO = 0.186
FOREARM_RATIO = 0.146
ARM_LENGTH_RATIO = UPPER_ARM_RATIO + FOREARM_RATIO
SHOULDER_WIDTH_RATIO = 0.215  # between the shoulder joint centres (biacromial breadth is 0.259 H)
HIP_WIDTH_RATIO = 0.11  # between the hip joint centres
EYE_HEIGHT_STD_M = 0.012  # head proportions vary a little
ARM_RATIO_STD = 0.035  # relative spread of arm length at a given stature
SHOULDER_WIDTH_STD = 0.05
# Initial (rest) wrist: below the shoulder by this fraction of the arm length (elbow a little bent).
REST_DROP_RANGE = (0.85, 0.97)
RIGHT_HANDED_FRACTION = 0.85

# --- OTP model (thesis lines 201, 208)
POPULATION_ARM_LENGTH_M = ARM_LENGTH_RATIO * HEIGHT_MEAN_M  # 0.558 m
OTP_MIDPOINT_GAIN = 0.5  # d_OH follows half the interpersonal distance ...
OTP_ARM_SLOPE = 0.96  # ... and the arm length, slope 0.96
OTP_SHORT_OF_MIDPOINT_M = 0.0291  # mean d_OH is 2.91 cm short of d_RH / 2
OTP_DISTANCE_NOISE_M = 0.01
OTP_LATERAL_NOISE_M = 0.01
OTP_HEIGHT_INTERCEPT_M = 0.822
OTP_EYE_COEF = 0.143
OTP_WRIST_COEF = 0.119
OTP_HEIGHT_NOISE_M = 0.0213


@dataclass(frozen=True)
class SyntheticGiver:
    """A synthetic giver standing on the floor in front of the robot.

    Attributes:
        height: stature (m).
        arm_length: shoulder-to-wrist length, upper arm + forearm (m).
        eye_height: eyes above the floor (m).
        shoulder_width: distance between the shoulder joint centres (m).
        position_xy: standing point (midpoint of the feet) in the robot base frame, (2,) m.
        facing_yaw: yaw of the giver's forward axis (rad); facing the robot means pointing
            at the robot's origin, ``atan2(-y, -x)``.
        hand: the handing hand.
        wrist_height: initial (rest) wrist height of the handing hand above the floor (m);
            the study's h_Wi.
    """

    height: float
    arm_length: float
    eye_height: float
    shoulder_width: float
    position_xy: tuple[float, float]
    facing_yaw: float
    hand: Hand
    wrist_height: float

    @property
    def distance_to_robot(self) -> float:
        """Horizontal distance d_RH from the robot's origin to the standing point (m)."""
        return math.hypot(*self.position_xy)

    @property
    def orientation_from_b(self) -> float:
        """O_RH: angle of the giver's position about the robot's vertical axis, 0 at B (rad)."""
        return math.atan2(self.position_xy[1], self.position_xy[0])

    @property
    def shoulder_height(self) -> float:
        """Shoulder joints above the floor (m), following the individual eye height."""
        return self.eye_height - (EYE_HEIGHT_RATIO - SHOULDER_HEIGHT_RATIO) * self.height

    @property
    def upper_arm(self) -> float:
        return self.arm_length * UPPER_ARM_RATIO / ARM_LENGTH_RATIO

    @property
    def forearm(self) -> float:
        return self.arm_length * FOREARM_RATIO / ARM_LENGTH_RATIO


def check_giver(giver: SyntheticGiver) -> SyntheticGiver:
    """Raise ValueError unless the giver's body fits together (positive sizes, wrist reachable)."""
    check_hand(giver.hand)
    for name in ("height", "arm_length", "eye_height", "shoulder_width", "wrist_height"):
        value = getattr(giver, name)
        if not (math.isfinite(value) and 0.0 < value < 3.0):
            raise ValueError(f"giver.{name}: expected a length between 0 and 3 m, got {value!r}")
    if not giver.eye_height < giver.height:
        raise ValueError(f"giver.eye_height: expected less than the height {giver.height}, got {giver.eye_height}")
    drop = giver.shoulder_height - giver.wrist_height
    if not 0.0 <= drop <= 0.99 * giver.arm_length:
        raise ValueError(
            f"giver.wrist_height: expected between {giver.shoulder_height - 0.99 * giver.arm_length:.3f} and "
            f"{giver.shoulder_height:.3f} m (reachable from the shoulder), got {giver.wrist_height}"
        )
    if giver.distance_to_robot < 0.5:
        raise ValueError(f"giver.position_xy: expected at least 0.5 m from the robot, got {giver.distance_to_robot:.3f} m")
    return giver


# --------------------------------------------------------------------------- sampling


def truncated_normal(rng: np.random.Generator, mean: float, std: float, lo: float, hi: float) -> float:
    """One draw of N(mean, std) restricted to [lo, hi] (rejection, then clip as a last resort)."""
    for _ in range(100):
        value = rng.normal(mean, std)
        if lo <= value <= hi:
            return float(value)
    return float(np.clip(mean, lo, hi))


def _sample_position(rng: np.random.Generator, position: str | tuple[float, float] | None) -> tuple[float, float]:
    """(distance, angle) of the standing point: in a study box, as given, or anywhere A..C."""
    lo, hi = STUDY_DISTANCE_M - STUDY_DISTANCE_HALF_RANGE_M, STUDY_DISTANCE_M + STUDY_DISTANCE_HALF_RANGE_M
    if position is None:
        angle = rng.uniform(STUDY_POSITIONS["A"][1], STUDY_POSITIONS["C"][1])
        return truncated_normal(rng, STUDY_DISTANCE_M, DISTANCE_STD_M, lo, hi), float(angle)
    if isinstance(position, str):
        if position not in STUDY_POSITIONS:
            raise ValueError(f"position: expected 'A', 'B', 'C', (distance, angle) or None, got {position!r}")
        distance, angle = STUDY_POSITIONS[position]
        return (
            truncated_normal(rng, distance, DISTANCE_STD_M, lo, hi),
            truncated_normal(rng, angle, ANGLE_STD_RAD, angle - 0.1, angle + 0.1),
        )
    try:
        distance, angle = (float(v) for v in position)
    except (TypeError, ValueError):
        raise ValueError(f"position: expected 'A', 'B', 'C', (distance, angle) or None, got {position!r}") from None
    if not (math.isfinite(distance) and math.isfinite(angle) and distance >= 0.5):
        raise ValueError(f"position: expected a finite distance >= 0.5 m and angle in radians, got {position!r}")
    return distance, angle


def sample_giver(rng: np.random.Generator, position: str | tuple[float, float] | None = None) -> SyntheticGiver:
    """Draw a synthetic giver.

    Parameters
    ----------
    rng : numpy Generator
        Source of randomness (seeded by the caller).
    position : 'A', 'B', 'C', (distance m, angle rad) or None
        A study box (1.16 m +/- 20 cm, at -40, 0, +30 deg), an exact standing point, or None
        for anywhere between A and C at 1.16 +/- 0.20 m.

    Returns
    -------
    SyntheticGiver
    """
    distance, angle = _sample_position(rng, position)
    height = truncated_normal(rng, HEIGHT_MEAN_M, HEIGHT_STD_M, *HEIGHT_RANGE_M)
    eye = EYE_HEIGHT_RATIO * height + rng.normal(0.0, EYE_HEIGHT_STD_M)
    arm = ARM_LENGTH_RATIO * height * (1.0 + truncated_normal(rng, 0.0, ARM_RATIO_STD, -0.1, 0.1))
    width = SHOULDER_WIDTH_RATIO * height * (1.0 + truncated_normal(rng, 0.0, SHOULDER_WIDTH_STD, -0.15, 0.15))
    shoulder = eye - (EYE_HEIGHT_RATIO - SHOULDER_HEIGHT_RATIO) * height
    wrist = shoulder - rng.uniform(*REST_DROP_RANGE) * arm
    xy = (distance * math.cos(angle), distance * math.sin(angle))
    facing = math.atan2(-xy[1], -xy[0]) + truncated_normal(rng, 0.0, FACING_STD_RAD, -0.15, 0.15)
    hand: Hand = "right" if rng.random() < RIGHT_HANDED_FRACTION else "left"
    return check_giver(SyntheticGiver(height, arm, eye, width, xy, facing, hand, wrist))


def otp_for(giver: SyntheticGiver, rng: np.random.Generator) -> np.ndarray:
    """The OTP this giver chooses, shape (3,), robot base frame (m).

    On the line from the giver to the robot's origin, at ``d_OH = 0.5 d_RH + 0.96 (l_arm -
    0.558) - 0.0291 + N(0, 1 cm)`` from the standing point, 1 cm lateral scatter; height
    ``0.822 + 0.143 h_E + 0.119 h_Wi + N(0, 2.1 cm)`` above the floor (thesis lines 201, 208).
    """
    g = np.asarray(giver.position_xy, dtype=float)
    d_rh = float(np.linalg.norm(g))
    toward = -g / d_rh
    left = np.array([-toward[1], toward[0]])
    d_oh = (
        OTP_MIDPOINT_GAIN * d_rh
        + OTP_ARM_SLOPE * (giver.arm_length - POPULATION_ARM_LENGTH_M)
        - OTP_SHORT_OF_MIDPOINT_M
        + rng.normal(0.0, OTP_DISTANCE_NOISE_M)
    )
    d_oh = float(np.clip(d_oh, 0.25, d_rh - 0.25))  # never behind the giver nor inside the robot
    xy = g + d_oh * toward + rng.normal(0.0, OTP_LATERAL_NOISE_M) * left
    h_o = (
        OTP_HEIGHT_INTERCEPT_M
        + OTP_EYE_COEF * giver.eye_height
        + OTP_WRIST_COEF * giver.wrist_height
        + rng.normal(0.0, OTP_HEIGHT_NOISE_M)
    )
    return np.array([xy[0], xy[1], floor_z() + h_o])


def study_statistics(givers: Sequence[SyntheticGiver], otps: np.ndarray) -> dict[str, float]:
    """The thesis' chapter-3 statistics of a set of givers and their OTPs.

    Parameters
    ----------
    givers : sequence of SyntheticGiver, length n
    otps : array, shape (n, 3), robot base frame

    Returns
    -------
    dict with ``mean_d_rh``, ``mean_d_oh``, ``mean_d_oh_minus_half_d_rh`` (difference of the
    means; thesis: -2.91 cm), ``mean_abs_d_oh_minus_half_d_rh`` (per handover),
    ``mean_d_oh_minus_arm`` (thesis: -7 mm), ``slope_d_oh_on_arm`` (thesis: 0.96),
    ``coef_eye``, ``coef_wrist`` (thesis: 0.143, 0.119), ``r2_height`` (thesis: 0.4131).
    """
    otps = np.asarray(otps, dtype=float)
    g = np.array([gv.position_xy for gv in givers])
    d_rh = np.linalg.norm(g, axis=1)
    d_oh = np.linalg.norm(otps[:, :2] - g, axis=1)
    arm = np.array([gv.arm_length for gv in givers])
    slope = np.polyfit(arm, d_oh, 1)[0]
    h_o = otps[:, 2] - floor_z()
    design = np.column_stack([np.ones(len(givers)), [gv.eye_height for gv in givers], [gv.wrist_height for gv in givers]])
    coef, *_ = np.linalg.lstsq(design, h_o, rcond=None)
    residual = h_o - design @ coef
    return {
        "mean_d_rh": float(d_rh.mean()),
        "mean_d_oh": float(d_oh.mean()),
        "mean_d_oh_minus_half_d_rh": float(d_oh.mean() - 0.5 * d_rh.mean()),
        "mean_abs_d_oh_minus_half_d_rh": float(np.abs(d_oh - 0.5 * d_rh).mean()),
        "mean_d_oh_minus_arm": float((d_oh - arm).mean()),
        "slope_d_oh_on_arm": float(slope),
        "coef_eye": float(coef[1]),
        "coef_wrist": float(coef[2]),
        "r2_height": float(1.0 - residual.var() / h_o.var()),
        "mean_h_o": float(h_o.mean()),
    }


__all__ = [
    "ANGLE_STD_RAD",
    "ARM_LENGTH_RATIO",
    "ARM_RATIO_STD",
    "DISTANCE_STD_M",
    "EYE_HEIGHT_RATIO",
    "EYE_HEIGHT_STD_M",
    "FACING_STD_RAD",
    "FOREARM_RATIO",
    "HEIGHT_MEAN_M",
    "HEIGHT_RANGE_M",
    "HEIGHT_STD_M",
    "HIP_HEIGHT_RATIO",
    "HIP_WIDTH_RATIO",
    "Hand",
    "OTP_ARM_SLOPE",
    "OTP_DISTANCE_NOISE_M",
    "OTP_EYE_COEF",
    "OTP_HEIGHT_INTERCEPT_M",
    "OTP_HEIGHT_NOISE_M",
    "OTP_LATERAL_NOISE_M",
    "OTP_MIDPOINT_GAIN",
    "OTP_SHORT_OF_MIDPOINT_M",
    "OTP_WRIST_COEF",
    "POPULATION_ARM_LENGTH_M",
    "REST_DROP_RANGE",
    "RIGHT_HANDED_FRACTION",
    "SHOULDER_HEIGHT_RATIO",
    "SHOULDER_WIDTH_RATIO",
    "SHOULDER_WIDTH_STD",
    "STUDY_DISTANCE_HALF_RANGE_M",
    "STUDY_DISTANCE_M",
    "STUDY_POSITIONS",
    "SyntheticGiver",
    "UPPER_ARM_RATIO",
    "check_giver",
    "otp_for",
    "sample_giver",
    "study_statistics",
    "truncated_normal",
]
