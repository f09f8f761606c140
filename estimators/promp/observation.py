"""An observation seen by a ProMP: its observed entries, whitened, for conditioning and the likelihood."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from estimators.promp.factors import ObservedFactor, ScaledFactor
from estimators.promp.linalg import LOG_2PI, SINGLE_THREAD_MACS, WORKSPACE, batched_cholesky_lower

if TYPE_CHECKING:
    from estimators.promp.basis import GaussianBasis
    from estimators.promp.model import ProMP


@dataclass
class ObservedEntries:
    """Which entries of a sample set are observed, independent of their phases.

    Attributes:
        factor: the per-channel cache of the prior for the observed channels.
        scaled: its noise-whitened regroupings.
        basis: the model's basis functions.
        values: the samples' values of the observed channels, shape (m, |J|) (NaN where unobserved).
        flat_observed: indices of the observed (sample, channel) entries, or None when all are.
        log_noise_total: sum of the log noise variances over the observed entries.
    """

    factor: ObservedFactor
    scaled: ScaledFactor
    basis: GaussianBasis
    values: np.ndarray
    flat_observed: np.ndarray | None
    log_noise_total: float

    @staticmethod
    def of(promp: ProMP, values: np.ndarray, nv: np.ndarray, dims: tuple[int, ...] | None = None) -> ObservedEntries | None:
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
        fac = promp.observed_factor(dims)
        scaled = fac.scaled(nv)
        if all_observed:
            return ObservedEntries(fac, scaled, promp.basis, values, None, values.shape[0] * scaled.log_noise_sum)
        assert mask is not None
        log_noise_total = float(mask.sum(axis=0) @ scaled.log_noise_var)
        return ObservedEntries(fac, scaled, promp.basis, values, np.flatnonzero(mask.ravel()), log_noise_total)


@dataclass
class Observation:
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

    factor: ObservedFactor
    scaled: ScaledFactor
    phi: np.ndarray
    n_hyp: int
    n_samples: int
    n_channels: int
    e: np.ndarray
    flat_observed: np.ndarray | None  # indices of the observed (sample, channel) entries; None = all
    log_noise_total: float = 0.0  # sum of log noise variances over the observed entries

    @staticmethod
    def of(
        promp: ProMP, phases: np.ndarray, values: np.ndarray, nv: np.ndarray, dims: tuple[int, ...] | None = None
    ) -> Observation | None:
        """Build from phases, shape (k, m) or (m,), and values (see `ObservedEntries.of`); None if nothing is observed."""
        entries = ObservedEntries.of(promp, values, nv, dims)
        return None if entries is None else Observation.at(entries, np.atleast_2d(phases))

    @staticmethod
    def at(entries: ObservedEntries, phases: np.ndarray) -> Observation:
        """The observed entries under phase hypotheses, shape (k, m)."""
        k, m = phases.shape
        fac, scaled = entries.factor, entries.scaled
        phi = entries.basis(phases.reshape(k * m))  # (k m, K)
        n_j = entries.values.shape[1]
        resid = (entries.values - (phi @ fac.mean_by_basis).reshape(k, m, n_j)) * scaled.r_scale
        flat = entries.flat_observed
        e = resid.reshape(k, -1) if flat is None else resid.reshape(k, -1)[:, flat]  # NaN entries dropped
        return Observation(fac, scaled, phi, k, m, n_j, e, flat, entries.log_noise_total)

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
        bordered = WORKSPACE.get("bordered", (k, q + 1, q + 1))
        if n_obs <= p:
            self._marginal_whitened(bordered[:, :q, :q])  # A = R^-1/2 H Sigma H^T R^-1/2 (+ I below), b = e
            bordered[:, q, :q] = self.e
        else:
            z = np.concatenate([self.whitened_z(), self.e[:, :, None]], axis=2)
            np.matmul(z.transpose(0, 2, 1), z, out=bordered)  # [[Z^T Z, Z^T e], [e^T Z, e^T e]] (+ I below)
        ee = np.einsum("ki,ki->k", self.e, self.e)
        bordered[:, q, q] = ee
        bordered.reshape(k, -1)[:, :: q + 2] += 1.0  # + I on every diagonal, border included
        chol = batched_cholesky_lower(bordered)
        diag = chol.reshape(k, -1)[:, :: q + 2]
        log_det = 2.0 * np.sum(np.log(diag[:, :q]), axis=1) + self.log_noise_total
        l2 = diag[:, q] ** 2
        # Observation form: e^T A^-1 e = c - l^2. Weight form (Woodbury): e^T (I + Z Z^T)^-1 e
        # = e^T e - b^T Q^-1 b = l^2 - 1, and log det(I + Z Z^T) = log det Q (Sylvester).
        quad = ee + 1.0 - l2 if n_obs <= p else l2 - 1.0
        return -0.5 * (n_obs * LOG_2PI + log_det + quad)

    def _marginal_whitened(self, out: np.ndarray) -> None:
        """Write R^-1/2 H Sigma_JJ H^T R^-1/2 over the observed entries into `out` (k, n_obs, n_obs).

        Built from the Sigma_JJ blocks (``Phi_t Sigma_ab Phi_s^T``): fewer flops than Z Z^T;
        the axis reorder it needs is done by the one copy into `out`.
        """
        k = self.n_hyp
        m, n_j = self.n_samples, self.n_channels
        kb = self.phi.shape[1]
        x = WORKSPACE.get("x", (k * m, n_j * n_j * kb))
        rows = max(1, SINGLE_THREAD_MACS // (kb * x.shape[1]))
        for start in range(0, k * m, rows):  # row blocks: see SINGLE_THREAD_MACS
            np.matmul(self.phi[start : start + rows], self.scaled.cov_by_basis, out=x[start : start + rows])
        phi_t = WORKSPACE.get("phi_t", (k, kb, m))
        phi_t[...] = self.phi.reshape(k, m, kb).transpose(0, 2, 1)  # contiguous: the batched product runs ~2x faster
        hsh = np.matmul(x.reshape(k, m * n_j * n_j, kb), phi_t, out=WORKSPACE.get("hsh", (k, m * n_j * n_j, m))).reshape(
            k, m, n_j, n_j, m
        )
        flat = self.flat_observed
        if flat is None:
            out.reshape(k, m, n_j, m, n_j)[...] = hsh.transpose(0, 1, 2, 4, 3)
        else:
            full = hsh.transpose(0, 1, 2, 4, 3).reshape(k, m * n_j, m * n_j)
            out[...] = full[:, flat][:, :, flat]


__all__ = ["Observation", "ObservedEntries"]
