"""SYNTHETIC givers and handovers for tests, demos and training when real data is short.

Everything made here is synthetic, and labelled so: every Recording carries
``meta.extra["synthetic"] = True`` and a name starting with ``synthetic_``. Nothing here is
a measurement; the generator only reproduces the summary statistics of the 20-subject
handover study of the thesis (seed text ``/work/shared/seed/000_80f95be444d44995.txt``):

- positions (line 178): givers stand in boxes A, B, C at 116 +/- 20 cm from the robot,
  B straight in front; A and C at the edge of the tracking camera's view; A farther from B
  than C (line 478). The angles -40 deg (A) and +30 deg (C) are the orientation labels of
  the author's analysis script (repository herambnemlekar/human-robot-handover,
  ``Prompt Human to Robot Handovers/Motion Study/ICRAplot.m``: trials 1-3, 10-12 -> -40,
  4-6 -> 0, 7-9, 13-15 -> 30). Which side is negative is not recorded; here negative is the
  robot's right (y < 0), matching atan2(x_kinect, z_kinect) of a camera facing the giver.
- OTP distance (line 201): the giver-OTP distance d_OH averages half the giver-robot
  distance d_RH minus 2.91 cm and the arm length minus 7 mm; it rises with arm length with
  slope 0.96. Generator: ``d_OH = d_RH / 2 + 0.96 (l_arm - 0.558) - 0.0291 + N(0, 1 cm)``;
  with the population's mean arm length 0.558 m, mean d_OH = mean l_arm - 7 mm as well.
- OTP height (line 208): ``h_O = a + 0.143 h_E + 0.119 h_Wi + noise`` explains 41.31 % of
  the variance. ``a = 0.822 m`` puts the mean OTP at 1.15 m above the floor (the middle of
  the author's plotted range 0.95-1.45 m, and the mean end height of the shipped kinesthetic
  demonstrations); the noise (2.1 cm) is set so that R^2 comes out near 0.41.
- the OTP lies on the line giver -> robot (lines 228, 315), here with 1 cm lateral scatter.

Body dimensions follow the segment-length ratios of Drillis & Contini (as tabulated in
Winter, "Biomechanics and motor control of human movement"): eye 0.936 H, shoulder
0.818 H, hip 0.530 H, upper arm 0.186 H, forearm 0.146 H (arm length = shoulder-wrist =
0.332 H). Stature ~ N(1.68, 0.09) m, truncated to 1.41-1.95 m: a mixed adult population whose
mean arm length (0.558 m) satisfies both distance statements above.

All positions are in the robot base frame (Baxter ``base`` link: x forward, y left, z up);
the floor is at :func:`robot.baxter.floor_z` (the pedestal's lowest point,
-0.924 m).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from estimators.io.recordings import GiverInfo, Recording, RecordingMeta
from estimators.otp.static_features import HEAD_ABOVE_EYES_M
from estimators.synthetic.giver_population import (
    HIP_HEIGHT_RATIO,
    HIP_WIDTH_RATIO,
    SyntheticGiver,
    check_giver,
    otp_for,
    sample_giver,
    truncated_normal,
)
from robot.baxter import arm_joint_names, floor_z
from robot.kinematics import ArmKinematics, arm_kinematics
from robot.transforms import Pose

# --- motion
REST_S = (0.4, 0.6)
REACH_S = (0.8, 1.5)
HOLD_S = (0.4, 0.6)
REACH_FRACTION = 0.95  # the handing arm ends a little short of straight
MAX_LEAN_RAD = 0.6
VIA_UP_M = (0.02, 0.06)  # the via-point lifts the mid-path: reaches arc upward
VIA_OUT_M = (0.0, 0.04)  # ... and a little outward
TREMOR_M = 0.0007  # physiological tremor amplitude per axis
TREMOR_HZ = (8.0, 12.0)
OBJECT_AHEAD_OF_WRIST_M = 0.05  # the object sits in the palm, beyond the wrist

# --- robot demonstration
ROBOT_OFFSET_M = (0.08, 0.01)  # gripper ends ~8 cm nearer the robot than the OTP (mean, std)
ROBOT_JOINT_NAMES = arm_joint_names("right")


# --------------------------------------------------------------------------- motion helpers


def minimum_jerk(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk profile s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 for tau in [0, 1], shape as tau.

    s, s' and s'' are 0 at tau = 0 and s = 1, s' = s'' = 0 at tau = 1.
    """
    t = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    return t**3 * (10.0 + t * (-15.0 + 6.0 * t))


