"""`handover eval limits`: the alternatives that tell an unmet target from an unreachable one."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from console.cli import main
from estimators.evaluation.annotated_streams import otp_table_path, stream_view
from estimators.evaluation.learned_gate import gate_features, hypothesis_errors, learned_gate_errors
from estimators.experiments.stream_limits import (
    DETECTION_TARGET,
    IDLE_TARGET,
    StreamFrames,
    giver_of,
    minimum_jerk_endpoint,
    minimum_jerk_profile,
    onset_frontier,
    onset_probabilities,
    run_limits,
    stream_frames,
)
from estimators.geometry.giver_frame import GiverFrame
from estimators.geometry.sensor_pose import STATIC_DIR
from estimators.io.model_folder import load_model
from estimators.io.recordings import list_recordings, read_otp_table, read_recording, read_recordings
from estimators.otp.evidence_gate import GateReading, GateWeights

STUDY = STATIC_DIR / "kinect_study"


def test_the_minimum_jerk_profile_starts_at_rest_crosses_half_way_at_mid_time_and_stops() -> None:
    tau = np.array([-0.5, 0.0, 0.5, 1.0, 1.5])
    np.testing.assert_allclose(minimum_jerk_profile(tau), [0.0, 0.0, 0.5, 1.0, 1.0], atol=1e-12)


def test_the_minimum_jerk_fit_recovers_the_end_of_an_exact_minimum_jerk_reach_from_its_first_45_percent() -> None:
    # A reach that waits 0.2 s, then moves 0.5 m in 1.2 s (both on the fit's grid), sampled at 30 Hz.
    start, end = np.array([0.9, -0.1, 0.8]), np.array([0.55, 0.2, 1.05])
    times = np.arange(0, 43) / 30.0  # up to 1.4 s: (1.4 - 0.2) * 0.45 + 0.2 = 0.74 s observed below
    hand = start + np.outer(minimum_jerk_profile((times - 0.2) / 1.2), end - start)
    seen = times <= 0.2 + 0.45 * 1.2
    np.testing.assert_allclose(minimum_jerk_endpoint(times[seen], hand[seen]), end, atol=1e-6)
    # Untracked rows are left out, not read as positions.
    gappy = hand[seen].copy()
    gappy[[5, 12]] = np.nan
    np.testing.assert_allclose(minimum_jerk_endpoint(times[seen], gappy), end, atol=1e-6)


def test_the_minimum_jerk_fit_of_a_hand_that_has_not_moved_is_the_hand() -> None:
    times = np.arange(6) / 30.0
    hand = np.tile([0.7, 0.0, 0.9], (6, 1))
    np.testing.assert_allclose(minimum_jerk_endpoint(times, hand), hand[-1])
    np.testing.assert_allclose(minimum_jerk_endpoint(times[:2], hand[:2]), hand[-1])  # too few samples


def test_the_frontier_counts_detections_idle_frames_and_false_onsets_per_threshold() -> None:
    times = np.arange(10, dtype=float)
    idle = np.zeros(10, dtype=bool)
    idle[6:] = True
    stream = StreamFrames("s01_a", times, np.zeros((10, 1)), np.zeros(10, dtype=int), idle, np.array([[1.5, 3.5]]))
    p = np.array([0.0, 0.0, 0.2, 0.8, 0.0, 0.0, 0.9, 0.9, 0.0, 0.6])
    low, high = onset_frontier([stream], [p], (0.5, 0.85))
    assert (low.detected, low.reaches, low.idle_over, low.idle_frames, low.false_onsets) == (1, 1, 3, 4, 2)
    assert (high.detected, high.idle_over, high.false_onsets) == (0, 2, 1)
    assert high.idle_share == 0.5 and low.detected_share == 1.0


def test_a_stream_s_giver_is_its_name_before_the_first_underscore() -> None:
    assert giver_of("subject01_collaborative") == "subject01"
    assert giver_of("subject03_noncollaborative") == "subject03"
    assert giver_of("session") == "session"


def test_the_classifier_is_trained_on_other_givers_only_and_refuses_a_single_giver() -> None:
    model = load_model()
    frames = []
    for name in ("subject01_collaborative", "subject01_noncollaborative"):
        rec = read_recording(STUDY / f"{name}.csv")
        t, xyz = read_otp_table(otp_table_path(STUDY / f"{name}.csv"))
        frames.append(stream_frames(rec, stream_view(rec, t, xyz, model)))
    with pytest.raises(ValueError, match="2 or more givers"):
        onset_probabilities(frames)
    f = frames[0]
    # Onset frames are each reach's first 30%; idle frames are negatives; the rest is not learned from.
    assert np.sum(f.labels == 1) > 0 and np.array_equal(f.labels == 0, f.idle)
    assert f.features.shape == (len(f.times), 21) and not np.any(np.isinf(f.features))
    assert np.mean(np.isfinite(f.features[:, 14:20])) > 0.95  # this tracker gives the head's orientation


def test_the_learned_gate_learns_from_other_givers_which_hypothesis_to_trust() -> None:
    # Moments where the reading tells which hypothesis is right: an arriving hand (arrival > 0.5)
    # is where the OTP is, otherwise the model-free estimate is. The default rule here gives
    # the hand only its arrival weight; the gate trained on the other giver learns the rule.
    rng = np.random.default_rng(0)
    frame = GiverFrame(np.array([1.5, 0.0, 1.0]), np.eye(3))
    readings, otps, givers, default = [], [], [], []
    for k in range(400):
        arrival = float(rng.uniform())
        hand, free, learned = rng.normal(0.0, 0.3, (3, 3))
        otp_giver = hand if arrival > 0.5 else free
        readings.append(GateReading(GateWeights(0.0, arrival, 0.1, 0.2), frame, learned, free, hand))
        otps.append(frame.to_robot(otp_giver))
        givers.append("a" if k % 2 else "b")
        default.append(float(np.linalg.norm((1 - arrival) * free + arrival * hand - otp_giver)))
    readings[0] = None  # no gate weighed: the default's error stays
    errors = learned_gate_errors(readings, np.array(otps), givers, np.array(default))
    assert errors[0] == default[0]
    assert np.median(errors[1:]) < 0.01 < 0.1 < np.median(default[1:])
    with pytest.raises(ValueError, match="2 or more groups"):
        learned_gate_errors(readings, np.array(otps), ["a"] * len(readings), np.array(default))
    # The features are what the gate reads live, nothing of the truth.
    assert gate_features(readings[1]).shape == (7,) and hypothesis_errors(readings[1], otps[1]).min() < 1e-12


def test_the_command_refuses_streams_of_one_giver_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for suffix in (".csv", ".json", "_otp.csv"):
        shutil.copy(STUDY / f"subject02_collaborative{suffix}", tmp_path / f"subject02_collaborative{suffix}")
    assert main(["eval", "limits", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "2 or more givers" in err and "subject02" in err
    assert main(["eval", "limits", str(tmp_path / "missing"), "--out", str(tmp_path / "out")]) == 2
    assert "not a folder of annotated streams" in capsys.readouterr().err


@pytest.mark.slow
def test_on_the_kinect_study_no_alternative_meets_the_targets_the_engine_misses(tmp_path: Path) -> None:
    fractions = (0.1, 0.2, 0.3, 0.45, 0.6, 0.8, 0.9)
    result = run_limits(list_recordings(STUDY), read_recordings(STUDY), load_model(), fractions)
    assert len(result.names) == 74 and result.givers == ("subject01", "subject02", "subject03", "subject04")
    # The default engine, as `handover eval accuracy` measures it on the same streams (1456 idle
    # frames active and 0.158 m on the machine of sessions 18-22: docs/history.md, session 23).
    assert result.engine_detected == (62, 74) and result.engine_idle == (1455, 4667)
    assert result.medians("integrated")[3] == pytest.approx(0.159, abs=0.001)
    # Where the hand stops at 45%: the 0.12 m is met by nothing measured.
    at45 = {k: float(result.medians(k)[3]) for k in result.errors}
    assert min(at45.values()) > 0.12
    assert at45["minimum_jerk"] == pytest.approx(0.205, abs=0.003)
    assert at45["session_mean_otp"] == pytest.approx(0.149, abs=0.002)
    # The engine's own hypotheses, weighed by trees trained on the other givers' reaches: no
    # nearer 0.12 m at 45%, and late in the reach no nearer the hand than the rule's 0.02 m.
    learned_gate, hand = result.medians("learned_gate"), result.medians("hand")
    assert at45["learned_gate"] == pytest.approx(0.161, abs=0.003)
    assert learned_gate[-1] > hand[-1] + 0.01 and learned_gate[-2] > hand[-2] + 0.01
    # Start detection: the classifier reaches 90% detected only with over 10% idle frames over the
    # threshold, and keeps 10% idle only below 90% detected (the engine is at 84% and 31%).
    bound, other = result.idle_bound(), result.detection_bound()
    assert bound is not None and other is not None
    assert bound.detected_share >= DETECTION_TARGET and bound.idle_share > 1.4 * IDLE_TARGET
    assert other.idle_share <= IDLE_TARGET and other.detected_share < DETECTION_TARGET - 0.05
    shares = [p.detected_share for p in result.frontier]
    assert all(a >= b for a, b in zip(shares, shares[1:]))  # a higher threshold never detects more
