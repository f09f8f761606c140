"""Giver frame geometry, reach segmentation and the intent detector on exact inputs."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import DEMOS

from estimators.geometry.frames import recording_in_robot_frame, shoulder_midpoint
from estimators.geometry.giver_frame import giver_frame_from_rest_hand, giver_frame_from_shoulders
from estimators.io.recordings import read_recording
from estimators.learning.reach_segments import before_withdrawal, find_reach, new_sample_mask, withdrawal_row
from estimators.otp.intent import HandoverState, IntentDetector, IntentSettings, facing_robot
from tests.shared_data import shared


def _rot_z(deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def test_giver_frame_from_shoulders_points_at_the_robot() -> None:
    frame = giver_frame_from_shoulders(np.array([1.2, -0.2, 0.5]), np.array([1.2, 0.2, 0.5]))
    np.testing.assert_allclose(frame.origin, [1.2, 0.0, 0.5])
    np.testing.assert_allclose(frame.rotation[:, 0], [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(frame.rotation[:, 2], [0, 0, 1])
    p = np.array([[0.3, 0.1, -0.2]])
    np.testing.assert_allclose(frame.to_giver(frame.to_robot(p)), p)
    # A point between giver and robot lies on the giver's +x axis.
    np.testing.assert_allclose(frame.to_giver(np.array([0.7, 0.0, 0.5])), [0.5, 0.0, 0.0], atol=1e-12)


def test_giver_frame_is_rotation_equivariant() -> None:
    """Rotating the giver about the robot's vertical axis leaves giver-frame coordinates unchanged."""
    rest = np.array([1.0, 0.3, -0.15])
    hand = np.array([0.8, -0.05, 0.35])
    base = giver_frame_from_rest_hand(rest, "right")
    for deg in (-60, -30, 30, 60):
        r = _rot_z(deg)
        moved = giver_frame_from_rest_hand(r @ rest, "right")
        np.testing.assert_allclose(moved.to_giver(r @ hand), base.to_giver(hand), atol=1e-12)


def test_rest_hand_approximation_puts_shoulders_above_and_inward() -> None:
    frame = giver_frame_from_rest_hand(np.array([1.0, 0.3, -0.15]), "right")
    assert frame.approximate
    assert frame.origin[2] == pytest.approx(0.30)
    assert frame.origin[1] < 0.3  # the giver's left (toward the midline) is the robot's -y here


def test_facing() -> None:
    ls, rs = np.array([1.2, -0.2, 0.5]), np.array([1.2, 0.2, 0.5])
    assert facing_robot(ls, rs, np.array([1.2, 0, 0.5]))
    assert not facing_robot(rs, ls, np.array([1.2, 0, 0.5]))  # back turned
    assert facing_robot(None, rs, np.zeros(3))


def test_reach_segment_on_a_real_demonstration() -> None:
    rec = read_recording(DEMOS / "demo_01.csv")
    hand = rec.joints["right_hand"]
    seg = find_reach(hand)
    assert 0 < seg.onset < seg.arrival < rec.n_rows
    assert np.linalg.norm(hand[seg.onset] - hand[0]) > 0.02
    assert np.all(np.linalg.norm(hand[: seg.onset] - hand[0], axis=1) <= 0.02)
    assert np.all(np.linalg.norm(hand[seg.arrival :] - hand[-1], axis=1) <= 0.02)
    assert np.linalg.norm(hand[seg.arrival - 1] - hand[-1]) > 0.02
    assert new_sample_mask(hand).sum() == 86  # the first row and 85 changes (data README: 16-85 per file)


def test_a_recording_that_goes_on_to_the_withdrawal_ends_where_the_object_was_handed() -> None:
    """Out 0.5 m, held, back to the body: the rows from where the hand left its farthest reach
    out (within 5 cm of it) are dropped; a hand that stays out, or comes back less than 10 cm,
    is kept whole; without shoulders nothing changes."""
    shoulders = np.tile([1.3, 0.0, 0.4], (9, 1))
    out = np.array([0.2, 0.3, 0.45, 0.5, 0.48, 0.46, 0.4, 0.3, 0.2])  # from the shoulders, toward the robot
    hand = shoulders + np.c_[-out, np.zeros(9), np.full(9, -0.2)]
    assert withdrawal_row(hand, shoulders) == 6
    trimmed = before_withdrawal(hand, shoulders)
    assert np.array_equal(trimmed[:6], hand[:6]) and np.all(np.isnan(trimmed[6:]))
    assert withdrawal_row(hand[:6], shoulders[:6]) is None  # 0.04 back: not withdrawn
    assert before_withdrawal(hand, None) is hand
    hand[2, :] = np.nan  # untracked rows are skipped
    assert withdrawal_row(hand, shoulders) == 6


