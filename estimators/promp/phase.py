"""Phase estimation of a partial observation against a ProMP (Maeda et al. 2017).

For each candidate total duration T the observed samples have phase ``elapsed / T``; the
candidate's score is the log marginal likelihood of the observed channels under the
ProMP at those phases (mean ``H mu_w``, covariance ``H Sigma_w H^T + R``, observed entries
only) plus an optional log prior over durations. The candidates are scored in one batch by
`ProMP.log_likelihood` (batched Cholesky of the smaller of the observation-space and
weight-space matrices); a parabola through the best candidate and its neighbours in log T
refines the estimate between grid points. A warm start (`near`, the previous frame's
estimate) scores a window of candidates around it and a few sentinels first, about a
third of the work per frame. Long observations are thinned to at most
``max_points`` evenly spread samples (the newest always kept): more points barely move the
estimate, cost grows with them, and neighbouring samples are not independent as the
likelihood assumes, so fewer points also keep it from being overconfident.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from estimators.promp import ProMP, check_observation, spread_indices

# Samples used for the likelihood. With the hand's 3 channels that is an 18 x 18 marginal per
# candidate, 40 candidates in about 0.25 ms; 20 samples would need the 45 x 45 weight-space
# form (~4x the time) for a duration error that drops only from ~6.5 % to ~5 % in tests.
DEFAULT_MAX_POINTS = 6
# Warm start (`near`): the candidates within NEAR_WINDOW grid steps of it, and every
# SENTINEL_STEP-th of the others as sentinels for a second peak, are scored first (15 of 40).
NEAR_WINDOW = 4
SENTINEL_STEP = 6


@dataclass(frozen=True)
class PhaseEstimate:
    """Result of `estimate_phase`.

    Attributes:
        phase: current phase in [0, 1] (how much of the motion has happened).
        duration: estimated total duration of the motion, same time unit as the input.
        speed: 1 / duration (phase per time unit).
        log_likelihood: data log-likelihood at the estimate (prior excluded; interpolated
            between grid points like the estimate).
    """

    phase: float
    duration: float
    speed: float
    log_likelihood: float


def check_durations(durations: np.ndarray, prior_log_weights: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Validate candidate durations and their log prior.

    Args:
        durations: shape (k,), positive and finite.
        prior_log_weights: shape (k,) or None (flat prior).

    Returns:
        (durations, log prior), both shape (k,), sorted by duration.

    Raises:
        ValueError: naming the wrong argument and what was expected.
    """
    t = np.asarray(durations, dtype=float)
    if t.ndim != 1 or t.size == 0 or not (math.isfinite(t.sum()) and t.min() > 0.0):
        raise ValueError(f"durations: expected a non-empty 1-D array of positive finite durations, got shape {t.shape}")
    if prior_log_weights is None:
        prior = np.zeros_like(t)
    else:
        prior = np.asarray(prior_log_weights, dtype=float)
        total = float(prior.sum()) if prior.shape == t.shape else math.nan  # NaN or +inf anywhere shows here
        if math.isnan(total) or total == math.inf:
            raise ValueError(f"prior_log_weights: expected shape {t.shape} of log weights (-inf allowed), got {prior.shape}")
    if t.size > 1 and not (t[1:] >= t[:-1]).all():
        order = np.argsort(t, kind="stable")
        t, prior = t[order], prior[order]
    return t, prior


