"""Handover intent: when a handover starts and ends, from the giver's body and hand (METHOD.md 4.4).

A handover starts when all four conditions hold on a new hand sample:
  1. the giver is within `max_distance` of the robot (horizontal, shoulder midpoint),
  2. the giver faces the robot (the angle between the giver's forward axis and the direction to
     the robot is under 90 degrees, i.e. pi/2 < theta < 3pi/2 between the two forward axes);
     without shoulders the giver is assumed to face the robot,
  3. the object is in hand (|object - hand| < 0.1 m; assumed when no object is tracked),
  4. the hand moves toward the static OTP (which lies between giver and receiver: on a
     human-human stream the sidecar's sensor pose puts the receiver where the robot is):
     within the last `approach_window` its distance to the static OTP shrank by more than
     `approach_distance`, mostly toward it (the shrinkage is at least `TOWARD_SHARE` of the
     move: a hand sorting objects sideways on a table, or lifting one, is not handing), and it
     did not descend by more than `DESCENT_M` (a hand putting something down is not handing).
     A reach covers 0.3-0.7 m in about a second; 3 cm is above the tracker's jitter (about
     1 cm) and is covered within the first fifth of the reach.
     With `approach_distance` <= 0 the thesis' rule applies instead: the hand left its rest
     position by `onset_distance` and its distance to the static OTP shrank by more than
     `approach_step` since the previous sample.
It ends when the hand withdraws `withdraw_distance` from the receiver (horizontally, two new
samples in a row: a person takes the object at once and the giver's hand never rests at the
OTP) and back toward the giver (nearer the shoulders, or behind them), is called off when it
stalls or turns before `withdraw_distance` toward the static OTP (a hand settling on the
table, sorting: not a handover; the approach rule only), is called
off when the hand comes to rest less than `HELD_OUT_M` in front of the giver's shoulders (beside
the body or on the table: nothing is held out; only with the shoulders tracked), and ends when
the hand comes to rest late in the motion (phase >= `min_phase_to_end`: new
samples spanning `rest_time` stay within `rest_radius`, or no new sample for `long_rest_time`:
a tracker that sends nothing new has lost the hand or samples it sparsely, and only a silence
as long as a long rest is taken for one), when it rests for `long_rest_time` at any phase, or
after `timeout`. When the hand then moves
`withdraw_distance` from where it stopped, either the giver paused and carries on (it moved
on along the reach, within acos(CARRY_ON_SHARE) of its direction) or it withdrew (anywhere
else: back, down to a table, to a bin; the next handover may start). Carrying on after a hand
*seen* at rest starts the reach anew from there (givers make a first move, pause, then reach:
the reach from the pause is what the models were taught); after a frozen tracker (no new
samples), and always under the opt-in approach rule, the same reach resumes. Repeated identical
positions are not new samples (trackers repeat the last value when they lose a joint).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

# After an end, a move counts as carrying on when its component along the reach's direction
# (rest -> end) exceeds this share of its length (about 45 degrees).
CARRY_ON_SHARE = 0.7
# The approach rule (condition 4): the move toward the static OTP is at least this share of the
# move (within about 45 degrees of the direction to it) ...
TOWARD_SHARE = 0.7
# ... and the hand did not go down by more than this (m) meanwhile.
DESCENT_M = 0.05
# The approach rule also looks at the last few new samples however old they are (a sparse
# tracker, or one that dropped out, delivers few per reach).
APPROACH_SAMPLES = 3
# A hand held out for a handover rests at least this far (m, horizontally) in front of the
# giver's shoulders: the annotated OTPs of the Kinect study lie 0.45 m or more in front (5th
# percentile), ipromps' reaches end 0.42 m or more from the shoulder. One resting nearer is at
# the giver's side or on the table (sorting, putting down): not a handover.
HELD_OUT_M = 0.35


class HandoverState(str, Enum):
    IDLE = "idle"
    ACTIVE = "active"
    ENDED = "ended"


@dataclass(frozen=True)
class IntentSettings:
    """Thresholds of the intent detector (metres, seconds)."""

    max_distance: float = 1.8  # the thesis: 1.5 m; givers across a table stand 1.4-1.9 m away (see the README)
    object_in_hand: float = 0.1
    approach_step: float = 0.001
    onset_distance: float = 0.02
    rest_radius: float = 0.015
    rest_time: float = 0.25
    min_phase_to_end: float = 0.7
    long_rest_time: float = 1.0
    withdraw_distance: float = 0.10
    timeout: float = 6.0
    approach_distance: float = 0.0  # > 0: the approach rule (opt-in; see the module docstring and README)
    approach_window: float = 1.0

    def to_json(self) -> dict[str, float]:
        return dict(self.__dict__)

    @staticmethod
    def from_json(data: dict[str, float]) -> IntentSettings:
        known = IntentSettings.__dataclass_fields__
        return IntentSettings(**{k: float(v) for k, v in data.items() if k in known})


@dataclass(frozen=True)
class IntentUpdate:
    """What changed on this frame."""

    state: HandoverState
    started: bool = False
    ended: bool = False
    resumed: bool = False
    start_time: float | None = None


def holding_object(obj: np.ndarray | None, hand: np.ndarray, within: float) -> bool:
    """Whether the object is in hand (assumed when no object is tracked)."""
    return obj is None or not np.all(np.isfinite(obj)) or float(np.linalg.norm(obj - hand)) < within


def facing_robot(left_shoulder: np.ndarray | None, right_shoulder: np.ndarray | None, origin: np.ndarray) -> bool:
    """Whether the giver faces the robot (robot at the base origin); True without shoulders."""
    if (
        left_shoulder is None
        or right_shoulder is None
        or not (np.all(np.isfinite(left_shoulder)) and np.all(np.isfinite(right_shoulder)))
    ):
        return True
    across = np.asarray(left_shoulder) - np.asarray(right_shoulder)
    # across x up, as np.cross computes it (np.cross's generality costs 30 us a call here)
    forward = np.array([across[1] * 1.0 - across[2] * 0.0, across[2] * 0.0 - across[0] * 1.0])
    to_robot = -np.asarray(origin, dtype=float)[:2]
    return float(forward @ to_robot) > 0.0


@dataclass
class IntentDetector:
    """Stateful start / end detection for one giver."""

    settings: IntentSettings = field(default_factory=IntentSettings)
    state: HandoverState = HandoverState.IDLE
    start_time: float | None = None
    _anchor: np.ndarray | None = None
    _last_hand: np.ndarray | None = None
    _last_otp_distance: float | None = None
    _end_position: np.ndarray | None = None
    _start_rest: np.ndarray | None = None  # where the hand rested when the handover started
    _recent: deque[tuple[float, list[float]]] = field(default_factory=lambda: deque(maxlen=256))  # (t, hand as floats)
    _closest: float | None = None  # the hand's closest distance to the static OTP in this handover
    _closest_receiver: float | None = None  # ... and horizontal distance to the receiver
    _target: list[float] | None = None  # the static OTP when the handover started
    _highest: float | None = None  # the hand's highest z in this handover
    _origin: tuple[float, float] | None = None  # the giver's shoulders (x, y) when it started
    _reach: float = 0.0  # the hand's largest horizontal distance from them in this handover
    _away_samples: int = 0  # new samples in a row farther than that by `withdraw_distance`
    _progress_log: deque[tuple[float, float]] = field(default_factory=deque)  # (t, closest) over the last rest_time
    _rested_end: bool = False  # the handover ended on a hand seen at rest (not a frozen tracker)
    _body: bool = True  # the giver's origin is measured shoulders (False: guessed from the hand)

    @property
    def anchor(self) -> np.ndarray | None:
        """The hand's rest position while idle (where a reach would start from)."""
        return self._anchor

    def reset(self) -> None:
        self.state = HandoverState.IDLE
        self.start_time = None
        self._anchor = self._last_hand = self._last_otp_distance = self._end_position = self._start_rest = None
        self._closest = self._closest_receiver = self._target = self._highest = self._origin = None
        self._reach = 0.0
        self._away_samples = 0
        self._recent.clear()

    def update(
        self,
        t: float,
        hand: np.ndarray,
        giver_origin: np.ndarray,
        static_otp: np.ndarray,
        *,
        facing: bool = True,
        object_position: np.ndarray | None = None,
        phase: float = 0.0,
        body: bool | None = None,
    ) -> IntentUpdate:
        """Advance with one frame (robot frame positions; hand must be finite).

        `giver_origin` is the giver's shoulder midpoint; `body` False says it is a guess (no
        shoulders tracked: guessed from the resting hand) and None keeps what the last frame said.
        """
        s = self.settings
        point = hand.tolist()  # plain floats: the rest test runs over many samples every frame
        is_new = self._last_hand is None or point != self._last_hand.tolist()
        self._last_hand = hand.copy()
        if not is_new:
            if self.state is HandoverState.ACTIVE and self.start_time is not None:
                # Silence is not rest: within the kinesthetic set's reaches 13% of the gaps
                # between new samples last 0.25 s or more (median 0.07 s). Ended after
                # `rest_time` of silence, demo_20, demo_23 and demo_24 took the hand where it was
                # last seen for the OTP, 2-6 cm short of where it went on to.
                frozen = bool(self._recent) and t - self._recent[-1][0] >= s.long_rest_time
                if t - self.start_time > s.timeout or (frozen and phase >= s.min_phase_to_end):
                    return self._end()
            return IntentUpdate(self.state)
        self._recent.append((t, point))
        if body is not None:
            self._body = body
        if self.state is HandoverState.IDLE:
            return self._update_idle(t, hand, giver_origin, static_otp, facing, object_position)
        if self.state is HandoverState.ACTIVE:
            if self.start_time is not None and t - self.start_time > s.timeout:
                return self._end()
            if s.approach_distance > 0.0 and self._stopped_short(t, hand):
                # Stopped, turned sideways or went down early in the reach (a hand settling on
                # the table, sorting, a gesture): not a handover;
                # the next move may start one.
                update = self._end()
                self._withdraw(hand, keep_window=False)
                return update
            if self._retreated(hand):
                # Withdrawn from the receiver: the object was taken (a person takes it at once,
                # the hand never rests at the OTP) or the giver changed their mind.
                update = self._end()
                self._withdraw(hand)
                return update
            rested = self._at_rest(t, s.rest_time)
            if rested and self._body and self._held_forward(hand) < HELD_OUT_M:
                # Came to rest beside the body or on the table (sorting, putting down): not a
                # handover; the next move may start one.
                update = self._end()
                self._withdraw(hand, keep_window=False)
                return update
            if (phase >= s.min_phase_to_end and rested) or self._at_rest(t, s.long_rest_time):
                return self._end(rested=True)
            return IntentUpdate(self.state)
        # ENDED: withdrawn (ready for the next handover), carrying on (the same one resumes), or
        # setting off anew from a rest (a new reach starts).
        if self._end_position is not None and np.linalg.norm(hand - self._end_position) > s.withdraw_distance:
            end = self._end_position
            move = hand - end
            reach = end - self._start_rest if self._start_rest is not None else np.zeros(3)
            along = float(move @ reach) / max(float(np.linalg.norm(reach)), 1e-9)
            if along > CARRY_ON_SHARE * float(np.linalg.norm(move)):
                self.state = HandoverState.ACTIVE
                self._end_position = None
                if self._rested_end and s.approach_distance <= 0.0:
                    # The hand was seen at rest and sets off onward: the reach starts anew from
                    # where it rested (a first move, a pause, then the reach to the receiver).
                    self.start_time, self._start_rest = t, end
                    self._begin(hand, static_otp, giver_origin)
                    return IntentUpdate(self.state, started=True, start_time=t)
                # The tracker froze (no new samples) and the hand carries on: the same reach resumes.
                return IntentUpdate(self.state, resumed=True, start_time=self.start_time)
            # Anywhere else (back, down to a table, sideways to a bin): withdrawn.
            self._withdraw(hand)
        return IntentUpdate(self.state)

    def _stopped_short(self, t: float, hand: np.ndarray) -> bool:
        """Called off: no gain of `withdraw_distance` yet (closer to the static OTP or to the
        receiver, farther from the body, or higher: lifting the object is part of a reach), and
        either no gain of `rest_radius` over the last `rest_time` (stalled; robust to jitter,
        unlike a rest radius), or its move since the start mostly sideways, or down (a reach
        that pauses later is a giver waiting, and stays a handover)."""
        s = self.settings
        if self._start_rest is None or self._closest is None or self.start_time is None or self._target is None:
            return False
        x, y, z = hand.tolist()
        x0, y0, z0 = self._start_rest.tolist()
        self._closest = min(self._closest, math.dist((x, y, z), self._target))
        start_r = math.hypot(x0, y0)
        self._closest_receiver = min(self._closest_receiver if self._closest_receiver is not None else start_r, math.hypot(x, y))
        self._reach = max(self._reach, self._extension(x, y))
        self._highest = max(self._highest if self._highest is not None else z, z)
        gains = (
            math.dist((x0, y0, z0), self._target) - self._closest,
            start_r - self._closest_receiver,
            self._reach - self._extension(x0, y0),
            self._highest - z0,
        )
        self._progress_log.append((t, sum(gains)))
        while len(self._progress_log) > 1 and self._progress_log[1][0] <= t - s.rest_time:
            self._progress_log.popleft()
        if max(gains) >= s.withdraw_distance:
            return False
        across = math.hypot(x - x0, y - y0)
        sideways = across > 0.5 * s.withdraw_distance and start_r - math.hypot(x, y) < TOWARD_SHARE * across
        if sideways or z - z0 < -DESCENT_M:
            return True
        t_old, gain_old = self._progress_log[0]
        return (
            t - self.start_time >= s.rest_time
            and t_old <= t - s.rest_time
            and self._progress_log[-1][1] - gain_old < s.rest_radius
        )

    def _extension(self, x: float, y: float) -> float:
        """The hand's horizontal distance from the giver's shoulders (where they stood at the start)."""
        o = self._origin if self._origin is not None else (0.0, 0.0)
        return math.hypot(x - o[0], y - o[1])

    def _retreated(self, hand: np.ndarray) -> bool:
        """Whether the hand went `withdraw_distance` farther from the receiver (horizontally) than
        its closest in this handover and back toward the giver's body, on two new samples in a row
        (a tracking jump lasts a frame or two; a robot may take the object beside it, where
        farther from its base is not back).

        Back is `withdraw_distance` nearer the shoulders than the farthest the hand got, or, with
        the shoulders tracked, behind them (a hand drawn back past the giver's side hangs as far
        from the shoulders' midpoint as it was held out, 0.15-0.3 m: it holds nothing out)."""
        x, y = float(hand[0]), float(hand[1])
        d = math.hypot(x, y)
        self._closest_receiver = d if self._closest_receiver is None else min(self._closest_receiver, d)
        e = self._extension(x, y)
        self._reach = max(self._reach, e)
        w = self.settings.withdraw_distance
        back = self._reach - e > w or (self._body and self._held_forward(hand) < 0.0)
        away = d - self._closest_receiver > w and back
        self._away_samples = self._away_samples + 1 if away else 0
        return self._away_samples >= 2

    def _withdraw(self, hand: np.ndarray, keep_window: bool = True) -> None:
        recent = list(self._recent) if keep_window else []
        self.reset()
        self._recent.extend(recent)  # a new reach may start at once: its window reaches back
        self._anchor = hand.copy()
        self._last_hand = hand.copy()

    def end(self) -> IntentUpdate:
        """End the handover in progress from outside (e.g. the hand lost past the timeout)."""
        return self._end() if self.state is HandoverState.ACTIVE else IntentUpdate(self.state)

    def _update_idle(
        self, t: float, hand: np.ndarray, origin: np.ndarray, otp: np.ndarray, facing: bool, obj: np.ndarray | None
    ) -> IntentUpdate:
        s = self.settings
        otp_distance = float(np.linalg.norm(hand - otp))
        previous, self._last_otp_distance = self._last_otp_distance, otp_distance
        if self._anchor is None:
            self._anchor = hand.copy()
            return IntentUpdate(self.state)
        near = float(np.hypot(origin[0], origin[1])) < s.max_distance
        if s.approach_distance > 0.0:
            return self._approach_rule(t, hand, otp, origin, near and facing and holding_object(obj, hand, s.object_in_hand))
        moved = float(np.linalg.norm(hand - self._anchor))
        if moved <= s.onset_distance:
            return IntentUpdate(self.state)
        holding = obj is None or not np.all(np.isfinite(obj)) or float(np.linalg.norm(obj - hand)) < s.object_in_hand
        # Approaching: closer than on the previous sample by > approach_step, or closer than at
        # rest by half the onset distance (sparse trackers deliver few samples per reach).
        from_rest = float(np.linalg.norm(self._anchor - otp)) - otp_distance
        approaching = (previous is not None and previous - otp_distance > s.approach_step) or from_rest > 0.5 * s.onset_distance
        if near and facing and holding and approaching:
            self.state = HandoverState.ACTIVE
            self.start_time = t
            self._start_rest = self._anchor.copy()
            self._begin(hand, otp, origin)
            return IntentUpdate(self.state, started=True, start_time=t)
        if from_rest <= 0.0:
            # Moved away from the OTP (e.g. a gesture): rest is wherever the hand is now.
            self._anchor = hand.copy()
        return IntentUpdate(self.state)

    def _approach_rule(self, t: float, hand: np.ndarray, otp: np.ndarray, origin: np.ndarray, allowed: bool) -> IntentUpdate:
        """Condition 4 by the approach rule (see the module docstring); `allowed`: conditions 1-3 hold."""
        s = self.settings
        point = hand.tolist()
        target = np.asarray(otp, dtype=float).tolist()
        now = math.dist(point, target)
        start = t - s.approach_window
        # The sample of the window farthest from the static OTP: where a reach would start from.
        far_d, far = now, point
        for k, (ti, p) in enumerate(reversed(self._recent)):
            if ti < start and k > APPROACH_SAMPLES:
                break  # (sparse trackers: the last few samples count however old, e.g. across a dropout)
            d = math.dist(p, target)
            if d > far_d:
                far_d, far = d, p
        toward = far_d - now
        to_otp = toward > s.approach_distance and toward >= TOWARD_SHARE * math.dist(point, far)
        # ... or toward the receiver, horizontally (the static OTP may be well off a giver's goal;
        # the receiver is where the robot is): the window's farthest sample from it.
        rx = math.hypot(point[0], point[1])
        far_r, far_rp = rx, point
        for k, (ti, p) in enumerate(reversed(self._recent)):
            if ti < start and k > APPROACH_SAMPLES:
                break
            d = math.hypot(p[0], p[1])
            if d > far_r:
                far_r, far_rp = d, p
        toward_r = far_r - rx
        to_receiver = toward_r > s.approach_distance and toward_r >= TOWARD_SHARE * math.hypot(
            point[0] - far_rp[0], point[1] - far_rp[1]
        )
        if to_receiver and not to_otp:
            far = far_rp
        if allowed and (to_otp or to_receiver) and point[2] - far[2] > -DESCENT_M:
            self.state = HandoverState.ACTIVE
            self.start_time = t
            self._start_rest = np.asarray(far, dtype=float)
            self._anchor = self._start_rest.copy()
            self._begin(hand, otp, origin)
            return IntentUpdate(self.state, started=True, start_time=t)
        self._anchor = np.asarray(far, dtype=float)
        return IntentUpdate(self.state)

    def _held_forward(self, hand: np.ndarray) -> float:
        """How far (m) the hand is in front of the giver's shoulders (where they stood at the
        start), horizontally, along the direction from the giver to the receiver."""
        o = self._origin if self._origin is not None else (0.0, 0.0)
        n = max(math.hypot(o[0], o[1]), 1e-9)
        return ((float(hand[0]) - o[0]) * -o[0] + (float(hand[1]) - o[1]) * -o[1]) / n

    def _begin(self, hand: np.ndarray, otp: np.ndarray, origin: np.ndarray) -> None:
        """Start a handover's bookkeeping (closest approach, reach, highest point) at `hand`."""
        point = hand.tolist()
        self._target = np.asarray(otp, dtype=float).tolist()
        self._closest = math.dist(point, self._target)
        self._closest_receiver, self._away_samples = math.hypot(point[0], point[1]), 0
        self._highest = point[2]
        self._origin = (float(origin[0]), float(origin[1]))
        self._reach = self._extension(point[0], point[1])
        self._progress_log.clear()

    def _at_rest(self, t: float, duration: float) -> bool:
        """New samples of the last `duration`, and the one held when it began, near the current hand."""
        start, radius = t - duration, self.settings.rest_radius
        if not self._recent or self._recent[0][0] > start:
            return False
        current = self._recent[-1][1]
        for ti, p in reversed(self._recent):  # newest first: a moving hand fails on the first samples
            if math.dist(p, current) >= radius:
                return False
            if ti < start:  # the sample held when the window began: the last one to check
                return True
        return True

    def _end(self, rested: bool = False) -> IntentUpdate:
        self.state = HandoverState.ENDED
        self._rested_end = rested
        self._end_position = None if self._last_hand is None else self._last_hand.copy()
        return IntentUpdate(self.state, ended=True, start_time=self.start_time)


__all__ = [
    "APPROACH_SAMPLES",
    "CARRY_ON_SHARE",
    "DESCENT_M",
    "HandoverState",
    "IntentDetector",
    "IntentSettings",
    "IntentUpdate",
    "TOWARD_SHARE",
    "facing_robot",
    "holding_object",
]
