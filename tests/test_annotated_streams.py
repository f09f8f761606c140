"""The Kinect study protocol: reaches from annotated OTPs, detection and idle-frame counts."""

from __future__ import annotations

import numpy as np

from estimators.evaluation.annotated_streams import (
    annotated_reaches,
    distinct_handovers,
    evaluate_stream,
    evaluate_streams,
    held_out_excursions,
    otp_table_path,
)
from estimators.geometry.frames import recording_in_robot_frame, seconds_of
from estimators.geometry.sensor_pose import STATIC_DIR
from estimators.io.model_folder import load_model
from estimators.io.recordings import read_otp_table, read_recording

STREAM = STATIC_DIR / "kinect_study" / "subject01_collaborative.csv"


def test_each_annotated_otp_gets_a_reach_that_starts_at_rest_and_ends_at_it() -> None:
    rec = read_recording(STREAM)
    pose = rec.meta.sensor_pose
    assert pose is not None  # the sidecar places the receiver
    positions = recording_in_robot_frame(rec, pose)
    times = seconds_of(rec)
    t_otp, xyz = read_otp_table(otp_table_path(STREAM))
    reaches = annotated_reaches(times, positions["right_hand"], t_otp, pose.apply(xyz))
    assert len(reaches) >= 11 and len(t_otp) == 12
    lengths = []
    for r in reaches:
        t0, t1 = times[r.start_row], times[r.end_row]
        assert t_otp[r.index] - 3.0 <= t0 < t1 <= t_otp[r.index]
        lengths.append(float(np.linalg.norm(positions["right_hand"][r.start_row] - r.otp)))
    # Real reaches across a table: the hand starts well away from where it hands over.
    assert np.median(lengths) > 0.3


def test_a_synthetic_stream_scores_exactly() -> None:
    """A hand that rests, reaches 0.5 m in 1 s (minimum jerk) and rests, at 30 Hz (SYNTHETIC)."""
    t = np.arange(0.0, 6.0, 1 / 30)
    tau = np.clip(t - 2.0, 0.0, 1.0)
    x = 0.5 * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
    hand = np.column_stack([1.0 - x, np.zeros_like(x), np.full_like(x, 1.0)])
    (reach,) = annotated_reaches(t, hand, np.array([3.0]), np.array([[0.5, 0.0, 1.0]]))
    assert 1.85 <= t[reach.start_row] <= 2.1 and t[reach.end_row] == t[t <= 3.0][-1]


def test_the_shipped_model_on_the_study_stream_counts_detections_and_idle_frames() -> None:
    rec = read_recording(STREAM)
    t_otp, xyz = read_otp_table(otp_table_path(STREAM))
    result = evaluate_stream(rec, t_otp, xyz, load_model(), (0.1, 0.45, 0.9))
    n = len(result.names)
    assert result.detected.shape == (n,) and result.errors["hand"].shape == (n, 3)
    # Under way counts every detected reach, and more where the engine set off before the last rest.
    assert (
        result.under_way is not None
        and np.all(result.under_way[result.detected])
        and result.under_way.sum() >= result.detected.sum()
    )
    assert 0 <= result.idle_active <= result.idle_frames and result.idle_frames > 300
    # The hand-now baseline is a plain fact of the data: far early, near late.
    hand = np.nanmedian(result.errors["hand"], axis=0)
    assert hand[0] > 0.3 and hand[2] < 0.05
    assert np.all(np.isfinite(result.errors["static"]))


