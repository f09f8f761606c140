"""The matched-demonstration mixture, the nearest-demonstration baseline and the evidence gate."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from estimators.geometry.giver_frame import giver_frame_from_shoulders
from estimators.geometry.sensor_pose import STATIC_DIR
from estimators.io.model_folder import load_model
from estimators.io.recordings import read_recording, read_recordings
from estimators.learning.demonstrations import demonstration_from_recording
from estimators.learning.training import train_model
from estimators.otp.evidence_gate import (
    BODY_REACH_M,
    HAND_STD,
    HEADING_MIN_MOVE_M,
    MAX_HAND_SPEED,
    MIN_SPEED_SPAN_S,
    NOVELTY_SIGMA,
    RECOGNISED_SLOWING,
    STOP_TIME_S,
    TO_GO_SHARE,
    ArrivalMeter,
    GateWeights,
    ModelFree,
    gate,
    gate_weights,
    heading_point,
    held_out,
    model_free,
    plausibility,
)
from estimators.otp.integrated_otp import (
    NINETY_PERCENT_VARIANCE,
    STATIC_STD_FLOOR,
    fuse,
    largest_eigenvalue,
    reported_static_cov,
    static_prior_cov,
    trace_of_inverse,
)
from estimators.otp.matched_otp import (
    GOAL_RADIUS,
    HEADING_MAX_STEP,
    HEADING_SIGMA,
    HEADING_STEP,
    MAX_STD,
    PATH_POINTS,
    MatchTracker,
    ReachLibrary,
    calibrated_scale,
    capped,
    mixture_mode,
    resampled_path,
)
from estimators.predict import run_engine


def _demos() -> list:
    return [d for d in (demonstration_from_recording(r) for r in read_recordings(STATIC_DIR / "demonstrations")) if d is not None]


def test_nearest_points_match_a_brute_force_search() -> None:
    rng = np.random.default_rng(3)
    paths = np.cumsum(rng.normal(0, 0.02, (6, 40, 3)), axis=1)
    lib = ReachLibrary(paths)
    p = rng.normal(0, 0.1, 3)
    dist, q, progress = lib.nearest(p)
    for j in range(6):
        # Dense sampling of every segment: the projection is the closest point.
        t = np.linspace(0, 1, 2001)[:, None, None]
        dense = (paths[j, :-1] + t * np.diff(paths[j], axis=0)).reshape(-1, 3)
        assert abs(dist[j] - np.min(np.linalg.norm(dense - p, axis=1))) < 1e-4
        assert abs(np.linalg.norm(q[j] - p) - dist[j]) < 1e-12
        assert 0.0 <= progress[j] <= 1.0


def test_nearest_keeps_its_precision_on_a_path_and_far_from_the_origin() -> None:
    """The squared distances are expanded about the paths' centroid: no precision lost to a far origin."""
    rng = np.random.default_rng(5)
    paths = np.cumsum(rng.normal(0, 0.02, (4, 40, 3)), axis=1) + np.array([25.0, -40.0, 3.0])
    lib = ReachLibrary(paths)
    on_path = paths[2, 17] + 0.3 * (paths[2, 18] - paths[2, 17])
    dist, q, progress = lib.nearest(on_path)
    assert dist[2] < 1e-9
    assert_allclose(q[2], on_path, atol=1e-9)
    assert progress[2] == pytest.approx((17 + 0.3) / 39, abs=1e-9)
    off = on_path + np.array([0.0, 0.0, 0.004])  # 4 mm above it
    dist, _, _ = lib.nearest(off, exclude=1)
    assert dist[2] <= 0.004 + 1e-12
    assert dist[1] == np.inf


def test_replaying_a_taught_reach_finds_its_own_end() -> None:
    demos = _demos()
    lib = ReachLibrary(np.stack([resampled_path(d.hand_giver) for d in demos]))
    d = demos[4]
    tracker = MatchTracker(lib)
    for p in d.hand_giver:
        est = tracker.add(p)
    # The mode is the local mean of the predictions within 5 cm: the same goal's other reaches.
    assert np.linalg.norm(est.otp - d.hand_giver[-1]) < 0.03
    assert est.novelty < 0.002 and est.phase > 0.95  # the path is resampled: points lie within a mm of it
    assert np.argmax(est.weights) == 4


