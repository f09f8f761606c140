"""Never worse than the evidence: the learned estimate gives way to the hand.

Two weights, both from what is observed right now:

- **novelty**: the observed path's smallest RMS distance to a training path
  (`estimators.otp.matched_otp`). Motion unlike everything taught says the learned dynamic
  estimate does not apply: trust `in_distribution = 1 / (1 + (novelty / NOVELTY_SIGMA)^4)`
  of it (about 1 for reaches like the taught ones, 0.01-0.02 m away; a half at NOVELTY_SIGMA;
  nothing for another set-up's, 0.1-0.2 m away), and the rest of the *model-free* estimate: the static OTP fused with the hand, the
  hand's variance `HAND_STD^2 + (TO_GO_SHARE * |static - hand|)^2` (far from the static OTP
  early in a reach, the hand says little about where it will stop; near it, much), its
  covariance the two inputs' mixture (see `model_free`); the hand enters it where it would stop
  beside the static OTP going on along its heading (`heading_point`), not where it is;
- **arrival**: the hand's speed against the peak speed of this reach. A hand slowing to a stop
  is arriving, and where it stops is the OTP: `arrival = 1 - speed / peak` once the peak
  exceeds `MIN_PEAK_SPEED` (before that the reach has not really started). The arriving
  hypothesis' spread is the hand's noise, what its speed may still carry it (`STOP_TIME_S`),
  and `TO_GO_SHARE` of its distance from where the other two hypotheses put the OTP: givers
  pause short of it, and a pause reads as an arrival. Motion like the
  taught reaches needs to slow further before its slowing counts, because the learned estimate
  already knows how those reaches slow: the weight is `arrival^(1 + RECOGNISED_SLOWING *
  in_distribution)` (ipromps givers are at a quarter of their peak speed by mid-reach and still
  0.15 m from the end, where the taught reaches' ends are right), and its in-distribution share
  counts only as far as the hand is plausible as the OTP under the learned estimate
  (`plausibility`: a hand slowing 0.3 m short of where a confident learned estimate puts the
  OTP is pausing, or its tracker stalled, as in three kinesthetic reaches mid-way).

With the giver's body tracked, both hand hypotheses count only as far as the hand is held out
from it (`held_out`): a hand beside the body or on the table near it is at no OTP, wherever it
pauses. Givers make a first move, pause, and then reach; without this the pause read as an
arrival and the estimate jumped to the hand at the giver's side. `held_out` rises from 0 at
`BODY_REACH_M[0]` to 1 at `BODY_REACH_M[1]` (horizontal distance from the shoulder midpoint,
the giver frame's origin); below it the arrival weight is scaled down and the hand's variance
in the model-free fusion scaled up by the same share. Without shoulders the giver frame's
origin is a guess from the resting hand (`geometry.giver_frame`), so the engine passes
`held` 1.

    estimate = (1 - arrival) * [in_distribution * learned + (1 - in_distribution) * model_free] + arrival * hand

and the covariance mixes the same way (each hypothesis' covariance plus its offset from the
mean), so the shown ellipsoid covers all of them. The model-free and arriving hypotheses'
spreads are Gaussian-consistent standard deviations, reported as 90% ellipsoids like the
learned one's (`integrated_otp.NINETY_PERCENT_VARIANCE`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from estimators.geometry.giver_frame import GiverFrame
from estimators.otp.integrated_otp import (
    NINETY_PERCENT_VARIANCE,
    adjugate_form,
    reported_static_cov,
    static_prior_cov,
    trace_of_inverse,
)

NOVELTY_SIGMA = 0.03
TO_GO_SHARE = 0.5
MIN_PEAK_SPEED = 0.10
HAND_STD = 0.02
# A hand still moving at speed v has about v * STOP_TIME_S to go: a minimum-jerk reach of
# 1-1.5 s past its peak speed has 0.08-0.27 of its duration times its speed left. The arriving
# hypothesis's spread grows so (a slowing hand is not yet where it stops).
STOP_TIME_S = 0.25
# How much further a hand whose motion is like the taught reaches must slow before its slowing
# counts as arriving (see the module docstring): in distribution (1), a hand at half its peak
# speed is 0.03 arriving instead of 0.5, at a tenth 0.59 instead of 0.9.
RECOGNISED_SLOWING = 4.0
# Speed is measured over the samples of the last SPEED_WINDOW_S (tracker jitter at 30 Hz).
SPEED_WINDOW_S = 0.1
# A longer gap between new samples is a tracking dropout: it says nothing about the speed.
DROPOUT_S = 0.2
# A speed over less time than this is timestamp jitter, not motion: ipromps' rows carry a new
# hand sample 5-7 us after the last (the tracker's joints arrive as separate messages), which
# read as peaks of 137-9747 m/s, after which every hand looked arriving (11 of the 71 scored
# reaches of 20171228). A third of a 30 Hz frame.
MIN_SPEED_SPAN_S = 0.01
# A sample implying a speed above this (m/s) from the one before it is a tracking glitch, not
# the hand (the bound the console's skeleton cleaner takes for a real joint,
# `CleaningSettings.max_speed_mps`): Kinect trackers flip the hand joint between the giver's hand
# and the object or the receiver's hand, 0.15-0.2 m apart, for a frame (4.5-6 m/s at 30 Hz; 2.9%
# of the Kinect study's hand steps read over 3 m/s, ipromps' 0.16%). Such a sample sets neither
# the speed nor the reach's peak: a glitch in the first frames of a handover made the peak 5 m/s
# and every later speed read as arriving; later in a reach, over the speed window's 0.1 s, a
# flip read 1.5-2 m/s and set the peak, or kept a hand at rest looking on the move.
MAX_HAND_SPEED = 5.0
# Horizontal distance (m) of the hand from the giver's shoulder midpoint: a hand hanging or
# resting beside the body is 0.18-0.25 m from it (half the shoulder width); handed objects are
# held farther out (5th percentiles: the Kinect study's annotated OTPs lie 0.45 m or more in
# front, ipromps' reaches end 0.48 m or more from the shoulder midpoint). Between the two the
# hand's hypotheses come in linearly.
BODY_REACH_M = (0.25, 0.45)
# A hand that has moved less than this (m) from the reach's start has no heading yet (tracker
# jitter is about 1 cm; a reach's first tenth covers 3-7 cm).
HEADING_MIN_MOVE_M = 0.05
_MIN_HELD = 1e-6  # below it the hand's share of the fusion is 0 to machine precision


@dataclass(frozen=True)
class GateWeights:
    """Attributes:
    in_distribution: weight of the learned estimate against the hand, in [0, 1].
    arrival: weight of the hand because it is arriving, in [0, 1].
    hand_speed: the hand's speed now (m/s): how far it may still go (see STOP_TIME_S).
    novelty: the observed path's RMS distance (m) to the nearest training path that
        `in_distribution` came from (NaN where not given).
    """

    in_distribution: float
    arrival: float
    hand_speed: float = 0.0
    novelty: float = math.nan

    @property
    def learned(self) -> float:
        """Total weight left on the learned estimate."""
        return (1.0 - self.arrival) * self.in_distribution

    @property
    def shares(self) -> tuple[float, float, float]:
        """The three hypotheses' shares of the estimate, summing to 1: (learned, model-free, arriving hand)."""
        return self.learned, (1.0 - self.arrival) * (1.0 - self.in_distribution), self.arrival


