"""The ProMP's basis functions of the phase, and the checks of an observation against a model."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from estimators.promp.linalg import readonly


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
        object.__setattr__(self, "_centers", readonly(np.linspace(0.0, 1.0, self.n_basis)))  # evaluated every frame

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


def check_noise_var(noise_var: np.ndarray | float | None, default: np.ndarray) -> np.ndarray:
    if noise_var is None:
        return default
    nv = np.asarray(noise_var, dtype=float)
    if nv.shape == ():
        nv = np.full(default.shape, float(nv))
    if nv.shape != default.shape or not np.all(np.isfinite(nv)) or np.any(nv <= 0.0):
        raise ValueError(f"noise_var: expected positive finite variances, shape {default.shape}, got {noise_var!r}")
    return nv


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


__all__ = ["GaussianBasis", "check_noise_var", "check_observation", "spread_indices"]
