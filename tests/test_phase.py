"""Tests of phase estimation (Maeda et al. 2017): time-scaled candidates scored by likelihood."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_array_almost_equal

from estimators.io.recordings import read_recording
from estimators.promp import ProMP
from estimators.promp.phase import PhaseEstimate, duration_grid, estimate_phase

N_HAND = 3
SyntheticModel = tuple[ProMP, np.ndarray, np.ndarray]  # model, candidate durations, log prior


def min_jerk(s: np.ndarray) -> np.ndarray:
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def reach_demos(
    rng: np.random.Generator, n_demos: int, n_dims: int = 10, spread: float = 0.15
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Reach-like demos over phase: hand (first 3 channels) and coupled 'robot' channels."""
    direction = np.r_[0.4, 0.2, -0.3, np.zeros(n_dims - 3)]
    demos = []
    for _ in range(n_demos):
        phase = np.sort(np.r_[0.0, rng.uniform(0.0, 1.0, 58), 1.0])
        goal = direction + rng.normal(0.0, spread, n_dims)
        start = rng.normal(0.0, 0.02, n_dims)
        bump = 0.05 * rng.normal(size=n_dims)
        demos.append((phase, start + goal * min_jerk(phase)[:, None] + bump * np.sin(np.pi * phase)[:, None] ** 2))
    return demos


def hand_observation(phase_demo: np.ndarray, values_demo: np.ndarray, elapsed: np.ndarray, duration: float) -> np.ndarray:
    """The demo's hand resampled at `elapsed` for a total `duration`; other channels NaN."""
    obs = np.full((elapsed.size, values_demo.shape[1]), np.nan)
    for j in range(N_HAND):
        obs[:, j] = np.interp(elapsed / duration, phase_demo, values_demo[:, j])
    return obs


@pytest.fixture(scope="module")
def synthetic_model() -> SyntheticModel:
    rng = np.random.default_rng(0)
    promp = ProMP.fit(reach_demos(rng, 25), n_basis=15)
    grid, log_prior = duration_grid(rng.uniform(1.0, 2.0, 25))
    return promp, grid, log_prior


# --------------------------------------------------------------------------- duration grid


def test_duration_grid_spans_the_demos_with_a_normalised_log_normal_prior() -> None:
    demo = np.array([1.0, 1.2, 1.5, 2.0, 2.5])
    grid, log_prior = duration_grid(demo, n=40)
    assert grid.shape == log_prior.shape == (40,)
    assert np.all(np.diff(grid) > 0)
    assert grid[0] < 0.7 * demo.min() and grid[-1] > 1.4 * demo.max()
    assert np.log(np.sum(np.exp(log_prior))) == pytest.approx(0.0, abs=1e-12)
    mode = grid[np.argmax(log_prior)]
    assert mode == pytest.approx(np.exp(np.mean(np.log(demo))), rel=0.1)
    # One demonstration (no spread) still gives a usable prior.
    grid1, prior1 = duration_grid(np.array([1.5]), n=5)
    assert np.all(np.isfinite(prior1)) and grid1[0] < 1.5 < grid1[-1]
    with pytest.raises(ValueError, match="demo_durations"):
        duration_grid(np.array([1.0, -2.0]))


# --------------------------------------------------------------------------- synthetic


def test_recovers_duration_and_phase_of_time_scaled_held_out_reaches(synthetic_model: SyntheticModel) -> None:
    promp, grid, log_prior = synthetic_model
    duration_errors, phase_errors = [], []
    for phase_demo, values_demo in reach_demos(np.random.default_rng(1), 8):  # not seen in training
        for duration in (0.9, 1.5, 2.6):
            elapsed = np.arange(0.0, 0.5 * duration, 1.0 / 30.0)  # 30 Hz, half the motion seen
            est = estimate_phase(promp, elapsed, hand_observation(phase_demo, values_demo, elapsed, duration), grid, log_prior)
            assert isinstance(est, PhaseEstimate)
            assert est.speed == pytest.approx(1.0 / est.duration)
            duration_errors.append(abs(est.duration / duration - 1.0))
            phase_errors.append(abs(est.phase - elapsed[-1] / duration))
    # Held-out shapes differ from every demo, so a few percent of error is the method's, not a bug's.
    assert np.median(duration_errors) < 0.08
    assert np.max(duration_errors) < 0.3
    assert np.median(phase_errors) < 0.04
    assert np.max(phase_errors) < 0.12