@dataclass(frozen=True)
class GateReading:
    """What the gate weighed for one estimate: its weights and the three hypotheses it mixed.

    Attributes:
        weights: the gate's weights (`shares` gives each hypothesis' share of the estimate).
        frame: the handover's giver frame, in which the hypotheses are kept.
        learned_giver, model_free_giver, hand_giver: shape (3,) each, giver frame: the learned
            estimate (the mixture's posterior mode), the model-free one (`model_free`), the hand.
    """

    weights: GateWeights
    frame: GiverFrame
    learned_giver: np.ndarray
    model_free_giver: np.ndarray
    hand_giver: np.ndarray

    def hypotheses(self) -> np.ndarray:
        """The learned, model-free and arriving-hand hypotheses in the robot base frame, shape (3, 3)."""
        return self.frame.to_robot(np.stack([self.learned_giver, self.model_free_giver, self.hand_giver]))


class ArrivalMeter:
    """Speed of the hand against this reach's peak speed (one instance per handover)."""

    def __init__(self) -> None:
        self._recent: deque[tuple[float, list[float]]] = deque(maxlen=64)
        self.peak = 0.0
        self.speed = 0.0
        self._glitch: list[float] | None = None  # the last sample taken for a glitch, until one is taken

    def add(self, t: float, hand: np.ndarray) -> float:
        """One more sample (seconds, robot or giver frame (3,)); returns the arrival weight.

        A sample equal to the last one is stale (the tracker sent nothing new; rows repeat
        between its samples) and is not taken: it would read as a stop.
        """
        p = np.asarray(hand, dtype=float).tolist()
        if self._recent and p == self._recent[-1][1]:
            return self.arrival
        if self._recent and t - self._recent[-1][0] > DROPOUT_S:
            self._recent.clear()  # measure afresh after a dropout; keep the last speed meanwhile
        for tq, q in reversed(self._recent):  # the step from the newest sample old enough to time it
            if t - tq >= MIN_SPEED_SPAN_S:
                if math.dist(p, q) / (t - tq) > MAX_HAND_SPEED:
                    # A glitch: not taken, so no speed is measured from it either.
                    self._glitch = p
                    return self.arrival
                if self._glitch is not None and math.dist(p, self._glitch) < math.dist(p, q):
                    # The jump stayed: the tracker found the hand elsewhere (or another one). No
                    # speed is measured across it (over two frames a 0.3 m jump reads 4.5 m/s and
                    # set the reach's peak); the window starts afresh here, as after a dropout.
                    self._recent.clear()
                break
        self._glitch = None
        self._recent.append((t, p))
        while len(self._recent) > 2 and t - self._recent[1][0] >= SPEED_WINDOW_S:
            self._recent.popleft()
        t0, p0 = self._recent[0]
        if t - t0 >= MIN_SPEED_SPAN_S:  # (shorter: keep the last speed)
            speed = math.dist(p, p0) / (t - t0)
            if speed > MAX_HAND_SPEED:  # over steps each too short to time (microseconds apart): a glitch too
                self._recent.pop()
                return self.arrival
            self.speed = speed
            self.peak = max(self.peak, speed)
        return self.arrival

    @property
    def arrival(self) -> float:
        if self.peak < MIN_PEAK_SPEED:
            return 0.0
        return float(min(max(1.0 - self.speed / self.peak, 0.0), 1.0))


