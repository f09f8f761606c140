"""Tests of the Interaction ProMP: fitting, closed-form conditioning, likelihood, storage."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_array_almost_equal, assert_array_equal
from scipy.stats import multivariate_normal

from estimators.promp import GaussianBasis, ProMP, spread_indices


def min_jerk(s: np.ndarray) -> np.ndarray:
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def synthetic_demos(
    rng: np.random.Generator, n_demos: int, n_dims: int, n_samples: int = 80
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Smooth reach-like curves: start + amplitude * min-jerk + a small bump, irregular phases."""
    demos = []
    for _ in range(n_demos):
        phase = np.sort(np.r_[0.0, rng.uniform(0.0, 1.0, n_samples - 2), 1.0])
        start, amp, bump = rng.normal(0.0, 0.3, (3, n_dims))
        values = start + amp * min_jerk(phase)[:, None] + 0.1 * bump * np.sin(np.pi * phase)[:, None] ** 2
        demos.append((phase, values))
    return demos


def random_promp(rng: np.random.Generator, n_dims: int, n_basis: int) -> ProMP:
    n = n_dims * n_basis
    a = rng.normal(size=(n, n))
    cov = a @ a.T / n + 0.01 * np.eye(n)
    return ProMP(GaussianBasis(n_basis), rng.normal(size=n), cov, rng.uniform(0.01, 0.05, n_dims))


