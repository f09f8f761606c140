"""Leave-one-demonstration-out evaluation of the OTP estimates (thesis experiments 1 and 2).

For each held-out recording: train on the others (`train_model`), run the engine over it as if
live (`run_engine`), and at the moment onset + f * (arrival - onset) of its reach read the
static, dynamic and integrated OTP of that output row and the hand's current position;
the error is the distance to the recording's final hand position (robot frame), before the
hand withdraws to the body when the recording goes on after the handover
(`reach_segments.before_withdrawal`). A recording whose reach was never observed is not
scored, and is named in the result (`has_observed_reach`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from estimators.engine import Estimate
from estimators.geometry.frames import recording_in_robot_frame, shoulder_midpoint
from estimators.geometry.giver_frame import GiverFrame
from estimators.geometry.sensor_pose import default_sensor_pose
from estimators.io.model_folder import HandoverModel
from estimators.io.recordings import Recording
from estimators.learning.demonstrations import demonstration_from_recording, giver_frame_at_onset
from estimators.learning.reach_segments import before_withdrawal, find_reach
from estimators.learning.training import train_model
from estimators.predict import run_engine
from estimators.sensing.skeleton_labels import other_side, positions_mirrored, swap_sides
from robot.transforms import Pose

FRACTIONS = tuple(round(0.1 * k, 1) for k in range(1, 10))
KINDS = ("static", "dynamic", "integrated", "hand", "nearest", "nearest_robot")


@dataclass(frozen=True)
class LooResult:
    """Errors per kind, shape (n_recordings, n_fractions), NaN where an estimate was not defined.

    `skipped` names the recordings left unscored because their reach was not observed
    (`has_observed_reach`).
    """

    names: tuple[str, ...]
    fractions: tuple[float, ...]
    errors: dict[str, np.ndarray]
    skipped: tuple[str, ...] = ()

    def median(self, kind: str) -> np.ndarray:
        """Median over recordings per fraction, shape (n_fractions,), ignoring undefined rows."""
        e = self.errors[kind]
        return np.array([np.nanmedian(col) if np.any(np.isfinite(col)) else np.nan for col in e.T])

    def quartiles(self, kind: str) -> tuple[np.ndarray, np.ndarray]:
        e = self.errors[kind]
        return np.nanpercentile(e, 25, axis=0), np.nanpercentile(e, 75, axis=0)

    def table(self, kinds: Sequence[str] = KINDS) -> str:
        """Markdown table of medians (m) per fraction."""
        head = "| estimate | " + " | ".join(f"{int(f * 100)}%" for f in self.fractions) + " |"
        sep = "|---|" + "---|" * len(self.fractions)
        rows = [f"| {k} | " + " | ".join(f"{v:.3f}" for v in self.median(k)) + " |" for k in kinds]
        return "\n".join([head, sep, *rows])


def rotated_about_robot(rec: Recording, degrees: float) -> Recording:
    """The recording with its skeleton rotated about the robot's vertical axis, in the robot frame.

    The result's sidecar pose is the identity (its positions are robot-frame already), so it
    stands for the same giver standing elsewhere around the robot.
    """
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    positions = recording_in_robot_frame(rec)
    joints = {k: positions[k] @ rot.T for k in rec.joints}
    points = {k: positions[k] @ rot.T for k in rec.points}
    meta = replace(rec.meta, sensor_pose=Pose.identity())
    return replace(rec, name=f"{rec.name}_rot{degrees:+g}", joints=joints, points=points, meta=meta)


def errors_at_fractions(
    rec: Recording, model: HandoverModel, fractions: Sequence[float] = FRACTIONS, coverage: bool = False, clean: bool = False
) -> dict[str, np.ndarray]:
    """Errors of each kind at each fraction of the reach for one recording, shape (n_fractions,) each.

    With `coverage`, a "coverage" entry too: 1.0 where the error lies inside the integrated
    OTP's 2-sigma ellipsoid, 0.0 outside (NaN where undefined). With `clean`, the engine reads
    the rows through the console's skeleton cleaner (`run_engine`); the reach, its end and the
    hand-now baseline are the recorded hand's either way (the hand the engine followed: with
    `clean` it may follow the other one in a recording where both move).
    """
    pose = rec.meta.sensor_pose if rec.meta.sensor_pose is not None else model.sensor_pose
    positions = recording_in_robot_frame(rec, pose)
    mirrored = positions_mirrored(positions, rec.meta.skeleton_labels or model.skeleton_labels)
    if mirrored:
        positions = swap_sides(positions)
    # The reach ends where the object was handed, not where the hand rests after withdrawing.
    shoulders = shoulder_midpoint(positions)
    hands = {h: before_withdrawal(positions[f"{h}_hand"], shoulders) for h in ("right", "left") if f"{h}_hand" in positions}
    # The engine only needs to run up to the last moment asked for.
    last_row = max(int(np.floor(find_reach(h).moment(max(fractions)) + 1e-9)) for h in hands.values())
    estimates = run_engine(rec, model, stop_after=last_row, clean=clean)
    label = rec.meta.giver_hand
    hand_name = estimates_hand(estimates) or ((other_side(label) if mirrored else label) if label else "right")
    hand = hands[hand_name]
    seg = find_reach(hand)
    final = hand[np.flatnonzero(np.all(np.isfinite(hand), axis=1))[-1]]
    frame = giver_frame_at_onset(positions, hand_name, seg.onset)
    out = {k: np.full(len(fractions), np.nan) for k in (*KINDS, "coverage")}
    for j, f in enumerate(fractions):
        row = int(np.floor(seg.moment(f) + 1e-9))
        nearest = nearest_demonstration(model, frame, hand[row])
        score_moment(out, j, estimates[row], hand[row], nearest, final, nearest_demonstration_robot(model, hand[row]))
    if not coverage:
        del out["coverage"]
    return out


def score_moment(
    out: dict[str, np.ndarray],
    j: int,
    e: Estimate,
    hand: np.ndarray,
    nearest: np.ndarray | None,
    truth: np.ndarray,
    nearest_robot: np.ndarray | None = None,
) -> None:
    """Column j of `out` (kind -> errors (n_fractions,), and "coverage"): every estimate's distance to `truth`."""
    for kind, value in (
        ("static", e.static_otp),
        ("dynamic", e.dynamic_otp),
        ("integrated", e.integrated_otp),
        ("hand", hand),
        ("nearest", nearest),
        ("nearest_robot", nearest_robot),
    ):
        if value is not None and np.all(np.isfinite(value)):
            out[kind][j] = float(np.linalg.norm(np.asarray(value) - truth))
    out["coverage"][j] = inside_two_sigma(e.integrated_otp, e.integrated_cov, truth)