def held_out(hand: np.ndarray) -> float:
    """How far the hand (giver frame, (3,)) is held out from the body, in [0, 1] (`BODY_REACH_M`)."""
    near, far = BODY_REACH_M
    r = math.hypot(float(hand[0]), float(hand[1]))
    return min(max((r - near) / (far - near), 0.0), 1.0) if math.isfinite(r) else 0.0


def gate_weights(
    novelty: float, arrival: float, hand_speed: float = 0.0, held: float = 1.0, plausible: float = 1.0
) -> GateWeights:
    """The two weights from the novelty (m) and the arrival weight; the hand's speed (m/s) rides along.

    `held` (`held_out` of the hand, in [0, 1]) scales the arrival: a hand beside the body is not
    arriving at an OTP, however slowly it moves. Motion like the taught reaches must slow
    further before it counts (`RECOGNISED_SLOWING`), and counts, for its in-distribution share,
    only as far as the hand is `plausible` as the OTP under the learned estimate (`plausibility`).
    """
    nov = novelty if math.isfinite(novelty) else math.inf
    speed = float(hand_speed) if math.isfinite(hand_speed) and hand_speed > 0 else 0.0
    in_distribution = 1.0 / (1.0 + (nov / NOVELTY_SIGMA) ** 4) if nov < math.inf else 0.0
    slowing = float(arrival) * min(max(float(held), 0.0), 1.0)
    p = min(max(float(plausible), 0.0), 1.0) if math.isfinite(plausible) else 1.0  # a glitch says nothing
    share = (1.0 - in_distribution) + in_distribution * p
    return GateWeights(in_distribution, slowing ** (1.0 + RECOGNISED_SLOWING * in_distribution) * share, speed, nov)