def _elbow_positions(shoulder: np.ndarray, wrist: np.ndarray, upper: float, fore: float, pole: np.ndarray) -> np.ndarray:
    """Elbows of a two-link arm, shape (n, 3), bending toward `pole` (3,), for (n, 3) ends."""
    axis = wrist - shoulder
    d = np.linalg.norm(axis, axis=1, keepdims=True)
    n = axis / np.maximum(d, 1e-9)
    d = np.clip(d, abs(upper - fore) + 1e-6, upper + fore - 1e-9)  # a straight arm at worst
    a = (upper**2 - fore**2 + d**2) / (2.0 * d)  # distance along the axis to the elbow's circle
    r = np.sqrt(np.maximum(upper**2 - a**2, 0.0))
    perp = pole[None, :] - np.sum(pole[None, :] * n, axis=1, keepdims=True) * n
    perp /= np.maximum(np.linalg.norm(perp, axis=1, keepdims=True), 1e-9)
    return shoulder + a * n + r * perp


@dataclass(frozen=True)
class _Body:
    """The giver's frame (origin on the floor at the standing point) and upright body points."""

    origin: np.ndarray  # (3,), robot base frame
    axes: np.ndarray  # (3, 3): columns forward, left, up in the robot base frame
    hip_z: float
    upright: dict[str, np.ndarray]  # joint -> (3,) in the giver frame, upright posture

    def to_base(self, local: np.ndarray) -> np.ndarray:
        """Giver-frame points (..., 3) -> robot base frame."""
        return self.origin + local @ self.axes.T

    def to_local(self, base: np.ndarray) -> np.ndarray:
        return (base - self.origin) @ self.axes


def _body_of(giver: SyntheticGiver) -> _Body:
    yaw = giver.facing_yaw
    forward = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    left = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    axes = np.column_stack([forward, left, [0.0, 0.0, 1.0]])
    origin = np.array([giver.position_xy[0], giver.position_xy[1], floor_z()])
    sh, hip, w = giver.shoulder_height, HIP_HEIGHT_RATIO * giver.height, giver.shoulder_width
    hw = HIP_WIDTH_RATIO * giver.height
    upright = {
        "head": np.array([0.0, 0.0, giver.eye_height + HEAD_ABOVE_EYES_M]),
        "neck": np.array([0.0, 0.0, sh + 0.04]),
        "torso": np.array([0.0, 0.0, 0.5 * (sh + hip)]),
        "left_shoulder": np.array([0.0, 0.5 * w, sh]),
        "right_shoulder": np.array([0.0, -0.5 * w, sh]),
        "left_hip": np.array([0.0, 0.5 * hw, hip]),
        "right_hip": np.array([0.0, -0.5 * hw, hip]),
    }
    return _Body(origin, axes, hip, upright)


def _lean(points: np.ndarray, angle: np.ndarray, hip_z: float, shift: np.ndarray) -> np.ndarray:
    """Pitch giver-frame points (3,) forward about the hip line by angle (n,), then shift (n,).

    Returns:
        shape (n, 3).
    """
    f, lat, z = points[0], points[1], points[2] - hip_z
    c, s = np.cos(angle), np.sin(angle)
    return np.column_stack([f * c + z * s + shift, np.full_like(angle, lat), -f * s + z * c + hip_z])