def joint_gaussian_posterior(
    promp: ProMP, phase: np.ndarray, values: np.ndarray, noise_var: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Textbook conditioning of the joint Gaussian of (w, y), built entry by entry.

    Returns:
        (posterior mean, posterior cov, marginal mean of y, marginal cov of y).
    """
    k, d = promp.n_basis, promp.n_dims
    phi = promp.basis(phase)
    rows, y, r = [], [], []
    for t in range(phase.shape[0]):
        for j in range(d):
            if not np.isnan(values[t, j]):
                h = np.zeros(d * k)
                h[j * k : (j + 1) * k] = phi[t]
                rows.append(h)
                y.append(values[t, j])
                r.append(noise_var[j])
    h, y = np.array(rows), np.array(y)
    mu, sigma = promp.mean_weights, promp.cov_weights
    s_yy = h @ sigma @ h.T + np.diag(r)
    s_wy = sigma @ h.T
    gain = s_wy @ np.linalg.inv(s_yy)
    return mu + gain @ (y - h @ mu), sigma - gain @ s_wy.T, h @ mu, s_yy


# --------------------------------------------------------------------------- basis


def test_basis_rows_are_normalised_and_clipped() -> None:
    basis = GaussianBasis(15)
    phase = np.linspace(-0.5, 1.5, 41)
    act = basis(phase)
    assert act.shape == (41, 15)
    assert_array_almost_equal(act.sum(axis=1), np.ones(41))
    assert np.all(act >= 0.0)
    assert_array_equal(basis(np.array([-0.3])), basis(np.array([0.0])))
    assert_array_equal(basis(np.array([1.7])), basis(np.array([1.0])))
    assert basis(np.zeros((4, 3))).shape == (4, 3, 15)


def test_basis_narrow_width_does_not_underflow() -> None:
    act = GaussianBasis(15, width=1e-4)(np.array([0.0, 0.033, 0.5, 1.0]))
    assert np.all(np.isfinite(act))
    assert_array_almost_equal(act.sum(axis=1), np.ones(4))


def test_basis_rejects_bad_parameters() -> None:
    with pytest.raises(ValueError, match="n_basis"):
        GaussianBasis(1)
    with pytest.raises(ValueError, match="width"):
        GaussianBasis(10, width=0.0)


def test_spread_indices_keep_first_and_last() -> None:
    assert_array_equal(spread_indices(5, 10), np.arange(5))
    for n in (7, 20, 61, 100):
        idx = spread_indices(n, 6)
        assert idx.size == 6 and idx[0] == 0 and idx[-1] == n - 1 and np.all(np.diff(idx) > 0)


# --------------------------------------------------------------------------- fitting


def test_fit_reproduces_smooth_curves() -> None:
    rng = np.random.default_rng(0)
    demos = synthetic_demos(rng, n_demos=6, n_dims=4)
    promp = ProMP.fit(demos, n_basis=15)
    assert promp.n_dims == 4 and promp.mean_weights.shape == (60,) and promp.cov_weights.shape == (60, 60)
    # Every demo's curves are linear in its parameters, so the mean curve is the mean of the curves.
    phase = np.linspace(0.0, 1.0, 200)
    mean, _ = promp.trajectory(phase)
    starts = np.mean([v[0] for _, v in demos], axis=0)
    assert_array_almost_equal(mean[0], starts, decimal=3)
    # Conditioning on a whole demo (small noise) gives that demo back.
    for phase_i, values_i in demos:
        fitted = promp.condition(phase_i, values_i, noise_var=1e-8).mean_trajectory(phase_i)
        rms = np.sqrt(np.mean((fitted - values_i) ** 2))
        assert rms < 1e-3
    assert np.all(promp.noise_var < 1e-5)


def test_fit_mean_and_cov_are_those_of_the_per_demo_weights() -> None:
    rng = np.random.default_rng(1)
    demos = synthetic_demos(rng, n_demos=5, n_dims=2)
    promp = ProMP.fit(demos, n_basis=10, prior_cov_floor=1e-4)
    basis = GaussianBasis(10)
    w = []
    for phase, values in demos:
        phi = basis(phase)
        gram = phi.T @ phi / len(phase) + 1e-6 * np.eye(10)
        w.append(np.linalg.solve(gram, phi.T @ values / len(phase)).T.ravel())
    w = np.array(w)
    assert_array_almost_equal(promp.mean_weights, w.mean(axis=0), decimal=8)
    assert_array_almost_equal(promp.cov_weights, np.cov(w, rowvar=False) + 1e-4 * np.eye(20), decimal=8)


def test_fit_rejects_inconsistent_demos() -> None:
    with pytest.raises(ValueError, match="at least one"):
        ProMP.fit([])
    with pytest.raises(ValueError, match="channels"):
        ProMP.fit([(np.linspace(0, 1, 5), np.zeros((5, 2))), (np.linspace(0, 1, 5), np.zeros((5, 3)))])
    with pytest.raises(ValueError, match="finite"):
        ProMP.fit([(np.linspace(0, 1, 3), np.array([[0.0], [np.nan], [1.0]]))])


def test_single_demo_fit_is_positive_definite() -> None:
    promp = ProMP.fit(synthetic_demos(np.random.default_rng(2), n_demos=1, n_dims=3))
    np.linalg.cholesky(promp.cov_weights)


# --------------------------------------------------------------------------- conditioning


@pytest.mark.parametrize("n_samples", [3, 12])  # observation form (< 18 entries) and weight form (> 18)
@pytest.mark.parametrize("missing_entry", [False, True])
def test_condition_equals_joint_gaussian(n_samples: int, missing_entry: bool) -> None:
    rng = np.random.default_rng(3)
    promp = random_promp(rng, n_dims=4, n_basis=6)
    phase = np.sort(rng.uniform(0.0, 1.0, n_samples))
    values = rng.normal(size=(n_samples, 4))
    values[:, 3] = np.nan  # an unobserved channel (robot joint)
    if missing_entry:
        values[0, 1] = np.nan  # and one missing entry of an observed channel
    post = promp.condition(phase, values)
    mean, cov, _, _ = joint_gaussian_posterior(promp, phase, values, promp.noise_var)
    assert_array_almost_equal(post.mean_weights, mean, decimal=8)
    assert_array_almost_equal(post.cov_weights, cov, decimal=8)


def test_condition_with_explicit_noise_equals_joint_gaussian() -> None:
    rng = np.random.default_rng(4)
    promp = random_promp(rng, n_dims=3, n_basis=5)
    phase = np.linspace(0.1, 0.6, 4)
    values = rng.normal(size=(4, 3))
    values[:, 2] = np.nan
    noise = np.array([0.2, 0.001, 0.5])
    post = promp.condition(phase, values, noise_var=noise)
    mean, cov, _, _ = joint_gaussian_posterior(promp, phase, values, noise)
    assert_array_almost_equal(post.mean_weights, mean, decimal=8)
    assert_array_almost_equal(post.cov_weights, cov, decimal=8)


def test_condition_without_observation_returns_the_prior() -> None:
    promp = random_promp(np.random.default_rng(5), n_dims=2, n_basis=4)
    assert promp.condition(np.array([0.2, 0.4]), np.full((2, 2), np.nan)) is promp


def test_posterior_trajectory_from_factors_equals_full_covariance() -> None:
    rng = np.random.default_rng(6)
    promp = random_promp(rng, n_dims=5, n_basis=6)
    phase_eval = np.linspace(0.0, 1.0, 9)
    for n_samples in (2, 20):  # both factored forms
        values = rng.normal(size=(n_samples, 5))
        values[:, 3:] = np.nan
        phase = np.linspace(0.0, 0.5, n_samples)
        factored = promp.condition(phase, values)
        mean, cov = factored.trajectory(phase_eval)  # before cov_weights is ever formed
        full = ProMP(factored.basis, factored.mean_weights, factored.cov_weights, factored.noise_var)
        mean_full, cov_full = full.trajectory(phase_eval)
        assert_array_almost_equal(mean, mean_full, decimal=12)
        assert_array_almost_equal(cov, cov_full, decimal=12)
        sub_mean, sub_cov = promp.condition(phase, values).trajectory(phase_eval, dims=[4, 0])
        assert_array_almost_equal(sub_mean, mean_full[:, [4, 0]], decimal=12)
        assert_array_almost_equal(sub_cov, cov_full[:, [4, 0]][:, :, [4, 0]], decimal=12)


def test_posterior_covariance_at_a_few_phases_equals_full_covariance() -> None:
    """Fewer phases than basis functions: the gain is projected before the solve (the engine's OTP covariance)."""
    rng = np.random.default_rng(16)
    promp = random_promp(rng, n_dims=5, n_basis=6)
    for n_samples in (2, 20):  # observation and weight form
        values = rng.normal(size=(n_samples, 5))
        values[:, 3:] = np.nan
        phase = np.linspace(0.0, 0.5, n_samples)
        post = promp.condition(phase, values)
        full = ProMP(post.basis, post.mean_weights, post.cov_weights, post.noise_var)
        for phase_eval, dims in ((np.array([1.0]), [0, 1, 2]), (np.array([0.2, 0.9]), [4, 1]), (np.array([0.6]), None)):
            _, cov = promp.condition(phase, values).trajectory(phase_eval, dims=dims)
            _, cov_full = full.trajectory(phase_eval, dims=dims)
            assert_array_almost_equal(cov, cov_full, decimal=12)


def test_channels_given_explicitly_match_the_nan_layout() -> None:
    """The engine passes only the observed channels and their indices: same posterior and likelihood."""
    rng = np.random.default_rng(17)
    promp = random_promp(rng, n_dims=5, n_basis=6)
    for n_samples, missing in ((3, False), (12, False), (12, True)):
        values = np.full((n_samples, 5), np.nan)
        values[:, [1, 2]] = rng.normal(size=(n_samples, 2))
        if missing:
            values[4, 2] = np.nan
        phase = np.sort(rng.uniform(0.0, 1.0, n_samples))
        nv = promp.noise_var
        by_nan = promp.condition_unchecked(phase, values, nv)
        by_dims = promp.condition_unchecked(phase, values[:, [1, 2]], nv, dims=(1, 2))
        assert_array_almost_equal(by_dims.mean_weights, by_nan.mean_weights, decimal=12)
        assert_array_almost_equal(by_dims.cov_weights, by_nan.cov_weights, decimal=12)
        phases = np.sort(rng.uniform(0.0, 1.2, (4, n_samples)), axis=1)
        ll_dims = promp.likelihood_function(values[:, [1, 2]], nv, dims=(1, 2))
        ll_nan = promp.likelihood_function(values, nv)
        assert ll_dims is not None and ll_nan is not None
        assert_array_almost_equal(ll_dims(phases), ll_nan(phases), decimal=10)
    assert promp.likelihood_function(np.full((3, 2), np.nan), promp.noise_var, dims=(1, 2)) is None


def test_batched_cholesky_matches_numpy_and_reports_a_bad_matrix() -> None:
    from estimators.promp.linalg import batched_cholesky_lower as _batched_cholesky_lower

    rng = np.random.default_rng(18)
    a = rng.normal(size=(7, 9, 12))
    spd = a @ a.transpose(0, 2, 1) + np.eye(9)
    assert_array_almost_equal(_batched_cholesky_lower(spd), np.linalg.cholesky(spd), decimal=12)
    bad = spd.copy()
    bad[3] = -np.eye(9)
    with pytest.raises(np.linalg.LinAlgError):
        _batched_cholesky_lower(bad)


def test_trajectory_covariance_is_phi_sigma_phi() -> None:
    rng = np.random.default_rng(7)
    promp = random_promp(rng, n_dims=3, n_basis=5)
    phase = np.array([0.0, 0.37, 1.0])
    mean, cov = promp.trajectory(phase)
    phi = promp.basis(phase)
    for t in range(3):
        h = np.kron(np.eye(3), phi[t])  # (d, dK) channel-major
        assert_array_almost_equal(mean[t], h @ promp.mean_weights, decimal=12)
        assert_array_almost_equal(cov[t], h @ promp.cov_weights @ h.T, decimal=12)
    assert_array_almost_equal(promp.mean_trajectory(phase), mean, decimal=12)


def assert_spd(cov: np.ndarray) -> None:
    assert_array_almost_equal(cov, cov.T, decimal=14)
    np.linalg.cholesky(cov)  # raises LinAlgError if not positive definite
    assert np.linalg.eigvalsh(cov).min() > 0.0


@pytest.mark.parametrize("near_duplicates", [False, True])
def test_posterior_stays_spd_with_few_demos(near_duplicates: bool) -> None:
    rng = np.random.default_rng(8)
    demos = synthetic_demos(rng, n_demos=3, n_dims=16)
    if near_duplicates:
        demos = [(demos[0][0], demos[0][1] + 1e-9 * rng.normal(size=demos[0][1].shape)) for _ in range(3)]
    promp = ProMP.fit(demos, n_basis=15)
    assert_spd(promp.cov_weights)
    phase, values = demos[1]
    observed = np.full_like(values, np.nan)
    observed[:, :3] = values[:, :3]  # hand only
    for n in (5, 40, 80):  # observation form and weight form
        post = promp.condition(phase[:n], observed[:n])
        assert_spd(post.cov_weights)
        _, traj_cov = post.trajectory(np.linspace(0.0, 1.0, 11))
        assert np.all(np.linalg.eigvalsh(traj_cov) > -1e-12)
    # Conditioning again on the posterior (chained) stays SPD too.
    twice = promp.condition(phase[:20], observed[:20]).condition(phase[20:40], observed[20:40])
    assert_spd(twice.cov_weights)
    once = promp.condition(phase[:40], observed[:40])
    assert_array_almost_equal(twice.mean_weights, once.mean_weights, decimal=6)


def test_constructor_rejects_bad_parameters() -> None:
    basis = GaussianBasis(3)
    with pytest.raises(ValueError, match="mean_weights"):
        ProMP(basis, np.zeros(5), np.eye(6), np.ones(2))
    with pytest.raises(ValueError, match="positive definite"):
        ProMP(basis, np.zeros(6), np.zeros((6, 6)), np.ones(2))
    with pytest.raises(ValueError, match="noise_var"):
        ProMP(basis, np.zeros(6), np.eye(6), np.array([1.0, 0.0]))
    promp = ProMP(basis, np.zeros(6), np.eye(6), np.ones(2))
    with pytest.raises(ValueError, match="values"):
        promp.condition(np.array([0.5]), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="noise_var"):
        promp.condition(np.array([0.5]), np.zeros((1, 2)), noise_var=np.array([1.0, -1.0]))


# --------------------------------------------------------------------------- likelihood


@pytest.mark.parametrize("n_samples", [3, 12])
def test_log_likelihood_equals_joint_gaussian(n_samples: int) -> None:
    rng = np.random.default_rng(9)
    promp = random_promp(rng, n_dims=4, n_basis=6)
    values = rng.normal(size=(n_samples, 4))
    values[:, 2] = np.nan
    values[-1, 0] = np.nan
    phases = np.sort(rng.uniform(0.0, 1.2, (5, n_samples)), axis=1)  # 5 hypotheses, some past 1
    ll = promp.log_likelihood(phases, values)
    assert ll.shape == (5,)
    for i in range(5):
        _, _, mean_y, cov_y = joint_gaussian_posterior(promp, np.clip(phases[i], 0, 1), values, promp.noise_var)
        observed = values[~np.isnan(values)]
        assert ll[i] == pytest.approx(multivariate_normal(mean_y, cov_y).logpdf(observed), abs=1e-8)
    assert promp.log_likelihood(phases[0], values) == pytest.approx(ll[0], abs=1e-10)


# --------------------------------------------------------------------------- movement_primitives


def test_condition_matches_movement_primitives() -> None:
    """Same basis and weights as movement_primitives' ProMP, conditioned at one time step.

    movement_primitives' `ProMP` uses centres linspace(0, 1, K) and normalised Gaussians of
    variance h = -1 / (8 K^2 ln 0.7); `GaussianBasis(K, width=sqrt(h))` is the same basis. Its
    `condition_position` observes every channel at a single phase with a given covariance,
    which is our `condition` with one sample, no NaN, and `noise_var` = the diagonal of that
    covariance (movement_primitives also accepts a full covariance; we do not, so the
    comparison uses a diagonal one). Partial observations (NaN channels) and several samples
    have no counterpart there: those are covered by the joint-Gaussian tests above.
    """
    movement_primitives = pytest.importorskip("movement_primitives.promp")
    rng = np.random.default_rng(10)
    n_dims, k = 3, 8
    theirs = movement_primitives.ProMP(n_dims=n_dims, n_weights_per_dim=k)
    width = np.sqrt(-1.0 / (8.0 * k**2 * np.log(0.7)))
    ours = ProMP.fit(synthetic_demos(rng, n_demos=12, n_dims=n_dims), n_basis=k, width=width, prior_cov_floor=1e-4)
    theirs.from_weight_distribution(ours.mean_weights.copy(), ours.cov_weights.copy())

    t = 0.4
    assert_array_almost_equal(ours.basis(np.array([t]))[0], theirs._rbfs_1d_point(t), decimal=12)
    y = np.array([0.1, -0.2, 0.3])
    noise = np.array([1e-3, 2e-3, 5e-4])
    their_post = theirs.condition_position(y, y_cov=np.diag(noise), t=t)
    our_post = ours.condition(np.array([t]), y[None, :], noise_var=noise)
    assert_array_almost_equal(our_post.mean_weights, their_post.weight_mean, decimal=6)
    assert_array_almost_equal(our_post.cov_weights, their_post.weight_cov, decimal=6)

    steps = np.linspace(0.0, 1.0, 21)
    mean, cov = our_post.trajectory(steps)
    assert_array_almost_equal(mean, their_post.mean_trajectory(steps.copy()), decimal=6)
    var = np.diagonal(cov, axis1=1, axis2=2)
    assert_array_almost_equal(var, their_post.var_trajectory(steps.copy()), decimal=6)


# --------------------------------------------------------------------------- storage


def test_arrays_round_trip_through_npz(tmp_path: Path) -> None:
    rng = np.random.default_rng(11)
    promp = ProMP.fit(synthetic_demos(rng, n_demos=4, n_dims=3), n_basis=7, width=0.2)
    post = promp.condition(np.array([0.1, 0.2]), np.array([[0.0, np.nan, 1.0], [0.1, np.nan, 1.1]]))
    for model in (promp, post):
        path = tmp_path / "model.npz"
        np.savez(path, **model.to_arrays())
        with np.load(path, allow_pickle=False) as data:
            back = ProMP.from_arrays(data)
        assert back.basis == model.basis
        assert_array_equal(back.mean_weights, model.mean_weights)
        assert_array_equal(back.cov_weights, model.cov_weights)
        assert_array_equal(back.noise_var, model.noise_var)
    default_width = ProMP.from_arrays(ProMP.fit(synthetic_demos(rng, 2, 1), n_basis=5).to_arrays())
    assert default_width.basis == GaussianBasis(5)
    with pytest.raises(ValueError, match="missing"):
        ProMP.from_arrays({"n_basis": np.array(3)})