def test_an_ipromps_recording_is_scored_where_baxter_took_the_object() -> None:
    """20171228 knife 21-18-01 ends with the hand hanging by the giver's side; the handover was
    0.5 m out, where the hand stopped before withdrawing."""
    rec = read_recording(shared("ipromps") / "20171228_knife_2017-12-28-21-18-01.csv")
    positions = recording_in_robot_frame(rec)
    hand = positions["left_hand"]  # the person's right hand (mirrored OpenNI labels)
    trimmed = before_withdrawal(hand, shoulder_midpoint(positions))
    last = trimmed[np.flatnonzero(np.all(np.isfinite(trimmed), axis=1))[-1]]
    final = hand[np.flatnonzero(np.all(np.isfinite(hand), axis=1))[-1]]
    assert final[2] < -0.15 and np.linalg.norm(final[:2] - [1.24, -0.06]) < 0.02  # back by the side
    assert np.linalg.norm(last[:2]) < 0.9 and last[2] > 0.15  # held out, toward Baxter
    assert np.linalg.norm(last - final) > 0.4


def _line(n: int, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    s = np.linspace(0, 1, n)[:, None]
    return start + (end - start) * (10 * s**3 - 15 * s**4 + 6 * s**5)


def test_intent_start_end_and_next_handover() -> None:
    det = IntentDetector(IntentSettings())
    origin = np.array([1.1, 0.0, 0.3])
    rest, otp = np.array([1.0, 0.2, -0.15]), np.array([0.6, 0.1, 0.2])
    t = 0.0
    states = []
    for p in (
        [rest] * 10
        + list(_line(30, rest, otp))
        + [otp + 1e-4 * k for k in range(20)]
        + list(_line(15, otp, rest))
        + [rest] * 5
        + list(_line(30, rest, otp))
    ):
        t += 1 / 30
        u = det.update(t, p, origin, otp, phase=min(1.0, det.start_time and (t - det.start_time) / 1.0 or 0.0))
        states.append((round(t, 4), u.state, u.started, u.ended))
    starts = [s for s in states if s[2]]
    ends = [s for s in states if s[3]]
    assert len(starts) == 2 and len(ends) == 1
    assert starts[0][0] == pytest.approx(
        14 / 30, abs=2 / 30
    )  # the thesis' rule: a few frames into the reach, once 2 cm from rest
    assert states[-1][1] is HandoverState.ACTIVE
    # The approach rule: the first sample 3 cm closer to the static OTP than at rest (the line heads straight for it).
    det = IntentDetector(APPROACH)
    reach = _line(30, rest, otp)
    ups = [det.update((k + 1) / 30, p, origin, otp) for k, p in enumerate([rest] * 10 + list(reach))]
    first = int(np.argmax(np.linalg.norm(rest - otp) - np.linalg.norm(reach - otp, axis=1) > APPROACH.approach_distance))
    assert [k for k, u in enumerate(ups) if u.started] == [10 + first]


APPROACH = IntentSettings(approach_distance=0.03)


def _run(det: IntentDetector, points: list, origin: np.ndarray, otp: np.ndarray, phase_of=None) -> list:  # noqa: ANN001
    """(t, update) per 30 Hz sample; `phase_of(t, det)` the phase the engine would pass (default 0)."""
    out = []
    for k, p in enumerate(points):
        t = (k + 1) / 30
        out.append((t, det.update(t, np.asarray(p, dtype=float), origin, otp, phase=phase_of(t, det) if phase_of else 0.0)))
    return out


def test_after_an_end_at_rest_an_onward_move_is_a_new_reach_and_a_frozen_tracker_resumes() -> None:
    origin, rest, otp = np.array([1.1, 0.0, 0.3]), np.array([1.0, 0.2, -0.15]), np.array([0.6, 0.1, 0.2])
    mid = rest + 0.6 * (otp - rest)
    late = lambda t, det: 1.0 if det.start_time is not None else 0.0  # noqa: E731 (late in the reach: rests end it)
    jitter = np.random.default_rng(1).normal(0.0, 0.002, (15, 3))
    seen = [rest] * 10 + list(_line(15, rest, mid)) + list(mid + jitter) + list(_line(15, mid, otp))
    ups = _run(IntentDetector(IntentSettings()), seen, origin, otp, late)
    assert sum(u.ended for _, u in ups) == 1 and sum(u.started for _, u in ups) == 2
    assert not any(u.resumed for _, u in ups)
    # The tracker repeating the last value (no new samples) while the hand paused for 0.5 s: the
    # silence alone ends nothing; the first new sample after it, 0.7 mm on (the onward line's
    # first point repeats `mid`), shows the hand was at rest, and the onward move is a new reach.
    short = [rest] * 10 + list(_line(15, rest, mid)) + [mid] * 15 + list(_line(15, mid, otp))
    ups = _run(IntentDetector(IntentSettings()), short, origin, otp, late)
    first_after = 10 + 15 + 15 + 1  # the row of the first new sample after the silence
    assert [k for k, (_, u) in enumerate(ups) if u.ended] == [first_after]
    assert sum(u.started for _, u in ups) == 2 and not any(u.resumed for _, u in ups)
    # Silent for longer than a long rest (1.3 s): the handover ends on the silence, after
    # `long_rest_time`, and when the hand shows up again further along the reach, it resumes.
    long = [rest] * 10 + list(_line(15, rest, mid)) + [mid] * 40 + list(_line(15, mid, otp))
    ups = _run(IntentDetector(IntentSettings()), long, origin, otp, late)
    ended = [t for t, u in ups if u.ended]
    last_seen = (10 + 15) / 30  # the time of the last new sample before the silence
    assert len(ended) == 1 and ended[0] - last_seen == pytest.approx(IntentSettings().long_rest_time, abs=1.5 / 30)
    assert sum(u.started for _, u in ups) == 1 and sum(u.resumed for _, u in ups) == 1


def test_a_sparse_tracker_late_in_the_reach_is_not_a_rest() -> None:
    # A new sample every 0.3 s (the rows repeat it between), 3 cm apart: the hand is moving.
    origin, rest, otp = np.array([1.1, 0.0, 0.3]), np.array([1.0, 0.2, -0.15]), np.array([0.6, 0.1, 0.2])
    late = lambda t, det: 1.0 if det.start_time is not None else 0.0  # noqa: E731
    samples = [rest] * 10 + list(rest + np.linspace(0.0, 1.0, 19)[1:, None] * (otp - rest))
    rows = samples[:10] + [p for p in samples[10:] for _ in range(9)]
    ups = _run(IntentDetector(IntentSettings()), rows, origin, otp, late)
    assert sum(u.started for _, u in ups) == 1
    assert not any(u.ended for _, u in ups), "0.3 s between samples read as a rest"


def test_intent_ignores_sideways_sorting_and_ends_on_withdrawal() -> None:
    origin = np.array([1.45, 0.0, 0.3])
    # Sorting on the table: 0.5 m sideways (the distance to the receiver barely changes).
    det = IntentDetector(APPROACH)
    a, b = np.array([1.3, -0.25, -0.2]), np.array([1.3, 0.25, -0.2])
    for k, p in enumerate([a] * 10 + list(_line(30, a, b)) + [b] * 10):
        assert not det.update(k / 30, p, origin, np.array([0.7, 0.0, 0.2])).started
    # A handover to a person: reach, the object taken at once, the hand withdrawn toward the table.
    det = IntentDetector(APPROACH)
    rest, otp = np.array([1.25, 0.2, -0.2]), np.array([0.75, 0.0, 0.1])
    ups = [
        det.update(k / 30, p, origin, otp)
        for k, p in enumerate([rest] * 10 + list(_line(30, rest, otp)) + list(_line(20, otp, rest)))
    ]
    start = next(k for k, u in enumerate(ups) if u.started)
    end = next(k for k, u in enumerate(ups) if u.ended)
    assert 10 < start < 20 and 40 < end < 60
    assert ups[-1].state is HandoverState.IDLE  # withdrawn: the next handover may start
    # A short move toward the receiver that stops far from it (a hand settling) is called off.
    det = IntentDetector(APPROACH)
    near_rest = rest + np.array([-0.06, 0.0, 0.0])
    ups = [
        det.update(k / 30, p, origin, otp)
        for k, p in enumerate([rest] * 10 + list(_line(6, rest, near_rest)) + [near_rest + 1e-3 * (k % 2) for k in range(30)])
    ]
    assert any(u.started for u in ups) and ups[-1].state is HandoverState.IDLE


def test_the_default_rule_ends_on_withdrawal_and_calls_off_a_rest_beside_the_body() -> None:
    # A giver across a table (shoulders 1.6 m from the receiver, within the 1.8 m default).
    origin, otp = np.array([1.6, 0.0, 0.3]), np.array([0.85, 0.0, 0.15])
    rest = np.array([1.35, 0.2, -0.2])  # 0.25 m in front of the shoulders, on the table
    held = np.array([0.95, 0.05, 0.1])  # 0.65 m in front: held out
    # Reach, the object taken at once, the hand withdrawn to the table: ended, then withdrawn.
    ups = _run(
        IntentDetector(IntentSettings()), [rest] * 10 + list(_line(30, rest, held)) + list(_line(20, held, rest)), origin, otp
    )
    starts = [k for k, (_, u) in enumerate(ups) if u.started]
    ends = [k for k, (_, u) in enumerate(ups) if u.ended]
    assert len(starts) == 1 and 10 < starts[0] <= 16  # 2 cm into a minimum-jerk reach
    assert len(ends) == 1 and 40 < ends[0] < 55  # on the way back, not at the end of the file
    assert ups[-1][1].state is HandoverState.IDLE
    # A move toward the receiver that comes to rest 0.3 m in front of the shoulders (sorting on
    # the table) is called off after `rest_time`; the same rest 0.5 m out stays a handover.
    jitter = 1e-3 * np.array([1.0, 0.0, 0.0])
    for stop, kept in ((np.array([1.3, 0.0, -0.1]), False), (np.array([1.1, 0.0, 0.0]), True)):
        resting = [stop + jitter * (k % 2) for k in range(12)]
        ups = _run(IntentDetector(IntentSettings()), [rest] * 10 + list(_line(15, rest, stop)) + resting, origin, otp)
        assert any(u.started for _, u in ups)
        assert (ups[-1][1].state is HandoverState.ACTIVE) is kept, (stop, ups[-1][1].state)
    # Without tracked shoulders nothing is known about the body: the rest is not called off.
    det = IntentDetector(IntentSettings())
    stop = np.array([1.3, 0.0, -0.1])
    points = [rest] * 10 + list(_line(15, rest, stop)) + [stop + jitter * (k % 2) for k in range(12)]
    ups = [det.update((k + 1) / 30, p, origin, otp, body=False) for k, p in enumerate(points)]
    assert any(u.started for u in ups) and ups[-1].state is HandoverState.ACTIVE


def test_a_hand_drawn_back_behind_the_shoulders_ends_the_handover_one_taken_aside_does_not() -> None:
    # A giver across a table; the handover starts on a small move toward the receiver from a
    # rest beside the body (0.15 m in front of the shoulders, 0.25 m to the side).
    origin, otp = np.array([1.6, 0.0, 0.3]), np.array([0.85, 0.0, 0.15])
    rest = np.array([1.45, 0.25, -0.2])
    nearer = rest + np.array([-0.05, 0.0, 0.0])
    # Then the hand is drawn back past the giver's side, 0.2 m behind the shoulders: as far
    # from their midpoint as it ever was in front, so "nearer the shoulders" never reads true.
    behind = np.array([1.8, 0.25, -0.25])
    ups = _run(
        IntentDetector(IntentSettings()),
        [rest] * 10 + list(_line(8, rest, nearer)) + list(_line(15, nearer, behind)),
        origin,
        otp,
    )
    starts = [k for k, (_, u) in enumerate(ups) if u.started]
    ends = [k for k, (_, u) in enumerate(ups) if u.ended]
    assert len(starts) == 1 and starts[0] < 18
    assert len(ends) == 1 and ends[0] > starts[0]
    assert ups[-1][1].state is HandoverState.IDLE  # withdrawn: the next handover may start
    # Held out, then taken aside in front of the body (a robot taking it at its side): farther
    # from the robot's base, not back; the handover goes on.
    held, aside = np.array([0.95, 0.05, 0.1]), np.array([1.0, 0.6, 0.1])
    ups = _run(
        IntentDetector(IntentSettings()), [rest] * 10 + list(_line(30, rest, held)) + list(_line(20, held, aside)), origin, otp
    )
    assert sum(u.started for _, u in ups) == 1 and not any(u.ended for _, u in ups)
    assert ups[-1][1].state is HandoverState.ACTIVE
    # Without tracked shoulders their midpoint is a guess from the resting hand: "behind" it
    # says nothing, and the first motion stays a handover.
    det = IntentDetector(IntentSettings())
    points = [rest] * 10 + list(_line(8, rest, nearer)) + list(_line(15, nearer, behind))
    ups = [det.update((k + 1) / 30, np.asarray(p), origin, otp, body=False) for k, p in enumerate(points)]
    assert any(u.started for u in ups) and not any(u.ended for u in ups)


def test_intent_ignores_far_givers_and_repeated_samples() -> None:
    det = IntentDetector(IntentSettings())
    rest, otp = np.array([2.5, 0.2, -0.15]), np.array([2.0, 0.1, 0.2])
    for k, p in enumerate(_line(30, rest, otp)):
        assert not det.update(k / 30, p, np.array([2.6, 0, 0.3]), otp).started
    det = IntentDetector(IntentSettings())
    near_rest = np.array([1.0, 0.2, -0.15])
    for k in range(40):
        assert not det.update(k / 30, near_rest, np.array([1.1, 0, 0.3]), np.array([0.6, 0.1, 0.2])).started