def plausibility(hand: np.ndarray, learned: np.ndarray, learned_cov: np.ndarray) -> float:
    """exp(-m^2 / 2), m the hand's (3,) Mahalanobis distance from the learned estimate (3,) under
    its reported covariance (3, 3): 1 where the learned estimate puts the OTP, near 0 far from it."""
    d = np.asarray(hand, dtype=float) - np.asarray(learned, dtype=float)
    # The closed-form 3x3 inverse, as `fuse` does: this runs on every frame of a handover.
    form, det = adjugate_form(d, np.asarray(learned_cov, dtype=float))
    if not (math.isfinite(det) and det != 0.0):
        return 1.0  # a degenerate covariance says nothing against the hand
    m2 = form / det
    return math.exp(-0.5 * m2) if math.isfinite(m2) and m2 >= 0 else 1.0


def heading_point(static: np.ndarray, hand: np.ndarray, start: np.ndarray | None) -> np.ndarray:
    """Where the hand (3,) would stop beside the static OTP (3,) if it went on along its heading.

    The heading is the chord from the reach's start (3,) to the hand; the point is the one on the
    ray hand + s * heading (s >= 0) nearest to the static OTP. A hand is short of where it will
    stop and goes on roughly along its heading (measured in session 17, the hand itself against
    this point: ipromps 1128 -> 1228 0.108 -> 0.101 m at 45%; the Kinect study 0.207 -> 0.190 m at
    20%). The hand itself when it has moved less than
    `HEADING_MIN_MOVE_M` (no heading yet), when it heads away from the static OTP, or without a
    start.
    """
    if start is None:
        return hand
    hx, hy, hz = np.asarray(hand, dtype=float).tolist()  # plain floats: this runs on every frame
    sx, sy, sz = np.asarray(start, dtype=float).tolist()
    ux, uy, uz = hx - sx, hy - sy, hz - sz
    moved = math.sqrt(ux * ux + uy * uy + uz * uz)
    if not moved >= HEADING_MIN_MOVE_M:  # (also catches NaN)
        return hand
    ox, oy, oz = np.asarray(static, dtype=float).tolist()
    ahead = ((ox - hx) * ux + (oy - hy) * uy + (oz - hz) * uz) / moved
    if not ahead > 0.0:
        return hand
    k = ahead / moved
    return np.array([hx + k * ux, hy + k * uy, hz + k * uz])


