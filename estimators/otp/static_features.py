"""The static OTP's five giver features, from skeleton joints before the reach; training rows from recordings.

Thesis 4.2 (seed text, lines 311-315): the giver's relative orientation O_RH (angle from
position B), the interpersonal distance d_RH, the eye height h_E and the arm length l_arm;
chapter 3 (line 208) adds the initial wrist height h_Wi.

Features are read from skeleton joints that are already in the robot base frame, taken in
the frames before the reach starts. Heights are above the floor; the floor lies at
:func:`robot.baxter.floor_z` in the base frame (the lowest point of Baxter's pedestal in the URDF).

Real kinesthetic demonstrations (``static/demonstrations``) track only the giver's right
hand: orientation and distance then come from the hand (shifted by
:data:`HAND_AHEAD_OF_BODY_M`), wrist height from the hand, and eye height and arm length fall
back to :data:`DEFAULT_FEATURES` (or to the sidecar's giver measurements when present).
That is expected: such rows mostly teach the model the OTPs of an average giver.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Literal

import numpy as np

from estimators.io.recordings import Recording
from robot.baxter import floor_z

FEATURE_NAMES: tuple[str, ...] = ("orientation_rad", "distance_m", "eye_height_m", "arm_length_m", "wrist_height_m")

# The Kinect/NI mate `head` joint is the centre of the head, a little above the eyes
# (anthropometric tables: eye level 0.936 H, head centre about 0.945 H for H = 1.7 m).
HEAD_ABOVE_EYES_M = 0.02
# A hand held at rest (object in hand, beside the hip) is about this far in front of the
# body's vertical axis; added to the hand's distance when the hand is all we see.
HAND_AHEAD_OF_BODY_M = 0.10
# Eye height as a fraction of stature (Drillis & Contini segment table, as in Winter,
# "Biomechanics and motor control of human movement"); used with a sidecar's giver height.
EYE_HEIGHT_RATIO = 0.936

# Fallbacks when a recording cannot provide a feature:
# - orientation 0: position B, straight in front of the robot (thesis line 178);
# - distance 1.16 m: the study's giver-robot distance, 116 +/- 20 cm (thesis line 178);
# - eye height 1.573 m, arm length 0.558 m, wrist height 0.866 m: a giver of 1.68 m (the
#   synthetic population's mean stature) with the segment ratios of synthetic_giver.py.
DEFAULT_FEATURES: dict[str, float] = {
    "orientation_rad": 0.0,
    "distance_m": 1.16,
    "eye_height_m": 1.573,
    "arm_length_m": 0.558,
    "wrist_height_m": 0.866,
}
# Values outside these ranges are tracking glitches, not people: they fall back to defaults.
PLAUSIBLE_RANGES: dict[str, tuple[float, float]] = {
    "orientation_rad": (-math.pi, math.pi),
    "distance_m": (0.2, 4.0),
    "eye_height_m": (0.8, 2.2),
    "arm_length_m": (0.3, 1.0),
    "wrist_height_m": (0.2, 2.0),
}


# --------------------------------------------------------------------------- validators


def check_hand(hand: str) -> Literal["right", "left"]:
    """Raise ValueError unless `hand` is 'right' or 'left'."""
    if hand not in ("right", "left"):
        raise ValueError(f"hand: expected 'right' or 'left', got {hand!r}")
    return "right" if hand == "right" else "left"  # narrowed to the Literal without a cast


def check_defaults(defaults: Mapping[str, float]) -> dict[str, float]:
    """Raise ValueError unless `defaults` has a finite number for every feature name."""
    missing = [n for n in FEATURE_NAMES if n not in defaults]
    if missing:
        raise ValueError(f"defaults: missing {', '.join(missing)} (expected all of {', '.join(FEATURE_NAMES)})")
    out = {n: float(defaults[n]) for n in FEATURE_NAMES}
    bad = [n for n, v in out.items() if not math.isfinite(v)]
    if bad:
        raise ValueError(f"defaults: {', '.join(bad)} must be finite numbers")
    return out


def check_features(features: np.ndarray) -> np.ndarray:
    """Features as shape (n, 5); accepts (5,) or (n, 5) finite values, else ValueError."""
    x = np.asarray(features, dtype=float)
    if x.ndim == 1:
        x = x[None, :]
    if x.ndim != 2 or x.shape[1] != len(FEATURE_NAMES):
        raise ValueError(
            f"features: expected shape (5,) or (n, 5) with columns {', '.join(FEATURE_NAMES)}, got shape {np.shape(features)}"
        )
    if not np.all(np.isfinite(x)):
        raise ValueError("features: expected finite values (giver_features replaces missing ones by defaults)")
    return x


# --------------------------------------------------------------------------- features


def _as_rows(value: np.ndarray) -> np.ndarray:
    """Joint positions (3,) or (n, 3) as shape (n, 3)."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"joint positions: expected shape (3,) or (n, 3), got {np.shape(value)}")
    return arr


