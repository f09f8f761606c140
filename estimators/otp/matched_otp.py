"""Matched-demonstration OTP: a mixture with one component per training reach.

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
0.055 m with both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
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


@dataclass(frozen=True)
class MatchEstimate:
    """The mixture's estimate after the latest sample (giver frame).

    Attributes:
        otp: shape (3,), the predicted end point.
        cov: shape (3, 3), its covariance (calibrated: what is shown and what the gate mixes).
        spread: shape (3, 3), the uncalibrated spread of the components' predictions (with the
            floor and novelty inflation): how much the competing goals disagree, which is what
            the fusion with the static OTP weighs (the calibrated covariance also carries the
            heavy tail of wrongly picked goals, and would hand every typical case to the static OTP).
        phase: weighted progress of the matched points, in [0, 1].
        novelty: smallest RMS distance (m) of the observed path to a training path.
        weights: shape (C,), the components' posterior weights (C = M reaches, or 2 M with both
            frames: the giver frame's first).
    """

    otp: np.ndarray
    cov: np.ndarray
    phase: float
    novelty: float
    weights: np.ndarray
    spread: np.ndarray | None = None


class ReachLibrary:
    """The training reaches' hand paths in the giver frame.

    Args:
        paths: shape (M, P, 3), each reach resampled at P evenly spaced progress values.
        cov_scale: factor on the mixture covariance (see `calibrated_scale`).
        robot_paths: shape (M, P, 3) or None, the same reaches in the robot frame (see the
            module docstring); kept as `robot`, a library of its own.
    """

    def __init__(
        self, paths: np.ndarray, cov_scale: float = 1.0, robot_paths: np.ndarray | None = None, *, name: str = "reach_paths"
    ) -> None:
        paths = np.asarray(paths, dtype=float)
        if paths.ndim != 3 or paths.shape[2] != 3 or paths.shape[0] < 1 or paths.shape[1] < 2:
            raise ValueError(f"{name}: expected shape (M >= 1, P >= 2, 3), got {paths.shape}")
        if not np.all(np.isfinite(paths)):
            raise ValueError(f"{name}: expected finite positions")
        self.paths = paths
        self.cov_scale = float(cov_scale)
        self.robot: ReachLibrary | None = None
        if robot_paths is not None:
            self.robot = ReachLibrary(robot_paths, name="reach_paths_robot")
            if self.robot.paths.shape != paths.shape:
                raise ValueError(
                    f"reach_paths_robot: expected the shape of reach_paths {paths.shape}, got {self.robot.paths.shape}"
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
        # (M * 2 (P-1), 3): per path its segments' starts, then their steps.
        self._starts_and_steps = np.concatenate([a_c, self._ab], axis=1).reshape(-1, 3)
        self._a_ab = np.einsum("msk,msk->ms", a_c, self._ab)  # (M, P-1)
        self._a_a = np.einsum("msk,msk->ms", a_c, a_c)
        self._row_starts = np.arange(paths.shape[0]) * (paths.shape[1] - 1)
        self._a_flat, self._ab_flat = starts.reshape(-1, 3), self._ab.reshape(-1, 3)

    @property
    def size(self) -> int:
        return int(self.paths.shape[0])

    def nearest(self, point: np.ndarray, exclude: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The nearest point of every path to `point` (3,).

        Returns:
            (distances (M,), nearest points (M, 3), progress of those points (M,) in [0, 1]).
        """
        p = np.asarray(point, dtype=float) - self._centre
        m, n_seg = self._len2.shape
        proj = (self._starts_and_steps @ p).reshape(m, 2, n_seg)  # p.a and p.ab per segment
        along = proj[:, 1] - self._a_ab  # (p - a).ab
        u = np.minimum(np.maximum(along / self._len2, 0.0), 1.0)
        # |p - a - u ab|^2 expanded: |p - a|^2 - 2 u (p - a).ab + u^2 |ab|^2.
        d2 = (float(p @ p) - 2.0 * proj[:, 0] + self._a_a) - u * (2.0 * along - u * self._len2)
        seg = np.argmin(d2, axis=1)
        best = self._row_starts + seg  # flat (M (P-1)) indices: one gather per array
        u_best = u.take(best)
        dist = np.sqrt(np.maximum(d2.take(best), 0.0))
        q = self._a_flat.take(best, axis=0) + u_best[:, None] * self._ab_flat.take(best, axis=0)
        progress = (seg + u_best) * (1.0 / (self.paths.shape[1] - 1))
        if exclude is not None:
            dist[exclude] = np.inf
        return dist, q, progress

    def to_arrays(self) -> dict[str, np.ndarray]:
        arrays = {"reach_paths": self.paths, "match_cov_scale": np.array(self.cov_scale)}
        if self.robot is not None:
            arrays["reach_paths_robot"] = self.robot.paths
        return arrays