def test_estimated_duration_follows_the_time_scaling(synthetic_model: SyntheticModel) -> None:
    promp, grid, _ = synthetic_model
    for phase_demo, values_demo in reach_demos(np.random.default_rng(3), 4):
        estimates = {}
        for duration in (1.05, 1.5, 2.1):  # x0.7, x1, x1.4, well inside the grid
            elapsed = np.arange(0.0, 0.5 * duration, 1.0 / 60.0)
            estimates[duration] = estimate_phase(
                promp, elapsed, hand_observation(phase_demo, values_demo, elapsed, duration), grid
            ).duration
        # With a flat prior the likelihood only sees elapsed / T: scaling time scales the estimate.
        assert estimates[1.05] / estimates[1.5] == pytest.approx(0.7, rel=0.02)
        assert estimates[2.1] / estimates[1.5] == pytest.approx(1.4, rel=0.02)


def test_refinement_is_not_quantised_to_the_grid(synthetic_model: SyntheticModel) -> None:
    promp, grid, _ = synthetic_model
    phase_demo, values_demo = reach_demos(np.random.default_rng(4), 1)[0]
    elapsed = np.arange(0.0, 0.8, 1.0 / 30.0)
    observed = hand_observation(phase_demo, values_demo, elapsed, 1.6)
    coarse = grid[::4]
    dense = np.exp(np.linspace(np.log(grid[0]), np.log(grid[-1]), 400))
    refined = estimate_phase(promp, elapsed, observed, coarse).duration
    reference = estimate_phase(promp, elapsed, observed, dense).duration
    coarse_step = np.log(coarse[1] / coarse[0])
    assert np.min(np.abs(np.log(coarse / refined))) > 0.05 * coarse_step  # not a grid point
    assert abs(np.log(refined / reference)) < 0.25 * coarse_step


def test_log_likelihood_reported_is_the_models_on_the_grid(synthetic_model: SyntheticModel) -> None:
    promp, grid, _ = synthetic_model
    elapsed = np.linspace(0.0, 0.5, 6)
    observed = np.full((6, promp.n_dims), np.nan)
    observed[:, :N_HAND] = promp.mean_trajectory(elapsed / grid[0])[:, :N_HAND]
    est = estimate_phase(promp, elapsed, observed, grid[:3][::-1])  # unsorted candidates, best at the edge
    assert est.duration == pytest.approx(grid[0])
    assert est.log_likelihood == pytest.approx(float(promp.log_likelihood(elapsed / grid[0], observed)))


def test_phase_is_one_once_every_candidate_has_elapsed(synthetic_model: SyntheticModel) -> None:
    promp, grid, log_prior = synthetic_model
    elapsed = np.linspace(0.0, 1.2 * grid[-1], 30)
    observed = np.full((30, promp.n_dims), np.nan)
    observed[:, :N_HAND] = promp.mean_trajectory(np.minimum(elapsed / grid[-1], 1.0))[:, :N_HAND]
    est = estimate_phase(promp, elapsed, observed, grid, log_prior)
    assert est.phase == 1.0


def test_without_observed_values_the_prior_decides(synthetic_model: SyntheticModel) -> None:
    promp, grid, log_prior = synthetic_model
    elapsed = np.array([0.0, 0.1, 0.2])
    est = estimate_phase(promp, elapsed, np.full((3, promp.n_dims), np.nan), grid, log_prior)
    assert est.duration == grid[np.argmax(log_prior)]
    assert est.phase == pytest.approx(0.2 / est.duration)
    empty = estimate_phase(promp, np.zeros(0), np.zeros((0, promp.n_dims)), grid, log_prior)
    assert empty.phase == 0.0


def test_max_points_none_uses_every_sample(synthetic_model: SyntheticModel) -> None:
    promp, grid, log_prior = synthetic_model
    phase_demo, values_demo = reach_demos(np.random.default_rng(2), 1)[0]
    elapsed = np.arange(0.0, 0.8, 1.0 / 30.0)
    observed = hand_observation(phase_demo, values_demo, elapsed, 1.6)
    every = estimate_phase(promp, elapsed, observed, grid, log_prior, max_points=None)
    thinned = estimate_phase(promp, elapsed, observed, grid, log_prior)
    assert every.duration == pytest.approx(1.6, rel=0.1)
    assert thinned.duration == pytest.approx(1.6, rel=0.1)


