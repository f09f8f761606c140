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

Likelihood (`ProMP.log_likelihood`, used by `estimators.phase`)
    ``log N(y | H mu, H Sigma H^T + R)`` over the observed entries, for k phase hypotheses at
    once, with the same choice of the smaller matrix: ``I + R^-1/2 H Sigma_JJ H^T R^-1/2``
    (built from ``Sigma_JJ`` blocks) or ``I + Z^T Z``. The log-determinant and the quadratic
    form come from one batched Cholesky of the matrix bordered by the residual: the last
    diagonal entry of ``chol([[A, b], [b^T, c]])`` is ``sqrt(c - b^T A^-1 b)``.

Speed notes (measured on the 2-core target): the likelihood's large temporaries live in a
per-thread workspace (fresh ones cost page faults every frame), and per-frame BLAS calls are
kept below OpenBLAS's multithreading sizes (see `_SINGLE_THREAD_MACS`). Running the whole
process with ``OPENBLAS_NUM_THREADS=1`` (set before numpy and scipy load, it covers both of
their OpenBLAS copies) also removes the remaining stalls caused by other code's BLAS calls.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import lapack, solve_triangular

_LOG_2PI = math.log(2.0 * math.pi)
# OpenBLAS (numpy's and scipy's copies) runs a product on several threads from about 2.6e5
# multiply-adds, a triangular solve from about 64 right-hand sides. On a 2-core machine with
# the other core busy, waking those threads stalled calls for 8 ms at the median (against
# 0.1 ms on one thread), so per-frame products and solves are split below those sizes.
_SINGLE_THREAD_MACS = 250_000
_SINGLE_THREAD_RHS = 48
# Noise vectors whose whitened factors `_ObservedFactor` keeps at once.
_MAX_NOISE_VECTORS = 4


