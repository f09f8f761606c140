"""A posterior ProMP's weight covariance, kept factored as ``base + sign * F^T F``.

Conditioning on ``n_obs`` samples changes the prior covariance by a term of rank
``min(n_obs, p)``; forming the ``dK x dK`` matrix every frame would cost more than the
conditioning itself. The factor ``F`` is linear in the gain ``G`` (dK, p): ``factor_fn(G^T M)``
is ``F M`` for any M, shape (dK, q) -> (r, q). So ``F`` itself is ``factor_fn(G^T)``, its
columns of some channels are ``factor_fn(G[cols]^T)``, and a trajectory at a few phases
projects ``G`` onto their basis rows before the solve (q = phases x channels instead of dK).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from estimators.promp.linalg import matmul_rows, readonly, symmetrised, trajectory_cov

__all__ = ["FactoredCovariance"]


@dataclass
class FactoredCovariance:
    """``base + sign * F^T F`` with ``F = factor_fn(gain^T)`` computed on first use.

    Attributes:
        base: shape (dK, dK), symmetric.
        base_pairs: returns `base` in the layout of `estimators.promp.linalg.pair_layout` (cached by its owner).
        sign: +1 (weight form) or -1 (observation form).
        factor_fn: ``M -> F M`` for the solve of this posterior, shape (dK, q) -> (r, q) on ``G^T M``.
        gain: G, shape (dK, p).
        base_zero: channels whose rows and columns of `base` are exactly zero (the observed
            ones in the weight form).
        n_dims: channels d.
        n_basis: basis functions per channel K.
    """

    base: np.ndarray
    base_pairs: Callable[[], np.ndarray]
    sign: float
    factor_fn: Callable[[np.ndarray], np.ndarray]
    gain: np.ndarray
    base_zero: frozenset[int]
    n_dims: int
    n_basis: int
    _factor: np.ndarray | None = field(default=None, init=False, repr=False)
    _factor_cols: dict[tuple[int, ...], np.ndarray] = field(default_factory=dict, init=False, repr=False)

    def dense(self) -> np.ndarray:
        """The covariance as a read-only (dK, dK) matrix (not cached here: the owner keeps it)."""
        f = self.factor()
        return readonly(symmetrised(self.base + self.sign * matmul_rows(f.T, f)))

    def factor(self) -> np.ndarray:
        """F, shape (r, dK); cached."""
        if self._factor is None:
            self._factor = self.factor_fn(self.gain.T)
        return self._factor

    def factor_of(self, sel: np.ndarray | None) -> np.ndarray:
        """F's columns of channels `sel` (all if None), shape (r, d', K); cached per channel set."""
        k = self.n_basis
        if sel is None or self._factor is not None:
            f = self.factor().reshape(-1, self.n_dims, k)
            return f if sel is None else f[:, sel]
        key = tuple(sel.tolist())
        cached = self._factor_cols.get(key)
        if cached is None:
            cols = (sel[:, None] * k + np.arange(k)).ravel()
            cached = self._factor_cols[key] = self.factor_fn(self.gain[cols].T).reshape(-1, sel.size, k)
        return cached

    def projected(self, phi: np.ndarray, sel: np.ndarray | None) -> np.ndarray:
        """F projected on a trajectory's basis rows: proj[t, :, a] = F[:, channel a] phi_t, shape (n, r, d').

        Fewer phases than basis functions, and F's columns not formed yet: G is projected
        first and only n d' right-hand sides are solved (the OTP's covariance: 3 instead of 3K).
        """
        k = self.n_basis
        d = self.n_dims if sel is None else sel.size
        n = phi.shape[0]
        if n >= k or self._factor is not None or (sel is not None and tuple(sel.tolist()) in self._factor_cols):
            f = self.factor_of(sel)  # (r, d', K)
            return matmul_rows(phi, f.reshape(-1, k).T).reshape(n, f.shape[0], d)
        g = self.gain if sel is None else self.gain.reshape(self.n_dims, k, -1)[sel]
        rhs = (phi @ g.reshape(d, k, -1)).transpose(1, 0, 2).reshape(n * d, -1)  # (n d', p): rows G^T (e_a kron phi_t)
        f = self.factor_fn(np.ascontiguousarray(rhs.T))  # (r, n d')
        return f.reshape(-1, n, d).transpose(1, 0, 2)

    def trajectory_cov(self, phi: np.ndarray, sel: np.ndarray | None) -> np.ndarray:
        """Phi (base +/- F^T F) Phi^T per phase, without forming the dK x dK matrix: shape (n, d', d')."""
        if sel is not None and self.base_zero.issuperset(sel.tolist()):
            cov = np.zeros((phi.shape[0], sel.size, sel.size))  # Phi base Phi^T is exactly 0 there
        else:
            cov = trajectory_cov(phi, self.base_pairs(), sel)
        proj = self.projected(phi, sel)  # (n, r, d')
        cov += self.sign * (proj.transpose(0, 2, 1) @ proj)
        return cov