def estimate_phase(
    promp: ProMP,
    elapsed: np.ndarray,
    values: np.ndarray,
    durations: np.ndarray,
    prior_log_weights: np.ndarray | None = None,
    max_points: int | None = DEFAULT_MAX_POINTS,
    near: float | None = None,
) -> PhaseEstimate:
    """Estimate the phase and total duration of a partially observed motion.

    Parameters
    ----------
    promp : ProMP
        The model (phase 0 = motion onset, 1 = end).
    elapsed : array, shape (m,)
        Time since motion onset of each observed sample, >= 0 and non-decreasing.
    values : array, shape (m, d)
        Observed values; NaN marks unobserved channels.
    durations : array, shape (k,)
        Candidate total durations (same unit as `elapsed`), e.g. from `duration_grid`.
    prior_log_weights : array, shape (k,), optional
        Log prior of each candidate; flat when omitted.
    max_points : int or None
        Use at most this many samples for the likelihood (None: all).
    near : float, optional
        A warm start, e.g. the previous frame's duration: the `NEAR_WINDOW` candidates on
        each side of it, and every `SENTINEL_STEP`-th other candidate, are scored first; the
        rest only when the best of those is not inside the window (a sentinel won, or the
        peak is at the window's edge). Same answer as scoring every candidate whenever the
        score has one peak on the grid, or its other peaks show at a sentinel; a narrow
        second peak between sentinels can be missed (on the 25 shipped demonstrations' leave-
        one-out, 3 of 399 warm-started frames). Without `near` every candidate is scored.

    Returns
    -------
    estimate : PhaseEstimate
        Phase ``elapsed[-1] / duration`` clipped to [0, 1] (1 once `elapsed[-1]` exceeds every
        candidate). Without observed entries the prior's best candidate is returned.
    """
    elapsed = np.asarray(elapsed, dtype=float)
    if elapsed.ndim != 1:
        raise ValueError(f"elapsed: expected shape (m,), got {elapsed.shape}")
    if elapsed.size and not (math.isfinite(elapsed.sum()) and elapsed[0] >= 0.0 and (elapsed[1:] >= elapsed[:-1]).all()):
        raise ValueError("elapsed: expected finite times >= 0 that do not decrease")
    _, values = check_observation(elapsed, values, promp.n_dims)
    t, prior = check_durations(durations, prior_log_weights)
    if near is not None and not (math.isfinite(near) and near > 0.0):
        raise ValueError(f"near: expected a positive finite duration or None, got {near!r}")
    return estimate_phase_unchecked(promp, elapsed, values, t, prior, max_points, near)


def estimate_phase_unchecked(
    promp: ProMP,
    elapsed: np.ndarray,
    values: np.ndarray,
    t: np.ndarray,
    prior: np.ndarray,
    max_points: int | None,
    near: float | None = None,
    dims: tuple[int, ...] | None = None,
) -> PhaseEstimate:
    """`estimate_phase` on checked arguments (candidates `t` sorted, `prior` their log prior).

    For callers that build their arguments themselves every frame (`estimators.otp.dynamic_otp`).
    `values` may hold only the channels `dims` (see `ProMP.likelihood_function`).
    """
    now = float(elapsed[-1]) if elapsed.size else 0.0
    if max_points is not None and elapsed.size > max_points:
        keep = spread_indices(elapsed.size, max_points)
        elapsed, values = elapsed[keep], values[keep]
    # Inputs are checked; the model's unchecked entry point saves a second validation.
    likelihood = promp.likelihood_function(values, promp.noise_var, dims) if elapsed.size else None
    if likelihood is None:  # nothing observed
        best = int(np.argmax(prior))
        return _estimate(now, float(t[best]), 0.0)
    log_lik, score, best = _search(likelihood, elapsed, t, prior, near)
    duration, ll = float(t[best]), float(log_lik[best])
    if 0 < best < t.size - 1:
        # Refine between grid points: parabola through the best and its neighbours in log T.
        u = [math.log(x) for x in t[best - 1 : best + 2].tolist()]
        s = score[best - 1 : best + 2].tolist()
        if all(math.isfinite(v) for v in s):
            u_star = _parabola_argmax(u, s)
            duration = math.exp(u_star)
            ll = _parabola_value(u, log_lik[best - 1 : best + 2].tolist(), u_star)
    return _estimate(now, duration, ll)


def _search(
    likelihood: Callable[[np.ndarray], np.ndarray], elapsed: np.ndarray, t: np.ndarray, prior: np.ndarray, near: float | None
) -> tuple[np.ndarray, np.ndarray, int]:
    """Score the candidates: all, or a window around `near` and sentinels first (see `estimate_phase`).

    Returns:
        (log likelihood (k,), score (k,), index of the best score); NaN where not scored.
    """
    n = t.size
    first = None
    if near is not None:
        first, lo, hi = _warm_candidates(n, int(np.searchsorted(t, near)))
    if first is None:
        log_lik = likelihood(elapsed / t[:, None])
        score = log_lik + prior
        return log_lik, score, int(np.argmax(score))
    log_lik = np.full(n, np.nan)
    log_lik[first] = likelihood(elapsed / t[first, None])
    score = log_lik + prior
    best = int(first[np.argmax(score[first])])
    if not lo < best < hi - 1 and not (best == lo == 0) and not (best == hi - 1 == n - 1):
        # A sentinel beat the window, or the peak may lie just outside it: score the rest too.
        rest = np.flatnonzero(np.isnan(log_lik))
        log_lik[rest] = likelihood(elapsed / t[rest, None])
        score[rest] = log_lik[rest] + prior[rest]
        best = int(np.argmax(score))
    return log_lik, score, best


