"""`--source sim-multi`: SYNTHETIC people arriving around the robot, each with a request, leaving once served.

Every person walks in (appears at their spot, facing the robot), rests a moment, holds their
right hand out toward the robot (a minimum-jerk reach to about halfway, chest high) and
keeps it there until the console tells the source they were served (`served(uid)`), or until
they give up (`patience_s`, default `PATIENCE_S`); then they lower the hand and leave. Half
want to give the robot an object, half to take one: the source announces each request
(`request_hint`), as an operator would enter it in the queue panel (the skeleton alone cannot
tell which). New people arrive (exponential gaps) while fewer than `max_people` are present.

Like the single-giver simulation, the frames are robot-frame `BodiesFrame`s on the console's
clock; everything here is SYNTHETIC and labelled so.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np

from estimators.geometry.frames import BodiesFrame
from estimators.planning.scheduler import RequestKind
from estimators.synthetic.synthetic_giver import minimum_jerk

FRAME_DT = 1.0 / 30.0
REST_S = 1.0
REACH_S = 1.0
LOWER_S = 0.8
LEAVE_S = 1.0
PATIENCE_S = 60.0
ANGLES_DEG = (-50.0, -15.0, 20.0, -70.0, 40.0, 0.0)  # spots around the robot, used in turn
DISTANCES_M = (1.15, 1.3, 1.2, 1.4, 1.25, 1.35)


@dataclass
class _Person:
    uid: int
    kind: RequestKind
    arrives: float
    xy: np.ndarray
    height: float
    patience_s: float = PATIENCE_S
    served_at: float | None = None

    def joints(self, t: float) -> dict[str, np.ndarray] | None:
        """The skeleton at time t (robot base frame), or None once gone."""
        since = t - self.arrives
        if since < 0:
            return None
        end = self.served_at if self.served_at is not None else self.arrives + self.patience_s
        if t > end + LOWER_S + LEAVE_S:
            return None
        forward = -self.xy / np.linalg.norm(self.xy)  # facing the robot
        left = np.array([-forward[1], forward[0]])
        floor = -0.93  # Baxter's base sits ~0.93 m above the floor (console/scene.py's grid)
        s_h = floor + 0.82 * self.height
        off = lambda a, b, z: np.array([*(self.xy + a * forward + b * left), z])  # noqa: E731
        j = {
            "head": off(0.0, 0.0, floor + 0.94 * self.height),
            "neck": off(0.0, 0.0, s_h + 0.04),
            "torso": off(0.0, 0.0, s_h - 0.25),
            "left_shoulder": off(0.0, 0.19, s_h),
            "right_shoulder": off(0.0, -0.19, s_h),
            "left_hip": off(0.0, 0.12, floor + 0.53 * self.height),
            "right_hip": off(0.0, -0.12, floor + 0.53 * self.height),
            "left_elbow": off(0.02, 0.24, s_h - 0.28),
            "left_hand": off(0.05, 0.25, s_h - 0.52),
        }
        rest = off(0.08, -0.25, s_h - 0.52)
        out = np.array([*(self.xy + 0.5 * (-self.xy)), s_h - 0.25])  # about halfway, below the chest
        out[:2] -= 0.1 * left  # in front of the right shoulder
        if since < REST_S:
            s = 0.0
        elif t <= end:
            s = float(minimum_jerk(np.array([(since - REST_S) / REACH_S]))[0])
        else:
            s = 1.0 - float(minimum_jerk(np.array([(t - end) / LOWER_S]))[0])
        hand = rest + s * (out - rest)
        j["right_hand"] = hand
        j["right_elbow"] = 0.5 * (j["right_shoulder"] + hand) + np.array([0.0, 0.0, -0.08 * (1.0 - s) - 0.05])
        return j


class MultiPersonSource:
    """SYNTHETIC people with requests (see the module docstring).

    Args:
        seed: seed of arrivals, requests and statures.
        max_people: at most this many present at once.
        first_people: people present from the start (arriving 0.5 s apart).
        mean_gap_s: mean time between later arrivals.
        patience_s: how long an unserved person holds their hand out before leaving.
    """

    kind = "sim"
    label = "simulated people with requests (synthetic, several at once)"

    def __init__(
        self, seed: int = 0, max_people: int = 3, first_people: int = 3, mean_gap_s: float = 6.0, patience_s: float = PATIENCE_S
    ) -> None:
        if not patience_s > 0.0:
            raise ValueError(f"patience: expected seconds > 0, got {patience_s!r}")
        self.rng = np.random.default_rng(seed)
        self.max_people = max_people
        self.mean_gap_s = mean_gap_s
        self.patience_s = float(patience_s)
        self._lock = threading.Lock()
        self._people: dict[int, _Person] = {}
        self._next_uid = 1
        self._spot = 0
        self._t0: float | None = None
        self._t = 0.0
        self._next_arrival = 0.0
        for k in range(first_people):
            self._add(0.5 * k)
        self._next_arrival = 0.5 * first_people + float(self.rng.exponential(mean_gap_s))

    def _add(self, t: float) -> None:
        k = self._spot % len(ANGLES_DEG)
        self._spot += 1
        a = math.radians(ANGLES_DEG[k])
        xy = DISTANCES_M[k] * np.array([math.cos(a), math.sin(a)])
        kind: RequestKind = "give" if self.rng.random() < 0.5 else "take"
        self._people[self._next_uid] = _Person(self._next_uid, kind, t, xy, float(self.rng.uniform(1.6, 1.85)), self.patience_s)
        self._next_uid += 1

    # ------------------------------------------------------------------ what the queue asks
    def request_hint(self, uid: int) -> RequestKind | None:
        """What person `uid` wants (the simulation announces it, as an operator would)."""
        with self._lock:
            p = self._people.get(uid)
            return p.kind if p is not None else None

    def served(self, uid: int) -> None:
        """Person `uid` was served (or skipped): they lower their hand and leave."""
        with self._lock:
            p = self._people.get(uid)
            if p is not None and p.served_at is None:
                p.served_at = max(self._t, p.arrives + REST_S + REACH_S)

    # ------------------------------------------------------------------ frames
    def poll(self, now: float) -> list[BodiesFrame]:
        with self._lock:
            if self._t0 is None:
                self._t0 = now - FRAME_DT
            target = now - self._t0
            out = []
            while self._t + FRAME_DT <= target + 1e-9:
                self._t += FRAME_DT
                t = self._t
                present = {uid: p.joints(t) for uid, p in self._people.items()}
                for uid in [u for u, j in present.items() if j is None and self._people[u].arrives <= t]:
                    del self._people[uid]  # gone
                if t >= self._next_arrival:
                    if sum(1 for p in self._people.values() if p.arrives <= t) < self.max_people:
                        self._add(t)
                    self._next_arrival = t + float(self.rng.exponential(self.mean_gap_s))
                out.append(BodiesFrame(t, {uid: j for uid, j in present.items() if j is not None}, "robot"))
            return out[-90:]  # a stalled loop does not replay a backlog

    def close(self) -> None:
        pass


__all__ = ["MultiPersonSource"]
