"""Collaboration cues of one handover: where the giver presents the object and how they reach.

The thesis (ch. 8) observed that in non-collaborative trials the OTP was lower and nearer the
giver's own side, and reaction times slower or less regular. Per annotated handover this
module measures (robot base frame, z up, metres and seconds):

- `height_shoulder_m`: OTP height minus the giver's shoulder-midpoint height (negative: below);
- `height_eye_m`: OTP height minus the head's height (the tracker's eye-height proxy);
- `reach_m`: OTP distance from the giver along the giver->receiver line (horizontal, from the
  shoulder midpoint), and `reach_share`: that distance over the giver-receiver distance (0.5 =
  the giver meets the receiver halfway);
- `duration_s`: the reach's duration, from where the hand last rested in the
  `LOOKBACK_S` (3 s) before the annotated time to the annotation (a rest: speed under
  `REST_SPEED_MPS` for `MIN_REST_S`, ending `MIN_REACH_S` before the annotation; without
  one the reach is taken to fill the look-back);
- `peak_speed_mps`: the hand's peak speed during the reach;
- `pause_s`: how long the hand rested before the reach began (at most `LOOKBACK_S`);
- `interval_s`: time since the previous handover's annotation (NaN for the first);
- `duration_sd_s`, `interval_cv`: regularity over the last `REGULARITY_WINDOW` handovers
  (standard deviation of the reach duration; coefficient of variation of the interval);
  NaN until enough handovers are seen.

The hand trajectory is the project's cleaned one (`estimators.sensing.skeleton_cleaning`): the shipped
Kinect stream has 20+ cm one-frame jumps and frozen joints that would otherwise dominate the
speeds. The hand "rests" while its speed stays under `REST_SPEED_MPS`.

The same functions serve the live console: `cues_of_reach` takes any hand history ending at
the moment the handover ended.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.ndimage import median_filter

from estimators.geometry.frames import BodiesFrame, frames_of
from estimators.geometry.sensor_pose import sensor_pose_of
from estimators.io.recordings import Recording, read_otp_table, read_recording
from estimators.sensing.skeleton_cleaning import SkeletonCleaner

LOOKBACK_S = 3.0
REST_SPEED_MPS = 0.15  # a resting hand on the cleaned Kinect stream moves ~0.02-0.08 m/s
SPEED_SMOOTH_S = 0.1  # speeds are differences over this span (one frame is too noisy)
MEDIAN_SAMPLES = 5  # positions are median-filtered first: the cleaned stream keeps some 1-2 frame spikes
MIN_REST_S = 0.25
MIN_REACH_S = 0.2
REGULARITY_WINDOW = 4
DUPLICATE_S = 1.0  # two annotations closer than this are one handover picked twice
CUE_NAMES: tuple[str, ...] = (
    "height_shoulder_m",
    "height_eye_m",
    "reach_m",
    "reach_share",
    "duration_s",
    "peak_speed_mps",
    "pause_s",
    "interval_s",
    "duration_sd_s",
    "interval_cv",
)


@dataclass(frozen=True)
class HandoverCues:
    """The cues of one handover (see the module docstring; NaN where not measurable)."""

    t: float
    height_shoulder_m: float
    height_eye_m: float
    reach_m: float
    reach_share: float
    duration_s: float
    peak_speed_mps: float
    pause_s: float
    interval_s: float
    duration_sd_s: float
    interval_cv: float

    def vector(self, names: Sequence[str] = CUE_NAMES) -> np.ndarray:
        """The cues as shape (len(names),)."""
        return np.array([getattr(self, n) for n in names], dtype=float)


@dataclass(frozen=True)
class SessionCues:
    """The cues of one recorded session.

    Attributes:
        name: recording stem, e.g. `subject01_collaborative`.
        subject: e.g. `subject01`.
        collaborative: the condition the giver was asked for (True, False), None if unknown.
        cues: one per distinct annotated handover, in time order.
        duplicates: annotations dropped as the same handover picked twice (within DUPLICATE_S).
    """

    name: str
    subject: str
    collaborative: bool | None
    cues: tuple[HandoverCues, ...]
    duplicates: int


@dataclass(frozen=True)
class BodyTrack:
    """A giver's cleaned joints over time (robot base frame).

    Attributes:
        times: shape (n,), seconds.
        hand: shape (n, 3), the handing hand; NaN where untracked.
        shoulders: shape (n, 3), shoulder midpoint; NaN where untracked.
        head: shape (n, 3); NaN where untracked.
    """

    times: np.ndarray
    hand: np.ndarray
    shoulders: np.ndarray
    head: np.ndarray


def cleaned_track(rec: Recording, hand: str = "right") -> BodyTrack:
    """The recording's giver through the project's skeleton cleaner, robot base frame."""
    cleaner = SkeletonCleaner()
    n = rec.n_rows
    out = {k: np.full((n, 3), np.nan) for k in ("hand", "left_shoulder", "right_shoulder", "head")}
    names = {"hand": f"{hand}_hand", "left_shoulder": "left_shoulder", "right_shoulder": "right_shoulder", "head": "head"}
    times = np.empty(n)
    for i, frame in enumerate(frames_of(rec, sensor_pose_of(rec))):
        times[i] = frame.t
        cleaned = cleaner.step(BodiesFrame(frame.t, {1: frame.joints}, "robot"))
        body = cleaned.bodies.get(1, {})
        for key, joint in names.items():
            if joint in body:
                out[key][i] = body[joint]
    return BodyTrack(times, out["hand"], 0.5 * (out["left_shoulder"] + out["right_shoulder"]), out["head"])


def hand_speed(times: np.ndarray, hand: np.ndarray, span_s: float = SPEED_SMOOTH_S) -> np.ndarray:
    """Speed (m/s) of `hand` (n, 3) at each sample, from the sample `span_s` earlier; NaN where unknown.

    The positions are median-filtered over MEDIAN_SAMPLES samples first (per axis).
    """
    n = times.shape[0]
    if n >= MEDIAN_SAMPLES:
        hand = median_filter(hand, size=(MEDIAN_SAMPLES, 1), mode="nearest")
    speed = np.full(n, np.nan)
    j = np.searchsorted(times, times - span_s, side="right") - 1
    ok = j >= 0
    idx = np.flatnonzero(ok)
    dt = times[idx] - times[j[idx]]
    good = dt > 1e-6
    idx, jj, dt = idx[good], j[idx][good], dt[good]
    speed[idx] = np.linalg.norm(hand[idx] - hand[jj], axis=1) / dt
    return speed


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) indices of every run of True in `mask` (n,), in order."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return list(zip(starts.tolist(), ends.tolist()))


def _nan_at(values: np.ndarray, times: np.ndarray, t: float) -> np.ndarray:
    """The last finite row of `values` (n, 3) at or before t; NaN (3,) without one."""
    i = int(np.searchsorted(times, t, side="right")) - 1
    while i >= 0 and not np.all(np.isfinite(values[i])):
        i -= 1
    return values[i] if i >= 0 else np.full(3, np.nan)


def cues_of_reach(
    track: BodyTrack,
    t_end: float,
    otp: np.ndarray,
    receiver_xy: np.ndarray,
    previous: Sequence[HandoverCues] = (),
) -> HandoverCues:
    """The cues of the handover that ended at `t_end` with the object at `otp` (3,).

    Args:
        track: the giver's cleaned joints up to (at least) `t_end`.
        receiver_xy: the receiver's (robot's) horizontal position (2,), base frame.
        previous: this giver's earlier handovers, oldest first (for the interval and regularity).
    """
    otp = np.asarray(otp, dtype=float)
    t = track.times
    lo = int(np.searchsorted(t, t_end - LOOKBACK_S, side="left"))
    hi = int(np.searchsorted(t, t_end, side="right"))
    speed = hand_speed(t, track.hand)
    window_t, window_v = t[lo:hi], speed[lo:hi]
    onset, pause, peak = t_end - LOOKBACK_S, math.nan, math.nan
    if np.isfinite(window_v).sum() >= 3:
        slow = np.isfinite(window_v) & (window_v < REST_SPEED_MPS)  # an untracked sample is not a rest
        runs = _runs(slow)
        # A rest lasts MIN_REST_S at least (a sub-movement's brief slow-down is not one) and ends
        # MIN_REACH_S before the annotation (the hand resting at the OTP is the reach's end).
        rests = [(a, b) for a, b in runs if window_t[b] - window_t[a] >= MIN_REST_S and window_t[b] <= t_end - MIN_REACH_S]
        if rests:
            a, b = rests[-1]
            onset, pause = float(window_t[b]), float(window_t[b] - window_t[a])
        else:
            pause = 0.0
        during = (window_t >= onset) & np.isfinite(window_v)
        peak = float(np.max(window_v[during])) if during.any() else math.nan
    shoulders = _nan_at(track.shoulders, t, onset)
    head = _nan_at(track.head, t, onset)
    to_receiver = np.asarray(receiver_xy, dtype=float) - shoulders[:2]
    gap = float(np.linalg.norm(to_receiver))
    reach = float(np.dot(otp[:2] - shoulders[:2], to_receiver / gap)) if gap > 1e-6 else math.nan
    interval = float(t_end - previous[-1].t) if previous else math.nan
    recent = [*previous[-(REGULARITY_WINDOW - 1) :]]
    durations = np.array([c.duration_s for c in recent] + [t_end - onset])
    intervals = np.array(
        [c.interval_s for c in recent if math.isfinite(c.interval_s)] + ([interval] if math.isfinite(interval) else [])
    )
    duration_sd = float(np.std(durations)) if durations.size >= 3 else math.nan
    interval_cv = float(np.std(intervals) / np.mean(intervals)) if intervals.size >= 3 and np.mean(intervals) > 0 else math.nan
    return HandoverCues(
        t=float(t_end),
        height_shoulder_m=float(otp[2] - shoulders[2]),
        height_eye_m=float(otp[2] - head[2]),
        reach_m=reach,
        reach_share=reach / gap if gap > 1e-6 else math.nan,
        duration_s=float(t_end - onset),
        peak_speed_mps=peak,
        pause_s=pause,
        interval_s=interval,
        duration_sd_s=duration_sd,
        interval_cv=interval_cv,
    )


def distinct_annotations(times: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Annotations sorted by time, with repeats (within DUPLICATE_S of a kept one) dropped.

    The hand-picked tables list some handovers twice (subject04_collaborative has one row
    three times; subject02_collaborative lists five handovers twice).

    Returns:
        (times (k,), points (k, 3), number dropped).
    """
    order = np.argsort(times, kind="stable")
    kept: list[int] = []
    for i in order:
        if not kept or times[i] - times[kept[-1]] >= DUPLICATE_S:
            kept.append(int(i))
    return times[kept], points[kept], int(times.shape[0] - len(kept))


