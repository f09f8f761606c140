"""SYNTHETIC tracker realism: clean synthetic giver frames made to look like live tracker output.

Everything made here is synthetic (a model of a tracker's faults, not a measurement), for
tests and demos of `estimators.sensing.skeleton_cleaning`. `realistic_bodies` takes the clean
robot-frame `Frame`s of synthetic givers (e.g. ``frames_of`` over ``synthesize_dataset``, or
the console's simulated source) and yields the `BodiesFrame`s a Kinect-class tracker would
deliver in that scene:

- per-axis white jitter on every joint (`jitter_m`, 5 mm);
- whole frames that never arrive (`dropped_frame_probability`);
- joints untracked (NaN) for a few frames, and joints frozen at their last value;
- one- or two-frame jumps of 20-40 cm on the hands and elbows, where the shared Kinect
  stream shows them (``static/kinect_study``: 31-32 jumps > 20 cm on the right hand per
  session, none on the head);
- bystanders in view: farther away than the givers, turned away from the robot, drifting
  slowly sideways;
- givers arriving and leaving: a pause of more than `new_giver_gap_s` in the input means the
  giver left; the next giver appears with a new user id, and the tracker keeps delivering
  frames (bystanders only) at `rate_hz` through the pause.

User ids: bystanders are 1 .. `n_bystanders`; givers are `first_giver_id`, then one more for
each new giver (`giver_ids` lists them for a stream). Timestamps are the input's.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from estimators.geometry.frames import BodiesFrame, Frame
from estimators.otp.static_features import HEAD_ABOVE_EYES_M
from estimators.synthetic.giver_population import (
    EYE_HEIGHT_RATIO,
    FOREARM_RATIO,
    HIP_HEIGHT_RATIO,
    HIP_WIDTH_RATIO,
    SHOULDER_HEIGHT_RATIO,
    SHOULDER_WIDTH_RATIO,
    UPPER_ARM_RATIO,
)
from robot.baxter import floor_z

SYNTHETIC_LABEL = "synthetic tracker realism"


@dataclass(frozen=True)
class TrackerRealism:
    """The faults `realistic_bodies` adds (metres, seconds, per-frame probabilities).

    Attributes:
        jitter_m: per-axis standard deviation of white noise on every joint: the low end of
            an unsmoothed Kinect v2 skeleton's 5-10 mm at 1-2 m. (NI mate smooths what it
            sends: the shared Kinect stream moves less than 1 mm from frame to frame at rest,
            so this is a harsher tracker than the recorded one.)
        dropped_frame_probability: chance that a whole frame never arrives.
        joint_dropout_probability: chance per joint per frame that the joint goes
            untracked (NaN) ...
        joint_dropout_frames: ... for this many frames (inclusive range; 6 frames = 0.2 s).
        freeze_probability: chance per joint per frame that the tracker repeats the
            joint's last value ...
        freeze_frames: ... for this many frames (inclusive range).
        jump_probability: chance per body per frame that one joint of `jump_joints` jumps ...
        jump_m: ... by a distance in this range, in a random direction ...
        jump_frames: ... for this many frames (inclusive range), then comes back.
        jump_joints: joints that jump.
        n_bystanders: people in view who do not hand anything.
        bystander_distance_m: their horizontal distance from the robot (range) ...
        bystander_bearing_rad: ... and bearing about the robot's vertical axis (range).
        bystander_turned_away_rad: their forward axis is within this angle of pointing
            straight away from the robot (so they never face it).
        bystander_speed_mps: peak speed of their slow sideways drift ...
        bystander_sway_m: ... over this amplitude (range).
        bystander_height_m: stature (range).
        new_giver_gap_s: a pause longer than this in the input means a new giver.
        first_giver_id: the first giver's user id.
        rate_hz: the tracker's frame rate while no giver frames come (during pauses).
    """

    jitter_m: float = 0.005
    dropped_frame_probability: float = 0.03
    joint_dropout_probability: float = 0.004
    joint_dropout_frames: tuple[int, int] = (1, 6)
    freeze_probability: float = 0.003
    freeze_frames: tuple[int, int] = (2, 5)
    jump_probability: float = 0.03
    jump_m: tuple[float, float] = (0.20, 0.40)
    jump_frames: tuple[int, int] = (1, 2)
    jump_joints: tuple[str, ...] = ("right_hand", "left_hand", "right_elbow", "left_elbow")
    n_bystanders: int = 1
    bystander_distance_m: tuple[float, float] = (2.3, 3.0)
    bystander_bearing_rad: tuple[float, float] = (math.radians(-30.0), math.radians(30.0))
    bystander_turned_away_rad: float = math.radians(60.0)
    bystander_speed_mps: float = 0.15
    bystander_sway_m: tuple[float, float] = (0.3, 0.8)
    bystander_height_m: tuple[float, float] = (1.55, 1.90)
    new_giver_gap_s: float = 0.5
    first_giver_id: int = 10
    rate_hz: float = 30.0


def check_tracker_realism(realism: TrackerRealism) -> TrackerRealism:
    """Raise ValueError unless every setting is usable (probabilities in [0, 1], ranges ordered)."""
    for name in ("dropped_frame_probability", "joint_dropout_probability", "freeze_probability", "jump_probability"):
        value = getattr(realism, name)
        if not (math.isfinite(value) and 0.0 <= value <= 1.0):
            raise ValueError(f"{name}: expected a probability in [0, 1], got {value!r}")
    for name in ("jitter_m", "bystander_speed_mps", "bystander_turned_away_rad"):
        value = getattr(realism, name)
        if not (math.isfinite(value) and value >= 0.0):
            raise ValueError(f"{name}: expected a finite non-negative number, got {value!r}")
    for name in (
        "joint_dropout_frames",
        "freeze_frames",
        "jump_frames",
        "jump_m",
        "bystander_distance_m",
        "bystander_bearing_rad",
        "bystander_sway_m",
        "bystander_height_m",
    ):
        lo, hi = getattr(realism, name)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise ValueError(f"{name}: expected an ordered range (lo, hi), got {(lo, hi)!r}")
    for name in ("joint_dropout_frames", "freeze_frames", "jump_frames"):
        if getattr(realism, name)[0] < 1:
            raise ValueError(f"{name}: expected at least 1 frame, got {getattr(realism, name)!r}")
    if realism.bystander_sway_m[0] <= 0.0:
        raise ValueError(f"bystander_sway_m: expected a positive amplitude, got {realism.bystander_sway_m!r}")
    if realism.n_bystanders < 0 or realism.first_giver_id <= realism.n_bystanders:
        raise ValueError(
            f"first_giver_id: expected more than n_bystanders ({realism.n_bystanders}) so ids stay distinct, got {realism.first_giver_id}"
        )
    if not (math.isfinite(realism.new_giver_gap_s) and realism.new_giver_gap_s > 0.0):
        raise ValueError(f"new_giver_gap_s: expected a positive duration, got {realism.new_giver_gap_s!r}")
    if not (math.isfinite(realism.rate_hz) and 1.0 <= realism.rate_hz <= 1000.0):
        raise ValueError(f"rate_hz: expected a frame rate between 1 and 1000 Hz, got {realism.rate_hz!r}")
    return realism


@dataclass(frozen=True)
class _Bystander:
    """A person standing in view, turned away, drifting sideways: p(t) = centre + lateral A sin(w t + phi)."""

    uid: int
    centre: np.ndarray  # (2,) robot base frame
    lateral: np.ndarray  # (2,) unit, perpendicular to the direction to the robot
    amplitude_m: float
    omega: float  # rad/s
    phase: float
    yaw: float  # forward axis heading (rad)
    height: float

    def joints(self, t: float) -> dict[str, np.ndarray]:
        """Joint name -> position, shape (3,), robot base frame, at time t."""
        xy = self.centre + self.lateral * self.amplitude_m * math.sin(self.omega * t + self.phase)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        forward, left = np.array([c, s, 0.0]), np.array([-s, c, 0.0])
        h, floor = self.height, floor_z()
        base = np.array([xy[0], xy[1], floor])
        sh, hip = SHOULDER_HEIGHT_RATIO * h, HIP_HEIGHT_RATIO * h
        half_w, half_hip = 0.5 * SHOULDER_WIDTH_RATIO * h, 0.5 * HIP_WIDTH_RATIO * h
        upper, fore = UPPER_ARM_RATIO * h, FOREARM_RATIO * h
        swing = 0.05 * math.sin(2.0 * self.omega * t + self.phase)  # arms swing a little as they drift

        def at(f: float, lat: float, z: float) -> np.ndarray:
            return base + f * forward + lat * left + np.array([0.0, 0.0, z])

        out = {
            "head": at(0.0, 0.0, EYE_HEIGHT_RATIO * h + HEAD_ABOVE_EYES_M),
            "neck": at(0.0, 0.0, sh + 0.04),
            "torso": at(0.0, 0.0, 0.5 * (sh + hip)),
            "left_hip": at(0.0, half_hip, hip),
            "right_hip": at(0.0, -half_hip, hip),
        }
        for side, sign in (("left", 1.0), ("right", -1.0)):
            out[f"{side}_shoulder"] = at(0.0, sign * half_w, sh)
            out[f"{side}_elbow"] = at(sign * swing * 0.5, sign * (half_w + 0.03), sh - upper)
            out[f"{side}_hand"] = at(0.05 + sign * swing, sign * (half_w + 0.04), sh - upper - fore)
        return out


def _bystanders(realism: TrackerRealism, rng: np.random.Generator) -> list[_Bystander]:
    out = []
    for uid in range(1, realism.n_bystanders + 1):
        d = rng.uniform(*realism.bystander_distance_m)
        bearing = rng.uniform(*realism.bystander_bearing_rad)
        centre = d * np.array([math.cos(bearing), math.sin(bearing)])
        lateral = np.array([-math.sin(bearing), math.cos(bearing)])
        amplitude = rng.uniform(*realism.bystander_sway_m)
        omega = realism.bystander_speed_mps / amplitude
        away = bearing + rng.uniform(-realism.bystander_turned_away_rad, realism.bystander_turned_away_rad)
        out.append(
            _Bystander(
                uid,
                centre,
                lateral,
                amplitude,
                omega,
                rng.uniform(0.0, 2.0 * math.pi),
                away,
                rng.uniform(*realism.bystander_height_m),
            )
        )
    return out


@dataclass
class _JointFaults:
    """Faults in progress on one joint of one body (frames left of each, and their values)."""

    dropout_left: int = 0
    freeze_left: int = 0
    frozen: np.ndarray | None = None
    jump_left: int = 0
    jump_offset: np.ndarray | None = None
    last: np.ndarray | None = None


class _Corruptor:
    """Applies `TrackerRealism`'s per-joint faults, body by body, with one generator."""

    def __init__(self, realism: TrackerRealism, rng: np.random.Generator) -> None:
        self.r = realism
        self.rng = rng
        self.faults: dict[tuple[int, str], _JointFaults] = {}

    def forget(self, uid: int) -> None:
        for key in [k for k in self.faults if k[0] == uid]:
            del self.faults[key]

    def body(self, uid: int, joints: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        r, rng = self.r, self.rng
        jumpable = [j for j in r.jump_joints if j in joints]
        if jumpable and rng.random() < r.jump_probability:
            f = self.faults.setdefault((uid, jumpable[int(rng.integers(len(jumpable)))]), _JointFaults())
            if f.jump_left == 0:
                direction = rng.normal(size=3)
                direction /= max(float(np.linalg.norm(direction)), 1e-9)
                f.jump_offset = direction * rng.uniform(*r.jump_m)
                f.jump_left = int(rng.integers(r.jump_frames[0], r.jump_frames[1] + 1))
        out: dict[str, np.ndarray] = {}
        for name, clean in joints.items():
            f = self.faults.setdefault((uid, name), _JointFaults())
            value = np.asarray(clean, dtype=float) + rng.normal(0.0, r.jitter_m, 3)
            if f.jump_left > 0 and f.jump_offset is not None:
                value = value + f.jump_offset
                f.jump_left -= 1
            if f.freeze_left == 0 and f.last is not None and rng.random() < r.freeze_probability:
                f.freeze_left = int(rng.integers(r.freeze_frames[0], r.freeze_frames[1] + 1))
                f.frozen = f.last.copy()
            if f.freeze_left > 0 and f.frozen is not None:
                value = f.frozen.copy()
                f.freeze_left -= 1
            if f.dropout_left == 0 and rng.random() < r.joint_dropout_probability:
                f.dropout_left = int(rng.integers(r.joint_dropout_frames[0], r.joint_dropout_frames[1] + 1))
            if f.dropout_left > 0:
                f.dropout_left -= 1
                out[name] = np.full(3, np.nan)
                continue
            f.last = value
            out[name] = value
        return out


def realistic_bodies(frames: Iterable[Frame], realism: TrackerRealism | None = None, seed: int = 0) -> Iterator[BodiesFrame]:
    """SYNTHETIC tracker output for a stream of clean synthetic giver frames (robot frame).

    Parameters
    ----------
    frames : iterable of Frame
        Clean frames of one giver at a time, robot base frame, increasing times; a pause
        longer than ``realism.new_giver_gap_s`` starts a new giver. May be endless.
    realism : TrackerRealism, optional
        The faults to add; the defaults above.
    seed : int
        Seed of the only random generator used: the same input and seed give the same output.

    Yields
    ------
    BodiesFrame
        ``frame == "robot"``; ``bodies`` maps user id -> (joint -> position, shape (3,), NaN
        where untracked). Giver frames keep their input times; during pauses, frames of the
        bystanders alone come every ``1 / rate_hz`` s.

    Raises
    ------
    ValueError
        A sensor-frame input frame, or settings rejected by `check_tracker_realism`.
    """
    r = check_tracker_realism(realism if realism is not None else TrackerRealism())
    rng = np.random.default_rng(seed)
    bystanders = _bystanders(r, rng)
    corrupt = _Corruptor(r, rng)
    giver_id = r.first_giver_id
    last_t: float | None = None
    period = 1.0 / r.rate_hz

    def emit(t: float, giver: dict[str, np.ndarray] | None) -> BodiesFrame | None:
        bodies: dict[int, dict[str, np.ndarray]] = {}
        for b in bystanders:
            bodies[b.uid] = corrupt.body(b.uid, b.joints(t))
        if giver is not None:
            bodies[giver_id] = corrupt.body(giver_id, giver)
        if rng.random() < r.dropped_frame_probability:
            return None  # the faults still advanced: a dropped frame hides them, it does not pause them
        return BodiesFrame(t, bodies, "robot")

    for frame in frames:
        if frame.frame != "robot":
            raise ValueError(f"frames: expected robot-frame frames (synthetic givers), got frame {frame.frame!r}")
        t = float(frame.t)
        if last_t is not None and t - last_t > r.new_giver_gap_s:
            corrupt.forget(giver_id)
            giver_id += 1  # the giver left; whoever comes next is a new person to the tracker
            k = 1
            while last_t + (k + 0.5) * period < t:
                out = emit(last_t + k * period, None)
                if out is not None:
                    yield out
                k += 1
        last_t = t if last_t is None else max(last_t, t)
        out = emit(t, {k: np.asarray(v, dtype=float) for k, v in frame.joints.items()})
        if out is not None:
            yield out


def giver_ids(stream: Iterable[BodiesFrame], realism: TrackerRealism | None = None) -> list[int]:
    """User ids of the givers (not bystanders) appearing in a `realistic_bodies` stream, in order.

    Pass a list: a generator would be used up.
    """
    r = realism if realism is not None else TrackerRealism()
    seen: list[int] = []
    for bf in stream:
        for uid in bf.bodies:
            if uid >= r.first_giver_id and uid not in seen:
                seen.append(uid)
    return seen


__all__ = ["SYNTHETIC_LABEL", "TrackerRealism", "check_tracker_realism", "giver_ids", "realistic_bodies"]
