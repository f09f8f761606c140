"""Whole tracked sessions with hand-picked OTPs (the Kinect study): accuracy and detection.

A stream `NAME.csv` with `NAME_otp.csv` beside it (`t,x,y,z`, sensor frame) holds many
handovers. For each annotated OTP at time t_a:

- the reach starts where the handing hand last *rested* in the `LOOKBACK_S` before t_a:
  the last sample whose speed (over `SPEED_SAMPLES` samples) is under `REST_SPEED` while the
  hand is more than `REST_AWAY` from the OTP (a hand slowing at the OTP is arriving, not
  resting); without one, the sample farthest from the OTP. It ends at t_a. A reach whose hand
  is never seen more than `REST_AWAY` from the OTP in that time was not observed (the hand
  appears at the OTP after a tracking gap, as in subject 02's first seconds, or is held out
  there the whole time) and is not scored;
- the errors of every estimate at shares of that reach are distances to the annotated OTP;
- the handover is *detected* when the engine starts a handover between `EARLY_START_S`
  before the reach's start and `DETECT_SHARE` of the reach (strict), and *under way* when at
  `DETECT_SHARE` of the reach the engine is in a handover that it started within the
  annotation's `LOOKBACK_S` (it set off earlier, when the giver first moved toward the
  receiver, and the reach counted here is the last stretch after a pause);
- frames more than `IDLE_MARGIN_S` from every annotated reach are *idle*: the share of them
  that the engine marks active counts false starts (sorting objects, gestures);
- annotations within `SAME_HANDOVER_S` of each other are one handover (picked twice), counted once;
- idle frames inside an *outward excursion* of the hand like a handover's are counted apart
  (`held_out_excursions`): the hand goes from under `BODY_REACH_M[0]` to `BODY_REACH_M[1]` or
  more in front of the giver's shoulders (as far as the annotated OTPs) and back below
  `HELD_OUT_M`. The givers also take objects from their partner and sort them across the
  table; from the hand alone such a move is a handover, so the share of idle frames in these
  excursions is what even a detector told in advance which moves go out that far would mark
  active.

The engine runs once over the whole stream, as live, with the stream's sidecar (sensor pose,
giver hand, skeleton labels).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from estimators.evaluation.scoring import KINDS, nearest_demonstration, nearest_demonstration_robot, score_moment
from estimators.geometry.frames import recording_in_robot_frame, seconds_of, shoulder_midpoint
from estimators.geometry.giver_frame import giver_frame_of
from estimators.io.model_folder import HandoverModel
from estimators.io.recordings import Recording, read_otp_table
from estimators.otp.evidence_gate import BODY_REACH_M, GateReading
from estimators.otp.intent import HELD_OUT_M
from estimators.predict import run_engine
from estimators.sensing.skeleton_labels import other_side, positions_mirrored, swap_sides
from robot.transforms import Pose

# Annotations closer in time than this are one handover picked twice (a handover takes a second
# or more): the shared tables repeat 8 of their 84 OTPs 0.0-0.23 s apart.
SAME_HANDOVER_S = 1.0
LOOKBACK_S = 3.0
REST_SPEED = 0.10
REST_AWAY = 0.10
SPEED_SAMPLES = 5
DETECT_SHARE = 0.3
EARLY_START_S = 1.0
IDLE_MARGIN_S = 2.0


def otp_table_path(recording_path: str | Path) -> Path:
    """`NAME_otp.csv` beside `NAME.csv`."""
    p = Path(recording_path)
    return p.with_name(f"{p.stem}_otp.csv")


@dataclass(frozen=True)
class AnnotatedReach:
    """One annotated handover of a stream: rows `start_row..end_row`, the OTP in the robot frame (3,)."""

    index: int
    start_row: int
    end_row: int
    otp: np.ndarray


def distinct_handovers(otp_times: np.ndarray) -> np.ndarray:
    """Indices of the annotations that are distinct handovers, shape (m,), in table order: of
    annotations within `SAME_HANDOVER_S` of an earlier kept one, only the earlier is kept.

    Args:
        otp_times: shape (k,), annotation times (any order).
    """
    times = np.asarray(otp_times, dtype=float)
    kept: list[int] = []
    for i in np.argsort(times, kind="stable"):
        if not kept or times[i] - times[kept[-1]] >= SAME_HANDOVER_S:
            kept.append(int(i))
    return np.sort(np.asarray(kept, dtype=int))


def annotated_reaches(times: np.ndarray, hand: np.ndarray, otp_times: np.ndarray, otps: np.ndarray) -> list[AnnotatedReach]:
    """The reaches of a stream (see the module docstring).

    Args:
        times: shape (n,), seconds.
        hand: shape (n, 3), the handing hand (robot frame), NaN where untracked.
        otp_times: shape (k,), annotation times.
        otps: shape (k, 3), annotated OTPs (robot frame).
    """
    tracked = np.all(np.isfinite(hand), axis=1)
    out: list[AnnotatedReach] = []
    for k, (t_a, otp) in enumerate(zip(otp_times, otps)):
        rows = np.flatnonzero((times >= t_a - LOOKBACK_S) & (times <= t_a) & tracked)
        if rows.size < SPEED_SAMPLES:
            continue
        h, t = hand[rows], times[rows]
        step = np.linalg.norm(np.diff(h, axis=0), axis=1) / np.maximum(np.diff(t), 1e-3)
        speed = np.convolve(np.r_[step[0], step], np.ones(SPEED_SAMPLES) / SPEED_SAMPLES, mode="same")
        away = np.linalg.norm(h - otp, axis=1)
        rest = np.flatnonzero((speed < REST_SPEED) & (away > REST_AWAY))
        start = int(rest[-1]) if rest.size else int(np.argmax(away))
        if start >= rows.size - 1 or away[start] <= REST_AWAY:
            continue  # the reach was not seen: the hand was near the OTP throughout (a tracking gap, or held out)
        out.append(AnnotatedReach(k, int(rows[start]), int(rows[-1]), np.asarray(otp, dtype=float)))
    return out


def held_out_excursions(hand: np.ndarray, shoulders: np.ndarray) -> np.ndarray:
    """Frames inside outward excursions of the hand like a handover's, shape (n,) bool.

    An excursion reaches `BODY_REACH_M[1]` or more in front of the shoulders (horizontally, along
    the direction from the giver to the receiver at the robot's origin); it runs from the first
    frame of the move out at `BODY_REACH_M[0]` or more to the first frame back under
    `HELD_OUT_M`, both included.

    Args:
        hand: shape (n, 3), robot frame, NaN where untracked.
        shoulders: shape (n, 3), the shoulder midpoint, NaN where untracked.
    """
    near, far = BODY_REACH_M
    toward = -shoulders[:, :2] / np.linalg.norm(shoulders[:, :2], axis=1, keepdims=True)
    ahead = np.sum((hand[:, :2] - shoulders[:, :2]) * toward, axis=1)
    ahead = np.where(np.isfinite(ahead), ahead, -np.inf)  # untracked: not held out
    inside = np.zeros(len(ahead), dtype=bool)
    k = 0
    while k < len(ahead):
        if ahead[k] < far:
            k += 1
            continue
        a = k
        while a > 0 and ahead[a - 1] >= near:
            a -= 1
        b = k
        while b + 1 < len(ahead) and ahead[b] >= HELD_OUT_M:
            b += 1
        inside[a : b + 1] = True
        k = b + 1
    return inside


@dataclass(frozen=True)
class StreamResult:
    """One stream's results.

    Attributes:
        names: reach labels `stream#k`, shape (r,).
        fractions: shares of the reach.
        errors: kind -> shape (r, n_fractions) (m), NaN where undefined; "coverage" 1/0 inside 2 sigma.
        detected: shape (r,), handover detected within `DETECT_SHARE` of its reach.
        idle_frames: frames more than `IDLE_MARGIN_S` from every reach.
        idle_active: how many of them the engine marked active.
        under_way: shape (r,), detected, or in a handover started within `LOOKBACK_S` of the
            annotation when `DETECT_SHARE` of the reach has passed.
        idle_excursion: idle frames inside an outward excursion like a handover's
            (`held_out_excursions`); 0 without shoulders.
        gates: per reach, per share of it, the evidence gate's reading on the engine's estimate
            at that moment (`Estimate.gate`; None where no gate weighed), shape (r, n_fractions).
        otps: the reaches' annotated OTPs, robot frame, shape (r, 3).
    """

    names: tuple[str, ...]
    fractions: tuple[float, ...]
    errors: dict[str, np.ndarray]
    detected: np.ndarray
    idle_frames: int
    idle_active: int
    under_way: np.ndarray | None = None
    idle_excursion: int = 0
    gates: tuple[tuple[GateReading | None, ...], ...] = ()
    otps: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))


@dataclass(frozen=True)
class StreamView:
    """A stream in the robot frame with its sidecar applied, and the reaches that are scored.

    Attributes:
        pose: the sensor pose used (the sidecar's, else the model's).
        positions: joint name -> shape (n, 3), robot frame, the person's own sides.
        hand_name: the handing hand's joint prefix in `positions` ("right" or "left").
        times: shape (n,), seconds.
        reaches: the distinct annotated reaches whose reach was observed.
    """

    pose: Pose
    positions: dict[str, np.ndarray]
    hand_name: str
    times: np.ndarray
    reaches: list[AnnotatedReach]


def stream_view(rec: Recording, otp_times: np.ndarray, otps_sensor: np.ndarray, model: HandoverModel) -> StreamView:
    """The stream as the protocol scores it (see `StreamView`); `otps_sensor` shape (k, 3), sensor frame."""
    pose = rec.meta.sensor_pose if rec.meta.sensor_pose is not None else model.sensor_pose
    positions = recording_in_robot_frame(rec, pose)
    mirrored = positions_mirrored(positions, rec.meta.skeleton_labels or model.skeleton_labels)
    if mirrored:
        positions = swap_sides(positions)
    label = rec.meta.giver_hand or "right"
    hand_name = other_side(label) if mirrored else label
    times = seconds_of(rec)
    otps = pose.apply(np.asarray(otps_sensor, dtype=float))
    reaches = annotated_reaches(times, positions[f"{hand_name}_hand"], np.asarray(otp_times, dtype=float), otps)
    distinct = set(distinct_handovers(otp_times).tolist())
    return StreamView(pose, positions, hand_name, times, [r for r in reaches if r.index in distinct])


def moment_row(times: np.ndarray, reach: AnnotatedReach, fraction: float) -> int:
    """The row observed at `fraction` of the reach: the last one at or before that moment (times shape (n,))."""
    t0, t1 = times[reach.start_row], times[reach.end_row]
    return min(int(np.searchsorted(times, t0 + fraction * (t1 - t0), side="right")) - 1, reach.end_row)


def detection_window(times: np.ndarray, reach: AnnotatedReach) -> tuple[float, float]:
    """The times (s) within which a start counts as detecting the reach: `EARLY_START_S` before its
    start to `DETECT_SHARE` of it."""
    t0, t1 = float(times[reach.start_row]), float(times[reach.end_row])
    return t0 - EARLY_START_S, t0 + DETECT_SHARE * (t1 - t0)


def idle_frames(times: np.ndarray, reaches: Sequence[AnnotatedReach]) -> np.ndarray:
    """Frames more than `IDLE_MARGIN_S` from every reach, shape (n,) bool (times shape (n,))."""
    near = np.zeros(len(times), dtype=bool)
    for r in reaches:
        near |= (times >= times[r.start_row] - IDLE_MARGIN_S) & (times <= times[r.end_row] + IDLE_MARGIN_S)
    return ~near


def scored_handovers(rec: Recording, otp_times: np.ndarray, otps_sensor: np.ndarray, model: HandoverModel) -> np.ndarray:
    """Indices into the annotation table of the handovers the protocol scores, shape (m,):
    distinct (`distinct_handovers`) and with their reach observed (`annotated_reaches`)."""
    return np.asarray([r.index for r in stream_view(rec, otp_times, otps_sensor, model).reaches], dtype=int)


def evaluate_stream(
    rec: Recording,
    otp_times: np.ndarray,
    otps_sensor: np.ndarray,
    model: HandoverModel,
    fractions: Sequence[float],
    clean: bool = False,
) -> StreamResult:
    """Run the engine over a whole stream and score it against its annotated OTPs.

    With `clean`, the engine reads the rows through the console's skeleton cleaner
    (`run_engine`); the reaches and the hand-now baseline are the recorded hand's either way.
    """
    view = stream_view(rec, otp_times, otps_sensor, model)
    pose, positions, hand_name, times, reaches = view.pose, view.positions, view.hand_name, view.times, view.reaches
    hand = positions[f"{hand_name}_hand"]
    estimates = run_engine(rec, model, pose, clean=clean)
    kinds = (*KINDS, "coverage")
    errors = {k: np.full((len(reaches), len(fractions)), np.nan) for k in kinds}
    detected = np.zeros(len(reaches), dtype=bool)
    under_way = np.zeros(len(reaches), dtype=bool)
    gates = []
    for i, r in enumerate(reaches):
        joints = {k: v[r.start_row] for k, v in positions.items()}
        frame = giver_frame_of(joints, hand_name)
        row_errors = {k: v[i] for k, v in errors.items()}  # views into row i
        rows = [moment_row(times, r, f) for f in fractions]
        gates.append(tuple(estimates[row].gate for row in rows))
        for j, row in enumerate(rows):
            nearest = nearest_demonstration(model, frame, hand[row]) if frame is not None else None
            score_moment(row_errors, j, estimates[row], hand[row], nearest, r.otp, nearest_demonstration_robot(model, hand[row]))
        early, late = detection_window(times, r)
        last = int(np.searchsorted(times, late, side="right")) - 1
        first = int(np.searchsorted(times, early, side="left"))
        detected[i] = any(estimates[k].started for k in range(first, max(last, first) + 1))
        at = estimates[max(last, first)]
        since = at.start_time if at.active and at.start_time is not None else -np.inf
        under_way[i] = detected[i] or since >= times[r.end_row] - LOOKBACK_S
    idle = idle_frames(times, reaches)
    idle_active = int(sum(1 for k in np.flatnonzero(idle) if estimates[k].active))
    shoulders = shoulder_midpoint(positions)
    excursion = 0 if shoulders is None else int(np.sum(idle & held_out_excursions(hand, shoulders)))
    names = tuple(f"{rec.name}#{r.index}" for r in reaches)
    otps = np.array([r.otp for r in reaches], dtype=float).reshape(-1, 3)
    return StreamResult(
        names,
        tuple(float(f) for f in fractions),
        errors,
        detected,
        int(idle.sum()),
        idle_active,
        under_way,
        excursion,
        tuple(gates),
        otps,
    )


def has_otp_table(rec_path: str | Path) -> bool:
    return otp_table_path(rec_path).is_file()


def evaluate_streams(
    paths: Sequence[Path], recordings: Sequence[Recording], model: HandoverModel, fractions: Sequence[float], clean: bool = False
) -> StreamResult:
    """Every annotated stream of a folder, pooled into one StreamResult (`clean`: see `evaluate_stream`)."""
    parts = []
    for path, rec in zip(paths, recordings):
        table = otp_table_path(path)
        if table.is_file():
            t, xyz = read_otp_table(table)
            parts.append(evaluate_stream(rec, t, xyz, model, fractions, clean))
    if not parts:
        raise ValueError("no recording has an OTP table (NAME_otp.csv) beside it")
    kinds = parts[0].errors.keys()
    return StreamResult(
        tuple(n for p in parts for n in p.names),
        parts[0].fractions,
        {k: np.vstack([p.errors[k] for p in parts]) for k in kinds},
        np.concatenate([p.detected for p in parts]),
        sum(p.idle_frames for p in parts),
        sum(p.idle_active for p in parts),
        np.concatenate([p.under_way for p in parts if p.under_way is not None]),
        sum(p.idle_excursion for p in parts),
        tuple(g for p in parts for g in p.gates),
        np.vstack([p.otps for p in parts]),
    )


__all__ = [
    "SAME_HANDOVER_S",
    "AnnotatedReach",
    "StreamResult",
    "StreamView",
    "annotated_reaches",
    "detection_window",
    "distinct_handovers",
    "evaluate_stream",
    "evaluate_streams",
    "has_otp_table",
    "held_out_excursions",
    "idle_frames",
    "moment_row",
    "otp_table_path",
    "scored_handovers",
    "stream_view",
]
