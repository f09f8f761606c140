"""Tests of the SYNTHETIC giver generator: study statistics, reach shape, robot demo, IO."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_array_almost_equal, assert_array_equal

from estimators.io.recordings import SKELETON_JOINTS, read_recording, write_recording
from estimators.synthetic.giver_population import STUDY_POSITIONS, SyntheticGiver, otp_for, sample_giver, study_statistics
from estimators.synthetic.synthetic_giver import minimum_jerk, synthesize_dataset, synthesize_handover
from robot.baxter import arm_joint_names, floor_z
from robot.kinematics import arm_kinematics


@pytest.fixture(scope="module")
def population() -> tuple[list[SyntheticGiver], np.ndarray]:
    rng = np.random.default_rng(2019)
    givers = [sample_giver(rng, "ABC"[i % 3]) for i in range(3000)]
    otps = np.array([otp_for(g, rng) for g in givers])
    return givers, otps


def test_study_positions_follow_the_thesis() -> None:
    for distance, _ in STUDY_POSITIONS.values():
        assert distance == pytest.approx(1.16)
    assert STUDY_POSITIONS["B"][1] == 0.0
    assert STUDY_POSITIONS["A"][1] == pytest.approx(math.radians(-40))
    assert STUDY_POSITIONS["C"][1] == pytest.approx(math.radians(30))
    # Thesis line 478: A is farther from B than C.
    assert abs(STUDY_POSITIONS["A"][1]) > abs(STUDY_POSITIONS["C"][1])


def test_sample_giver_positions() -> None:
    rng = np.random.default_rng(0)
    for name, (_, angle) in STUDY_POSITIONS.items():
        for _ in range(50):
            g = sample_giver(rng, name)
            assert 0.96 - 1e-9 <= g.distance_to_robot <= 1.36 + 1e-9
            assert abs(g.orientation_from_b - angle) <= 0.1 + 1e-9
            # Facing the robot: the forward axis points at the origin, give or take the noise.
            assert abs(math.remainder(g.facing_yaw - math.atan2(-g.position_xy[1], -g.position_xy[0]), 2 * math.pi)) < 0.16
    g = sample_giver(rng, (1.3, 0.2))
    assert g.distance_to_robot == pytest.approx(1.3)
    assert g.orientation_from_b == pytest.approx(0.2)
    anywhere = [sample_giver(rng, None).orientation_from_b for _ in range(200)]
    assert min(anywhere) >= math.radians(-40) - 1e-9 and max(anywhere) <= math.radians(30) + 1e-9
    with pytest.raises(ValueError, match="position"):
        sample_giver(rng, "D")
    with pytest.raises(ValueError, match="position"):
        sample_giver(rng, (0.1, 0.0))


def test_body_dimensions_are_plausible(population: tuple[list[SyntheticGiver], np.ndarray]) -> None:
    givers, _ = population
    height = np.array([g.height for g in givers])
    arm = np.array([g.arm_length for g in givers])
    eye = np.array([g.eye_height for g in givers])
    assert 1.65 < height.mean() < 1.71 and 0.07 < height.std() < 0.11
    assert 0.54 < arm.mean() < 0.58
    assert np.all(eye < height) and np.all(eye > 0.88 * height)
    assert {g.hand for g in givers} == {"right", "left"}


def test_otp_distance_reproduces_the_study(population: tuple[list[SyntheticGiver], np.ndarray]) -> None:
    givers, otps = population
    g = np.array([gv.position_xy for gv in givers])
    d_rh = np.linalg.norm(g, axis=1)
    d_oh = np.linalg.norm(otps[:, :2] - g, axis=1)
    arm = np.array([gv.arm_length for gv in givers])
    # Thesis line 201: mean d_OH differs from half of mean d_RH by 2.91 cm (short of it) ...
    assert d_oh.mean() - 0.5 * d_rh.mean() == pytest.approx(-0.0291, abs=0.005)
    # ... and per handover the OTP is about half-way: mean |difference| within 3 cm of 2.91 cm.
    assert abs(np.abs(d_oh - 0.5 * d_rh).mean() - 0.0291) < 0.03
    # Mean d_OH is 7 mm less than the mean arm length; slope 0.96 on arm length.
    assert (d_oh - arm).mean() == pytest.approx(-0.007, abs=0.005)
    slope = np.polyfit(arm, d_oh, 1)[0]
    assert slope == pytest.approx(0.96, abs=0.1)


def test_otp_height_regression_reproduces_the_study(population: tuple[list[SyntheticGiver], np.ndarray]) -> None:
    givers, otps = population
    h_o = otps[:, 2] - floor_z()
    design = np.column_stack([np.ones(len(givers)), [g.eye_height for g in givers], [g.wrist_height for g in givers]])
    coef, *_ = np.linalg.lstsq(design, h_o, rcond=None)
    r2 = 1 - np.var(h_o - design @ coef) / np.var(h_o)
    assert coef[1] == pytest.approx(0.143, abs=0.04)
    assert coef[2] == pytest.approx(0.119, abs=0.04)
    assert r2 == pytest.approx(0.4131, abs=0.08)
    stats = study_statistics(givers, otps)
    assert stats["coef_eye"] == pytest.approx(coef[1])
    assert stats["r2_height"] == pytest.approx(r2)


def test_otp_lies_on_the_line_to_the_robot(population: tuple[list[SyntheticGiver], np.ndarray]) -> None:
    givers, otps = population
    g = np.array([gv.position_xy for gv in givers])
    u = -g / np.linalg.norm(g, axis=1, keepdims=True)
    rel = otps[:, :2] - g
    lateral = np.abs(rel[:, 0] * u[:, 1] - rel[:, 1] * u[:, 0])
    assert np.median(lateral) < 0.01 and lateral.max() < 0.05
    assert np.all(np.sum(rel * u, axis=1) > 0)  # toward the robot


def test_minimum_jerk_profile() -> None:
    tau = np.linspace(0, 1, 2001)
    s = minimum_jerk(tau)
    ds = np.gradient(s, tau)
    assert s[0] == 0.0 and s[-1] == pytest.approx(1.0)
    assert abs(ds[0]) < 1e-5 and abs(ds[-1]) < 1e-5
    assert ds.max() == pytest.approx(1.875, abs=1e-3)
    assert np.all(np.diff(s) >= 0)


def _handover(seed: int = 4, position: str = "B", **kwargs: object):
    rng = np.random.default_rng(seed)
    giver = sample_giver(rng, position)
    return giver, synthesize_handover(giver, rng, **kwargs)  # type: ignore[arg-type]


def test_handover_shapes_and_labels() -> None:
    giver, rec = _handover(robot_demo=True)
    n = rec.n_rows
    assert rec.name.startswith("synthetic_")
    assert rec.meta.extra["synthetic"] is True
    assert rec.meta.sensor_pose is not None and rec.meta.sensor_pose.is_identity()
    assert rec.meta.giver.height == giver.height and rec.meta.giver.arm_length == giver.arm_length
    assert rec.meta.giver_hand == giver.hand and rec.meta.arm == "right"
    assert set(rec.joints) == set(SKELETON_JOINTS)
    for arr in (*rec.joints.values(), *rec.points.values()):
        assert arr.shape == (n, 3) and np.all(np.isfinite(arr))
    assert set(rec.arm_joints) == set(arm_joint_names("right"))
    assert all(v.shape == (n,) and np.all(np.isfinite(v)) for v in rec.arm_joints.values())
    assert np.all(np.diff(rec.times) > 0) and rec.times[1] - rec.times[0] == pytest.approx(1 / 30)
    info = rec.meta.extra["synthetic_handover"]
    onset, end = info["reach_onset_index"], info["reach_end_index"]
    assert 0.4 - 0.05 <= rec.times[onset] <= 0.6 + 0.05
    assert 0.8 - 0.05 <= rec.times[end] - rec.times[onset] <= 1.5 + 0.05
    assert 0.4 - 0.05 <= rec.times[-1] - rec.times[end] <= 0.6 + 0.05
    # Everyone stands on the floor: heads at eye height, hips above the floor.
    assert rec.joints["head"][0, 2] - floor_z() == pytest.approx(giver.eye_height + 0.02)
    with pytest.raises(ValueError, match="synthetic_"):
        synthesize_handover(giver, np.random.default_rng(0), name="demo")


def test_reach_is_minimum_jerk_without_tremor() -> None:
    giver, rec = _handover(seed=8, robot_demo=False, tremor_m=0.0)
    info = rec.meta.extra["synthetic_handover"]
    onset, end = info["reach_onset_index"], info["reach_end_index"]
    hand = rec.joints[f"{giver.hand}_hand"]
    assert_array_almost_equal(hand[end], info["otp"], decimal=12)
    assert np.ptp(hand[: onset + 1], axis=0).max() == 0.0  # at rest before the onset
    assert np.ptp(hand[end:], axis=0).max() == 0.0  # holding at the OTP
    speed = np.linalg.norm(np.diff(hand, axis=0), axis=1) * 30.0
    peak = speed.max()
    assert peak > 0.3
    # Zero velocity at both ends of the reach: the first and last steps are tiny.
    assert speed[onset] < 0.01 * peak and speed[end - 1] < 0.01 * peak
    # The path bends through the via-point: the mid-path leaves the chord.
    chord = hand[end] - hand[onset]
    mid = hand[(onset + end) // 2] - hand[onset]
    off_chord = np.linalg.norm(mid - chord * (mid @ chord) / (chord @ chord))
    assert 0.005 < off_chord < 0.1


def test_reach_with_tremor_stays_close() -> None:
    giver, rec = _handover(seed=9, robot_demo=False)
    info = rec.meta.extra["synthetic_handover"]
    onset, end = info["reach_onset_index"], info["reach_end_index"]
    hand = rec.joints[f"{giver.hand}_hand"]
    assert np.linalg.norm(hand[end] - info["otp"]) < 0.002
    speed = np.linalg.norm(np.diff(hand, axis=0), axis=1) * 30.0
    assert speed[onset] < 0.1 * speed.max() and speed[end - 1] < 0.1 * speed.max()


def test_arms_keep_their_bone_lengths() -> None:
    for seed, position in ((1, "A"), (2, "B"), (3, "C")):
        giver, rec = _handover(seed=seed, position=position, robot_demo=False)
        for side in ("right", "left"):
            s, e, h = (rec.joints[f"{side}_{j}"] for j in ("shoulder", "elbow", "hand"))
            assert_array_almost_equal(np.linalg.norm(s - e, axis=1), np.full(rec.n_rows, giver.upper_arm), decimal=6)
            assert_array_almost_equal(np.linalg.norm(e - h, axis=1), np.full(rec.n_rows, giver.forearm), decimal=6)
        # Elbows hang below the shoulder at rest.
        assert rec.joints[f"{giver.hand}_elbow"][0, 2] < rec.joints[f"{giver.hand}_shoulder"][0, 2]


def test_robot_demo_within_limits_and_reaches_target() -> None:
    kin = arm_kinematics("right")
    for seed, position in ((11, "A"), (12, "B"), (13, "C")):
        giver, rec = _handover(seed=seed, position=position)
        q = rec.arm_trajectory()
        assert q is not None and q.shape == (rec.n_rows, 7)
        assert all(kin.within_limits(row) for row in q)
        info = rec.meta.extra["synthetic_handover"]
        onset, end = info["reach_onset_index"], info["reach_end_index"]
        target = np.array(info["robot_target"])
        assert np.linalg.norm(kin.position(q[-1]) - target) < 0.01
        assert np.linalg.norm(kin.position(q[end]) - target) < 0.01
        assert_array_equal(q[onset], kin.neutral)  # starts when the giver starts
        assert not np.allclose(q[onset + 3], kin.neutral)
        # ~8 cm nearer the robot than the OTP, same height.
        otp = np.array(info["otp"])
        assert 0.05 - 1e-9 <= np.linalg.norm(otp - target) <= 0.11 + 1e-9
        assert np.linalg.norm(target[:2]) < np.linalg.norm(otp[:2])
        # Smooth: no joint jumps between frames.
        assert np.abs(np.diff(q, axis=0)).max() < 0.3


def test_robot_demo_clamps_an_unreachable_target() -> None:
    rng = np.random.default_rng(3)
    giver = sample_giver(rng, (3.2, 0.0))  # the OTP lands ~1.6 m out, beyond Baxter's reach
    rec = synthesize_handover(giver, rng)
    info = rec.meta.extra["synthetic_handover"]
    assert info["robot_target_clamped"] is True
    kin = arm_kinematics("right")
    q = rec.arm_trajectory()
    assert q is not None and all(kin.within_limits(row) for row in q)
    target = np.array(info["robot_target"])
    assert np.linalg.norm(kin.position(q[-1]) - target) < 0.01
    # The clamped target lies on the path from the neutral gripper toward the OTP.
    start = kin.position(kin.neutral)
    wanted = np.array(info["otp"])
    direction = wanted - start
    t = (target - start) @ direction / (direction @ direction)
    assert 0.0 < t < 1.0


def test_recording_round_trip(tmp_path: Path) -> None:
    _, rec = _handover(seed=21)
    path = write_recording(rec, tmp_path / f"{rec.name}.csv")
    back = read_recording(path)
    assert back.name == rec.name
    assert_array_equal(back.times, rec.times)
    assert set(back.joints) == set(rec.joints)
    for name, arr in rec.joints.items():
        assert_array_equal(back.joints[name], arr)
    for name, arr in rec.points.items():
        assert_array_equal(back.points[name], arr)
    for name, arr in rec.arm_joints.items():
        assert_array_equal(back.arm_joints[name], arr)
    assert back.meta == rec.meta


def test_dataset_is_seeded_labelled_and_fast() -> None:
    start = time.perf_counter()
    first = synthesize_dataset(25, seed=5)
    elapsed = time.perf_counter() - start
    assert elapsed < 5.0
    second = synthesize_dataset(25, seed=5)
    assert [r.name for r in first] == [r.name for r in second]
    assert len({r.name for r in first}) == 25
    for a, b in zip(first, second):
        assert a.name.startswith("synthetic_s5_") and a.meta.extra["synthetic"] is True
        assert_array_equal(a.joints["right_hand"], b.joints["right_hand"])
        assert_array_equal(a.arm_trajectory(), b.arm_trajectory())
    assert [r.name[-1] for r in first[:3]] == ["A", "B", "C"]
    other = synthesize_dataset(3, seed=6, positions=None, robot_demo=False)
    assert all(r.name.endswith("_any") and not r.arm_joints for r in other)
    assert not np.array_equal(other[0].joints["head"], first[0].joints["head"])