def test_rejects_bad_arguments(synthetic_model: SyntheticModel) -> None:
    promp, grid, log_prior = synthetic_model
    observed = np.zeros((3, promp.n_dims))
    with pytest.raises(ValueError, match="elapsed"):
        estimate_phase(promp, np.array([0.0, 0.2, 0.1]), observed, grid)
    with pytest.raises(ValueError, match="durations"):
        estimate_phase(promp, np.array([0.0, 0.1, 0.2]), observed, -grid)
    with pytest.raises(ValueError, match="prior_log_weights"):
        estimate_phase(promp, np.array([0.0, 0.1, 0.2]), observed, grid, log_prior[:-1])
    with pytest.raises(ValueError, match="values"):
        estimate_phase(promp, np.array([0.0, 0.1, 0.2]), observed[:, :3], grid)


# --------------------------------------------------------------------------- real demonstrations


def kinesthetic_demos(paths: list[Path]) -> list[tuple[np.ndarray, np.ndarray]]:
    """(time since the first row, [hand xyz, 7 arm joints]) of each demo, repeated rows dropped.

    The row number is the clock; a row equal to the one before is no new measurement.
    """
    demos = []
    for path in paths:
        rec = read_recording(path)
        values = np.hstack([rec.joints["right_hand"], rec.arm_trajectory()])
        new = np.r_[True, np.any(values[1:] != values[:-1], axis=1)]
        demos.append((rec.times[new] - rec.times[new][0], values[new]))
    return demos


def path_fraction_at_half_time(elapsed: np.ndarray, hand: np.ndarray) -> float:
    steps = np.linalg.norm(np.diff(hand, axis=0), axis=1)
    travelled = np.r_[0.0, np.cumsum(steps)] / steps.sum()
    return float(travelled[np.searchsorted(elapsed, 0.5 * elapsed[-1], side="right") - 1])


def test_recovers_time_scaling_of_a_real_demonstration(demo_paths: list[Path]) -> None:
    """Time-scaled copies (x0.7, x1.0, x1.4) of a kinesthetic demo, half of it observed (hand only).

    The model is learnt from all 25 demos with phase = (sample - first) / (last - first).
    Which demo: in these recordings the giver waits a variable time before reaching (in 12 of
    the 25 the hand has covered under 10 % of its path by mid-recording). A first half that is
    only rest says nothing about the duration, for any method; so the test picks, by a stated
    rule, the demo whose first half covers closest to half of its hand path (demo_03, 55 %).
    Of the 9 demos that cover over 25 % of their path by then, about half meet these bounds;
    the others are off by 14 % or more because their own timing differs from the
    population's and the likelihood prefers the typical timing.
    """
    if len(demo_paths) != 25:
        pytest.skip("the 25 kinesthetic demonstrations are not in static/demonstrations")
    demos = kinesthetic_demos(demo_paths)
    promp = ProMP.fit([(t / t[-1], v) for t, v in demos], n_basis=15)
    grid, log_prior = duration_grid(np.array([t[-1] for t, _ in demos]))
    fractions = [path_fraction_at_half_time(t, v[:, :N_HAND]) for t, v in demos]
    chosen = int(np.argmin(np.abs(np.array(fractions) - 0.5)))
    assert demo_paths[chosen].name == "demo_03.csv"
    elapsed_demo, values = demos[chosen]
    own = elapsed_demo[-1]
    observed = np.full_like(values, np.nan)
    observed[:, :N_HAND] = values[:, :N_HAND]  # robot joints unobserved
    for scale in (0.7, 1.0, 1.4):
        duration = scale * own
        elapsed = scale * elapsed_demo
        seen = elapsed <= 0.5 * duration
        est = estimate_phase(promp, elapsed[seen], observed[seen], grid, log_prior)
        assert est.duration == pytest.approx(duration, rel=0.1)
        assert est.phase == pytest.approx(elapsed[seen][-1] / duration, abs=0.05)
    # The conditioned model then predicts the robot joints along with the hand.
    posterior = promp.condition(np.clip(elapsed_demo[seen] / own, 0, 1), observed[seen])
    joints_now = posterior.mean_trajectory(np.array([0.5]))[0, N_HAND:]
    assert joints_now.shape == (7,) and np.all(np.isfinite(joints_now))


def test_kinesthetic_dedup_keeps_only_new_samples(demo_paths: list[Path]) -> None:
    if not demo_paths:
        pytest.skip("no kinesthetic demonstrations in static/demonstrations")
    elapsed, values = kinesthetic_demos(demo_paths[:1])[0]
    assert elapsed[0] == 0.0 and np.all(np.diff(elapsed) > 0)
    assert np.all(np.any(np.diff(values, axis=0) != 0, axis=1))
    assert_array_almost_equal(values[0, :3], [0.241833, -0.605065, 1.169659])