def nearest_demonstration(model: HandoverModel, frame: GiverFrame, hand: np.ndarray) -> np.ndarray | None:
    """The nearest-demonstration baseline (robot frame), or None without training paths.

    Take the hand's current position p; among the training reaches find the one passing
    closest to p (its nearest point q); predict that reach's end point shifted by p - q.
    Done in the giver frame, where the training paths are kept.
    """
    library = model.dynamic.library
    if library is None or not np.all(np.isfinite(hand)):
        return None
    p = frame.to_giver(hand)
    dist, q, _ = library.nearest(p)
    j = int(np.argmin(dist))
    return frame.to_robot(library.ends[j] + p - q[j])


def nearest_demonstration_robot(model: HandoverModel, hand: np.ndarray) -> np.ndarray | None:
    """The same rule on the training reaches where they were taught (robot frame, (3,)), or None.

    None without robot-frame paths: a model folder written before them, or a robot-frame model,
    whose giver frame is the robot frame (its `nearest_demonstration` is this rule already).
    On the kinesthetic set, whose giver frame is placed from the resting hand, it is the
    stronger of the two early in the reach (the README's Experiment 1).
    """
    library = model.dynamic.library
    robot = library.robot_frame_library() if library is not None else None
    if robot is None or not np.all(np.isfinite(hand)):
        return None
    p = np.asarray(hand, dtype=float)
    dist, q, _ = robot.nearest(p)
    j = int(np.argmin(dist))
    return robot.ends[j] + p - q[j]