def model_free(
    static: np.ndarray, static_cov: np.ndarray, hand: np.ndarray, held: float = 1.0, start: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The static OTP fused with the hand (see the module docstring): mean (3,), covariance (3, 3).

    With the reach's `start` (3,), the hand's hypothesis is not the hand but `heading_point`:
    where it would stop beside the static OTP going on along its heading. Its spread is the
    hand's (from its distance to the static OTP) either way.

    The mean is the precision-weighted fusion. The covariance is the two inputs' mixture at the
    fusion's share (each input's covariance plus its offset from the mean), not the product's:
    the product would claim that the static OTP and the hand are independent and unbiased
    estimates of the OTP, and where the model-free estimate matters (motion unlike the taught
    reaches) neither is; the mixture is never smaller than the product in any direction. Each
    input's covariance is reported as a 90% ellipsoid (`NINETY_PERCENT_VARIANCE`).

    `held` (`held_out` of the hand, in [0, 1]) divides the hand's precision in the fusion: a hand
    beside the body says nothing yet about where it will be held out (at 0 the mean is the
    static OTP).
    """
    return ModelFree(static, static_cov)(hand, held, start)


class ModelFree:
    """`model_free` for one static OTP (3,) and its covariance (3, 3): a handover's, frozen for it.

    The hand's covariance is isotropic, v I, so the fusion's gain S (S + v I)^-1 is
    V diag(l / (l + v)) V^T from the static prior's eigen-decomposition S = V diag(l) V^T, made
    once per handover; each sample then costs a few dozen products, done in plain floats (this
    runs on every frame of a handover, where numpy's per-call cost on 3-vectors is most of the
    work).
    """

    def __init__(self, static: np.ndarray, static_cov: np.ndarray) -> None:
        self.static = np.array(static, dtype=float)
        self._static = self.static.tolist()
        prior = static_prior_cov(static_cov)
        eigenvalues, vectors = np.linalg.eigh(prior)
        self._eigenvalues: list[float] = eigenvalues.tolist()
        self._vectors: list[list[float]] = vectors.tolist()
        # trace(S^-1): the static prior's information, as `fuse` weighs its share (and lambda's).
        self.static_information = trace_of_inverse(prior)
        self._reported_static_cov: list[list[float]] = reported_static_cov(static_cov).tolist()

    def __call__(self, hand: np.ndarray, held: float = 1.0, start: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Mean (3,) and covariance (3, 3) for the hand (3,) held out by `held`, from the reach's `start` (3,)."""
        hand = np.asarray(hand, dtype=float)
        s0, s1, s2 = self._static
        hand_var = HAND_STD**2 + (TO_GO_SHARE * math.dist(self._static, hand.tolist())) ** 2
        # From the static OTP to the hand's hypothesis (x), and the fusion's step along it (d = gain @ x).
        a0, a1, a2 = heading_point(self.static, hand, start).tolist()
        x0, x1, x2 = a0 - s0, a1 - s1, a2 - s2
        if held > _MIN_HELD:
            var = hand_var if held >= 1.0 else hand_var / held
            (v00, v01, v02), (v10, v11, v12), (v20, v21, v22) = self._vectors
            e0, e1, e2 = self._eigenvalues
            y0 = (v00 * x0 + v10 * x1 + v20 * x2) * (e0 / (e0 + var))
            y1 = (v01 * x0 + v11 * x1 + v21 * x2) * (e1 / (e1 + var))
            y2 = (v02 * x0 + v12 * x1 + v22 * x2) * (e2 / (e2 + var))
            d0, d1, d2 = v00 * y0 + v01 * y1 + v02 * y2, v10 * y0 + v11 * y1 + v12 * y2, v20 * y0 + v21 * y1 + v22 * y2
            share = (3.0 / var) / (self.static_information + 3.0 / var)
        else:
            d0 = d1 = d2 = share = 0.0
        # The two inputs' mixture about the fused mean (see `model_free`): each input's covariance
        # plus its offset from the mean, weighted. The static OTP lies -d from the mean, the hand's
        # hypothesis b = x - d.
        b0, b1, b2 = x0 - d0, x1 - d1, x2 - d2
        keep, spread = 1.0 - share, share * hand_var * NINETY_PERCENT_VARIANCE
        (r00, r01, r02), (_, r11, r12), (_, _, r22) = self._reported_static_cov
        c01 = keep * (r01 + d0 * d1) + share * b0 * b1
        c02 = keep * (r02 + d0 * d2) + share * b0 * b2
        c12 = keep * (r12 + d1 * d2) + share * b1 * b2
        cov = [
            [keep * (r00 + d0 * d0) + share * b0 * b0 + spread, c01, c02],
            [c01, keep * (r11 + d1 * d1) + share * b1 * b1 + spread, c12],
            [c02, c12, keep * (r22 + d2 * d2) + share * b2 * b2 + spread],
        ]
        return np.array([s0 + d0, s1 + d1, s2 + d2]), np.array(cov)