def condition_of(name: str) -> bool | None:
    """True for `*_collaborative`, False for `*_noncollaborative`, None otherwise."""
    if name.endswith("_noncollaborative"):
        return False
    if name.endswith("_collaborative"):
        return True
    return None


def session_cues(csv_path: str | Path) -> SessionCues:
    """The cues of every annotated handover of one session (`NAME.csv` + `NAME_otp.csv`).

    Raises:
        RecordingError: for a malformed recording or OTP table (naming the file).
        FileNotFoundError: when the recording or its `_otp.csv` is missing.
    """
    path = Path(csv_path)
    rec = read_recording(path)
    otp_path = path.with_name(path.stem + "_otp.csv")
    if not otp_path.exists():
        raise FileNotFoundError(f"{otp_path}: missing (the session's annotated OTPs, t,x,y,z)")
    times, points_sensor = read_otp_table(otp_path)
    times, points_sensor, dropped = distinct_annotations(times, points_sensor)
    pose = sensor_pose_of(rec)
    points = pose.apply(points_sensor)
    hand = rec.meta.giver_hand or "right"
    track = cleaned_track(rec, hand)
    receiver = np.zeros(2)  # the sidecar's pose puts the receiver at the base frame's origin
    cues: list[HandoverCues] = []
    for t, p in zip(times, points):
        cues.append(cues_of_reach(track, float(t), p, receiver, cues))
    return SessionCues(path.stem, path.stem.split("_")[0], condition_of(path.stem), tuple(cues), dropped)


def study_sessions(folder: str | Path) -> list[SessionCues]:
    """Every annotated session of a folder (recordings with an `_otp.csv` beside them), sorted by name.

    Raises:
        ValueError: when the folder holds no annotated session.
    """
    folder = Path(folder)
    paths = sorted(p for p in folder.glob("*.csv") if not p.stem.endswith("_otp") and p.with_name(p.stem + "_otp.csv").exists())
    if not paths:
        raise ValueError(f"{folder}: no annotated sessions (NAME.csv with NAME_otp.csv beside it)")
    return [session_cues(p) for p in paths]


__all__ = [
    "CUE_NAMES",
    "BodyTrack",
    "HandoverCues",
    "SessionCues",
    "cleaned_track",
    "condition_of",
    "cues_of_reach",
    "distinct_annotations",
    "hand_speed",
    "session_cues",
    "study_sessions",
]