def inside_two_sigma(estimate: np.ndarray | None, cov: np.ndarray | None, truth: np.ndarray) -> float:
    """1.0 if `truth` lies inside the 2-sigma ellipsoid of (estimate, cov), 0.0 if not, NaN if undefined."""
    if estimate is None or cov is None or not np.all(np.isfinite(estimate)) or not np.all(np.isfinite(cov)):
        return float("nan")
    err = np.asarray(truth, dtype=float) - np.asarray(estimate, dtype=float)
    try:
        m2 = float(err @ np.linalg.solve(np.asarray(cov, dtype=float), err))
    except np.linalg.LinAlgError:
        return float("nan")
    return 1.0 if m2 <= 4.0 else 0.0


def estimates_hand(estimates: Sequence[object]) -> str | None:
    """The handing hand of the first handover the engine detected."""
    for e in estimates:
        if getattr(e, "started", False):
            return getattr(e, "hand", None)
    return None


def has_observed_reach(rec: Recording) -> bool:
    """Whether the recording holds an observed reach: one that training can learn from.

    The same rule as training's (`demonstration_from_recording`: 3 or more new hand samples
    between the reach's onset and arrival). A reach made during a tracking dropout (three
    kinesthetic demonstrations jump 0.56-0.76 m between two samples) or under a frozen
    skeleton (four ipromps recordings never move) has no moments to score: every share of it
    falls on the same row, where the engine has seen nothing of it.
    """
    return demonstration_from_recording(rec, rec.meta.sensor_pose or default_sensor_pose()) is not None


def scored_recordings(
    recordings: Sequence[Recording], holdout: Sequence[bool] | None = None
) -> tuple[list[int], tuple[str, ...]]:
    """The indices of the recordings an evaluation scores, and the names of those it skips.

    Every recording (leave-one-out), or the flagged ones with `holdout`, less those without an
    observed reach (`has_observed_reach`).
    """
    candidates = list(range(len(recordings))) if holdout is None else [i for i, h in enumerate(holdout) if h]
    observed = {i: has_observed_reach(recordings[i]) for i in candidates}
    return [i for i in candidates if observed[i]], tuple(recordings[i].name for i in candidates if not observed[i])


def leave_one_out(
    recordings: Sequence[Recording],
    *,
    fractions: Sequence[float] = FRACTIONS,
    transform: Callable[[Recording], Recording] | None = None,
    synthetic_static_rows: int = 150,
    seed: int = 0,
    frame_mode: str = "giver",
    estimator: str = "matched",
    holdout: Sequence[bool] | None = None,
    clean: bool = False,
) -> LooResult:
    """Leave-one-out over `recordings`; `transform` changes the held-out recording (e.g. rotates it).

    With `holdout` (one flag per recording), one model is trained on the unflagged recordings
    and tested on each flagged one instead (e.g. train one session, test another). With
    `clean`, the engine reads the test recordings as the console does (`errors_at_fractions`).
    """
    return leave_one_out_variants(
        recordings,
        {"": transform},
        fractions=fractions,
        synthetic_static_rows=synthetic_static_rows,
        seed=seed,
        frame_mode=frame_mode,
        estimator=estimator,
        holdout=holdout,
        clean=clean,
    )[""]