def _finite_rows(joints: Mapping[str, np.ndarray], *names: str) -> list[np.ndarray] | None:
    """Rows where all the named joints are tracked, one (k, 3) array per name; None if none."""
    arrays = [a for a in (joints.get(n) for n in names) if a is not None]
    if len(arrays) < len(names):
        return None
    rows = [_as_rows(a) for a in arrays]
    n = min(r.shape[0] for r in rows)
    rows = [r[-n:] for r in rows]  # align on the latest frames when lengths differ
    ok = np.all([np.all(np.isfinite(r), axis=1) for r in rows], axis=0)
    if not np.any(ok):
        return None
    return [r[ok] for r in rows]


def _mean_point(joints: Mapping[str, np.ndarray], name: str) -> np.ndarray | None:
    """Average position (3,) of a joint over its tracked frames, or None."""
    rows = _finite_rows(joints, name)
    return None if rows is None else rows[0].mean(axis=0)


def _giver_point(joints: Mapping[str, np.ndarray], hand: str) -> tuple[np.ndarray | None, float]:
    """Where the giver is: shoulder midpoint, else head, else the handing hand.

    Returns:
        (point (3,) or None, extra distance in metres to add for the hand fallback).
    """
    shoulders = _finite_rows(joints, "left_shoulder", "right_shoulder")
    if shoulders is not None:
        return 0.5 * (shoulders[0] + shoulders[1]).mean(axis=0), 0.0
    head = _mean_point(joints, "head")
    if head is not None:
        return head, 0.0
    hand_point = _mean_point(joints, f"{hand}_hand")
    return hand_point, HAND_AHEAD_OF_BODY_M


def _plausible(name: str, value: float | None, defaults: Mapping[str, float]) -> float:
    lo, hi = PLAUSIBLE_RANGES[name]
    if value is None or not math.isfinite(value) or not lo <= value <= hi:
        return float(defaults[name])
    return float(value)


def giver_features(joints: Mapping[str, np.ndarray], hand: str, defaults: Mapping[str, float] = DEFAULT_FEATURES) -> np.ndarray:
    """The five static-OTP features of a giver from skeleton joints in the robot base frame.

    Parameters
    ----------
    joints : mapping joint name -> array, shape (3,) or (n, 3)
        Positions in the robot base frame (m) at, or over the frames before, the reach;
        several frames are averaged ignoring untracked (NaN) rows.
    hand : 'right' or 'left'
        The giver's handing hand.
    defaults : mapping feature name -> value
        Used for every feature the joints cannot provide (missing, NaN or implausible).

    Returns
    -------
    features : array, shape (5,)
        ``orientation_rad`` (atan2(y, x) of the giver about the robot's vertical axis, 0 at
        position B), ``distance_m`` (horizontal giver-robot distance), ``eye_height_m`` (head
        z - :data:`HEAD_ABOVE_EYES_M` above the floor), ``arm_length_m`` (shoulder-elbow +
        elbow-hand of the handing side), ``wrist_height_m`` (handing hand above the floor).
    """
    hand = check_hand(hand)
    defaults = check_defaults(defaults)
    floor = floor_z()
    point, extra = _giver_point(joints, hand)
    orientation = distance = None
    if point is not None:
        orientation = math.atan2(point[1], point[0])
        distance = math.hypot(point[0], point[1]) + extra
    head = _mean_point(joints, "head")
    eye = None if head is None else head[2] - HEAD_ABOVE_EYES_M - floor
    arm_rows = _finite_rows(joints, f"{hand}_shoulder", f"{hand}_elbow", f"{hand}_hand")
    arm = None
    if arm_rows is not None:
        s, e, h = arm_rows
        # Median over frames: a glitchy frame must not stretch the arm.
        arm = float(np.median(np.linalg.norm(s - e, axis=1) + np.linalg.norm(e - h, axis=1)))
    hand_point = _mean_point(joints, f"{hand}_hand")
    wrist = None if hand_point is None else hand_point[2] - floor
    values = dict(zip(FEATURE_NAMES, (orientation, distance, eye, arm, wrist)))
    return np.array([_plausible(n, values[n], defaults) for n in FEATURE_NAMES])