class MatchTracker:
    """The mixture's running state over one handover (one call per new hand sample).

    Args:
        library: the training reaches.
        exclude: a component to leave out (leave-one-out calibration on the training set).
        frame: the handover's giver frame. With it, and robot-frame paths in the library, the
            mixture has both frames' components (the giver frame's first, then the robot frame's).
    """

    def __init__(self, library: ReachLibrary, exclude: int | None = None, frame: GiverFrame | None = None) -> None:
        self.library = library
        self.exclude = exclude
        self._robot = library.robot if frame is not None else None
        if frame is not None:
            # The frame's map, kept as plain arrays: giver -> robot is p R^T + o.
            self._rotation, self._origin = np.asarray(frame.rotation, dtype=float), np.asarray(frame.origin, dtype=float)
        self._sum_d2 = np.zeros(library.size * (2 if self._robot is not None else 1))
        self._weight = 0.0
        self.n = 0
        self.last: MatchEstimate | None = None

    def _components(self, hand: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every component's distance to `hand` (giver frame, (3,)), prediction (giver frame) and progress: (C,), (C, 3), (C,)."""
        lib = self.library
        dist, q, progress = lib.nearest(hand, self.exclude)
        preds = lib.ends + (hand - q)
        if self._robot is None:
            return dist, preds, progress
        hand_robot = hand @ self._rotation.T + self._origin
        dist_r, q_r, progress_r = self._robot.nearest(hand_robot, self.exclude)
        # The robot-frame prediction, mapped into the giver frame: (end + hand - q - o) R.
        preds_r = (self._robot.ends + (hand_robot - self._origin - q_r)) @ self._rotation
        return np.concatenate([dist, dist_r]), np.concatenate([preds, preds_r]), np.concatenate([progress, progress_r])

    def add(self, hand_giver: np.ndarray) -> MatchEstimate:
        """Match one more observed sample (giver frame, shape (3,)) and return the estimate."""
        lib = self.library
        hand = np.asarray(hand_giver, dtype=float)
        dist, preds, progress = self._components(hand)
        finite = np.isfinite(dist)
        d2_now = np.where(finite, dist * dist, 0.0) if self.exclude is not None else dist * dist
        self._sum_d2 *= PATH_MEMORY
        self._sum_d2 += d2_now
        self._weight = PATH_MEMORY * self._weight + 1.0
        self.n += 1
        mean_d2 = self._sum_d2 / self._weight
        logw = mean_d2 * (-1.0 / (2 * PATH_SIGMA**2)) - d2_now * (1.0 / (2 * POINT_SIGMA**2))
        if self.exclude is not None:
            logw[~finite] = -np.inf
        w = np.exp(logw - logw.max())
        w /= w.sum()
        otp = mixture_mode(preds, w)
        spread = preds - otp
        cov = (spread.T * w) @ spread
        cov.flat[::4] += FLOOR_STD**2
        novelty = math.sqrt(float(mean_d2.min() if self.exclude is None else np.min(mean_d2[finite])))
        # Far from every taught path, the spread between taught goals understates the error.
        inflation = 1.0 + (novelty / NOVELTY_SCALE) ** 2
        cov *= inflation
        self.last = MatchEstimate(otp, capped(lib.cov_scale * cov), float(w @ progress), novelty, w, capped(cov))
        return self.last


def capped(cov: np.ndarray, max_std: float = MAX_STD) -> np.ndarray:
    """`cov` (3, 3) scaled down, shape kept, so that no axis has a standard deviation above `max_std`."""
    if float(cov.trace()) <= max_std**2:
        return cov  # the largest eigenvalue is at most the trace (the common case: no eigen-solve)
    top = float(np.linalg.eigvalsh(cov)[-1])
    return cov * (max_std**2 / top) if top > max_std**2 else cov


def mixture_mode(points: np.ndarray, weights: np.ndarray, bandwidth: float = MODE_BANDWIDTH) -> np.ndarray:
    """The weighted mean of the points near the densest one (points (M, 3), weights (M,)) -> (3,)."""
    live = np.flatnonzero(weights > 1e-6 * weights.max())
    pts, w = points[live], weights[live]
    centred = pts - pts[0]  # the Gram form below loses no precision to the points' distance from the origin
    sq = np.einsum("mk,mk->m", centred, centred)
    d2 = sq[:, None] + sq[None, :] - 2.0 * (centred @ centred.T)
    kernel = np.exp(d2 * (-0.5 / bandwidth**2))
    k = int(np.argmax(kernel @ w))
    local = w * kernel[k]
    return local @ pts / local.sum()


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


def calibrated_scale(library: ReachLibrary, observed: list[np.ndarray], frames: list[GiverFrame] | None = None) -> float:
    """Covariance factor making the 2-sigma ellipsoid hold `TARGET_COVERAGE` of held-out errors.

    Leave-one-out over the training reaches themselves (component j left out while reach j is
    replayed): cheap, as the mixture needs no refit.

    Args:
        observed: per training reach (same order as the library), its observed hand samples (m_j, 3).
        frames: per training reach, its giver frame (the robot-frame components need it).
    """
    m2: list[float] = []
    unscaled = ReachLibrary(library.paths, 1.0, library.robot.paths if library.robot is not None else None)
    for j, samples in enumerate(observed):
        if library.size < 2 or len(samples) < 2:
            continue
        tracker = MatchTracker(unscaled, exclude=j, frame=frames[j] if frames is not None else None)
        targets = {max(int(round(share * (len(samples) - 1))), 0) for share in CALIBRATION_SHARES}
        for k, p in enumerate(samples):
            est = tracker.add(p)
            if k in targets:
                err = samples[-1] - est.otp
                m2.append(float(err @ np.linalg.solve(est.cov, err)))
    if not m2:
        return 1.0
    return float(np.clip(np.quantile(m2, TARGET_COVERAGE) / 4.0, 0.05, 1e4))


__all__ = [
    "CALIBRATION_SHARES",
    "FLOOR_STD",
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
    "resampled_path",
]