def test_the_shipped_model_detects_most_study_handovers_pinned() -> None:
    """All seven shipped study streams with the shipped model: detection within 30% of the reach
    and idle frames marked active, pinned at the measured values (62 of the 74 scored
    handovers, 68 under way, 31.2% of idle frames active; 63, 69 and 32.5% before a hand
    behind the shoulders counted as withdrawn; the targets, 90% and 10%, are not met: see the
    README's Intent paragraph)."""
    folder = STATIC_DIR / "kinect_study"
    paths = sorted(p for p in folder.glob("*.csv") if not p.name.endswith("_otp.csv"))
    shares = (0.1, 0.2, 0.3, 0.45, 0.6, 0.8, 0.9)  # the README table's
    result = evaluate_streams(paths, [read_recording(p) for p in paths], load_model(), shares)
    # 84 annotations: 8 repeat a handover (picked twice), 2 reaches were not seen (the hand
    # within 10 cm of the OTP for the 3 s before it: after a tracking gap, or held out that long).
    assert len(result.detected) == 74
    assert int(result.detected.sum()) >= 61 and result.under_way is not None and int(result.under_way.sum()) >= 67
    assert result.idle_active / result.idle_frames <= 0.34
    # 550 of the 4667 idle frames (11.8%) lie in outward excursions of the hand like a handover's:
    # from the hand alone they are handovers, so the 10% target needs more than the hand's path.
    assert result.idle_excursion == 550
    # The 2-sigma ellipsoid holds 87.6% of the errors (87.5% while a hand behind the shoulders
    # was not withdrawn; 88.4% while a one-frame flip of the hand could set the reach's peak
    # speed; 87.1% with the model-free hand where it was, not ahead along its heading; 81.5%
    # while the arriving hand's spread ignored how far short of the other hypotheses it had
    # stopped: these givers pause short of the OTP).
    assert 0.85 <= np.nanmean(result.errors["coverage"]) <= 0.99
    # Median errors (m) at 10 20 30 45 60 80 90%, measured 0.200 0.190 0.172 0.158 0.125 0.064
    # 0.043. Before:
    # - 0.205 0.190 0.172 0.155 0.122 0.064 0.043 while a hand drawn back behind the shoulders
    #   was not withdrawn and the estimate followed it;
    # - 0.209 0.190 0.172 0.158 0.122 0.066 0.043 while a jump that stays read as a speed over
    #   two frames;
    # - 0.120 / 0.075 / 0.042 at 60 / 80 / 90% while a one-frame flip mid-reach could set the
    #   reach's peak speed; 0.125 at 60% while a glitch faster than a hand could set it in the
    #   first frames;
    # - 0.210 0.208 0.193 0.163 0.124 0.073 0.042 with the model-free hand where it was;
    # - 0.240 .. 0.174 at 45% .. 0.040 while a hand paused beside the body counted as arriving.
    # The static OTP 0.190 0.190 0.193 0.193 0.193 0.193 0.193, the hand 0.464 0.390 0.302 0.204
    # 0.135 0.054 0.020.
    med = {k: np.nanmedian(result.errors[k], axis=0) for k in ("integrated", "static", "hand")}
    integrated, static, hand = med["integrated"], med["static"], med["hand"]
    assert integrated[0] <= 0.212 and integrated[1] <= 0.200 and integrated[3] <= 0.162 and integrated[6] <= 0.052
    assert integrated[5] <= 0.069  # 0.075 while a flip mid-reach could set the peak speed, 0.066 a jump that stays
    assert np.all(integrated[:5] < hand[:5])
    # Within 0.01 m of its static part at every share (at 10% 0.0094 above; 0.015 while a hand
    # behind the shoulders was not withdrawn); not of the hand at 90% (0.023 above; 0.010 at 80%).
    assert np.all(integrated <= static + 0.01)


def test_annotations_of_one_handover_picked_twice_count_once() -> None:
    times = np.array([28.94, 30.74, 12.57, 28.81, 30.74, 12.61, 43.94])
    assert distinct_handovers(times).tolist() == [1, 2, 3, 6]  # 28.81, 30.74, 12.57, 43.94
    t, _ = read_otp_table(otp_table_path(STATIC_DIR / "kinect_study" / "subject02_collaborative.csv"))
    assert len(t) == 12 and len(distinct_handovers(t)) == 7


def test_an_outward_excursion_runs_from_leaving_the_body_to_coming_back() -> None:
    """From the first frame at 0.25 m or more on the way out to 0.45 m, to the first back under
    0.35 m (ahead of the shoulders, toward the receiver at the robot's origin); a move that
    stops short of 0.45 m is not one, and an untracked hand is not held out."""
    ahead = np.array([0.1, 0.2, 0.3, 0.5, 0.5, 0.4, 0.3, 0.2, 0.3, 0.4, np.nan, 0.3])
    shoulders = np.tile([1.5, 0.0, 0.4], (len(ahead), 1))
    hand = shoulders + np.c_[-ahead, np.full(len(ahead), 0.1), np.full(len(ahead), -0.3)]
    expected = [False, False, True, True, True, True, True, False, False, False, False, False]
    assert held_out_excursions(hand, shoulders).tolist() == expected
    turned = shoulders.copy()
    turned[:, :2] = [0.0, -1.5]  # the giver beside the robot: "ahead" is +y
    hand_turned = turned + np.c_[np.full(len(ahead), 0.1), ahead, np.zeros(len(ahead))]
    assert held_out_excursions(hand_turned, turned).tolist() == expected