# --------------------------------------------------------------------------- training rows


def _defaults_for(rec: Recording) -> dict[str, float]:
    """DEFAULT_FEATURES with the sidecar's giver measurements where it has them."""
    out = dict(DEFAULT_FEATURES)
    if rec.meta.giver.arm_length is not None:
        out["arm_length_m"] = float(rec.meta.giver.arm_length)
    if rec.meta.giver.height is not None:
        out["eye_height_m"] = EYE_HEIGHT_RATIO * float(rec.meta.giver.height)
    return out


def training_row_from_recording(
    rec: Recording, onset_index: int, end_index: int, hand: str | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """One training row: giver features before the reach and the OTP at its end.

    Parameters
    ----------
    rec : Recording
        Joints already in the robot base frame (callers apply the sensor pose first).
    onset_index : int
        Last row before the hand starts moving; rows 0..onset_index give the features.
    end_index : int
        Row where the hand arrives at the OTP (onset_index < end_index < n_rows).
    hand : 'right', 'left' or None
        Handing hand; None uses the sidecar's ``giver_hand``, else 'right'.

    Returns
    -------
    features : array, shape (5,)
    target : array, shape (3,)
        The handing hand at `end_index` (the last tracked position up to it), robot base frame.
    """
    n = rec.n_rows
    if not 0 <= onset_index < end_index < n:
        raise ValueError(
            f"indices: expected 0 <= onset_index < end_index < {n}, got onset_index={onset_index}, end_index={end_index}"
        )
    hand = check_hand(hand or rec.meta.giver_hand or "right")
    before = {name: arr[: onset_index + 1] for name, arr in rec.joints.items()}
    features = giver_features(before, hand, _defaults_for(rec))
    hand_rows = rec.joints.get(f"{hand}_hand")
    if hand_rows is None:
        raise ValueError(f"recording {rec.name!r}: no {hand}_hand joint, expected the handing hand to give the OTP")
    tracked = np.flatnonzero(np.all(np.isfinite(hand_rows[: end_index + 1]), axis=1))
    tracked = tracked[tracked > onset_index]
    if tracked.size == 0:
        raise ValueError(
            f"recording {rec.name!r}: {hand}_hand untracked between rows {onset_index + 1} and {end_index}, expected the OTP there"
        )
    return features, hand_rows[tracked[-1]].copy()


def training_rows_from_recordings(items: Sequence[tuple[Recording, int, int]]) -> tuple[np.ndarray, np.ndarray]:
    """Training rows of several recordings.

    Parameters
    ----------
    items : sequence of (recording, onset_index, end_index)
        As for :func:`training_row_from_recording`, joints in the robot base frame.

    Returns
    -------
    features : array, shape (n, 5)
    targets : array, shape (n, 3)
    """
    rows = [training_row_from_recording(rec, onset, end) for rec, onset, end in items]
    if not rows:
        return np.zeros((0, len(FEATURE_NAMES))), np.zeros((0, 3))
    return np.stack([r[0] for r in rows]), np.stack([r[1] for r in rows])


__all__ = [
    "DEFAULT_FEATURES",
    "EYE_HEIGHT_RATIO",
    "FEATURE_NAMES",
    "HAND_AHEAD_OF_BODY_M",
    "HEAD_ABOVE_EYES_M",
    "PLAUSIBLE_RANGES",
    "check_defaults",
    "check_features",
    "check_hand",
    "giver_features",
    "training_row_from_recording",
    "training_rows_from_recordings",
]
