"""Factorisations of a ProMP's prior per set of observed channels, cached by the model."""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_triangular

from estimators.promp.linalg import pair_layout, readonly, symmetrised

# Noise vectors whose whitened factors `ObservedFactor` keeps at once.
_MAX_NOISE_VECTORS = 4


class ObservedFactor:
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
        self._scaled: dict[bytes, ScaledFactor] = {}

    def base(self) -> np.ndarray:
        """Sigma - G G^T: covariance of all weights given w_J exactly, shape (dK, dK); cached."""
        if self._base is None:
            base = self._cov - self.gain @ self.gain.T
            base[self.idx, :] = 0.0  # exactly zero, not rounding noise: w_J is given
            base[:, self.idx] = 0.0
            self._base = readonly(symmetrised(base))
        return self._base

    def base_pairs(self) -> np.ndarray:
        """`base` in the layout of `pair_layout`; cached."""
        if self._base_pairs is None:
            n_basis = self.mean_by_basis.shape[0]
            self._base_pairs = pair_layout(self.base(), self.gain.shape[0] // n_basis, n_basis)
        return self._base_pairs

    def scaled(self, noise_var: np.ndarray) -> ScaledFactor:
        """The factors in noise-whitened observation units, cached per noise vector (all d channels, shape (d,)).

        The engine alternates two every frame (the model's own noise for the phase search,
        the tracker's for conditioning); a few more are kept before the cache starts over.
        """
        key = noise_var.tobytes()
        scaled = self._scaled.get(key)
        if scaled is None:
            if len(self._scaled) >= _MAX_NOISE_VECTORS:
                self._scaled.clear()
            scaled = self._scaled[key] = ScaledFactor(self, noise_var[list(self.dims)])
        return scaled


class ScaledFactor:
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

    def __init__(self, fac: ObservedFactor, noise_var_j: np.ndarray) -> None:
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


__all__ = ["ObservedFactor", "ScaledFactor"]