@functools.lru_cache(maxsize=256)
def _warm_candidates(n: int, centre: int) -> tuple[np.ndarray | None, int, int]:
    """(indices scored first, window start, window end) for a warm start at grid index `centre`; None: score all."""
    lo, hi = max(centre - NEAR_WINDOW, 0), min(centre + NEAR_WINDOW + 1, n)
    outside = np.concatenate([np.arange(0, lo), np.arange(hi, n)])
    first = np.concatenate([np.arange(lo, hi), outside[::SENTINEL_STEP]])
    if first.size >= n or hi - lo < 3:
        return None, lo, hi
    first.flags.writeable = False
    return first, lo, hi


def _estimate(now: float, duration: float, log_likelihood: float) -> PhaseEstimate:
    phase = min(max(now / duration, 0.0), 1.0)
    return PhaseEstimate(phase, duration, 1.0 / duration, log_likelihood)


def _parabola_argmax(x: list[float], y: list[float]) -> float:
    """Vertex of the parabola through three points (x increasing, y[1] the largest), kept in [x0, x2]."""
    d1 = (y[1] - y[0]) / (x[1] - x[0])
    d2 = (y[2] - y[1]) / (x[2] - x[1])
    curvature = (d2 - d1) / (x[2] - x[0])
    if not curvature < 0.0:  # flat or degenerate: stay on the grid point
        return float(x[1])
    vertex = 0.5 * (x[0] + x[1]) - d1 / (2.0 * curvature)
    return min(max(vertex, x[0]), x[2])


def _parabola_value(x: list[float], y: list[float], at: float) -> float:
    """Value at `at` of the parabola through three points (Newton's divided differences)."""
    d1 = (y[1] - y[0]) / (x[1] - x[0])
    d2 = (y[2] - y[1]) / (x[2] - x[1])
    curvature = (d2 - d1) / (x[2] - x[0])
    return float(y[0] + (at - x[0]) * (d1 + curvature * (at - x[1])))


def duration_grid(
    demo_durations: np.ndarray, n: int = 40, margin: float = 1.6, min_log_std: float = 0.1
) -> tuple[np.ndarray, np.ndarray]:
    """Candidate durations for `estimate_phase` and a log-normal log prior over them.

    Parameters
    ----------
    demo_durations : array, shape (M,)
        Durations of the demonstrations (positive).
    n : int
        Number of candidates (log-spaced).
    margin : float
        The grid spans ``[min / margin, max * margin]``: people hand over faster or slower
        than in the demonstrations.
    min_log_std : float
        Floor of the prior's standard deviation of log duration (one or identical demos).

    Returns
    -------
    durations : array, shape (n,)
        Increasing.
    log_prior : array, shape (n,)
        Log-normal fitted to the demos' log durations, evaluated on the grid and normalised
        so that ``logsumexp(log_prior) == 0``.
    """
    d = np.asarray(demo_durations, dtype=float).ravel()
    if d.size == 0 or not np.all(np.isfinite(d)) or np.any(d <= 0.0):
        raise ValueError(f"demo_durations: expected at least one positive finite duration, got {demo_durations!r}")
    if n < 1:
        raise ValueError(f"n: expected at least 1 candidate, got {n}")
    if not margin >= 1.0:
        raise ValueError(f"margin: expected a factor >= 1, got {margin!r}")
    logs = np.log(d)
    grid = np.exp(np.linspace(logs.min() - math.log(margin), logs.max() + math.log(margin), n))
    std = max(float(np.std(logs, ddof=1)) if d.size > 1 else 0.0, min_log_std)
    log_prior = -0.5 * ((np.log(grid) - logs.mean()) / std) ** 2
    log_prior -= np.log(np.sum(np.exp(log_prior - log_prior.max()))) + log_prior.max()
    return grid, log_prior


__all__ = [
    "DEFAULT_MAX_POINTS",
    "NEAR_WINDOW",
    "PhaseEstimate",
    "SENTINEL_STEP",
    "check_durations",
    "duration_grid",
    "estimate_phase",
    "estimate_phase_unchecked",
]
