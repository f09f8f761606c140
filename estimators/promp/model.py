"""Interaction ProMP: a Gaussian over the basis weights of every channel (Maeda et al. 2017).

Each channel (hand xyz, grasp points, robot joints) is a weighted sum of normalised Gaussian
basis functions of the phase; the weights of all channels are stacked channel-major,
``w = [w_dim0 (K), w_dim1 (K), ...]``, and one Gaussian ``N(mu_w, Sigma_w)`` over the stack
couples the channels, so observing the human channels predicts the robot channels.

Design
------
Learning (`ProMP.fit`)
    Per demonstration and channel, ridge regression of the weights on the basis,
    ``(Phi^T Phi / n + ridge I) w = Phi^T y / n``: the penalty is per sample, so it does not
    depend on how densely a demonstration was sampled. ``mu_w`` and ``Sigma_w`` are the mean
    and unbiased covariance of the per-demo weights. That covariance has rank ``M - 1`` at
    most, far below ``d K``, so ``prior_cov_floor`` is added to its diagonal (an independent
    prior variance per weight, in the channel's unit squared): positive definite for any
    number of demonstrations, near-duplicates included, and every posterior stays positive
    definite too. The noise variance per channel is the mean squared fit residual, floored
    at ``min_noise_var``.

Conditioning (`ProMP.condition`)
    Only the observed channels ``J`` enter: their weights ``w_J`` (``p = |J| K``) see the data,
    the others follow through ``Cov(w, w_J)``. Per set ``J`` the model caches, once, the
    Cholesky factor ``L`` of ``Sigma_JJ`` and ``G = Sigma[:, J] L^-T``. In whitened
    coordinates ``w_J = mu_J + L z`` with noise-scaled observations ``Z = R^-1/2 H_J L``:

    * weight (information) form, ``n_obs >= p``: factorise ``Q = I + Z^T Z`` (p x p,
      eigenvalues >= 1, so well conditioned; with every entry observed ``Z^T Z`` comes from
      the K x K Gram matrix ``Phi^T Phi``); mean ``mu + G Q^-1 Z^T e``, covariance
      ``(Sigma - G G^T) + E^T E`` with ``E = chol(Q)^-1 G^T``, a sum of two PSD terms;
    * observation (Woodbury) form, ``n_obs < p``: factorise ``N = I + Z Z^T``; mean
      ``mu + G Z^T N^-1 e``, covariance ``Sigma - Y^T Y`` with ``Y = chol(N)^-1 Z G^T``.

    Only Cholesky factors and triangular solves (LAPACK ``potrf`` / ``potrs`` / ``trtrs``
    through ``scipy.linalg.lapack``), never an inverse. A posterior keeps its covariance factored as
    ``base +/- F^T F`` (rank ``min(n_obs, p)``, F computed on first use) and forms the
    ``dK x dK`` matrix only when `ProMP.cov_weights` is read; `ProMP.trajectory` works from
    the factors. Per frame this costs the small factorisation and the mean update.
    Incremental (rank-one) updates would not help: the phase is re-estimated every frame,
    which moves every row of ``H``, so each frame is a fresh solve of bounded size.

Likelihood (`ProMP.log_likelihood`, used by `estimators.promp.phase`)
    ``log N(y | H mu, H Sigma H^T + R)`` over the observed entries, for k phase hypotheses at
    once, with the same choice of the smaller matrix: ``I + R^-1/2 H Sigma_JJ H^T R^-1/2``
    (built from ``Sigma_JJ`` blocks) or ``I + Z^T Z``. The log-determinant and the quadratic
    form come from one batched Cholesky of the matrix bordered by the residual: the last
    diagonal entry of ``chol([[A, b], [b^T, c]])`` is ``sqrt(c - b^T A^-1 b)``.

Speed notes (measured on the 2-core target): the likelihood's large temporaries live in a
per-thread workspace (fresh ones cost page faults every frame), and per-frame BLAS calls are
kept below OpenBLAS's multithreading sizes (see `SINGLE_THREAD_MACS`). Running the whole
process with ``OPENBLAS_NUM_THREADS=1`` (set before numpy and scipy load, it covers both of
their OpenBLAS copies) also removes the remaining stalls caused by other code's BLAS calls.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from estimators.promp.basis import GaussianBasis, check_noise_var, check_observation, spread_indices
from estimators.promp.factored_covariance import FactoredCovariance
from estimators.promp.factors import ObservedFactor
from estimators.promp.linalg import (
    cho_solve_lower,
    cholesky_lower,
    matmul_rows,
    pair_layout,
    readonly,
    solve_lower,
    symmetrised,
    trajectory_cov,
)
from estimators.promp.observation import Observation, ObservedEntries


class ProMP:
    """Multi-channel ProMP; weights stacked channel-major: w = [w_dim0 (K), w_dim1 (K), ...].

    Attributes:
        n_dims: number of channels d.
        basis: the basis functions (K = basis.n_basis per channel).
        mean_weights: array, shape (d K,).
        cov_weights: array, shape (d K, d K), symmetric positive definite.
        noise_var: observation noise variance per channel, shape (d,).

    Instances are immutable (arrays are read-only), so per-channel factorisations are cached.
    """

    def __init__(self, basis: GaussianBasis, mean_weights: np.ndarray, cov_weights: np.ndarray, noise_var: np.ndarray) -> None:
        mean = np.array(mean_weights, dtype=float)
        cov = np.array(cov_weights, dtype=float)
        nv = np.array(noise_var, dtype=float)
        k = basis.n_basis
        if nv.ndim != 1 or nv.size == 0:
            raise ValueError(f"noise_var: expected shape (n_dims,), got {nv.shape}")
        n = nv.size * k
        if mean.shape != (n,):
            raise ValueError(f"mean_weights: expected shape ({n},) for {nv.size} channels x {k} basis, got {mean.shape}")
        if cov.shape != (n, n):
            raise ValueError(f"cov_weights: expected shape ({n}, {n}), got {cov.shape}")
        if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(cov)) and np.all(np.isfinite(nv))):
            raise ValueError("ProMP parameters must be finite (NaN/inf found)")
        if np.any(nv <= 0.0):
            raise ValueError(f"noise_var: expected positive variances, got {nv}")
        if not np.allclose(cov, cov.T, rtol=1e-10, atol=1e-14):
            raise ValueError("cov_weights: expected a symmetric matrix")
        cov = symmetrised(cov)
        try:
            np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:
            raise ValueError("cov_weights: expected a positive definite matrix (raise prior_cov_floor)") from None
        self._init(basis, mean, cov, nv)

    def _init(self, basis: GaussianBasis, mean: np.ndarray, cov: np.ndarray | None, noise_var: np.ndarray) -> None:
        self.basis = basis
        self.mean_weights = readonly(mean)
        self.noise_var = readonly(noise_var)
        self._cov = None if cov is None else readonly(cov)
        self._pairs: np.ndarray | None = None  # cov_weights in the layout of pair_layout
        self._factored: FactoredCovariance | None = None  # a posterior's covariance until formed
        self._factors: dict[tuple[int, ...], ObservedFactor] = {}
        self._noise_checked: np.ndarray | None = None  # a read-only noise vector already validated

    @classmethod
    def posterior(cls, prior: ProMP, mean: np.ndarray, covariance: FactoredCovariance) -> ProMP:
        """A posterior of `prior` with mean weights `mean` (dK,) and a factored covariance.

        Built without `__init__`'s checks: conditioning produced both, and its covariance is
        positive definite by construction (a sum of two PSD terms, or the Woodbury form).
        """
        obj = cls.__new__(cls)
        obj._init(prior.basis, mean, None, prior.noise_var)
        obj._factored = covariance
        return obj

    def _noise_var_of(self, noise_var: np.ndarray | float | None) -> np.ndarray:
        """Validated noise variances (d,); a read-only array seen before is not checked again."""
        if noise_var is None:
            return self.noise_var
        if noise_var is self._noise_checked:
            return self._noise_checked
        nv = check_noise_var(noise_var, self.noise_var)
        if nv is noise_var and not nv.flags.writeable:
            self._noise_checked = nv
        return nv

    def _pair_layout(self) -> np.ndarray:
        if self._pairs is None:
            self._pairs = pair_layout(self.cov_weights, self.n_dims, self.n_basis)
        return self._pairs

    # ------------------------------------------------------------------ properties

    @property
    def n_dims(self) -> int:
        return int(self.noise_var.shape[0])

    @property
    def n_basis(self) -> int:
        return self.basis.n_basis

    @property
    def cov_weights(self) -> np.ndarray:
        """Weight covariance, shape (d K, d K) (formed on first access for a posterior)."""
        if self._cov is None:
            assert self._factored is not None  # a prior always has its dense covariance
            self._cov = self._factored.dense()
        return self._cov

    def __repr__(self) -> str:
        return f"ProMP(n_dims={self.n_dims}, n_basis={self.n_basis})"

    # ------------------------------------------------------------------ learning

    @classmethod
    def fit(
        cls,
        demos: Sequence[tuple[np.ndarray, np.ndarray]],
        n_basis: int = 15,
        ridge: float = 1e-6,
        min_noise_var: float = 1e-6,
        prior_cov_floor: float = 1e-6,
        width: float | None = None,
    ) -> ProMP:
        """Learn the weight distribution from demonstrations.

        Parameters
        ----------
        demos : list of (phase, values)
            phase : array, shape (n_i,), already normalised to [0, 1] by the caller.
            values : array, shape (n_i, d), finite.
        n_basis : int
            Basis functions per channel K.
        ridge : float
            Per-sample ridge penalty on the weights (see the module docstring).
        min_noise_var : float
            Floor of the per-channel noise variance.
        prior_cov_floor : float
            Added to the diagonal of the weight covariance (keeps it positive definite).
        width : float or None
            Basis width, see `GaussianBasis`.

        Returns
        -------
        promp : ProMP

        Raises
        ------
        ValueError
            If there is no demonstration, shapes disagree or values are not finite.
        """
        if len(demos) == 0:
            raise ValueError("demos: expected at least one (phase, values) demonstration, got none")
        for name, v in (("ridge", ridge), ("min_noise_var", min_noise_var), ("prior_cov_floor", prior_cov_floor)):
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name}: expected a positive number, got {v!r}")
        basis = GaussianBasis(n_basis, width)
        checked = [_check_demo(i, phase, values) for i, (phase, values) in enumerate(demos)]
        n_dims = checked[0][1].shape[1]
        for i, (_, values) in enumerate(checked):
            if values.shape[1] != n_dims:
                raise ValueError(f"demos[{i}]: expected {n_dims} channels like demos[0], got {values.shape[1]}")
        weights = np.empty((len(checked), n_dims * n_basis))
        sq_residual = np.zeros(n_dims)
        n_samples = 0
        for i, (phase, values) in enumerate(checked):
            w, res = _ridge_weights(basis(phase), values, ridge)
            weights[i] = w.T.ravel()  # channel-major
            sq_residual += np.sum(res**2, axis=0)
            n_samples += phase.shape[0]
        mean = weights.mean(axis=0)
        centred = weights - mean
        cov = centred.T @ centred / max(len(checked) - 1, 1)
        cov[np.diag_indices_from(cov)] += prior_cov_floor
        noise_var = np.maximum(sq_residual / n_samples, min_noise_var)
        return cls(basis, mean, symmetrised(cov), noise_var)

    # ------------------------------------------------------------------ trajectories

    def _weights_by_dim(self, w: np.ndarray) -> np.ndarray:
        return w.reshape(self.n_dims, self.n_basis)

    def mean_trajectory(self, phase: np.ndarray) -> np.ndarray:
        """Mean trajectory only (cheaper than `trajectory`).

        Args:
            phase: array, shape (n,).

        Returns:
            Array, shape (n, d).
        """
        return self.basis(np.asarray(phase, dtype=float)) @ self._weights_by_dim(self.mean_weights).T

    def trajectory(self, phase: np.ndarray, dims: Sequence[int] | np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Mean and covariance of the trajectory (the weights' uncertainty, without observation noise).

        Args:
            phase: array, shape (n,).
            dims: channels to return (all when None); fewer channels are cheaper.

        Returns:
            (mean, shape (n, d'), cov, shape (n, d', d')) with d' = len(dims) or d.
        """
        phi = self.basis(np.asarray(phase, dtype=float))
        sel = None if dims is None else np.asarray(dims, dtype=int)
        w = self._weights_by_dim(self.mean_weights)
        mean = phi @ (w if sel is None else w[sel]).T
        return mean, self.trajectory_cov_at(phi, sel)

    def trajectory_cov_at(self, phi: np.ndarray, sel: np.ndarray | None) -> np.ndarray:
        """`trajectory`'s covariance from basis rows phi (n, K), channels `sel` (all if None): shape (n, d', d').

        For callers that evaluate the same phases every frame and keep their basis rows.
        """
        if self._cov is not None or self._factored is None:
            return trajectory_cov(phi, self._pair_layout(), sel)
        return self._factored.trajectory_cov(phi, sel)

    # ------------------------------------------------------------------ conditioning

    def observed_factor(self, dims: tuple[int, ...]) -> ObservedFactor:
        fac = self._factors.get(dims)
        if fac is None:
            fac = ObservedFactor(self.cov_weights, self.mean_weights, dims, self.n_basis)
            self._factors[dims] = fac
        return fac

    def condition(
        self,
        phase: np.ndarray,
        values: np.ndarray,
        noise_var: np.ndarray | None = None,
        max_samples: int | None = None,
    ) -> ProMP:
        """Posterior ProMP given observed samples (closed-form Gaussian conditioning).

        Parameters
        ----------
        phase : array, shape (m,)
            Phase of each observed sample.
        values : array, shape (m, d)
            Observed values; NaN marks an unobserved channel (e.g. robot joints while only
            the hand is seen).
        noise_var : array, shape (d,), or float, optional
            Observation noise variance per channel; the model's `noise_var` by default.
        max_samples : int, optional
            Use at most this many samples, evenly spread, the newest always included.

        Returns
        -------
        posterior : ProMP
            Same basis and noise; the covariance is kept factored until `cov_weights` is read.
        """
        phase, values = check_observation(phase, values, self.n_dims)
        if phase.ndim != 1:
            raise ValueError(f"phase: expected shape (m,) for conditioning, got {phase.shape}")
        nv = self._noise_var_of(noise_var)
        if max_samples is not None and phase.shape[0] > max_samples:
            keep = spread_indices(phase.shape[0], max_samples)
            phase, values = phase[keep], values[keep]
        return self.condition_unchecked(phase, values, nv)

    def condition_unchecked(
        self, phase: np.ndarray, values: np.ndarray, nv: np.ndarray, dims: tuple[int, ...] | None = None
    ) -> ProMP:
        """`condition` without argument checks: phase (m,), values (m, d), noise variances (d,).

        `values` may be (m, len(dims)) of channels `dims` only (see `ObservedEntries.of`).
        For callers that build their arguments themselves every frame (`estimators.otp.dynamic_otp`).
        """
        obs = Observation.of(self, phase, values, nv, dims)
        if obs is None:
            return self
        fac, e = obs.factor, obs.e[0]
        n_obs, p = obs.n_obs, fac.idx.size
        if n_obs < p:
            # Observation (Woodbury) form: factorise N = I + Z Z^T.
            z = obs.whitened_z()[0]
            n_mat = z @ z.T
            n_mat[np.diag_indices(n_obs)] += 1.0
            c_n = cholesky_lower(n_mat)
            z_bar = z.T @ cho_solve_lower(c_n, e)

            def factor(gain_rhs: np.ndarray) -> np.ndarray:  # Y = chol(N)^-1 Z G^T; posterior = Sigma - Y^T Y
                return solve_lower(c_n, matmul_rows(z, gain_rhs))

            base, base_pairs, sign, zero = self.cov_weights, self._pair_layout, -1.0, frozenset[int]()
        else:
            # Weight (information) form: factorise Q = I + Z^T Z.
            ztz, zte = obs.information()
            ztz[np.diag_indices(p)] += 1.0
            c_q = cholesky_lower(ztz)
            z_bar = cho_solve_lower(c_q, zte)

            def factor(gain_rhs: np.ndarray) -> np.ndarray:  # E = chol(Q)^-1 G^T; posterior = (Sigma - G G^T) + E^T E
                return solve_lower(c_q, gain_rhs)

            base, base_pairs, sign, zero = fac.base(), fac.base_pairs, 1.0, frozenset(fac.dims)
        mean = self.mean_weights + fac.gain @ z_bar
        covariance = FactoredCovariance(base, base_pairs, sign, factor, fac.gain, zero, self.n_dims, self.n_basis)
        return ProMP.posterior(self, mean, covariance)

    def log_likelihood(self, phase: np.ndarray, values: np.ndarray, noise_var: np.ndarray | None = None) -> np.ndarray:
        """Log marginal likelihood of observed samples, for one or many phase hypotheses.

        ``log N(y | H mu_w, H Sigma_w H^T + R)`` over the observed entries only.

        Parameters
        ----------
        phase : array, shape (m,) or (k, m)
            Phases of the samples; each row is one hypothesis (e.g. one time scaling).
        values : array, shape (m, d)
            NaN marks unobserved channels.
        noise_var : array, shape (d,), optional
            Observation noise; the model's by default.

        Returns
        -------
        log_likelihood : array, shape () or (k,)
        """
        phase, values = check_observation(phase, values, self.n_dims)
        nv = self._noise_var_of(noise_var)
        phases = np.atleast_2d(phase)
        fn = self.likelihood_function(values, nv)
        ll = np.zeros(phases.shape[0]) if fn is None else fn(phases)
        return ll[0] if phase.ndim == 1 else ll

    def likelihood_function(
        self, values: np.ndarray, noise_var: np.ndarray, dims: tuple[int, ...] | None = None
    ) -> Callable[[np.ndarray], np.ndarray] | None:
        """The log likelihood of checked `values` as a function of phases (k, m) -> (k,).

        `values`: shape (m, d), or (m, len(dims)) of channels `dims` (see `ObservedEntries.of`).
        What depends only on which entries are observed is set up once, so a search can
        score its candidates in several batches (`estimators.promp.phase`). None when nothing is observed.
        """
        entries = ObservedEntries.of(self, values, noise_var, dims)
        if entries is None:
            return None
        return lambda phases: Observation.at(entries, np.atleast_2d(phases)).log_likelihood()

    # ------------------------------------------------------------------ storage

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Plain arrays for NPZ storage (no pickle): see `from_arrays`."""
        return {
            "n_basis": np.array(self.n_basis, dtype=np.int64),
            "width": np.array(np.nan if self.basis.width is None else self.basis.width, dtype=float),
            "mean_weights": np.array(self.mean_weights),
            "cov_weights": np.array(self.cov_weights),
            "noise_var": np.array(self.noise_var),
        }

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> ProMP:
        """Inverse of `to_arrays` (also accepts an open ``np.load`` NPZ file).

        Raises:
            ValueError: if a key is missing or a shape does not fit.
        """
        missing = [k for k in ("n_basis", "width", "mean_weights", "cov_weights", "noise_var") if k not in arrays]
        if missing:
            raise ValueError(f"ProMP arrays: missing {', '.join(missing)} (expected the keys written by to_arrays)")
        width = float(np.asarray(arrays["width"]))
        basis = GaussianBasis(int(np.asarray(arrays["n_basis"])), None if math.isnan(width) else width)
        return cls(basis, arrays["mean_weights"], arrays["cov_weights"], arrays["noise_var"])


# --------------------------------------------------------------------------- helpers


def _check_demo(i: int, phase: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    phase = np.asarray(phase, dtype=float)
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        values = values[:, None]
    if phase.ndim != 1 or values.ndim != 2 or values.shape[0] != phase.shape[0] or phase.shape[0] == 0:
        raise ValueError(f"demos[{i}]: expected phase (n,) and values (n, d) with n >= 1, got {phase.shape} and {values.shape}")
    if not (np.all(np.isfinite(phase)) and np.all(np.isfinite(values))):
        raise ValueError(f"demos[{i}]: expected finite phase and values (NaN/inf found)")
    return phase, values


def _ridge_weights(phi: np.ndarray, values: np.ndarray, ridge: float) -> tuple[np.ndarray, np.ndarray]:
    """Ridge regression of every channel on the same basis.

    Args:
        phi: shape (n, K).
        values: shape (n, d).

    Returns:
        (weights, shape (K, d), residuals, shape (n, d)).
    """
    n, k = phi.shape
    gram = phi.T @ phi / n + ridge * np.eye(k)
    w = cho_solve_lower(cholesky_lower(gram), phi.T @ values / n)
    return w, values - phi @ w


__all__ = ["ProMP"]
