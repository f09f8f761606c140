"""Live collaboration estimates: cues of each person's finished handovers, a Beta estimate per person.

The classifier (`estimators.collaboration.estimate`) is fitted at start on the shipped Kinect study's
cue table (`static/collaboration_cues.csv`, milliseconds). Each tick the tracker keeps the last
`TRACK_S` of every person's cleaned joints; when a handover with a person ends -- the engine's
handover of its giver ending, or a served request of the one-to-many queue -- the cues of that
reach (`collaboration_cues.cues_of_reach`, receiver = the robot's base origin) update the
person's estimate. `reach_policy` turns the current giver's estimate into the reach planner's
collaboration policy (target moved toward the giver, faster pace).
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass

import numpy as np

from estimators.collaboration.cues import BodyTrack, HandoverCues, cues_of_reach
from estimators.collaboration.estimate import CollaborationClassifier, CollaborationEstimate, GiverCollaboration, read_cues_table
from estimators.engine import Estimate
from estimators.geometry.sensor_pose import STATIC_DIR
from estimators.otp.intent import HandoverState
from estimators.planning.reach import CollaborationShift, collaboration_pace_scale, collaboration_target

CUES_TABLE = STATIC_DIR / "collaboration_cues.csv"
TRACK_S = 4.0
SAME_HANDOVER_S = 1.5  # an end reported twice (engine and queue) within this is one handover
HISTORY_KEPT = 8
_NAN3 = np.full(3, np.nan)


@dataclass(frozen=True)
class CueRecord:
    """One finished handover of one person, for the Live tab's cue history."""

    uid: int
    cues: HandoverCues
    p_handover: float
    estimate: CollaborationEstimate


class _Person:
    def __init__(self) -> None:
        self.samples: deque[tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = deque()
        self.estimate = GiverCollaboration()
        self.cues: list[HandoverCues] = []

    def track(self, hand: str) -> BodyTrack:
        t = np.array([s[0] for s in self.samples])
        k = 1 if hand == "right" else 2
        return BodyTrack(
            t,
            np.array([s[k] for s in self.samples]).reshape(-1, 3),
            np.array([s[3] for s in self.samples]).reshape(-1, 3),
            np.array([s[4] for s in self.samples]).reshape(-1, 3),
        )


class CollaborationTracker:
    """Per-person collaboration estimates (see the module docstring)."""

    def __init__(self, classifier: CollaborationClassifier | None = None) -> None:
        self.classifier = classifier or CollaborationClassifier().fit_sessions(read_cues_table(CUES_TABLE))
        self._lock = threading.Lock()
        self._people: dict[int, _Person] = {}
        self.history: deque[CueRecord] = deque(maxlen=HISTORY_KEPT)
        self.handovers = 0
        self._was_active: tuple[int, str, np.ndarray] | None = None  # giver id, hand, last hand position

    def observe(
        self, t: float | None, bodies: dict[int, dict[str, np.ndarray]], giver_id: int | None, estimate: Estimate | None
    ) -> None:
        """One tick: remember every body's joints; a giver's handover that just ended updates their estimate."""
        if t is None:
            return
        with self._lock:
            for uid, j in bodies.items():
                p = self._people.setdefault(uid, _Person())
                ls, rs = j.get("left_shoulder"), j.get("right_shoulder")
                mid = 0.5 * (ls + rs) if ls is not None and rs is not None else _NAN3
                p.samples.append((t, j.get("right_hand", _NAN3), j.get("left_hand", _NAN3), mid, j.get("head", _NAN3)))
                while p.samples and p.samples[0][0] < t - TRACK_S:
                    p.samples.popleft()
            for uid in [u for u in self._people if u not in bodies]:
                if not self._people[uid].samples or self._people[uid].samples[-1][0] < t - 30.0:
                    del self._people[uid]
        active = estimate is not None and estimate.state is HandoverState.ACTIVE and giver_id is not None
        if active and giver_id is not None and estimate is not None and estimate.hand_position is not None:
            self._was_active = (giver_id, estimate.hand or "right", estimate.hand_position.copy())
        elif self._was_active is not None:
            uid, hand, otp = self._was_active
            self._was_active = None
            if estimate is not None and estimate.hand_position is not None and uid == giver_id:
                otp = estimate.hand_position
            self.handover_ended(uid, t, otp, hand)

    def handover_ended(self, uid: int, t_end: float, otp: np.ndarray, hand: str = "right") -> CueRecord | None:
        """A handover with person `uid` ended at `t_end` with the object at `otp` (3,)."""
        with self._lock:
            p = self._people.get(uid)
            if p is None or len(p.samples) < 5 or not np.all(np.isfinite(otp)):
                return None
            if p.cues and abs(t_end - p.cues[-1].t) < SAME_HANDOVER_S:
                return None
            cues = cues_of_reach(p.track(hand), t_end, np.asarray(otp, dtype=float), np.zeros(2), p.cues)
            p.cues.append(cues)
            prob = self.classifier.probability(cues)
            est = p.estimate.update(prob)
            record = CueRecord(uid, cues, prob, est)
            self.history.append(record)
            self.handovers += 1
            return record

    def estimate_of(self, uid: int) -> CollaborationEstimate | None:
        with self._lock:
            p = self._people.get(uid)
            return p.estimate.estimate if p is not None else None

    def estimates(self) -> dict[int, CollaborationEstimate]:
        with self._lock:
            return {uid: p.estimate.estimate for uid, p in self._people.items()}

    def reach_policy(self, giver_id: int | None, e: Estimate) -> tuple[np.ndarray, float, CollaborationShift | None]:
        """(target, pace scale, shift) for the giver's integrated OTP under the collaboration policy."""
        assert e.integrated_otp is not None
        est = self.estimate_of(giver_id) if giver_id is not None else None
        if est is None or est.n_handovers == 0:
            return e.integrated_otp, 1.0, None
        giver_xy = e.giver_frame.origin[:2] if e.giver_frame is not None else None
        shift = collaboration_target(e.integrated_otp, giver_xy, e.lam, est.probability, est.sd)
        return shift.target, collaboration_pace_scale(est.probability, est.sd), shift


__all__ = ["CollaborationTracker", "CueRecord"]