def leave_one_out_variants(
    recordings: Sequence[Recording],
    variants: Mapping[str, Callable[[Recording], Recording] | None],
    *,
    fractions: Sequence[float] = FRACTIONS,
    synthetic_static_rows: int = 150,
    seed: int = 0,
    frame_mode: str = "giver",
    estimator: str = "matched",
    holdout: Sequence[bool] | None = None,
    clean: bool = False,
) -> dict[str, LooResult]:
    """Leave-one-out with one model per fold, evaluated on every variant of the held-out recording.

    Args:
        variants: name -> transform of the held-out recording (None: unchanged).
        estimator: the models' estimator ("matched" or "thesis").
        holdout: one flag per recording: train once on the unflagged, test the flagged ones.
        clean: the engine reads the test recordings through the console's skeleton cleaner.

    Returns:
        name -> LooResult (rows: every recording, or the flagged ones with `holdout`, less those
        without an observed reach, named in its `skipped`).
    """
    if holdout is not None and len(holdout) != len(recordings):
        raise ValueError(f"holdout: expected {len(recordings)} flags, got {len(holdout)}")
    tested, skipped = scored_recordings(recordings, holdout)
    if holdout is not None:
        train_all = [r for r, h in zip(recordings, holdout) if not h]
        if not tested or len(train_all) < 2:
            raise ValueError(
                f"holdout: {len(tested)} test recordings with an observed reach ({len(skipped)} without) and "
                f"{len(train_all)} training recordings; need at least 1 and 2"
            )
        shared = train_model(
            train_all, synthetic_static_rows=synthetic_static_rows, seed=seed, frame_mode=frame_mode, estimator=estimator
        )
        folds: list[tuple[int, HandoverModel | None]] = [(i, shared) for i in tested]
    else:
        if not tested:
            raise ValueError(f"none of the {len(recordings)} recordings holds an observed reach to score")
        folds = [(i, None) for i in tested]
    errors = {v: {k: np.full((len(tested), len(fractions)), np.nan) for k in (*KINDS, "coverage")} for v in variants}
    for row, (i, model) in enumerate(folds):
        held_out = recordings[i]
        if model is None:
            train = [r for j, r in enumerate(recordings) if j != i]
            model = train_model(
                train, synthetic_static_rows=synthetic_static_rows, seed=seed, frame_mode=frame_mode, estimator=estimator
            )
        for name, transform in variants.items():
            test = transform(held_out) if transform else held_out
            for k, v in errors_at_fractions(test, model, fractions, coverage=True, clean=clean).items():
                errors[name][k][row] = v
    names = tuple(recordings[i].name for i in tested)
    return {v: LooResult(names, tuple(fractions), errors[v], skipped) for v in variants}


__all__ = [
    "FRACTIONS",
    "KINDS",
    "LooResult",
    "errors_at_fractions",
    "has_observed_reach",
    "leave_one_out",
    "leave_one_out_variants",
    "rotated_about_robot",
    "scored_recordings",
]


def reach_resemblance_loo(recordings: Sequence[Recording], n_points: int = 30) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """How much planned reaches resemble the taught ones, leave-one-out.

    For each demonstration with robot joints: train on the others, plan from its first joint
    configuration to its final OTP (the hand's final position) with `ReachPlanner`, and
    compare with the taught joint trajectory at the same phases (path progress of the taught
    gripper); the reference is plain IK interpolation (joint-space minimum-jerk from the same
    start to the IK solution for the same target, IK started at the start configuration).

    Returns:
        (model joint RMS (M,), IK-interpolation joint RMS (M,), names), radians.
    """
    from estimators.geometry.sensor_pose import default_hand_offset_gripper
    from estimators.learning.demonstrations import demonstration_from_recording
    from estimators.otp.dynamic_otp import DynamicModel, path_length, resample_by_progress
    from estimators.planning.reach import ReachPlanner, smooth_ramp
    from robot.kinematics import ArmKinematics

    demos = [d for d in (demonstration_from_recording(r) for r in recordings) if d is not None and d.arm is not None]
    kin = ArmKinematics("right")
    model_rms, ik_rms, names = [], [], []
    for i, held in enumerate(demos):
        dynamic = DynamicModel.fit([d for j, d in enumerate(demos) if j != i], calibrate=False)
        planner = ReachPlanner(dynamic, kin, default_hand_offset_gripper(), n_points=n_points)
        q0 = kin.clip(held.arm[0])  # type: ignore[index]  # demos are filtered to d.arm is not None
        plan = planner.plan(0.0, q0, held.final_hand, 1.0)
        s = path_length(held.hand_giver)
        _, taught = resample_by_progress(s / max(float(s[-1]), 1e-9), held.arm, n_points)  # type: ignore[arg-type]  # demos are filtered to d.arm is not None
        ik = kin.inverse(plan.gripper_target, q0, restarts=0)
        interpolated = q0 + smooth_ramp(n_points)[:, None] * (ik.q - q0)
        model_rms.append(float(np.sqrt(np.mean((plan.q - taught) ** 2))))
        ik_rms.append(float(np.sqrt(np.mean((interpolated - taught) ** 2))))
        names.append(held.name)
    return np.array(model_rms), np.array(ik_rms), names