def _posture_for(body: _Body, giver: SyntheticGiver, otp_local: np.ndarray, lean0: float) -> tuple[float, float]:
    """Final lean (rad) and forward body shift (m) so the handing shoulder reaches the OTP."""
    shoulder = body.upright[f"{giver.hand}_shoulder"]
    limit = REACH_FRACTION * giver.arm_length
    for angle in np.linspace(lean0, MAX_LEAN_RAD, 40):
        if np.linalg.norm(_lean(shoulder, np.array([angle]), body.hip_z, np.zeros(1))[0] - otp_local) <= limit:
            return float(angle), 0.0
    # Still short at the deepest lean: step forward by what is missing (rare, far OTPs).
    s = _lean(shoulder, np.array([MAX_LEAN_RAD]), body.hip_z, np.zeros(1))[0]
    gap = otp_local - s
    rest = max(limit**2 - gap[1] ** 2 - gap[2] ** 2, 0.0)
    return MAX_LEAN_RAD, float(max(gap[0] - math.sqrt(rest), 0.0))


def _tremor(rng: np.random.Generator, times: np.ndarray, amplitude: float) -> np.ndarray:
    """Smooth physiological tremor, shape (n, 3): one 8-12 Hz sinusoid per axis (m)."""
    if amplitude <= 0.0:
        return np.zeros((times.size, 3))
    freq = rng.uniform(*TREMOR_HZ, size=3)
    phase = rng.uniform(0.0, 2.0 * math.pi, size=3)
    return amplitude * np.sin(2.0 * math.pi * freq[None, :] * times[:, None] + phase[None, :])


# --------------------------------------------------------------------------- handover