def test_a_held_out_reach_is_matched_to_its_own_goal_late_in_the_reach() -> None:
    # Five goals, five demonstrations each (files 1-5, 6-10, ...): leave one out, the mixture's
    # strongest component at 80 % of the reach should be a demonstration of the same goal.
    recs = read_recordings(STATIC_DIR / "demonstrations")
    demos = [(i // 5, d) for i, d in enumerate(demonstration_from_recording(r) for r in recs) if d is not None]
    lib = ReachLibrary(np.stack([resampled_path(d.hand_giver) for _, d in demos]))
    same = 0
    for k, (goal, d) in enumerate(demos):
        tracker = MatchTracker(lib, exclude=k)
        for p in d.hand_giver[: max(2, int(0.8 * len(d.hand_giver)))]:
            est = tracker.add(p)
        same += demos[int(np.argmax(est.weights))][0] == goal
    assert same >= 0.7 * len(demos)


def test_robot_frame_components_find_the_goal_better_on_the_set_up_they_were_taught_on() -> None:
    """The shipped reaches, leave-one-out: with both frames' components the mixture's OTP is closer.

    Without shoulders the giver frame is placed from the resting hand, which puts every taught
    start at the same point; the robot frame keeps where each reach started (measured: median
    error 0.190 / 0.072 / 0.076 m with the giver frame alone at 30 / 50 / 80% of the samples,
    0.172 / 0.059 / 0.043 m with both; 0.213 / 0.071 / 0.052 and 0.172 / 0.058 / 0.043 before the
    heading term).
    """
    demos = _demos()
    giver = np.stack([resampled_path(d.hand_giver) for d in demos])
    robot = np.stack([resampled_path(d.hand_robot) for d in demos])
    for share, alone_m, both_m in ((0.3, 0.190, 0.172), (0.5, 0.0715, 0.0585), (0.8, 0.076, 0.043)):
        medians = []
        for lib, both in ((ReachLibrary(giver), False), (ReachLibrary(giver, robot_paths=robot), True)):
            errors = []
            for j, d in enumerate(demos):
                tracker = MatchTracker(lib, exclude=j, frame=d.giver_frame if both else None)
                for p in d.hand_giver[: max(2, int(share * len(d.hand_giver)))]:
                    est = tracker.add(p)
                assert est.weights.shape == (len(demos) * (2 if both else 1),)
                errors.append(np.linalg.norm(est.otp - d.hand_giver[-1]))
            medians.append(float(np.median(errors)))
        assert medians == pytest.approx([alone_m, both_m], abs=0.001)


def test_a_giver_frame_equal_to_the_robot_frames_map_gives_twin_components() -> None:
    """Robot-frame paths that are the giver-frame paths mapped by the handover's frame: each reach's two components agree exactly."""
    rng = np.random.default_rng(7)
    giver_paths = np.cumsum(rng.normal(0, 0.02, (5, 40, 3)), axis=1)
    frame = giver_frame_from_shoulders(np.array([1.6, 0.35, 1.4]), np.array([1.7, 0.0, 1.4]))
    lib = ReachLibrary(giver_paths, robot_paths=frame.to_robot(giver_paths))
    tracker, alone = MatchTracker(lib, frame=frame), MatchTracker(ReachLibrary(giver_paths))
    for p in giver_paths[2, :25] + 0.003:
        est, ref = tracker.add(p), alone.add(p)
    assert_allclose(est.weights[:5], est.weights[5:], rtol=1e-9, atol=1e-15)
    assert_allclose(est.weights[:5] * 2, ref.weights, rtol=1e-9, atol=1e-15)
    assert_allclose(est.otp, ref.otp, atol=1e-12)
    assert est.novelty == pytest.approx(ref.novelty, abs=1e-12)


def test_the_static_prior_reweighs_the_goals_and_the_estimate_stays_a_mode() -> None:
    """Two goals 0.4 m apart, equally likely from the path: the prior near one picks it (not a point between)."""
    x = np.linspace(0.0, 0.3, 40)
    paths = np.stack([np.column_stack([x, np.zeros(40), np.zeros(40)]) for _ in range(2)])
    paths[1, -8:, 1] = np.linspace(0.0, 0.4, 8)  # the second reach turns to a goal 0.4 m to the side
    lib = ReachLibrary(paths)
    prior_mean, prior_cov = np.array([0.3, 0.35, 0.0]), np.eye(3) * STATIC_STD_FLOOR**2
    alone, informed = MatchTracker(lib), MatchTracker(lib, prior=(prior_mean, prior_cov))
    for p in paths[0, :20]:  # the shared first half: the path cannot tell the goals apart
        a, b = alone.add(p), informed.add(p)
    assert_allclose(a.weights, [0.5, 0.5], atol=1e-9)
    # The prior's factor N(pred_j; s, S), pred_j = end_j (the hand is on both paths): the second
    # goal lies 0.05 m from s, the first 0.35 m.
    off = lib.ends - prior_mean
    expected = np.exp(-0.5 * np.sum(off**2, axis=1) / STATIC_STD_FLOOR**2)
    assert_allclose(b.weights, expected / expected.sum(), rtol=1e-9)
    assert np.linalg.norm(b.otp - lib.ends[1]) < 1e-6  # the mode: the likelier goal itself
    assert_allclose(b.path_otp, a.otp, atol=1e-15)  # the dynamic OTP is the path's alone
    assert_allclose(b.path_cov, a.cov, atol=1e-15)
    with pytest.raises(ValueError, match=r"prior: expected a finite mean \(3,\) and covariance \(3, 3\)"):
        MatchTracker(lib, prior=(np.array([np.nan, 0.0, 0.0]), prior_cov))


def test_robot_frame_paths_must_match_the_giver_frame_ones() -> None:
    paths = np.zeros((3, 40, 3))
    paths[:, :, 0] = np.linspace(0, 0.5, 40)
    with pytest.raises(ValueError, match=r"reach_paths_robot: expected the shape of reach_paths \(3, 40, 3\), got \(2, 40, 3\)"):
        ReachLibrary(paths, robot_paths=paths[:2])
    bad = paths.copy()
    bad[1, 3, 2] = np.nan
    with pytest.raises(ValueError, match="reach_paths_robot: expected finite positions"):
        ReachLibrary(paths, robot_paths=bad)


def test_the_mode_of_two_goals_is_one_of_them_not_their_middle() -> None:
    pts = np.array([[0.0, 0, 0], [0.01, 0, 0], [0.5, 0, 0]])
    mode = mixture_mode(pts, np.array([0.3, 0.3, 0.4]))
    assert mode[0] < 0.02


def test_calibration_targets_ninety_percent_inside_two_sigma() -> None:
    """90% of the held-out errors inside 2 sigma of the scaled spread, pooled over both replays of
    each reach: toward a taught goal (itself left out) and toward an untaught one (its whole goal
    left out). The untaught goals' errors are the larger; the reported covariance is capped at
    MAX_STD, so fewer of those fall inside it."""
    demos = _demos()
    lib = ReachLibrary(np.stack([resampled_path(d.hand_giver) for d in demos]))
    scale = calibrated_scale(lib, [d.hand_giver for d in demos])
    assert 0.05 <= scale <= 1e4
    calibrated = ReachLibrary(lib.paths, scale)
    inside: dict[str, list[bool]] = {"taught": [], "untaught": []}
    reported: list[bool] = []
    for j, d in enumerate(demos):
        goal = np.flatnonzero(np.linalg.norm(lib.ends - lib.ends[j], axis=1) <= GOAL_RADIUS).tolist()
        replays = {"taught": j} | ({"untaught": goal} if 1 < len(goal) < lib.size else {})
        for kind, exclude in replays.items():
            tracker = MatchTracker(calibrated, exclude=exclude)
            for k, p in enumerate(d.hand_giver):
                est = tracker.add(p)
                if k in {max(int(round(s * (len(d.hand_giver) - 1))), 0) for s in (0.1, 0.3, 0.5, 0.7, 0.9)}:
                    err = d.hand_giver[-1] - est.otp
                    inside[kind].append(float(err @ np.linalg.solve(scale * est.spread, err)) <= 4.0)
                    reported.append(float(err @ np.linalg.solve(est.cov, err)) <= 4.0)
    assert len(inside["untaught"]) >= len(inside["taught"]) // 2, "most goals have several reaches"
    pooled = inside["taught"] + inside["untaught"]
    assert 0.88 <= float(np.mean(pooled)) <= 0.92
    assert np.mean(inside["taught"]) > np.mean(inside["untaught"])
    assert 0.75 <= float(np.mean(reported)) <= float(np.mean(pooled))


def test_the_ninety_percent_factor_is_the_chi_square_quantile() -> None:
    """A 3-D Gaussian's 2-sigma ellipsoid holds 73.8%; scaled by chi2_3(0.9) / 4 it holds 90%."""
    from scipy.stats import chi2

    assert chi2.cdf(4.0, 3) == pytest.approx(0.7385, abs=1e-4)
    assert NINETY_PERCENT_VARIANCE == pytest.approx(chi2.ppf(0.9, 3) / 4.0, abs=1e-4)


def test_fusion_weighs_by_precision_and_floors_the_static_spread() -> None:
    s, d = np.zeros(3), np.array([1.0, 0.0, 0.0])
    otp, cov, share = fuse(s, np.zeros((3, 3)), d, np.eye(3) * STATIC_STD_FLOOR**2)
    assert_allclose(otp, [0.5, 0, 0], atol=1e-12)
    assert abs(share - 0.5) < 1e-12
    otp, _, share = fuse(s, np.zeros((3, 3)), d, np.eye(3) * 1e-6)
    assert otp[0] > 0.99 and share > 0.99


def test_the_gate_gives_way_to_the_hand_when_novel_or_arriving() -> None:
    learned, hand = np.array([0.5, 0.0, 0.0]), np.zeros(3)
    free, free_cov = model_free(np.array([0.3, 0, 0]), np.eye(3) * 0.01, hand)
    mean, cov = gate(learned, np.eye(3) * 1e-4, free, free_cov, hand, gate_weights(0.0, 0.0))
    assert_allclose(mean, learned, atol=1e-12)
    mean, _ = gate(learned, np.eye(3) * 1e-4, free, free_cov, hand, GateWeights(1.0, 1.0))
    assert_allclose(mean, hand, atol=1e-12)
    novel = gate_weights(0.5, 0.0)
    assert novel.in_distribution < 1e-4  # 0.5 m from every taught path
    mean, cov = gate(learned, np.eye(3) * 1e-4, free, free_cov, hand, novel)
    assert_allclose(mean, free, atol=1e-4)
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    assert gate_weights(float("nan"), 0.0).in_distribution == 0.0


def test_the_model_free_spread_covers_both_of_its_inputs() -> None:
    """Its mean is the fusion's; its covariance is the inputs' mixture (each a 90% ellipsoid), never below the product's."""
    static, static_cov = np.array([0.3, 0.1, 0.0]), np.diag([0.004, 0.001, 0.002])
    hand = static - np.array([0.4, 0.0, 0.0])  # early in a reach: 0.4 m still to go
    to_go = float(np.linalg.norm(static - hand))
    hand_cov = np.eye(3) * (HAND_STD**2 + (TO_GO_SHARE * to_go) ** 2)
    product_mean, product_cov, share = fuse(static, static_cov, hand, hand_cov)
    mean, cov = model_free(static, static_cov, hand)
    assert_allclose(mean, product_mean, atol=1e-15)
    a, b = static - mean, hand - mean
    k = NINETY_PERCENT_VARIANCE
    expected = (1 - share) * (k * static_prior_cov(static_cov) + np.outer(a, a)) + share * (k * hand_cov + np.outer(b, b))
    assert_allclose(cov, expected, atol=1e-15)
    assert np.linalg.eigvalsh(cov - product_cov).min() > 0.0  # wider than the product in every direction
    # Both inputs lie inside its 2-sigma ellipsoid (Mahalanobis^2 0.22 and 1.05); the product's excludes the hand (5.97).
    assert (a @ np.linalg.solve(cov, a)) <= 4.0
    assert (b @ np.linalg.solve(cov, b)) <= 4.0 < (b @ np.linalg.solve(product_cov, b))


def test_the_per_handover_closed_forms_are_the_general_fusion_and_mixture() -> None:
    """`ModelFree` (the static prior's eigen-decomposition, once per handover) gives the general
    fusion's mean (`fuse`) and the inputs' mixture, and `gate` the three hypotheses' mixture, for
    any static spread (full covariances), held-out share and gate weights."""
    rng = np.random.default_rng(7)
    for _ in range(200):
        a = rng.normal(0.0, 0.1, (3, 3))
        static, static_cov, hand = rng.normal(0.0, 0.5, 3), a @ a.T, rng.normal(0.0, 0.5, 3)
        start = hand - rng.normal(0.0, 0.3, 3)
        held = float(rng.choice([1.0, rng.uniform(0.01, 1.0)]))
        ahead = heading_point(static, hand, start)
        hand_var = HAND_STD**2 + (TO_GO_SHARE * np.linalg.norm(static - hand)) ** 2
        fused, _, share = fuse(static, static_cov, ahead, np.eye(3) * hand_var / held)
        mean, cov = ModelFree(static, static_cov)(hand, held, start)
        assert_allclose(mean, fused, atol=1e-12)
        k, u, v = NINETY_PERCENT_VARIANCE, static - fused, ahead - fused
        expected = (1 - share) * (k * static_prior_cov(static_cov) + np.outer(u, u)) + share * (
            k * hand_var * np.eye(3) + np.outer(v, v)
        )
        assert_allclose(cov, expected, atol=1e-12)
        b = rng.normal(0.0, 0.1, (3, 3))
        learned_cov, speed = b @ b.T, float(rng.uniform(0.0, 1.0))
        w = GateWeights(float(rng.uniform()), float(rng.choice([0.0, rng.uniform()])), speed)
        out, out_cov = gate(fused, learned_cov, mean, cov, hand, w)
        parts = [
            ((1 - w.arrival) * w.in_distribution, fused),
            ((1 - w.arrival) * (1 - w.in_distribution), mean),
            (w.arrival, hand),
        ]
        expected_mean = sum(p * m for p, m in parts)
        assert_allclose(out, expected_mean, atol=1e-12)
        not_arrived = w.in_distribution * fused + (1 - w.in_distribution) * mean
        to_go = TO_GO_SHARE * np.linalg.norm(not_arrived - hand) if w.arrival > 0 else 0.0
        arriving = np.eye(3) * (HAND_STD**2 + (speed * STOP_TIME_S) ** 2 + to_go**2) * k
        spread = sum(
            p * (c + np.outer(m - expected_mean, m - expected_mean)) for (p, m), c in zip(parts, (learned_cov, cov, arriving))
        )
        assert_allclose(out_cov, spread, atol=1e-12)


def test_the_model_free_hand_goes_on_along_its_heading() -> None:
    """With the reach's start, the hand enters the fusion where it would stop beside the static
    OTP going on along its heading (the ray's point nearest to it), with the hand's own spread;
    without a heading (too little motion, heading away, no start, NaN) it is the hand."""
    static, static_cov = np.array([0.6, 0.2, 0.0]), np.eye(3) * 0.01
    start, hand = np.array([0.0, 0.0, 0.0]), np.array([0.2, 0.0, 0.0])  # heading +x, 0.4 m to go along it
    assert_allclose(heading_point(static, hand, start), [0.6, 0.0, 0.0], atol=1e-15)
    assert_allclose(heading_point(static, hand, np.array([0.2, -0.2, 0.0])), [0.2, 0.2, 0.0], atol=1e-15)  # heading +y
    mean, cov = model_free(static, static_cov, hand, start=start)
    hand_cov = np.eye(3) * (HAND_STD**2 + (TO_GO_SHARE * float(np.linalg.norm(static - hand))) ** 2)
    expected, _, share = fuse(static, static_cov, np.array([0.6, 0.0, 0.0]), hand_cov)
    assert_allclose(mean, expected, atol=1e-15)
    assert 0.0 < share < 1.0 and mean[0] == pytest.approx(0.6) and 0.0 < mean[1] < 0.2  # no longer pulled back to x = 0.2
    assert np.linalg.norm(mean - static) < np.linalg.norm(model_free(static, static_cov, hand)[0] - static)
    a, b = static - mean, np.array([0.6, 0.0, 0.0]) - mean
    k = NINETY_PERCENT_VARIANCE
    assert_allclose(
        cov,
        (1 - share) * (k * static_prior_cov(static_cov) + np.outer(a, a)) + share * (k * hand_cov + np.outer(b, b)),
        atol=1e-15,
    )
    # No heading: the hand itself, and model_free as without a start.
    barely = hand - np.array([HEADING_MIN_MOVE_M * 0.9, 0.0, 0.0])
    away = hand + np.array([0.1, 0.0, 0.0])  # came from beyond it: heading away from the static OTP
    for no_heading in (barely, away, None, np.array([np.nan, 0.0, 0.0])):
        assert heading_point(static, hand, no_heading) is hand
        assert_allclose(
            model_free(static, static_cov, hand, start=no_heading)[0], model_free(static, static_cov, hand)[0], atol=1e-15
        )
    # Beside the body the fusion still ignores the hand, heading or not.
    assert_allclose(model_free(static, static_cov, hand, held=0.0, start=start)[0], static, atol=1e-15)


def test_a_hand_still_moving_is_not_yet_where_it_stops() -> None:
    """The arriving hypothesis spreads by the distance the hand may still go: speed x STOP_TIME_S,
    and TO_GO_SHARE of its distance from where the other hypotheses put the OTP (a pause)."""
    hand = np.zeros(3)
    free, free_cov = model_free(np.zeros(3), np.eye(3) * 0.01, hand)
    at_end = np.zeros(3)  # the learned estimate where the hand stopped: nothing more to go
    _, still = gate(at_end, np.eye(3) * 1e-4, free, free_cov, hand, gate_weights(0.0, 1.0, 0.0))
    assert_allclose(still, np.eye(3) * HAND_STD**2 * NINETY_PERCENT_VARIANCE, atol=1e-15)
    _, moving = gate(at_end, np.eye(3) * 1e-4, free, free_cov, hand, gate_weights(0.0, 1.0, 0.4))
    assert_allclose(moving, np.eye(3) * (HAND_STD**2 + (0.4 * STOP_TIME_S) ** 2) * NINETY_PERCENT_VARIANCE, atol=1e-15)
    short = np.array([0.5, 0.0, 0.0])  # in distribution, the taught reaches end 0.5 m further on
    _, paused = gate(short, np.eye(3) * 1e-4, free, free_cov, hand, gate_weights(0.0, 1.0, 0.0))
    assert_allclose(paused, np.eye(3) * (HAND_STD**2 + (TO_GO_SHARE * 0.5) ** 2) * NINETY_PERCENT_VARIANCE, atol=1e-15)
    assert gate_weights(0.0, 1.0, float("nan")).hand_speed == 0.0  # a glitch says nothing


def test_a_hand_beside_the_body_is_neither_arriving_nor_at_the_otp() -> None:
    """A pause beside the body (a first move, then the reach) leaves the static OTP in charge;
    held out, the hand counts in full. `held_out` is horizontal distance from the shoulders."""
    near, far = BODY_REACH_M
    assert held_out(np.array([0.0, 0.2, -0.45])) == 0.0  # hanging beside the hip
    assert held_out(np.array([0.0, near, 0.0])) == 0.0
    assert abs(held_out(np.array([0.0, 0.5 * (near + far), 0.3])) - 0.5) < 1e-12  # height does not count
    assert held_out(np.array([far, 0.0, -0.2])) == 1.0 and held_out(np.array([0.6, 0.2, 0.0])) == 1.0
    assert held_out(np.array([np.nan, 0.0, 0.0])) == 0.0
    novel = float("inf")  # (motion like the taught reaches must slow further: the next test)
    assert gate_weights(novel, 0.8, 0.1, held=0.5).arrival == pytest.approx(0.4)
    assert gate_weights(novel, 0.8, 0.1, held=0.0).arrival == 0.0
    assert gate_weights(novel, 0.8, 0.1).arrival == 0.8  # held out unless told otherwise
    static, static_cov = np.array([0.5, 0.0, 0.0]), np.eye(3) * 0.01
    side = np.array([0.05, -0.2, -0.4])
    mean, cov = model_free(static, static_cov, side, held=0.0)
    assert_allclose(mean, static, atol=1e-15)
    assert_allclose(cov, reported_static_cov(static_cov), atol=1e-15)
    full, _ = model_free(static, static_cov, side)
    half, _ = model_free(static, static_cov, side, held=0.5)
    assert_allclose(model_free(static, static_cov, side, held=1.0)[0], full, atol=1e-15)
    # Half held out: the hand's variance doubles in the fusion, so the mean moves less toward it.
    assert 0.0 < np.linalg.norm(half - static) < np.linalg.norm(full - static)
    hand_var = HAND_STD**2 + (TO_GO_SHARE * np.linalg.norm(static - side)) ** 2
    expected, _, _ = fuse(static, static_cov, side, np.eye(3) * 2.0 * hand_var)
    assert_allclose(half, expected, atol=1e-15)
    # The arriving hypothesis gets nothing beside the body: the estimate is the model-free one.
    learned = np.array([0.45, 0.05, 0.0])
    free, free_cov = model_free(static, static_cov, side, held=held_out(side))
    mean, _ = gate(learned, np.eye(3) * 1e-4, free, free_cov, side, gate_weights(float("inf"), 1.0, 0.0, held_out(side)))
    assert_allclose(mean, static, atol=1e-12)


def test_motion_like_the_taught_reaches_must_slow_further_before_it_counts_as_arriving() -> None:
    """arrival ** (1 + RECOGNISED_SLOWING * in_distribution): unchanged for novel motion, a hand
    at half its peak speed 0.5 ** 5 arriving when the motion is like the taught reaches; a
    stopped hand arrives either way."""
    assert gate_weights(float("inf"), 0.5).arrival == 0.5
    assert gate_weights(0.0, 0.5).arrival == pytest.approx(0.5 ** (1 + RECOGNISED_SLOWING))
    half = gate_weights(NOVELTY_SIGMA, 0.5)  # in_distribution one half
    assert half.in_distribution == pytest.approx(0.5)
    assert half.arrival == pytest.approx(0.5 ** (1 + 0.5 * RECOGNISED_SLOWING))
    assert gate_weights(0.0, 1.0).arrival == 1.0 and gate_weights(0.0, 0.0).arrival == 0.0


def test_a_slow_hand_far_from_a_confident_learned_estimate_is_not_arriving() -> None:
    """The arrival's in-distribution share counts only as far as the hand is plausible as the OTP
    under the learned estimate: exp(-m^2 / 2). Novel motion (in_distribution 0) is unaffected."""
    learned, cov = np.array([0.6, 0.0, 0.0]), np.eye(3) * 0.05**2
    assert plausibility(learned, learned, cov) == 1.0
    short = np.array([0.3, 0.0, 0.0])  # 0.3 m short: m^2 = 36
    assert plausibility(short, learned, cov) == pytest.approx(math.exp(-18.0))
    assert plausibility(np.array([0.65, 0.0, 0.0]), learned, cov) == pytest.approx(math.exp(-0.5))
    assert plausibility(short, learned, np.zeros((3, 3))) == 1.0  # a degenerate covariance says nothing
    taught = gate_weights(0.0, 0.9, plausible=plausibility(short, learned, cov))
    assert taught.in_distribution == 1.0 and taught.arrival < 1e-7
    assert gate_weights(0.0, 0.9, plausible=1.0).arrival == pytest.approx(0.9 ** (1 + RECOGNISED_SLOWING))
    novel = gate_weights(float("inf"), 0.9, plausible=0.0)
    assert novel.arrival == pytest.approx(0.9)
    half = gate_weights(NOVELTY_SIGMA, 0.9, plausible=0.0)  # half in distribution: half the weight
    assert half.arrival == pytest.approx(0.5 * 0.9 ** (1 + 0.5 * RECOGNISED_SLOWING))
    assert gate_weights(0.0, 0.9, plausible=float("nan")) == gate_weights(0.0, 0.9)  # a glitch says nothing


def test_arrival_rises_as_the_hand_stops_and_ignores_dropouts() -> None:
    meter = ArrivalMeter()
    t = np.arange(0, 1.0, 1 / 30)
    x = 0.4 * (10 * t**3 - 15 * t**4 + 6 * t**5)  # minimum-jerk reach over 1 s
    weights = [meter.add(ti, np.array([xi, 0.0, 0.0])) for ti, xi in zip(t, x)]
    assert weights[3] == 0.0  # before the peak speed is reached, nothing is arriving
    assert weights[15] < 0.2 and weights[-1] > 0.8
    meter = ArrivalMeter()
    for ti, xi in zip(t[:15], x[:15]):
        meter.add(ti, np.array([xi, 0.0, 0.0]))
    before = meter.arrival
    meter.add(t[15] + 1.0, np.array([x[16], 0.0, 0.0]))  # a 1 s dropout says nothing of the speed
    assert meter.arrival == before


def test_a_repeated_sample_is_stale_not_a_stop() -> None:
    """Rows repeat between tracker samples (ipromps: 50 rows a second, 30 samples): a repeat says
    nothing new and must not read as the hand stopping."""
    t = np.arange(0, 1.0, 1 / 60)
    x = 0.4 * (10 * t**3 - 15 * t**4 + 6 * t**5)
    fresh, repeated = ArrivalMeter(), ArrivalMeter()
    for k, (ti, xi) in enumerate(zip(t, x)):
        if k % 2 == 0:
            fresh.add(ti, np.array([xi, 0.0, 0.0]))
            repeated.add(ti, np.array([xi, 0.0, 0.0]))
        else:
            repeated.add(ti, np.array([x[k - 1], 0.0, 0.0]))  # the last sample again, a row later
        assert repeated.speed == fresh.speed and repeated.arrival == fresh.arrival
    assert fresh.peak > 0.5


def test_a_glitch_faster_than_a_hand_sets_neither_speed_nor_peak() -> None:
    """Kinect trackers flip the hand joint 0.15-0.2 m to the object or the receiver's hand for a
    frame: over the first frames of a handover (a window of 33 ms) that reads 5-6 m/s. It must
    not become the reach's peak (every later speed would read as arriving), nor the speed."""
    t = np.arange(0, 1.0, 1 / 30)
    x = 0.4 * (10 * t**3 - 15 * t**4 + 6 * t**5)  # peak 0.75 m/s
    clean, flipped = ArrivalMeter(), ArrivalMeter()
    for k, (ti, xi) in enumerate(zip(t, x)):
        clean.add(ti, np.array([xi, 0.0, 0.0]))
        glitch = k == 1 and 0.2 / (t[1] - t[0]) > MAX_HAND_SPEED  # 6 m/s from the first sample
        flipped.add(ti, np.array([xi, 0.2 if glitch else 0.0, 0.0]))
        if glitch:
            assert flipped.peak == 0.0 and flipped.speed == 0.0
    assert flipped.peak == pytest.approx(clean.peak, rel=1e-9) and 0.5 < clean.peak < 1.0
    assert flipped.arrival == pytest.approx(clean.arrival, abs=1e-9)
    fast = ArrivalMeter()
    fast.add(0.0, np.zeros(3))
    fast.add(0.1, np.array([0.45, 0.0, 0.0]))  # 4.5 m/s: fast, but a hand's
    assert fast.speed == pytest.approx(4.5) and fast.peak == pytest.approx(4.5)


def test_a_flip_for_one_frame_mid_reach_is_a_glitch_too() -> None:
    """Later in a reach the speed window spans 0.1 s, over which a 0.2 m flip reads 2 m/s: more
    than the reach's peak. The flip's own step (6 m/s over one frame) is what marks it."""
    t = np.arange(0, 1.0, 1 / 30)
    x = 0.4 * (10 * t**3 - 15 * t**4 + 6 * t**5)
    clean, flipped = ArrivalMeter(), ArrivalMeter()
    for k, (ti, xi) in enumerate(zip(t, x)):
        before = flipped.speed
        clean.add(ti, np.array([xi, 0.0, 0.0]))
        flipped.add(ti, np.array([xi, 0.2 if k in (22, 26) else 0.0, 0.0]))  # two flips while the hand slows
        assert flipped.peak == pytest.approx(clean.peak, rel=1e-12)  # (the flip read 2.03 m/s over the window)
        if k in (22, 26):
            assert flipped.speed == before  # the last speed kept
        else:  # the same hand, over a window up to a frame longer (the flip is not in it)
            assert flipped.speed == pytest.approx(clean.speed, rel=0.15)
    assert 0.5 < clean.peak < 1.0 and flipped.arrival == pytest.approx(clean.arrival, rel=1e-12) and clean.arrival > 0.8
    # The hand found again 0.3 m away (not a flip: it stays) is taken from its second frame on, the window afresh.
    moved = ArrivalMeter()
    for ti in np.arange(0, 0.5, 1 / 30):
        moved.add(ti, np.array([0.3 if ti >= 0.2 else 0.0, 0.01 * (ti * 30 % 2), 0.0]))
    assert moved._recent[-1][1][0] == 0.3 and all(p[0] == 0.3 for _, p in moved._recent)


def test_a_jump_that_stays_is_not_a_speed() -> None:
    """The tracker finding the hand 0.3 m away, where it stays (or another hand), is no motion:
    over two frames the jump reads 4.5 m/s, under the glitch bound, and it set the reach's peak
    at 3 m/s (the Kinect study's hands flip between the giver's and the receiver's). The window
    starts afresh after it, as after a dropout."""
    t = np.arange(0, 1.0, 1 / 30)
    x = 0.3 * t  # a hand moving at 0.3 m/s
    clean, jumped = ArrivalMeter(), ArrivalMeter()
    for k, (ti, xi) in enumerate(zip(t, x)):
        clean.add(ti, np.array([xi, 0.0, 0.0]))
        jumped.add(ti, np.array([xi, 0.3 if k >= 15 else 0.0, 0.0]))
        assert jumped.peak < 0.31 and jumped.peak == pytest.approx(clean.peak, rel=1e-9)
    assert jumped.speed == pytest.approx(0.3, rel=1e-9)
    # A flip that comes back is still a one-frame glitch, and the window is kept.
    clean, flipped = ArrivalMeter(), ArrivalMeter()
    for k, (ti, xi) in enumerate(zip(t, x)):
        clean.add(ti, np.array([xi, 0.0, 0.0]))
        flipped.add(ti, np.array([xi, 0.3 if k == 15 else 0.0, 0.0]))
        assert flipped.peak == pytest.approx(clean.peak, rel=1e-9)
    assert [q for _, q in flipped._recent] == [q for _, q in clean._recent]


def test_samples_microseconds_apart_are_not_a_speed() -> None:
    """ipromps' rows carry a new hand sample 5-7 us after the last; 1 cm over 6 us is not a
    1667 m/s peak that would make every later hand look arriving."""
    t = np.arange(0, 1.0, 1 / 30)
    x = 0.4 * (10 * t**3 - 15 * t**4 + 6 * t**5)
    clean, bunched = ArrivalMeter(), ArrivalMeter()
    for k, (ti, xi) in enumerate(zip(t, x)):
        clean.add(ti, np.array([xi, 0.0, 0.0]))
        bunched.add(ti, np.array([xi, 0.0, 0.0]))
        if k == 0:  # the window's second sample (as after every dropout) 6 us after its first
            bunched.add(ti + 6e-6, np.array([xi + 0.01, 0.0, 0.0]))
    assert bunched.peak < 1.0 and bunched.peak == pytest.approx(clean.peak, rel=0.2)
    assert abs(bunched.arrival - clean.arrival) < 0.1 and clean.arrival > 0.8
    still = ArrivalMeter()
    still.add(0.0, np.zeros(3))
    still.add(MIN_SPEED_SPAN_S * 0.5, np.array([0.01, 0.0, 0.0]))
    assert still.speed == 0.0 and still.peak == 0.0  # too short a span to say anything yet
    still.add(MIN_SPEED_SPAN_S * 2, np.array([0.002, 0.0, 0.0]))
    assert still.speed == pytest.approx(0.002 / (MIN_SPEED_SPAN_S * 2))


def test_a_novel_path_claims_at_most_an_arms_length_of_uncertainty() -> None:
    """`capped` bounds every axis at MAX_STD and keeps the ellipsoid's shape; small covariances pass unchanged."""
    small = np.diag([0.01, 0.02, 0.03]) ** 2
    assert capped(small) is small
    rot = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0]
    huge = rot @ np.diag([4.0, 1.0, 0.25]) ** 2 @ rot.T  # std 4 m along one axis
    out = capped(huge)
    assert_allclose(np.sqrt(np.linalg.eigvalsh(out)[-1]), MAX_STD)
    assert_allclose(out / out[0, 0], huge / huge[0, 0])  # the same shape, scaled
    # On a path unlike every taught one (half a metre off their plane), the covariance is capped.
    paths = np.stack([np.column_stack([np.linspace(0, 0.5, 40), np.full(40, y), np.zeros(40)]) for y in (0.0, 0.3)])
    tracker = MatchTracker(ReachLibrary(paths, 1.0))
    for x in np.linspace(0.0, 0.2, 10):
        est = tracker.add(np.array([x, 0.15, 0.5]))
    assert est.novelty > 0.3
    assert np.sqrt(np.linalg.eigvalsh(est.cov)[-1]) <= MAX_STD + 1e-9
    assert np.sqrt(np.linalg.eigvalsh(est.spread)[-1]) <= MAX_STD + 1e-9


def test_the_closed_form_largest_eigenvalue_agrees_with_lapack() -> None:
    """`largest_eigenvalue` (what `capped` takes on every frame of novel motion) against eigvalsh:
    random covariances over five decades, two or three eigenvalues (nearly) equal, the identity."""
    rng = np.random.default_rng(5)
    for k in range(3000):
        rot = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        values = rng.uniform(0.0, 1.0, 3) * 10 ** rng.uniform(-4, 1)
        if k % 3 == 1:
            values[1] = values[0] * (1 + 10 ** rng.uniform(-14, -3))  # the cubic's double root
        elif k % 3 == 2:
            values[:] = values[0]
        a = rot @ np.diag(values) @ rot.T
        a = 0.5 * (a + a.T)
        exact = np.linalg.eigvalsh(a)
        # The root is ill-conditioned as the two largest eigenvalues approach, and a random draw can
        # bring them within 1e-4 of the norm (LAPACK's QR differs between builds): judged by the gap.
        apart = exact[-1] - exact[-2] >= 1e-2 * np.linalg.norm(a)
        tol = 1e-14 if apart else 1e-7
        assert abs(largest_eigenvalue(a) - exact[-1]) <= tol * np.linalg.norm(a)
    assert largest_eigenvalue(np.eye(3) * 0.3) == pytest.approx(0.3, rel=1e-15)
    assert largest_eigenvalue(np.zeros((3, 3))) == 0.0
    assert math.isnan(largest_eigenvalue(np.full((3, 3), np.nan)))


def test_fusion_equals_the_information_form_on_random_covariances() -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        a, b = rng.normal(size=(3, 3)) * 0.1, rng.normal(size=(3, 3)) * 10 ** rng.uniform(-2.5, 0.5)
        s_tree, d_cov = a @ a.T, b @ b.T + np.eye(3) * 1e-6
        s_otp, d_otp = rng.normal(size=3), rng.normal(size=3)
        s_cov = static_prior_cov(s_tree)
        s_info, d_info = np.linalg.inv(s_cov), np.linalg.inv(d_cov)
        cov = np.linalg.inv(s_info + d_info)
        otp, got_cov, share = fuse(s_otp, s_tree, d_otp, d_cov)
        np.testing.assert_allclose(otp, cov @ (s_info @ s_otp + d_info @ d_otp), atol=1e-9)
        np.testing.assert_allclose(got_cov, cov, atol=1e-12)
        assert share == pytest.approx(np.trace(d_info) / (np.trace(s_info) + np.trace(d_info)), rel=1e-9)
        assert trace_of_inverse(d_cov) == pytest.approx(np.trace(d_info), rel=1e-9)


def _there_and_back() -> MatchTracker:
    """A tracker over two taught reaches along the same 0.4 m line, +x and -x: only the heading tells them apart."""
    line = np.linspace([0.0, 0.0, 0.0], [0.4, 0.0, 0.0], PATH_POINTS)
    return MatchTracker(ReachLibrary(np.stack([line, line[::-1]])))


def test_the_hands_heading_tells_apart_two_reaches_along_the_same_line() -> None:
    tracker = _there_and_back()
    first = tracker.add(np.array([0.05, 0.0, 0.0]))
    assert first.weights == pytest.approx([0.5, 0.5])  # no heading read yet: the positions are the same
    for x in np.arange(0.06, 0.3, 0.01):  # the hand moves along +x, 1 cm per sample
        est = tracker.add(np.array([x, 0.0, 0.0]))
    # Every reading gives 1 - cos = 0 and 2: the log-weights end 2 / (2 HEADING_SIGMA^2) apart.
    assert est.weights[1] == pytest.approx(math.exp(-1.0 / HEADING_SIGMA**2) / (1 + math.exp(-1.0 / HEADING_SIGMA**2)), rel=1e-6)
    assert_allclose(est.otp, [0.4, 0.0, 0.0], atol=1e-6)


def test_a_jump_longer_than_a_heading_step_reads_no_heading() -> None:
    tracker = _there_and_back()
    tracker.add(np.array([0.05, 0.0, 0.0]))
    est = tracker.add(np.array([0.05 + HEADING_MAX_STEP + 0.01, 0.0, 0.0]))  # across a dropout
    assert est.weights == pytest.approx([0.5, 0.5])
    est = tracker.add(np.array([0.05 + HEADING_MAX_STEP + 0.01 + HEADING_STEP + 0.005, 0.0, 0.0]))  # read from the jump's end
    assert est.weights[0] > 0.99


def test_a_non_finite_hand_reads_no_heading() -> None:
    tracker = _there_and_back()
    tracker.add(np.array([0.05, 0.0, 0.0]))
    for bad in (np.array([np.nan, 0.0, 0.0]), np.array([np.inf, 0.0, 0.0])):
        tracker._read_heading(bad, np.array([0.5, 0.5]))
    assert tracker._turn_weight == 0.0 and np.all(np.isfinite(tracker._sum_turn))
    est = tracker.add(np.array([0.05 + HEADING_STEP + 0.005, 0.0, 0.0]))  # still read from the last finite hand
    assert est.weights[0] > 0.99


def test_the_gate_reading_is_what_the_integrated_otp_is_made_of() -> None:
    # Every estimate of a handover in progress says what the gate weighed: its three hypotheses
    # and their shares (the Live tab shows them), and they rebuild the integrated OTP.
    demos = read_recordings(STATIC_DIR / "demonstrations")
    held = next(r for r in demos if r.name == "demo_05")
    model = train_model([r for r in demos if r is not held], name="without demo_05", seed=0)
    taught = [e for e in run_engine(held, model) if e.gate is not None]
    study = run_engine(read_recording(STATIC_DIR / "kinect_study" / "subject01_collaborative.csv"), load_model())
    novel = [e for e in study if e.gate is not None]
    assert len(taught) > 200 and len(novel) > 500
    for e in taught + novel:
        shares = np.array(e.gate.weights.shares)
        assert np.all(shares >= 0) and shares.sum() == pytest.approx(1.0, abs=1e-12)
        assert_allclose(shares @ e.gate.hypotheses(), e.integrated_otp, atol=1e-12)
    # A reach like the taught ones (0.01-0.02 m from the nearest): the taught reaches carry
    # most of its estimates (423 of 544 measured; the rest is the hand arriving).
    assert np.mean([e.gate.weights.learned > 0.5 for e in taught]) > 0.7
    assert np.median([e.gate.weights.novelty for e in taught]) < NOVELTY_SIGMA
    # The Kinect study's givers reach unlike the demonstrations (0.1 m or more from every one):
    # the model-free estimate and the hand carry every estimate.
    assert min(e.gate.weights.novelty for e in novel) > 2 * NOVELTY_SIGMA
    assert max(e.gate.weights.learned for e in novel) < 0.05
    # No gate where none was weighed: before a handover, on the hand at rest, and under the
    # thesis' estimator.
    assert all(e.gate is None for e in study if not e.active or e.direct_feedback)
    thesis = run_engine(held, dataclasses.replace(model, estimator="thesis"))
    assert any(e.active for e in thesis) and all(e.gate is None for e in thesis)
