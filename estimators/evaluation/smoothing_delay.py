"""How far a smoothed joint trajectory lags the raw one during motion (the cleaner's cost, measured)."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["smoothing_delay_s"]


def smoothing_delay_s(
    times: np.ndarray,
    raw: np.ndarray,
    smoothed: np.ndarray,
    *,
    min_speed_mps: float = 0.3,
    max_lag_s: float = 0.2,
    max_error_m: float = 0.1,
) -> float:
    """Delay of a smoothed trajectory behind the raw one during motion (s).

    The lag tau (1 ms steps up to `max_lag_s`) that minimises the mean squared distance
    between smoothed(t) and raw(t - tau) over the frames where the raw joint moves faster
    than `min_speed_mps` (a cross-correlation peak, for 3-D positions). Frames where the two
    differ by more than `max_error_m` (rejected glitches, accepted jumps) are left out.

    Parameters
    ----------
    times : array, shape (n,), increasing
    raw, smoothed : array, shape (n, 3), NaN where untracked

    Returns
    -------
    float, seconds; NaN when fewer than 10 frames move.
    """
    times = np.asarray(times, dtype=float)
    raw = np.asarray(raw, dtype=float)
    smoothed = np.asarray(smoothed, dtype=float)
    ok = np.all(np.isfinite(raw), axis=1) & np.all(np.isfinite(smoothed), axis=1) & np.isfinite(times)
    t, r, sm = times[ok], raw[ok], smoothed[ok]
    if t.size < 10:
        return math.nan
    speed = np.linalg.norm(np.gradient(r, t, axis=0), axis=1)
    mask = (speed > min_speed_mps) & (np.linalg.norm(sm - r, axis=1) < max_error_m)
    mask[:5] = False
    if np.count_nonzero(mask) < 10:
        return math.nan
    lags = np.arange(0.0, max_lag_s + 1e-9, 0.001)
    errors = []
    for lag in lags:
        shifted = np.column_stack([np.interp(t[mask] - lag, t, r[:, k]) for k in range(3)])
        errors.append(float(np.mean(np.sum((sm[mask] - shifted) ** 2, axis=1))))
    return float(lags[int(np.argmin(errors))])