def _robot_demo(kin: ArmKinematics, target: np.ndarray, profile: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """Joint trajectory of Baxter's right gripper from neutral toward `target` (3,).

    Parameters
    ----------
    kin : right-arm kinematics
    target : array, shape (3,), robot base frame
    profile : array, shape (n,), the minimum-jerk progress 0..1 of every frame

    Returns
    -------
    q : array, shape (n, 7), radians, within limits
    target : array, shape (3,), the (possibly clamped) target
    clamped : whether the target had to be pulled in along the path to be reachable
    """
    start = kin.position(kin.neutral)
    clamped = False
    if not kin.inverse(target, kin.neutral, restarts=2).success:
        # Nearest reachable point on the straight path start -> target (bisection).
        lo, hi = 0.0, 1.0
        for _ in range(14):
            mid = 0.5 * (lo + hi)
            if kin.inverse(start + mid * (target - start), kin.neutral, restarts=2).success:
                lo = mid
            else:
                hi = mid
        target, clamped = start + lo * (target - start), True
    q = np.empty((profile.size, 7))
    q_prev = kin.neutral.copy()
    for i, s in enumerate(profile):
        if s <= 0.0:
            q[i] = kin.neutral
            continue
        # Warm start from the previous frame keeps the arm in the elbow-down branch of neutral.
        q_prev = kin.inverse(start + s * (target - start), q_prev, restarts=0, max_iterations=60).q
        q[i] = q_prev
    final = np.flatnonzero(profile >= 1.0)
    if final.size and np.linalg.norm(kin.position(q[final[0]]) - target) > 1e-3:
        fix = kin.inverse(target, q[final[0]], restarts=4).q
        q[final] = fix
    return q, target, clamped


def synthesize_handover(
    giver: SyntheticGiver,
    rng: np.random.Generator,
    rate_hz: float = 30.0,
    robot_demo: bool = True,
    *,
    name: str = "synthetic_handover",
    tremor_m: float = TREMOR_M,
) -> Recording:
    """One synthetic handover: skeleton (and robot arm) over time, robot base frame.

    Rest (0.4-0.6 s), a minimum-jerk reach of the handing hand from beside the hip to the
    OTP (0.8-1.5 s; the path bends through a raised, slightly outward via-point; the upper
    body leans forward just enough for the arm to reach), hold at the OTP (0.4-0.6 s). The
    elbows follow as two-link arms bending down and out; the other arm hangs. A smooth 8-12 Hz
    tremor of `tremor_m` per axis rides on the handing hand. The object sits 5 cm beyond the
    handing wrist.

    With `robot_demo`, Baxter's right gripper moves by minimum jerk in task space from its
    neutral pose to the OTP shifted ~8 cm toward the robot, over the giver's reach (a
    kinesthetic teacher's demonstration); joints by IK warm-started frame to frame from
    ``ArmKinematics.neutral`` (elbow-down). An unreachable target is pulled in along the path
    to the nearest reachable point (``meta.extra["synthetic_handover"]["robot_target_clamped"]``).
    The IK uses the shared ``arm_kinematics("right")`` (its Pinocchio Data is per thread).

    Parameters
    ----------
    giver : SyntheticGiver
    rng : numpy Generator
    rate_hz : float
        Frame rate (Hz).
    robot_demo : bool
        Add ``right_s0 .. right_w2``.
    name : str
        Recording name; must start with ``synthetic_``.
    tremor_m : float
        Tremor amplitude (m); 0 gives an exact minimum-jerk reach.

    Returns
    -------
    Recording
        ``times`` (n,), joints (n, 3) for all 11 skeleton joints, ``points["object"]`` (n, 3),
        arm joints (n,) each, ``meta.sensor_pose`` identity, ``meta.extra["synthetic"]`` True,
        and in ``meta.extra["synthetic_handover"]`` the OTP, the reach's onset and end rows
        (the last rest row and the first row at the OTP) and the robot target.
    """
    check_giver(giver)
    if not name.startswith("synthetic_"):
        raise ValueError(f"name: expected a name starting with 'synthetic_', got {name!r}")
    if not (math.isfinite(rate_hz) and 1.0 <= rate_hz <= 1000.0):
        raise ValueError(f"rate_hz: expected a frame rate between 1 and 1000 Hz, got {rate_hz!r}")
    otp = otp_for(giver, rng)
    n_rest = max(1, round(rng.uniform(*REST_S) * rate_hz))
    n_reach = max(2, round(rng.uniform(*REACH_S) * rate_hz))
    n_hold = max(1, round(rng.uniform(*HOLD_S) * rate_hz))
    n = n_rest + n_reach + n_hold + 1
    times = np.arange(n) / rate_hz
    onset, end = n_rest, n_rest + n_reach
    profile = minimum_jerk((np.arange(n) - onset) / n_reach)  # 0 at rest, 1 from `end` on

    body = _body_of(giver)
    side = giver.hand
    other = "left" if side == "right" else "right"
    otp_local = body.to_local(otp)
    lean_final, shift_final = _posture_for(body, giver, otp_local, rng.uniform(0.03, 0.10))
    lean, shift = lean_final * profile, shift_final * profile

    local: dict[str, np.ndarray] = {}
    for joint, point in body.upright.items():
        if joint.endswith("_hip"):
            local[joint] = np.tile(point, (n, 1)) + np.outer(shift, [1.0, 0.0, 0.0])  # hips stay upright
        else:
            local[joint] = _lean(point, lean, body.hip_z, shift)

    def rest_offset(hand_side: str) -> np.ndarray:
        # Hand beside the hip, a little forward (holding the object) and out from the body.
        sign = -1.0 if hand_side == "right" else 1.0
        drop = giver.shoulder_height - giver.wrist_height
        room = max((0.985 * giver.arm_length) ** 2 - drop**2 - 0.04**2, 0.0)
        return np.array([rng.uniform(0.3, 0.9) * math.sqrt(room), sign * 0.04, -drop])

    # The other arm hangs from its (leaning) shoulder.
    local[f"{other}_hand"] = local[f"{other}_shoulder"] + rest_offset(other)
    rest = body.upright[f"{side}_shoulder"] + rest_offset(side)
    sign = -1.0 if side == "right" else 1.0
    via = np.array([0.0, sign * rng.uniform(*VIA_OUT_M), rng.uniform(*VIA_UP_M)])
    s = profile[:, None]
    path = rest + s * (otp_local - rest) + 4.0 * s * (1.0 - s) * via
    local[f"{side}_hand"] = path + _tremor(rng, times, tremor_m) @ body.axes  # tremor given in base axes
    for arm_side in ("right", "left"):
        out = -1.0 if arm_side == "right" else 1.0
        pole = np.array([-0.2, 0.5 * out, -1.0])  # elbows point down, out and a little back
        local[f"{arm_side}_elbow"] = _elbow_positions(
            local[f"{arm_side}_shoulder"], local[f"{arm_side}_hand"], giver.upper_arm, giver.forearm, pole
        )
    joints = {name_: body.to_base(arr) for name_, arr in local.items()}
    forearm = joints[f"{side}_hand"] - joints[f"{side}_elbow"]
    forearm /= np.linalg.norm(forearm, axis=1, keepdims=True)
    points = {"object": joints[f"{side}_hand"] + OBJECT_AHEAD_OF_WRIST_M * forearm}

    info: dict[str, object] = {
        "otp": [float(v) for v in otp],
        "reach_onset_index": int(onset),
        "reach_end_index": int(end),
        "reach_duration_s": float(n_reach / rate_hz),
        "lean_rad": float(lean_final),
        "step_m": float(shift_final),
        "rate_hz": float(rate_hz),
        "tremor_m": float(tremor_m),
    }
    arm_joints: dict[str, np.ndarray] = {}
    if robot_demo:
        toward = -np.asarray(giver.position_xy) / giver.distance_to_robot
        offset = truncated_normal(rng, ROBOT_OFFSET_M[0], ROBOT_OFFSET_M[1], 0.05, 0.11)
        target = otp + offset * np.array([toward[0], toward[1], 0.0])
        q, target, clamped = _robot_demo(arm_kinematics("right"), target, profile)
        arm_joints = {jn: q[:, i].copy() for i, jn in enumerate(ROBOT_JOINT_NAMES)}
        info.update(
            {"robot_target": [float(v) for v in target], "robot_target_clamped": bool(clamped), "robot_offset_m": float(offset)}
        )
    meta = RecordingMeta(
        sensor_pose=Pose.identity(),
        arm="right",
        giver_hand=giver.hand,
        giver=GiverInfo(height=float(giver.height), arm_length=float(giver.arm_length)),
        extra={
            "synthetic": True,
            "synthetic_giver": {
                "position_xy": [float(v) for v in giver.position_xy],
                "facing_yaw": float(giver.facing_yaw),
                "eye_height": float(giver.eye_height),
                "wrist_height": float(giver.wrist_height),
                "shoulder_width": float(giver.shoulder_width),
                "orientation_from_b": float(giver.orientation_from_b),
                "distance_to_robot": float(giver.distance_to_robot),
            },
            "synthetic_handover": info,
        },
    )
    return Recording(name=name, times=times, time_column="t", joints=joints, points=points, arm_joints=arm_joints, meta=meta)


def synthesize_dataset(
    n: int, seed: int, positions: Sequence[str] | None = ("A", "B", "C"), robot_demo: bool = True, rate_hz: float = 30.0
) -> list[Recording]:
    """`n` synthetic handovers from one seed, cycling through `positions`.

    Parameters
    ----------
    n : int
        Number of handovers.
    seed : int
        Seed of the only random generator used: the same seed gives the same recordings.
    positions : sequence of 'A' / 'B' / 'C', or None
        Boxes to cycle through; None or empty places givers anywhere between A and C.
    robot_demo : bool
        Add the kinesthetic robot demonstration.
    rate_hz : float
        Frame rate (Hz).

    Returns
    -------
    list of Recording, named ``synthetic_s{seed}_{i:04d}_{position}``.
    """
    if n < 0:
        raise ValueError(f"n: expected a non-negative number of handovers, got {n}")
    rng = np.random.default_rng(seed)
    cycle = list(positions) if positions else [None]
    out = []
    for i in range(n):
        position = cycle[i % len(cycle)]
        giver = sample_giver(rng, position)
        label = position if isinstance(position, str) else "any"
        out.append(synthesize_handover(giver, rng, rate_hz, robot_demo, name=f"synthetic_s{seed}_{i:04d}_{label}"))
    return out


__all__ = [
    "HOLD_S",
    "MAX_LEAN_RAD",
    "OBJECT_AHEAD_OF_WRIST_M",
    "REACH_FRACTION",
    "REACH_S",
    "REST_S",
    "ROBOT_JOINT_NAMES",
    "ROBOT_OFFSET_M",
    "TREMOR_HZ",
    "TREMOR_M",
    "VIA_OUT_M",
    "VIA_UP_M",
    "minimum_jerk",
    "synthesize_dataset",
    "synthesize_handover",
]
