"""Handover intent: when a handover starts and ends, from the giver's body and hand (METHOD.md 4.4).

A handover starts when all four conditions hold on a new hand sample:
  1. the giver is within `max_distance` of the robot (horizontal, shoulder midpoint or hand),
  2. the giver faces the robot (the angle between the giver's forward axis and the direction to
     the robot is under 90 degrees, i.e. pi/2 < theta < 3pi/2 between the two forward axes);
     without shoulders the giver is assumed to face the robot,
  3. the object is in hand (|object - hand| < 0.1 m; assumed when no object is tracked),
  4. the hand moves toward the static OTP: it has left its rest position by `onset_distance`
     and its distance to the static OTP shrank by more than 1 mm since the previous sample.
It ends when the hand comes to rest late in the motion (phase >= `min_phase_to_end`: new
samples spanning `rest_time` stay within `rest_radius`, or no new sample for `rest_time`, the
tracker repeating a hand that stopped), when it rests for `long_rest_time` at any phase, or
after `timeout`. When the hand then moves
`withdraw_distance` from where it stopped, either the giver paused and carries on (it moved
on along the reach, within acos(CARRY_ON_SHARE) of its direction: the same handover resumes)
or it withdrew (anywhere else: back, down to a table, to a bin; the next handover may start). Repeated identical positions
are not new samples (trackers repeat the last value when they lose a joint).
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


class HandoverState(str, Enum):
    IDLE = "idle"
    ACTIVE = "active"
    ENDED = "ended"


@dataclass(frozen=True)
class IntentSettings:
    """Thresholds of the intent detector (metres, seconds)."""

    max_distance: float = 1.5
    object_in_hand: float = 0.1
    approach_step: float = 0.001
    onset_distance: float = 0.02
    rest_radius: float = 0.015
    rest_time: float = 0.25
    min_phase_to_end: float = 0.7
    long_rest_time: float = 1.0
    withdraw_distance: float = 0.10
    timeout: float = 6.0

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


def facing_robot(left_shoulder: np.ndarray | None, right_shoulder: np.ndarray | None, origin: np.ndarray) -> bool:
    """Whether the giver faces the robot (robot at the base origin); True without shoulders."""
    if left_shoulder is None or right_shoulder is None or not (np.all(np.isfinite(left_shoulder)) and np.all(np.isfinite(right_shoulder))):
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

    @property
    def anchor(self) -> np.ndarray | None:
        """The hand's rest position while idle (where a reach would start from)."""
        return self._anchor

    def reset(self) -> None:
        self.state = HandoverState.IDLE
        self.start_time = None
        self._anchor = self._last_hand = self._last_otp_distance = self._end_position = self._start_rest = None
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
    ) -> IntentUpdate:
        """Advance with one frame (robot frame positions; hand must be finite)."""
        s = self.settings
        point = hand.tolist()  # plain floats: the rest test runs over many samples every frame
        is_new = self._last_hand is None or point != self._last_hand.tolist()
        self._last_hand = hand.copy()
        if not is_new:
            if self.state is HandoverState.ACTIVE and self.start_time is not None:
                frozen = bool(self._recent) and t - self._recent[-1][0] >= s.rest_time
                if t - self.start_time > s.timeout or (frozen and phase >= s.min_phase_to_end):
                    return self._end()
            return IntentUpdate(self.state)
        self._recent.append((t, point))
        if self.state is HandoverState.IDLE:
            return self._update_idle(t, hand, giver_origin, static_otp, facing, object_position)
        if self.state is HandoverState.ACTIVE:
            if self.start_time is not None and t - self.start_time > s.timeout:
                return self._end()
            if (phase >= s.min_phase_to_end and self._at_rest(t, s.rest_time)) or self._at_rest(t, s.long_rest_time):
                return self._end()
            return IntentUpdate(self.state)
        # ENDED: withdrawn (ready for the next handover) or carrying on (the same one resumes).
        if self._end_position is not None and np.linalg.norm(hand - self._end_position) > s.withdraw_distance:
            end = self._end_position
            move = hand - end
            reach = end - self._start_rest if self._start_rest is not None else np.zeros(3)
            along = float(move @ reach) / max(float(np.linalg.norm(reach)), 1e-9)
            if along > CARRY_ON_SHARE * float(np.linalg.norm(move)):
                # Onward along the reach: the giver paused and carries on.
                self.state = HandoverState.ACTIVE
                self._end_position = None
                return IntentUpdate(self.state, resumed=True, start_time=self.start_time)
            # Anywhere else (back, down to a table, sideways to a bin): withdrawn.
            self._withdraw(hand)
        return IntentUpdate(self.state)

    def _withdraw(self, hand: np.ndarray) -> None:
        self.reset()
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
        moved = float(np.linalg.norm(hand - self._anchor))
        if moved <= s.onset_distance:
            return IntentUpdate(self.state)
        near = float(np.hypot(origin[0], origin[1])) < s.max_distance
        holding = obj is None or not np.all(np.isfinite(obj)) or float(np.linalg.norm(obj - hand)) < s.object_in_hand
        # Approaching: closer than on the previous sample by > approach_step, or closer than at
        # rest by half the onset distance (sparse trackers deliver few samples per reach).
        from_rest = float(np.linalg.norm(self._anchor - otp)) - otp_distance
        approaching = (previous is not None and previous - otp_distance > s.approach_step) or from_rest > 0.5 * s.onset_distance
        if near and facing and holding and approaching:
            self.state = HandoverState.ACTIVE
            self.start_time = t
            self._start_rest = self._anchor.copy()
            return IntentUpdate(self.state, started=True, start_time=t)
        if from_rest <= 0.0:
            # Moved away from the OTP (e.g. a gesture): rest is wherever the hand is now.
            self._anchor = hand.copy()
        return IntentUpdate(self.state)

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

    def _end(self) -> IntentUpdate:
        self.state = HandoverState.ENDED
        self._end_position = None if self._last_hand is None else self._last_hand.copy()
        return IntentUpdate(self.state, ended=True, start_time=self.start_time)