def _matmul_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` for 2-D arrays, in row blocks small enough for one BLAS thread."""
    rows = max(1, _SINGLE_THREAD_MACS // max(1, a.shape[1] * b.shape[1]))
    if rows >= a.shape[0]:
        return a @ b
    out = np.empty((a.shape[0], b.shape[1]))
    for start in range(0, a.shape[0], rows):
        np.matmul(a[start : start + rows], b, out=out[start : start + rows])
    return out


def _solve_lower(lower: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``lower^-1 rhs`` for a lower-triangular factor, in column blocks for one BLAS thread.

    LAPACK's ``trtrs`` directly (what ``scipy.linalg.solve_triangular`` calls, without its
    argument checks: those cost more than the solve at these sizes).
    """
    if rhs.shape[1] <= _SINGLE_THREAD_RHS:
        return lapack.dtrtrs(lower, rhs, lower=1)[0]
    out = np.empty(rhs.shape)
    for start in range(0, rhs.shape[1], _SINGLE_THREAD_RHS):
        block = slice(start, start + _SINGLE_THREAD_RHS)
        out[:, block] = lapack.dtrtrs(lower, rhs[:, block], lower=1)[0]
    return out


def _cholesky_lower(a: np.ndarray) -> np.ndarray:
    """Lower Cholesky factor of a symmetric positive definite matrix (upper triangle not cleared).

    LAPACK's ``potrf``, as ``scipy.linalg.cho_factor(a, lower=True)`` computes it.

    Raises:
        numpy.linalg.LinAlgError: if `a` is not positive definite.
    """
    c, info = lapack.dpotrf(a, lower=1, clean=0)
    if info != 0:
        raise np.linalg.LinAlgError(f"{info}-th leading minor not positive definite")
    return c


try:
    # numpy's batched Cholesky kernel itself: `np.linalg.cholesky`'s argument checks and error
    # state cost as much as factorising the phase search's 15 small matrices.
    from numpy.linalg import _umath_linalg

    _CHOLESKY_LO = _umath_linalg.cholesky_lo
except (ImportError, AttributeError):  # a numpy without it: the public function
    _CHOLESKY_LO = None


def _batched_cholesky_lower(a: np.ndarray) -> np.ndarray:
    """Lower Cholesky factors of a stack of symmetric positive definite matrices, shape (k, n, n).

    Raises:
        numpy.linalg.LinAlgError: if one is not positive definite.
    """
    if _CHOLESKY_LO is not None:
        with np.errstate(invalid="ignore"):  # a failure is reported below, not as a warning
            chol = _CHOLESKY_LO(a, signature="d->d")
        if math.isfinite(float(chol.reshape(a.shape[0], -1)[:, :: a.shape[1] + 1].sum())):
            return chol
        # The kernel marks a failed factor with NaN: the public function names the error.
    return np.linalg.cholesky(a)


def _cho_solve_lower(chol: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``A^-1 rhs`` from the lower factor of `_cholesky_lower` (LAPACK ``potrs``, as ``cho_solve``)."""
    return lapack.dpotrs(chol, rhs, lower=1)[0]


class _Workspace(threading.local):
    """Per-thread scratch arrays, reused from frame to frame.

    The batched likelihood needs a few temporaries of some hundred kB; allocated afresh each
    call they come from new pages (glibc maps blocks that large and trims them on free) and
    the page faults made it up to twice as slow in measurements. Thread-local, so concurrent
    callers never share a buffer.
    """

    def __init__(self) -> None:
        self.arrays: dict[str, np.ndarray] = {}

    def get(self, name: str, shape: tuple[int, ...]) -> np.ndarray:
        a = self.arrays.get(name)
        if a is None or a.shape != shape:
            a = np.empty(shape)
            self.arrays[name] = a
        return a


_WORKSPACE = _Workspace()


# --------------------------------------------------------------------------- basis


@dataclass(frozen=True)
class GaussianBasis:
    """Normalised Gaussian basis functions with centres evenly spread over the phase [0, 1].

    Attributes:
        n_basis: number of basis functions K (at least 2).
        width: standard deviation of each Gaussian in phase units; None means the centre
            spacing ``1 / (K - 1)``, wide enough for smooth fits with little ringing.
    """

    n_basis: int = 15
    width: float | None = None
    _centers: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if isinstance(self.n_basis, bool) or not isinstance(self.n_basis, (int, np.integer)) or self.n_basis < 2:
            raise ValueError(f"n_basis: expected an integer >= 2, got {self.n_basis!r}")
        if self.width is not None and not (math.isfinite(self.width) and self.width > 0.0):
            raise ValueError(f"width: expected a positive finite phase width or None, got {self.width!r}")
        object.__setattr__(self, "_centers", _readonly(np.linspace(0.0, 1.0, self.n_basis)))  # evaluated every frame

    @property
    def centers(self) -> np.ndarray:
        """Centres of the basis functions, shape (K,), from 0 to 1."""
        return self._centers

    @property
    def sigma(self) -> float:
        """The width actually used (phase units)."""
        return float(self.width) if self.width is not None else 1.0 / (self.n_basis - 1)

    def __call__(self, phase: np.ndarray) -> np.ndarray:
        """Basis activations.

        Args:
            phase: array, shape (...,); clipped to [0, 1] (the model holds its end values
                outside the demonstrated range rather than extrapolating).

        Returns:
            Array, shape (..., K), each row non-negative and summing to 1.
        """
        p = np.minimum(np.maximum(np.asarray(phase, dtype=float), 0.0), 1.0)  # np.clip's wrapper costs more
        act = p[..., None] - self._centers
        np.square(act, out=act)
        sigma = self.sigma
        if sigma < 0.05 / (self.n_basis - 1):
            # Very narrow bases would underflow to 0/0 between centres: shift by the row minimum.
            act -= act.min(axis=-1, keepdims=True)
        act *= -0.5 / sigma**2
        np.exp(act, out=act)
        act /= act.sum(axis=-1, keepdims=True)
        return act


# --------------------------------------------------------------------------- checks


def check_observation(phase: np.ndarray, values: np.ndarray, n_dims: int) -> tuple[np.ndarray, np.ndarray]:
    """Validate an observation for conditioning or the likelihood.

    Args:
        phase: array, shape (m,) or (k, m) (k phase hypotheses of the same samples).
        values: array, shape (m, n_dims); NaN marks an unobserved channel of a sample.
        n_dims: channels of the model.

    Returns:
        (phase as float array, values as float array).

    Raises:
        ValueError: naming what is wrong and what was expected.
    """
    phase = np.asarray(phase, dtype=float)
    values = np.asarray(values, dtype=float)
    if values.ndim != 2 or values.shape[1] != n_dims:
        raise ValueError(f"values: expected shape (m, {n_dims}) with NaN for unobserved channels, got {values.shape}")
    m = values.shape[0]
    if phase.ndim not in (1, 2) or phase.shape[-1] != m:
        raise ValueError(f"phase: expected shape ({m},) or (k, {m}) to match values {values.shape}, got {phase.shape}")
    if not np.isfinite(phase.sum()):
        raise ValueError("phase: expected finite numbers (NaN/inf found)")
    if np.isinf(values).any():
        raise ValueError("values: expected finite numbers or NaN for unobserved, found inf")
    return phase, values


def _check_noise_var(noise_var: np.ndarray | None, default: np.ndarray) -> np.ndarray:
    if noise_var is None:
        return default
    nv = np.asarray(noise_var, dtype=float)
    if nv.shape == ():
        nv = np.full(default.shape, float(nv))
    if nv.shape != default.shape or not np.all(np.isfinite(nv)) or np.any(nv <= 0.0):
        raise ValueError(f"noise_var: expected positive finite variances, shape {default.shape}, got {noise_var!r}")
    return nv


def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def _symmetrised(a: np.ndarray) -> np.ndarray:
    return 0.5 * (a + a.T)


def spread_indices(n: int, max_points: int | None) -> np.ndarray:
    """Indices of at most `max_points` of `n` samples, evenly spread, first and last included.

    Returns:
        Array of int, shape (min(n, max_points),), increasing.
    """
    if max_points is None or n <= max_points:
        return np.arange(n)
    if max_points < 2:
        return np.array([n - 1])
    # round(i (n - 1) / (max_points - 1)) in integers; strictly increasing because n > max_points.
    steps = max_points - 1
    return (np.arange(max_points) * (n - 1) + steps // 2) // steps


# --------------------------------------------------------------------------- per observed-channel cache


class _ObservedFactor:
    """Factorisations of the prior that depend only on which channels are observed.

    Attributes:
        dims: observed channels J, increasing.
        idx: their weight indices, shape (p,), p = |J| K.
        chol: lower Cholesky factor L of Sigma_JJ, shape (p, p).
        gain: G = Sigma[:, J] L^-T, shape (dK, p) (covariance of all weights with z).
        mean_by_basis: mu_J as shape (K, |J|), so that ``Phi @ mean_by_basis`` is the mean.
    """

    def __init__(self, cov: np.ndarray, mean: np.ndarray, dims: tuple[int, ...], n_basis: int) -> None:
        k = n_basis
        self.dims = dims
        self.idx = np.concatenate([np.arange(j * k, (j + 1) * k) for j in dims])
        n_j = len(dims)
        self._cov = cov
        self._cov_jj = cov[np.ix_(self.idx, self.idx)]
        self.chol = np.linalg.cholesky(self._cov_jj)
        # G = Sigma[:, J] L^-T  <=>  L G^T = Sigma[J, :]
        self.gain = solve_triangular(self.chol, cov[self.idx, :], lower=True, check_finite=False).T
        self.mean_by_basis = mean[self.idx].reshape(n_j, k).T.copy()
        self._base: np.ndarray | None = None
        self._base_pairs: np.ndarray | None = None
        self._scaled: dict[bytes, _ScaledFactor] = {}

    def base(self) -> np.ndarray:
        """Sigma - G G^T: covariance of all weights given w_J exactly, shape (dK, dK); cached."""
        if self._base is None:
            base = self._cov - self.gain @ self.gain.T
            base[self.idx, :] = 0.0  # exactly zero, not rounding noise: w_J is given
            base[:, self.idx] = 0.0
            self._base = _readonly(_symmetrised(base))
        return self._base

    def base_pairs(self) -> np.ndarray:
        """`base` in the layout of `_pair_layout`; cached."""
        if self._base_pairs is None:
            n_basis = self.mean_by_basis.shape[0]
            self._base_pairs = _pair_layout(self.base(), self.gain.shape[0] // n_basis, n_basis)
        return self._base_pairs

    def scaled(self, noise_var: np.ndarray) -> _ScaledFactor:
        """The factors in noise-whitened observation units, cached per noise vector (all d channels, shape (d,)).

        The engine alternates two every frame (the model's own noise for the phase search,
        the tracker's for conditioning); a few more are kept before the cache starts over.
        """
        key = noise_var.tobytes()
        scaled = self._scaled.get(key)
        if scaled is None:
            if len(self._scaled) >= _MAX_NOISE_VECTORS:
                self._scaled.clear()
            scaled = self._scaled[key] = _ScaledFactor(self, noise_var[list(self.dims)])
        return scaled


class _ScaledFactor:
    """Per-basis regroupings of L and Sigma_JJ with the noise whitening R^-1/2 folded in.

    Attributes:
        r_scale: 1 / sqrt(noise variance) per observed channel, shape (|J|,).
        log_noise_var: shape (|J|,).
        log_noise_sum: its sum (one fully observed sample's share of log det R).
        chol_scaled: R_J^-1/2 L, shape (p, p) (rows of channel a scaled by r_scale[a]).
        chol_by_basis: shape (K, |J| p); ``Phi @ chol_by_basis`` gives, per sample and
            observed channel, the row of Z = R^-1/2 H_J L.
        cov_by_basis: shape (K, |J| |J| K); ``Phi @ cov_by_basis`` contracted with Phi again
            gives R^-1/2 H_J Sigma_JJ H_J^T R^-1/2.
    """

    def __init__(self, fac: _ObservedFactor, noise_var_j: np.ndarray) -> None:
        n_j = len(fac.dims)
        k = fac.mean_by_basis.shape[0]
        p = n_j * k
        self.r_scale = 1.0 / np.sqrt(noise_var_j)
        self.log_noise_var = np.log(noise_var_j)
        self.log_noise_sum = float(self.log_noise_var.sum())
        row_scale = np.repeat(self.r_scale, k)
        chol = fac.chol * row_scale[:, None]
        self.chol_scaled = chol
        self.chol_by_basis = np.ascontiguousarray(chol.reshape(n_j, k, p).transpose(1, 0, 2).reshape(k, n_j * p))
        cov = fac._cov_jj * np.outer(row_scale, row_scale)
        self.cov_by_basis = np.ascontiguousarray(cov.reshape(n_j, k, n_j, k).transpose(1, 0, 2, 3).reshape(k, n_j * n_j * k))


# --------------------------------------------------------------------------- ProMP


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
        cov = _symmetrised(cov)
        try:
            np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:
            raise ValueError("cov_weights: expected a positive definite matrix (raise prior_cov_floor)") from None
        self._init(basis, mean, cov, nv)

    def _init(self, basis: GaussianBasis, mean: np.ndarray, cov: np.ndarray | None, noise_var: np.ndarray) -> None:
        self.basis = basis
        self.mean_weights = _readonly(mean)
        self.noise_var = _readonly(noise_var)
        self._cov = None if cov is None else _readonly(cov)
        self._pairs: np.ndarray | None = None  # cov_weights in the layout of _pair_layout
        # Factored covariance of a posterior: base + sign * F^T F, F built on demand.
        self._cov_base: np.ndarray | None = None
        self._cov_base_pairs: Callable[[], np.ndarray] | None = None
        self._cov_sign = 1.0
        self._cov_factor_fn: Callable[[np.ndarray], np.ndarray] | None = None
        self._cov_gain: np.ndarray | None = None  # G, shape (dK, p): F = factor_fn(G^T)
        self._cov_factor: np.ndarray | None = None
        self._cov_factor_cols: dict[tuple[int, ...], np.ndarray] = {}  # F's columns of some channels
        self._cov_base_zero: frozenset[int] = frozenset()  # channels whose rows and columns of base are 0
        self._factors: dict[tuple[int, ...], _ObservedFactor] = {}
        self._noise_checked: np.ndarray | None = None  # a read-only noise vector already validated

    @classmethod
    def _posterior(
        cls,
        prior: ProMP,
        mean: np.ndarray,
        base: np.ndarray,
        base_pairs: Callable[[], np.ndarray],
        sign: float,
        gain: np.ndarray,
        factor_fn: Callable[[np.ndarray], np.ndarray],
        base_zero: tuple[int, ...] = (),
    ) -> ProMP:
        """A posterior with covariance ``base + sign * F^T F``, computed on demand.

        F is linear in the gain G (dK, p): ``factor_fn(G^T M)`` is ``F M`` for any M, shape
        (dK, q) -> (r, q). So F itself is ``factor_fn(G^T)``, its columns `cols` are
        ``factor_fn(G[cols]^T)``, and a trajectory at a few phases projects G onto their basis
        rows before the solve (q = phases x channels instead of dK). `base_zero`: channels
        whose rows and columns of `base` are exactly zero (the observed ones, in the weight form).
        """
        obj = cls.__new__(cls)
        obj._init(prior.basis, mean, None, prior.noise_var)
        obj._cov_base, obj._cov_base_pairs, obj._cov_sign, obj._cov_factor_fn = base, base_pairs, sign, factor_fn
        obj._cov_gain = gain
        obj._cov_base_zero = frozenset(base_zero)
        return obj

    def _noise_var_of(self, noise_var: np.ndarray | float | None) -> np.ndarray:
        """Validated noise variances (d,); a read-only array seen before is not checked again."""
        if noise_var is None:
            return self.noise_var
        if noise_var is self._noise_checked:
            return noise_var  # type: ignore[return-value]
        nv = _check_noise_var(noise_var, self.noise_var)  # type: ignore[arg-type]
        if nv is noise_var and not nv.flags.writeable:
            self._noise_checked = nv
        return nv

    def _pair_layout(self) -> np.ndarray:
        if self._pairs is None:
            self._pairs = _pair_layout(self.cov_weights, self.n_dims, self.n_basis)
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
            f = self._low_rank_factor()
            cov = self._cov_base + self._cov_sign * _matmul_rows(f.T, f)  # type: ignore[operator]
            self._cov = _readonly(_symmetrised(cov))
        return self._cov

    def _low_rank_factor(self) -> np.ndarray:
        if self._cov_factor is None:
            self._cov_factor = self._cov_factor_fn(self._cov_gain.T)  # type: ignore[misc, union-attr]
        return self._cov_factor

    def _low_rank_factor_of(self, sel: np.ndarray | None) -> np.ndarray:
        """F's columns of channels `sel` (all if None), shape (r, d', K); cached per channel set."""
        k = self.n_basis
        if sel is None or self._cov_factor is not None:
            f = self._low_rank_factor().reshape(-1, self.n_dims, k)
            return f if sel is None else f[:, sel]
        key = tuple(sel.tolist())
        f = self._cov_factor_cols.get(key)
        if f is None:
            cols = (sel[:, None] * k + np.arange(k)).ravel()
            f = self._cov_factor_fn(self._cov_gain[cols].T).reshape(-1, sel.size, k)  # type: ignore[misc, index]
            self._cov_factor_cols[key] = f
        return f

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
        return cls(basis, mean, _symmetrised(cov), noise_var)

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

    def trajectory(self, phase: np.ndarray, dims: Sequence[int] | None = None) -> tuple[np.ndarray, np.ndarray]:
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
        return mean, self._trajectory_cov_of(phi, sel)

    def _trajectory_cov_of(self, phi: np.ndarray, sel: np.ndarray | None) -> np.ndarray:
        """`trajectory`'s covariance from basis rows phi (n, K), channels `sel` (all if None): shape (n, d', d').

        For callers that evaluate the same phases every frame and keep their basis rows.
        """
        if self._cov is not None or self._cov_base_pairs is None:
            return _trajectory_cov(phi, self._pair_layout(), sel)
        # Posterior kept factored: Phi (base +/- F^T F) Phi^T without forming the dK x dK matrix.
        if sel is not None and self._cov_base_zero.issuperset(sel.tolist()):
            cov = np.zeros((phi.shape[0], sel.size, sel.size))  # Phi base Phi^T is exactly 0 there
        else:
            cov = _trajectory_cov(phi, self._cov_base_pairs(), sel)
        proj = self._factor_projected(phi, sel)  # (n, r, d')
        cov += self._cov_sign * (proj.transpose(0, 2, 1) @ proj)
        return cov

    def _factor_projected(self, phi: np.ndarray, sel: np.ndarray | None) -> np.ndarray:
        """F projected on the trajectory's basis rows: proj[t, :, a] = F[:, channel a] phi_t, shape (n, r, d').

        Fewer phases than basis functions, and F's columns not formed yet: G is projected
        first and only n d' right-hand sides are solved (the OTP's covariance: 3 instead of 3K).
        """
        k = self.n_basis
        d = self.n_dims if sel is None else sel.size
        n = phi.shape[0]
        if n >= k or self._cov_factor is not None or (sel is not None and tuple(sel.tolist()) in self._cov_factor_cols):
            f = self._low_rank_factor_of(sel)  # (r, d', K)
            return _matmul_rows(phi, f.reshape(-1, k).T).reshape(n, f.shape[0], d)
        g = self._cov_gain if sel is None else self._cov_gain.reshape(self.n_dims, k, -1)[sel]  # type: ignore[union-attr]
        rhs = (phi @ g.reshape(d, k, -1)).transpose(1, 0, 2).reshape(n * d, -1)  # (n d', p): rows G^T (e_a kron phi_t)
        f = self._cov_factor_fn(np.ascontiguousarray(rhs.T))  # type: ignore[misc]  # (r, n d')
        return f.reshape(-1, n, d).transpose(1, 0, 2)

    # ------------------------------------------------------------------ conditioning

    def _observed_factor(self, dims: tuple[int, ...]) -> _ObservedFactor:
        fac = self._factors.get(dims)
        if fac is None:
            fac = _ObservedFactor(self.cov_weights, self.mean_weights, dims, self.n_basis)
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
        return self._condition(phase, values, nv)

    def _condition(self, phase: np.ndarray, values: np.ndarray, nv: np.ndarray, dims: tuple[int, ...] | None = None) -> ProMP:
        """`condition` without argument checks: phase (m,), values (m, d), noise variances (d,).

        `values` may be (m, len(dims)) of channels `dims` only (see `_ObservedEntries.of`).
        For callers that build their arguments themselves every frame (`estimators.dynamic_otp`).
        """
        obs = _Observation.of(self, phase, values, nv, dims)
        if obs is None:
            return self
        fac, e = obs.factor, obs.e[0]
        n_obs, p = obs.n_obs, fac.idx.size
        if n_obs < p:
            # Observation (Woodbury) form: factorise N = I + Z Z^T.
            z = obs.whitened_z()[0]
            n_mat = z @ z.T
            n_mat[np.diag_indices(n_obs)] += 1.0
            c_n = _cholesky_lower(n_mat)
            z_bar = z.T @ _cho_solve_lower(c_n, e)

            def factor(gain_rhs: np.ndarray) -> np.ndarray:  # Y = chol(N)^-1 Z G^T; posterior = Sigma - Y^T Y
                return _solve_lower(c_n, _matmul_rows(z, gain_rhs))

            base, base_pairs, sign, zero = self.cov_weights, self._pair_layout, -1.0, ()
        else:
            # Weight (information) form: factorise Q = I + Z^T Z.
            ztz, zte = obs.information()
            ztz[np.diag_indices(p)] += 1.0
            c_q = _cholesky_lower(ztz)
            z_bar = _cho_solve_lower(c_q, zte)

            def factor(gain_rhs: np.ndarray) -> np.ndarray:  # E = chol(Q)^-1 G^T; posterior = (Sigma - G G^T) + E^T E
                return _solve_lower(c_q, gain_rhs)

            base, base_pairs, sign, zero = fac.base(), fac.base_pairs, 1.0, fac.dims
        mean = self.mean_weights + fac.gain @ z_bar
        return ProMP._posterior(self, mean, base, base_pairs, sign, fac.gain, factor, zero)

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
        fn = self._likelihood_of(values, nv)
        ll = np.zeros(phases.shape[0]) if fn is None else fn(phases)
        return ll[0] if phase.ndim == 1 else ll

    def _likelihood_of(self, values: np.ndarray, noise_var: np.ndarray, dims: tuple[int, ...] | None = None) -> Callable[[np.ndarray], np.ndarray] | None:
        """The log likelihood of checked `values` as a function of phases (k, m) -> (k,).

        `values`: shape (m, d), or (m, len(dims)) of channels `dims` (see `_ObservedEntries.of`).
        What depends only on which entries are observed is set up once, so a search can
        score its candidates in several batches (`estimators.phase`). None when nothing is observed.
        """
        entries = _ObservedEntries.of(self, values, noise_var, dims)
        if entries is None:
            return None
        return lambda phases: _Observation.at(entries, np.atleast_2d(phases)).log_likelihood()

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
    w = _cho_solve_lower(_cholesky_lower(gram), phi.T @ values / n)
    return w, values - phi @ w


def _pair_layout(cov: np.ndarray, n_dims: int, n_basis: int) -> np.ndarray:
    """Sigma rearranged as pairs[(k, l), a, b] = Sigma[(a, k), (b, l)], shape (K K, d, d)."""
    k = n_basis
    return np.ascontiguousarray(cov.reshape(n_dims, k, n_dims, k).transpose(1, 3, 0, 2)).reshape(k * k, n_dims, n_dims)


def _trajectory_cov(phi: np.ndarray, pairs: np.ndarray, sel: np.ndarray | None) -> np.ndarray:
    """cov[t, a, b] = phi_t^T Sigma_ab phi_t for the selected channels (all if None), shape (n, d', d').

    Args:
        phi: basis activations, shape (n, K).
        pairs: Sigma in the layout of `_pair_layout`, shape (K K, d, d).
        sel: channel indices or None.
    """
    n, k = phi.shape
    if sel is not None:
        pairs = pairs[:, sel][:, :, sel]
    outer = (phi[:, :, None] * phi[:, None, :]).reshape(n, k * k)  # phi_t phi_t^T, flattened
    d = pairs.shape[1]
    return _matmul_rows(outer, pairs.reshape(k * k, d * d)).reshape(n, d, d)


@dataclass
class _ObservedEntries:
    """Which entries of a sample set are observed, independent of their phases.

    Attributes:
        factor: the per-channel cache of the prior for the observed channels.
        scaled: its noise-whitened regroupings.
        basis: the model's basis functions.
        values: the samples' values of the observed channels, shape (m, |J|) (NaN where unobserved).
        flat_observed: indices of the observed (sample, channel) entries, or None when all are.
        log_noise_total: sum of the log noise variances over the observed entries.
    """

    factor: _ObservedFactor
    scaled: _ScaledFactor
    basis: GaussianBasis
    values: np.ndarray
    flat_observed: np.ndarray | None
    log_noise_total: float

    @staticmethod
    def of(promp: ProMP, values: np.ndarray, nv: np.ndarray, dims: tuple[int, ...] | None = None) -> _ObservedEntries | None:
        """From values with NaN for unobserved entries; None if nothing is observed.

        Args:
            values: shape (m, d); or (m, len(dims)) when `dims` names its channels (increasing),
                which saves finding them (the engine knows it observes the hand).
            nv: noise variances of all d channels, shape (d,).
        """
        if dims is None:
            observed = ~np.isnan(values)
            dims_arr = np.flatnonzero(observed.any(axis=0))
            if dims_arr.size == 0:
                return None
            dims, values, mask = tuple(dims_arr.tolist()), values[:, dims_arr], observed[:, dims_arr]
            all_observed = bool(mask.all())
        else:
            all_observed = not math.isnan(float(values.sum()))  # no NaN anywhere (inputs have no inf)
            mask = None if all_observed else ~np.isnan(values)
            if mask is not None and not mask.any():
                return None
        fac = promp._observed_factor(dims)
        scaled = fac.scaled(nv)
        if all_observed:
            return _ObservedEntries(fac, scaled, promp.basis, values, None, values.shape[0] * scaled.log_noise_sum)
        assert mask is not None
        log_noise_total = float(mask.sum(axis=0) @ scaled.log_noise_var)
        return _ObservedEntries(fac, scaled, promp.basis, values, np.flatnonzero(mask.ravel()), log_noise_total)


@dataclass
class _Observation:
    """Observed entries of a sample set under k phase hypotheses, noise-whitened.

    Attributes:
        factor: the per-channel cache of the prior.
        scaled: its noise-whitened regroupings.
        phi: basis activations, shape (k * m, K) (hypothesis-major).
        n_hyp: k.
        n_samples: m.
        n_channels: |J|, the observed channels.
        e: whitened residuals R^-1/2 (y - H mu), shape (k, n_obs), entries ordered (sample, channel).
        flat_observed: indices of the observed entries among all (sample, channel) pairs, or
            None when all are observed.
    """

    factor: _ObservedFactor
    scaled: _ScaledFactor
    phi: np.ndarray
    n_hyp: int
    n_samples: int
    n_channels: int
    e: np.ndarray
    flat_observed: np.ndarray | None  # indices of the observed (sample, channel) entries; None = all
    log_noise_total: float = 0.0  # sum of log noise variances over the observed entries

    @staticmethod
    def of(promp: ProMP, phases: np.ndarray, values: np.ndarray, nv: np.ndarray, dims: tuple[int, ...] | None = None) -> _Observation | None:
        """Build from phases, shape (k, m) or (m,), and values (see `_ObservedEntries.of`); None if nothing is observed."""
        entries = _ObservedEntries.of(promp, values, nv, dims)
        return None if entries is None else _Observation.at(entries, np.atleast_2d(phases))

    @staticmethod
    def at(entries: _ObservedEntries, phases: np.ndarray) -> _Observation:
        """The observed entries under phase hypotheses, shape (k, m)."""
        k, m = phases.shape
        fac, scaled = entries.factor, entries.scaled
        phi = entries.basis(phases.reshape(k * m))  # (k m, K)
        n_j = entries.values.shape[1]
        resid = (entries.values - (phi @ fac.mean_by_basis).reshape(k, m, n_j)) * scaled.r_scale
        flat = entries.flat_observed
        e = resid.reshape(k, -1) if flat is None else resid.reshape(k, -1)[:, flat]  # NaN entries dropped
        return _Observation(fac, scaled, phi, k, m, n_j, e, flat, entries.log_noise_total)

    @property
    def n_obs(self) -> int:
        return int(self.e.shape[1])

    def whitened_z(self) -> np.ndarray:
        """Z = R^-1/2 H_J L, shape (k, n_obs, p)."""
        z = (self.phi @ self.scaled.chol_by_basis).reshape(self.n_hyp, self.n_samples * self.n_channels, -1)
        flat = self.flat_observed
        return z if flat is None else z[:, flat]

    def information(self) -> tuple[np.ndarray, np.ndarray]:
        """Z^T Z, shape (p, p), and Z^T e, shape (p,), of the first hypothesis.

        With every entry observed, Z^T Z = Ls^T (I_J kron Phi^T Phi) Ls with Ls = R^-1/2 L:
        a K x K Gram matrix instead of the (m |J|) x p matrix Z (fewer flops for many samples).
        """
        if self.flat_observed is not None:
            z = self.whitened_z()[0]
            return z.T @ z, z.T @ self.e[0]
        m, n_j = self.n_samples, self.n_channels
        kb = self.phi.shape[1]
        phi = self.phi[:m]
        ls = self.scaled.chol_scaled
        gram_ls = (phi.T @ phi) @ ls.reshape(n_j, kb, -1)  # (|J|, K, p)
        proj_e = (phi.T @ self.e[0].reshape(m, n_j)).T.reshape(-1)  # Phi^T e per channel, channel-major
        return ls.T @ gram_ls.reshape(n_j * kb, -1), ls.T @ proj_e

    def log_likelihood(self) -> np.ndarray:
        """Log marginal likelihood per hypothesis, shape (k,)."""
        k, n_obs, p = self.n_hyp, self.n_obs, self.factor.idx.size
        q = min(n_obs, p)
        # One batched Cholesky of the bordered matrix [[A, b], [b^T, c]] (lower triangle read):
        # log det A from its diagonal, l^2 = c - b^T A^-1 b from its last entry.
        # c = e^T e + 1 exceeds b^T A^-1 b because A >= I, so the border stays positive.
        bordered = _WORKSPACE.get("bordered", (k, q + 1, q + 1))
        if n_obs <= p:
            self._marginal_whitened(bordered[:, :q, :q])  # A = R^-1/2 H Sigma H^T R^-1/2 (+ I below), b = e
            bordered[:, q, :q] = self.e
        else:
            z = np.concatenate([self.whitened_z(), self.e[:, :, None]], axis=2)
            np.matmul(z.transpose(0, 2, 1), z, out=bordered)  # [[Z^T Z, Z^T e], [e^T Z, e^T e]] (+ I below)
        ee = np.einsum("ki,ki->k", self.e, self.e)
        bordered[:, q, q] = ee
        bordered.reshape(k, -1)[:, :: q + 2] += 1.0  # + I on every diagonal, border included
        chol = _batched_cholesky_lower(bordered)
        diag = chol.reshape(k, -1)[:, :: q + 2]
        log_det = 2.0 * np.sum(np.log(diag[:, :q]), axis=1) + self.log_noise_total
        l2 = diag[:, q] ** 2
        # Observation form: e^T A^-1 e = c - l^2. Weight form (Woodbury): e^T (I + Z Z^T)^-1 e
        # = e^T e - b^T Q^-1 b = l^2 - 1, and log det(I + Z Z^T) = log det Q (Sylvester).
        quad = ee + 1.0 - l2 if n_obs <= p else l2 - 1.0
        return -0.5 * (n_obs * _LOG_2PI + log_det + quad)

    def _marginal_whitened(self, out: np.ndarray) -> None:
        """Write R^-1/2 H Sigma_JJ H^T R^-1/2 over the observed entries into `out` (k, n_obs, n_obs).

        Built from the Sigma_JJ blocks (``Phi_t Sigma_ab Phi_s^T``): fewer flops than Z Z^T;
        the axis reorder it needs is done by the one copy into `out`.
        """
        k = self.n_hyp
        m, n_j = self.n_samples, self.n_channels
        kb = self.phi.shape[1]
        x = _WORKSPACE.get("x", (k * m, n_j * n_j * kb))
        rows = max(1, _SINGLE_THREAD_MACS // (kb * x.shape[1]))
        for start in range(0, k * m, rows):  # row blocks: see _SINGLE_THREAD_MACS
            np.matmul(self.phi[start : start + rows], self.scaled.cov_by_basis, out=x[start : start + rows])
        phi_t = _WORKSPACE.get("phi_t", (k, kb, m))
        phi_t[...] = self.phi.reshape(k, m, kb).transpose(0, 2, 1)  # contiguous: the batched product runs ~2x faster
        hsh = np.matmul(x.reshape(k, m * n_j * n_j, kb), phi_t, out=_WORKSPACE.get("hsh", (k, m * n_j * n_j, m))).reshape(k, m, n_j, n_j, m)
        flat = self.flat_observed
        if flat is None:
            out.reshape(k, m, n_j, m, n_j)[...] = hsh.transpose(0, 1, 2, 4, 3)
        else:
            full = hsh.transpose(0, 1, 2, 4, 3).reshape(k, m * n_j, m * n_j)
            out[...] = full[:, flat][:, :, flat]
