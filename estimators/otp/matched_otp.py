"""Matched-demonstration OTP: a mixture over the training reaches, the static OTP its prior.

The training reaches end at several goals (five in the kinesthetic set, one per object and
place in ipromps). One Gaussian over all of them (the ProMP) averages the goals; here every
training reach is a mixture component instead:

- each new observed hand sample p (giver frame) is matched to every reach j's path: its
  nearest point q_j on the path (a polyline of `PATH_POINTS` points resampled by path
  progress), the distance d_j = |p - q_j| and the progress of q_j along the reach (the
  component's phase);
- component j's weight is its likelihood given the recent observed path, from a running mean
  of d_j^2 that forgets older samples (`PATH_MEMORY` per sample; the rest position says
  little about the goal) with `PATH_SIGMA`, and given the current sample (`POINT_SIGMA`):
  `log w_j = -mean(d_j^2) / (2 PATH_SIGMA^2) - d_j(now)^2 / (2 POINT_SIGMA^2)`;
- and given the way the hand is heading: each time the hand has moved `HEADING_STEP` from
  where the heading was last read, the direction of that move u is compared with the tangent
  t_j of reach j's path at its matched point, and a running mean of 1 - u.t_j (forgetting as
  the distances do) enters as `-mean(1 - u.t_j) / (2 HEADING_SIGMA^2)`. Early in a reach the
  paths to several goals pass near the hand; their directions there differ sooner than their
  positions (kinesthetic leave-one-out at 45 / 80% of the reach: 0.052 / 0.052 m by position
  alone, 0.047 / 0.048 m with the heading; ipromps 20171228 -> 20171128 at 45%: 0.086 / 0.079 m);
- component j predicts its own end point shifted by p - q_j (the giver is where the hand is,
  not where the demonstration's hand was);
- the OTP is the mixture's main mode: the weighted mean of the predictions within
  `MODE_BANDWIDTH` of the densest one (the mean of two competing goals lies between them,
  where no giver hands anything: a robot should head for the likelier goal and re-plan);
  its covariance is the weighted spread of *all* the predictions around it (so competing
  goals show as uncertainty) plus `FLOOR_STD`, scaled by a factor calibrated on held-out
  reaches; the phase is the weighted progress.

With one dominant component this is the nearest-demonstration rule; `novelty` (the smallest
RMS path distance) says how far the observed motion is from everything the model was taught,
which the evidence gate (`estimators.otp.evidence_gate`) uses to give way to the hand.

**Two frames.** Every reach is a component twice: once in the giver frame (the path relative
to the giver's shoulders: it follows a giver who stands elsewhere or turns) and once in the
robot frame (the path where it was taught: it keeps what the set-up says, e.g. which goal a
reach from this spot went to). The likelihood chooses between them: a giver standing where the
taught givers stood matches the robot-frame paths at least as closely, and without shoulders
(the giver frame's origin then is a guess from the resting hand, which puts every taught reach's
start at the same point) much more closely; a giver elsewhere matches only the giver-frame ones.
Leave-one-out on the kinesthetic set at 80% of the reach: 0.080 m with the giver frame alone,
0.055 m with both (the static OTP then averaged in after the mode, as below it no longer is).

**The static OTP is the mixture's prior.** Given the static OTP s and its honest covariance S
(`MatchTracker`'s `prior`), component j's weight is also multiplied by N(pred_j; s, S): the
body-based guess makes the goals near it more likely before the path tells them apart, and the
estimate is still the main mode of the posterior. This replaces a precision-weighted average of
the mode and the static OTP, which moved a right mode toward a static OTP 0.2-0.4 m away whenever
goals competed (kinesthetic leave-one-out at 45%: 0.094 m averaged, 0.052 m as the prior).
Without a prior (`prior` None) the weights are the path likelihood alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from estimators.otp.integrated_otp import largest_eigenvalue

if TYPE_CHECKING:
    from collections.abc import Sequence

    from estimators.geometry.giver_frame import GiverFrame

PATH_POINTS = 40
PATH_SIGMA = 0.05
PATH_MEMORY = 0.7
POINT_SIGMA = 0.012
FLOOR_STD = 0.02
MODE_BANDWIDTH = 0.05
# Novelty (m) at which the covariance doubles: in-session reaches lie 0.01-0.02 m from a
# taught path, reaches of another session 0.02-0.05 m, of another set-up 0.1-0.2 m.
NOVELTY_SCALE = 0.015
# The largest standard deviation (m) the estimate claims along any axis: an object is presented
# within an arm's length (~0.7 m, 2 sigma) of the hand, however unlike the taught paths the
# motion is (without it a novel path showed ellipsoids metres across).
MAX_STD = 0.35
# The heading term (module docstring). A path 45 degrees off the hand's heading loses 1.6 nats
# of log-weight, one at 90 degrees 5.6: a preference, not a veto, as a tracked hand wavers.
HEADING_SIGMA = 0.3
# The move (m) over which the hand's heading is read: as the evidence gate reads it
# (`evidence_gate.HEADING_MIN_MOVE_M`), well above a Kinect's 5 mm jitter at rest. Over 3 cm the
# synthetic collaboration policy's reluctant givers waited longer with the policy than without.
HEADING_STEP = 0.05
# A longer move between two readings (across a dropout, or a tracker's jump: the shipped
# demo_05 jumps 0.18 m) says nothing of the direction at one point of a path. Three steps: a
# hand at 2 m/s moves 7 cm between two 30 Hz frames.
HEADING_MAX_STEP = 0.15


@dataclass(frozen=True)
class MatchEstimate:
    """The mixture's estimate after the latest sample (giver frame).

    Attributes:
        otp: shape (3,), the predicted end point (the posterior's main mode).
        cov: shape (3, 3), its covariance (calibrated: what is shown and what the gate mixes).
        spread: shape (3, 3), the uncalibrated spread of the components' predictions (with the
            floor and novelty inflation): how much the competing goals disagree, against which
            the engine reads lambda, the dynamic estimate's share beside the static prior.
        phase: weighted progress of the matched points, in [0, 1].
        novelty: smallest RMS distance (m) of the observed path to a training path.
        weights: shape (C,), the components' posterior weights (C = M reaches, or 2 M with both
            frames: the giver frame's first).
        path_otp, path_cov: shapes (3,) and (3, 3), the same from the path likelihood alone
            (without the static prior: the dynamic OTP); `otp` and `cov` when there is no prior.
    """

    otp: np.ndarray
    cov: np.ndarray
    phase: float
    novelty: float
    weights: np.ndarray
    spread: np.ndarray
    path_otp: np.ndarray
    path_cov: np.ndarray


class ReachLibrary:
    """The training reaches' hand paths in the giver frame.

    Args:
        paths: shape (M, P, 3), each reach resampled at P evenly spaced progress values.
        cov_scale: factor on the mixture covariance (see `calibrated_scale`).
        robot_paths: shape (M, P, 3) or None, the same reaches in the robot frame (see the
            module docstring). Kept as arrays only: each handover maps them into its giver
            frame and searches them there (`MatchTracker`).
    """

    def __init__(self, paths: np.ndarray, cov_scale: float = 1.0, robot_paths: np.ndarray | None = None) -> None:
        paths = _checked_paths(paths, "reach_paths")
        self.paths = paths
        self.cov_scale = float(cov_scale)
        self.robot_paths: np.ndarray | None = None
        self._robot_library: ReachLibrary | None = None
        if robot_paths is not None:
            self.robot_paths = _checked_paths(robot_paths, "reach_paths_robot")
            if self.robot_paths.shape != paths.shape:
                raise ValueError(
                    f"reach_paths_robot: expected the shape of reach_paths {paths.shape}, got {self.robot_paths.shape}"
                )
        starts = paths[:, :-1, :]  # segment starts (M, P-1, 3)
        self._ab = np.diff(paths, axis=1)
        self._len2 = np.maximum(np.einsum("msk,msk->ms", self._ab, self._ab), 1e-12)
        self.ends = paths[:, -1, :].copy()
        # `nearest` runs on every sample of a handover: what does not depend on the sample is
        # computed here. Positions are taken about the paths' centroid so that the expanded
        # squared distances below lose no precision to the distance from the giver frame's origin.
        self._centre = paths.reshape(-1, 3).mean(axis=0)
        a_c = starts - self._centre
        # (3, 2 M (P-1)): every segment's start, then every segment's step, one column each: p @
        # this gives p.a and p.ab as two contiguous (M, P-1) blocks (5x faster than the (N, 3) @ p
        # of the row layout, and the elementwise work below runs on contiguous arrays).
        self._starts_and_steps = np.ascontiguousarray(np.concatenate([a_c.reshape(-1, 3), self._ab.reshape(-1, 3)]).T)
        self._a_ab = np.einsum("msk,msk->ms", a_c, self._ab)  # (M, P-1)
        self._a_a = np.einsum("msk,msk->ms", a_c, a_c)
        self._row_starts = np.arange(paths.shape[0]) * (paths.shape[1] - 1)
        self._a_flat, self._ab_flat = starts.reshape(-1, 3), self._ab.reshape(-1, 3)
        self._tangents = self._ab_flat / np.sqrt(self._len2.reshape(-1))[:, None]  # unit, (M (P-1), 3)

    @property
    def size(self) -> int:
        return int(self.paths.shape[0])

    def robot_frame_library(self) -> ReachLibrary | None:
        """The robot-frame paths as a library of their own, built on first use; None without them.

        Only the robot-frame nearest-demonstration baseline of the evaluation searches them
        there (a handover maps them into its giver frame instead, `MatchTracker`).
        """
        if self.robot_paths is None:
            return None
        if self._robot_library is None:
            self._robot_library = ReachLibrary(self.robot_paths)
        return self._robot_library

    def nearest(self, point: np.ndarray, exclude: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The nearest point of every path to `point` (3,).

        Returns:
            (distances (M,), nearest points (M, 3), progress of those points (M,) in [0, 1]).
        """
        p = np.asarray(point, dtype=float) - self._centre
        m, n_seg = self._len2.shape
        p_a, p_ab = (p @ self._starts_and_steps).reshape(2, m, n_seg)  # p.a and p.ab per segment
        along = p_ab - self._a_ab  # (p - a).ab
        u = along / self._len2
        np.minimum(np.maximum(u, 0.0, out=u), 1.0, out=u)  # (np.clip's wrapper costs more)
        # |p - a - u ab|^2 expanded: |p - a|^2 - 2 u (p - a).ab + u^2 |ab|^2, in place.
        d2 = p_a * -2.0
        d2 += self._a_a
        d2 += float(p @ p)
        grow = u * self._len2
        grow -= along
        grow -= along
        grow *= u
        d2 += grow
        seg = np.argmin(d2, axis=1)
        best = self._row_starts + seg  # flat (M (P-1)) indices: one gather per array
        u_best = u.take(best)
        dist = np.sqrt(np.maximum(d2.take(best), 0.0))
        q = self._a_flat.take(best, axis=0) + u_best[:, None] * self._ab_flat.take(best, axis=0)
        progress = (seg + u_best) * (1.0 / (self.paths.shape[1] - 1))
        if exclude is not None:
            dist[exclude] = np.inf
        return dist, q, progress

    def tangents_at(self, progress: np.ndarray) -> np.ndarray:
        """Every path's unit direction (M, 3) at its progress value (M,) in [0, 1], as `nearest`
        returns them (at a point between two segments, the later one's)."""
        n_seg = self.paths.shape[1] - 1
        seg = np.minimum((np.asarray(progress) * n_seg).astype(int), n_seg - 1)
        return self._tangents.take(self._row_starts + seg, axis=0)

    def to_arrays(self) -> dict[str, np.ndarray]:
        arrays = {"reach_paths": self.paths, "match_cov_scale": np.array(self.cov_scale)}
        if self.robot_paths is not None:
            arrays["reach_paths_robot"] = self.robot_paths
        return arrays