def gate(
    learned: np.ndarray,
    learned_cov: np.ndarray,
    fallback: np.ndarray,
    fallback_cov: np.ndarray,
    hand: np.ndarray,
    weights: GateWeights,
) -> tuple[np.ndarray, np.ndarray]:
    """The gated estimate and covariance (same frame as the inputs, shapes (3,) and (3, 3)).

    Args:
        learned, learned_cov: the models' estimate (the integrated OTP before the gate).
        fallback, fallback_cov: the model-free estimate (`model_free`).
        hand: the hand's current position.

    The covariances are symmetric: their upper triangles are read.
    """
    a, g = weights.arrival, weights.in_distribution
    # In plain floats: numpy's per-call cost on 3-vectors is most of the work (every frame).
    means = [np.asarray(x, dtype=float).tolist() for x in (learned, fallback, hand)]
    # A hand that slows far from where the other hypotheses put the OTP may be pausing, not
    # arriving (Kinect study givers pause 0.15-0.25 m short of it, then hand): its spread grows
    # with that distance as the model-free hand's does with its distance from the static OTP.
    to_go = 0.0
    if a > 0.0:  # (weightless otherwise)
        not_arrived = [g * x + (1 - g) * y for x, y in zip(means[0], means[1])]
        to_go = TO_GO_SHARE * math.dist(not_arrived, means[2])
    arriving_var = (HAND_STD**2 + (weights.hand_speed * STOP_TIME_S) ** 2 + to_go**2) * NINETY_PERCENT_VARIANCE
    # The mixture: each part's covariance plus its offset from the mean, weighted (the shown
    # ellipsoid covers every hypothesis).
    w0, w1, w2 = (1 - a) * g, (1 - a) * (1 - g), a
    (l0, l1, l2), (f0, f1, f2), (h0, h1, h2) = means
    m0, m1, m2 = w0 * l0 + w1 * f0 + w2 * h0, w0 * l1 + w1 * f1 + w2 * h1, w0 * l2 + w1 * f2 + w2 * h2
    # sum_k w_k (C_k + o_k o_k^T), o_k each part's offset from the mean: (o, p, q).
    o0, o1, o2, p0, p1, p2, q0, q1, q2 = l0 - m0, l1 - m1, l2 - m2, f0 - m0, f1 - m1, f2 - m2, h0 - m0, h1 - m1, h2 - m2
    (l00, l01, l02), (_, l11, l12), (_, _, l22) = np.asarray(learned_cov, dtype=float).tolist()
    (f00, f01, f02), (_, f11, f12), (_, _, f22) = np.asarray(fallback_cov, dtype=float).tolist()
    av = w2 * arriving_var
    c01 = w0 * (l01 + o0 * o1) + w1 * (f01 + p0 * p1) + w2 * q0 * q1
    c02 = w0 * (l02 + o0 * o2) + w1 * (f02 + p0 * p2) + w2 * q0 * q2
    c12 = w0 * (l12 + o1 * o2) + w1 * (f12 + p1 * p2) + w2 * q1 * q2
    cov = [
        [w0 * (l00 + o0 * o0) + w1 * (f00 + p0 * p0) + w2 * q0 * q0 + av, c01, c02],
        [c01, w0 * (l11 + o1 * o1) + w1 * (f11 + p1 * p1) + w2 * q1 * q1 + av, c12],
        [c02, c12, w0 * (l22 + o2 * o2) + w1 * (f22 + p2 * p2) + w2 * q2 * q2 + av],
    ]
    return np.array([m0, m1, m2]), np.array(cov)


__all__ = [
    "ArrivalMeter",
    "BODY_REACH_M",
    "DROPOUT_S",
    "GateReading",
    "GateWeights",
    "HAND_STD",
    "HEADING_MIN_MOVE_M",
    "MAX_HAND_SPEED",
    "MIN_PEAK_SPEED",
    "MIN_SPEED_SPAN_S",
    "ModelFree",
    "NOVELTY_SIGMA",
    "RECOGNISED_SLOWING",
    "SPEED_WINDOW_S",
    "STOP_TIME_S",
    "TO_GO_SHARE",
    "gate",
    "gate_weights",
    "heading_point",
    "held_out",
    "model_free",
    "plausibility",
]