class MatchTracker:
    """The mixture's running state over one handover (one call per new hand sample).

    Args:
        library: the training reaches.
        exclude: a component, or several, to leave out (the calibration on the training set).
        frame: the handover's giver frame. With it, and robot-frame paths in the library, the
            mixture has both frames' components (the giver frame's first, then the robot frame's).
        prior: the static OTP as the components' prior: its mean (3,) and covariance (3, 3) in
            the giver frame (see the module docstring), or None.
    """

    def __init__(
        self,
        library: ReachLibrary,
        exclude: int | Sequence[int] | None = None,
        frame: GiverFrame | None = None,
        prior: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        self.library = library
        self.exclude = exclude
        self._prior: tuple[np.ndarray, np.ndarray] | None = None
        if prior is not None:
            mean, cov = np.asarray(prior[0], dtype=float), np.asarray(prior[1], dtype=float)
            if mean.shape != (3,) or cov.shape != (3, 3) or not (np.all(np.isfinite(mean)) and np.all(np.isfinite(cov))):
                raise ValueError(f"prior: expected a finite mean (3,) and covariance (3, 3), got {mean.shape} and {cov.shape}")
            self._prior = (mean, -0.5 * np.linalg.inv(cov))
        # The paths searched: the giver-frame ones, then (with a frame) the robot-frame ones
        # mapped into this handover's giver frame, (p - o) R: distances are the same in either
        # frame, and one search over both costs less than two.
        self._search = library
        if frame is not None and library.robot_paths is not None:
            rotation, origin = np.asarray(frame.rotation, dtype=float), np.asarray(frame.origin, dtype=float)
            mapped = (library.robot_paths - origin) @ rotation
            self._search = ReachLibrary(np.concatenate([library.paths, mapped]))
        # Each left-out reach in every frame the search holds (frame k's copy of reach j is k * M + j).
        self._left_out = (
            None
            if exclude is None
            else (
                np.atleast_1d(np.asarray(exclude, dtype=int))[None, :] + np.arange(0, self._search.size, library.size)[:, None]
            ).ravel()
        )
        self._sum_d2 = np.zeros(self._search.size)
        self._weight = 0.0
        # The heading term: where the heading was last read, and the running mean's sum and weight.
        self._heading_from: np.ndarray | None = None
        self._sum_turn = np.zeros(self._search.size)
        self._turn_weight = 0.0
        self.n = 0
        self.last: MatchEstimate | None = None

    def components(self, hand_giver: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every component's distance to the hand (giver frame, (3,)), prediction (giver frame) and
        progress, (C,), (C, 3), (C,), none left out: what `add` matches. Trackers over the same
        library and frame may share them (the calibration replays a reach twice at once)."""
        hand = np.asarray(hand_giver, dtype=float)
        dist, q, progress = self._search.nearest(hand)
        return dist, self._search.ends + (hand - q), progress

    def add(self, hand_giver: np.ndarray, components: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> MatchEstimate:
        """Match one more observed sample (giver frame, shape (3,)) and return the estimate.

        `components`: this sample's `components`, when already computed (not modified here).
        """
        lib = self.library
        hand = np.asarray(hand_giver, dtype=float)
        dist, preds, progress = components if components is not None else self.components(hand)
        if self._left_out is not None:
            dist = dist.copy()
            dist[self._left_out] = np.inf
        finite = np.isfinite(dist) if self.exclude is not None else None
        d2_now = dist * dist if finite is None else np.where(finite, dist * dist, 0.0)
        self._sum_d2 *= PATH_MEMORY
        self._sum_d2 += d2_now
        self._weight = PATH_MEMORY * self._weight + 1.0
        self.n += 1
        mean_d2 = self._sum_d2 / self._weight
        logw = mean_d2 * (-1.0 / (2 * PATH_SIGMA**2)) - d2_now * (1.0 / (2 * POINT_SIGMA**2))
        self._read_heading(hand, progress)
        if self._turn_weight > 0.0:
            logw -= self._sum_turn * (1.0 / (self._turn_weight * 2 * HEADING_SIGMA**2))
        if finite is not None:
            logw[~finite] = -np.inf
        novelty = math.sqrt(float(mean_d2.min() if finite is None else np.min(mean_d2[finite])))
        # Far from every taught path, the spread between taught goals understates the error.
        inflation = 1.0 + (novelty / NOVELTY_SCALE) ** 2
        if self._prior is None:
            path_w = _normalised(logw[None, :])
            w, otp = path_w[0], mixture_modes(preds, path_w)[0]
            spread = _spreads(preds, otp[None, :], path_w, inflation)[0]
            cov = capped(lib.cov_scale * spread)
            path_otp, path_cov = otp, cov
        else:
            # The posterior (with the static prior) and the paths' own weighting, row by row: one
            # normalisation, one mode kernel and one spread for both (this runs on every sample).
            mean, half_precision = self._prior
            off = preds - mean
            both = np.empty((2, logw.size))
            np.add(logw, ((off @ half_precision) * off).sum(axis=1), out=both[0])
            both[1] = logw
            weights = _normalised(both)
            modes = mixture_modes(preds, weights)
            spreads = _spreads(preds, modes, weights, inflation)
            (w, _), (otp, path_otp), spread = weights, modes, spreads[0]
            cov, path_cov = capped(lib.cov_scale * spread), capped(lib.cov_scale * spreads[1])
        self.last = MatchEstimate(otp, cov, float(w @ progress), novelty, w, capped(spread), path_otp, path_cov)
        return self.last

    def _read_heading(self, hand: np.ndarray, progress: np.ndarray) -> None:
        """Once the hand (3,) is `HEADING_STEP` from where the heading was last read, add every
        component's 1 - cos(angle) between that move and its path's direction at its matched
        point (progress (C,)) to the running mean. A move longer than `HEADING_MAX_STEP` (across
        a dropout, or a tracker's jump) is no heading at one point: the reading starts afresh there."""
        if self._heading_from is None:
            if math.isfinite(float(hand.sum())):
                self._heading_from = hand.copy()
            return
        move = hand - self._heading_from
        length = math.sqrt(float(move @ move))
        if not HEADING_STEP <= length < math.inf:  # (a non-finite hand reads nothing, NaN included)
            return
        self._heading_from = hand.copy()
        if length > HEADING_MAX_STEP:
            return
        cos = self._search.tangents_at(progress) @ (move / length)
        self._sum_turn *= PATH_MEMORY
        self._sum_turn += 1.0 - cos
        self._turn_weight = PATH_MEMORY * self._turn_weight + 1.0


def _checked_paths(paths: np.ndarray, name: str) -> np.ndarray:
    """`paths` as float (M >= 1, P >= 2, 3) with finite positions; a one-line error naming the array otherwise."""
    paths = np.asarray(paths, dtype=float)
    if paths.ndim != 3 or paths.shape[2] != 3 or paths.shape[0] < 1 or paths.shape[1] < 2:
        raise ValueError(f"{name}: expected shape (M >= 1, P >= 2, 3), got {paths.shape}")
    if not np.all(np.isfinite(paths)):
        raise ValueError(f"{name}: expected finite positions")
    return paths


def _normalised(logw: np.ndarray) -> np.ndarray:
    """Weights (K, C), each row summing to 1, from log-weights (K, C)."""
    w = np.exp(logw - logw.max(axis=1, keepdims=True))
    w /= w.sum(axis=1, keepdims=True)
    return w


def _spreads(preds: np.ndarray, about: np.ndarray, w: np.ndarray, inflation: float) -> np.ndarray:
    """The weighted spreads (K, 3, 3) of the predictions (C, 3) about K points (K, 3) under K
    weightings (K, C), floored and inflated."""
    offsets = preds[None, :, :] - about[:, None, :]  # (K, C, 3)
    spread = (offsets.transpose(0, 2, 1) * w[:, None, :]) @ offsets
    spread.reshape(-1, 9)[:, ::4] += FLOOR_STD**2
    spread *= inflation
    return spread


def capped(cov: np.ndarray, max_std: float = MAX_STD) -> np.ndarray:
    """`cov` (3, 3) scaled down, shape kept, so that no axis has a standard deviation above `max_std`."""
    if float(cov.trace()) <= max_std**2:
        return cov  # the largest eigenvalue is at most the trace (the common case: no eigen-solve)
    top = largest_eigenvalue(cov)
    return cov * (max_std**2 / top) if top > max_std**2 else cov


def mixture_mode(points: np.ndarray, weights: np.ndarray, bandwidth: float = MODE_BANDWIDTH) -> np.ndarray:
    """The weighted mean of the points near the densest one (points (M, 3), weights (M,)) -> (3,)."""
    return mixture_modes(points, np.asarray(weights, dtype=float)[None, :], bandwidth)[0]


def mixture_modes(points: np.ndarray, weights: np.ndarray, bandwidth: float = MODE_BANDWIDTH) -> np.ndarray:
    """`mixture_mode` of the same points (M, 3) under K weightings (K, M) -> (K, 3), one kernel for all.

    A point counts under a weighting when its weight is above 1e-6 of that weighting's largest.
    """
    counts = weights > 1e-6 * weights.max(axis=1, keepdims=True)
    live = np.flatnonzero(counts.any(axis=0))
    pts, w = points.take(live, axis=0), (weights * counts).take(live, axis=1)
    centred = pts - pts[0]  # the Gram form below loses no precision to the points' distance from the origin
    # The kernel built in place in the Gram matrix's buffer (this runs on every frame):
    # |a - b|^2 = |a|^2 + |b|^2 - 2 a.b, then exp(-d^2 / 2 h^2).
    kernel = centred @ centred.T
    sq = kernel.diagonal().copy()
    kernel *= -2.0
    kernel += sq[:, None]
    kernel += sq[None, :]
    kernel *= -0.5 / bandwidth**2
    np.exp(kernel, out=kernel)
    densest = np.argmax(w @ kernel, axis=1)  # the kernel is symmetric: (w K)_i = (K w)_i
    local = w * kernel.take(densest, axis=0)
    return (local @ pts) / local.sum(axis=1, keepdims=True)


def resampled_path(hand_giver: np.ndarray, n: int = PATH_POINTS) -> np.ndarray:
    """A reach's hand path (m, 3) resampled at n evenly spaced path-length fractions, shape (n, 3)."""
    pts = np.asarray(hand_giver, dtype=float)
    steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    s = np.r_[0.0, np.cumsum(steps)]
    if s[-1] <= 0:
        return np.repeat(pts[:1], n, axis=0)
    keep = np.r_[True, steps > 0]
    z = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(z, s[keep], pts[keep, k]) for k in range(3)])


# Shares of each held-out reach's samples at which the calibration scores the mixture.
CALIBRATION_SHARES = (0.1, 0.3, 0.5, 0.7, 0.9)
# The 2-sigma ellipsoid should hold this share of held-out errors.
TARGET_COVERAGE = 0.9


# Reaches ending within this distance of each other go to one goal: the mode kernel
# (`MODE_BANDWIDTH`) does not tell their ends apart.
GOAL_RADIUS = 2 * MODE_BANDWIDTH


def calibrated_scale(library: ReachLibrary, observed: list[np.ndarray], frames: list[GiverFrame] | None = None) -> float:
    """Covariance factor making the 2-sigma ellipsoid hold `TARGET_COVERAGE` of held-out errors.

    The held-out errors are the training reaches replayed twice each, as the mixture meets
    reaches live: toward a taught goal (reach j's own component left out) and toward a goal
    it was not taught (every component ending within `GOAL_RADIUS` of reach j's end left out:
    another session's objects and places). Cheap, as the mixture needs no refit. A reach
    whose goal every other reach shares is replayed only the first way. The factor scales the
    spread before `capped`: where the cap binds, fewer errors fall inside than the target (a
    region wide enough for every untaught goal would be of no use to show).

    Args:
        observed: per training reach (same order as the library), its observed hand samples (m_j, 3).
        frames: per training reach, its giver frame (the robot-frame components need it).
    """
    m2: list[float] = []
    unscaled = ReachLibrary(library.paths, 1.0, library.robot_paths)
    ends = library.ends
    for j, samples in enumerate(observed):
        if library.size < 2 or len(samples) < 2:
            continue
        same_goal = np.flatnonzero(np.linalg.norm(ends - ends[j], axis=1) <= GOAL_RADIUS)
        left_out: list[int | list[int]] = [j] if same_goal.size in (1, library.size) else [j, same_goal.tolist()]
        targets = {max(int(round(share * (len(samples) - 1))), 0) for share in CALIBRATION_SHARES}
        trackers = [MatchTracker(unscaled, exclude=e, frame=frames[j] if frames is not None else None) for e in left_out]
        for k, p in enumerate(samples):
            shared = trackers[0].components(p)  # the same for both replays: one search
            for tracker in trackers:
                est = tracker.add(p, shared)
                if k in targets:
                    err = samples[-1] - est.otp
                    m2.append(float(err @ np.linalg.solve(est.cov, err)))
    if not m2:
        return 1.0
    return float(np.clip(np.quantile(m2, TARGET_COVERAGE) / 4.0, 0.05, 1e4))


__all__ = [
    "CALIBRATION_SHARES",
    "FLOOR_STD",
    "GOAL_RADIUS",
    "HEADING_MAX_STEP",
    "HEADING_SIGMA",
    "HEADING_STEP",
    "MAX_STD",
    "MODE_BANDWIDTH",
    "MatchEstimate",
    "MatchTracker",
    "NOVELTY_SCALE",
    "PATH_MEMORY",
    "PATH_POINTS",
    "PATH_SIGMA",
    "POINT_SIGMA",
    "ReachLibrary",
    "TARGET_COVERAGE",
    "calibrated_scale",
    "capped",
    "mixture_mode",
    "mixture_modes",
    "resampled_path",
]
