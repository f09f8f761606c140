"""The one-to-many queue, headless: request states per tracked person, the scheduler's order, serving.

Per tracked person (cleaned bodies, robot base frame) a `PersonState`:
- **wants to give / wants to take**: a request starts once the person holds a hand out toward
  the robot (`HELD_OUT_M` ahead of their shoulders, for `HOLD_S`). Its kind comes from the
  source when it knows (the simulated people announce theirs), else "give" when the engine is
  following this person's handover, else "take" (an open hand held out); the operator can
  change it.
- **waiting since**: when the request started (the console's clock);
- **serving**: the scheduler (`estimators.planning.scheduler.plan`) chose them; when the queue drives
  the arm (`drives_arm`: on for the simulated people, the operator's choice otherwise) the arm
  goes to their hand (`serve_target`); after the travel time plus the handover's dwell they are
- **served** (or **skipped** by the operator, or **left** when no longer tracked).

The order is recomputed whenever the arm becomes free. The operator can hold the queue (the current handover finishes, nobody new
is served), move a person to the
front (that order is kept ahead of the scheduler's) or skip them, or mark the current
handover done early. Travel times come from the reach planner (`scheduling_sim.ServiceModel`).
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from estimators.planning.reach import ReachPlanner
from estimators.planning.scheduler import Plan, Request, RequestKind, observed_arrival_rate, plan
from estimators.synthetic.scheduling_sim import C_G, DWELL_S, ServiceModel

HELD_OUT_M = 0.30
HOLD_S = 0.4
RETARGET_M = 0.05  # re-run the IK of a waiting person's target when their hand moved this far
SERVED_KEPT = 6
# The scheduler counts people still to come at the rate of the last ARRIVALS_KEPT requests
# (`scheduler.arrivals_cost`): on the seeded scenarios that lowers the plain total waiting
# below nearest-first's in both sets (README, "One robot, several people").
ARRIVALS_KEPT = 20


@dataclass
class PersonState:
    """One tracked person's request (times on the console's clock, positions in the base frame)."""

    uid: int
    status: str = "none"  # none | waiting | serving | served | skipped | left
    kind: RequestKind | None = None
    since: float | None = None
    otp: np.ndarray | None = None
    q: np.ndarray | None = None
    clamped: bool = False
    served_at: float | None = None
    priority: float = 1.0  # C_D
    _held_since: float | None = None

    def wait_s(self, now: float) -> float | None:
        if self.since is None:
            return None
        return (self.served_at if self.served_at is not None else now) - self.since

    def request(self) -> Request:
        kind = self.kind or "take"
        return Request(self.uid, kind, float(self.since or 0.0), C_G[kind], self.priority)


@dataclass(frozen=True)
class QueueView:
    """What the panel and the scene show."""

    now: float
    people: tuple[PersonState, ...]
    order: tuple[int, ...]  # waiting people in the planned order
    serving: int | None
    serve_ends: float | None
    pinned: tuple[int, ...]
    served: tuple[tuple[int, RequestKind, float], ...]  # (uid, kind, wait s), newest last
    plan_method: str = ""
    paused: bool = False
    arrival_rate_hz: float = 0.0  # the rate of new requests the plan counts on


@dataclass
class _Serving:
    uid: int
    ends: float


class QueueManager:
    """Request states and the serving loop (see the module docstring).

    Args:
        planner: the reach planner of the serving arm.
        hint: the source's announcement of what a person wants, or None.
        on_served: called with a person's id once served or skipped (e.g. the simulated person leaves).
        on_handover: called (uid, kind, t_arrived, otp) when a handover with a person completes.
    """

    def __init__(
        self,
        planner: ReachPlanner,
        hint: Callable[[int], RequestKind | None] | None = None,
        on_served: Callable[[int], None] | None = None,
        on_handover: Callable[[int, RequestKind, float, np.ndarray], None] | None = None,
    ) -> None:
        self.service = ServiceModel(planner)
        self.hint = hint
        self.on_served = on_served
        self.on_handover = on_handover
        self._lock = threading.RLock()
        self.people: dict[int, PersonState] = {}
        self.pinned: list[int] = []
        self._serving: _Serving | None = None
        self._arm_q = self.service.home
        self._served: list[tuple[int, RequestKind, float]] = []
        self._last_plan: Plan | None = None
        self._last_order: tuple[int, ...] = ()
        self._requests_at: deque[float] = deque(maxlen=ARRIVALS_KEPT)  # when the recent requests started
        self.now = 0.0
        self.paused = False  # the operator holds the queue: nobody new is served
        self.drives_arm = False  # the arm goes to the person being served (else the queue only advises)

    # ------------------------------------------------------------------ operator actions
    def set_paused(self, paused: bool) -> None:
        with self._lock:
            self.paused = bool(paused)

    def move_first(self, uid: int) -> None:
        with self._lock:
            self._check_waiting(uid)
            self.pinned = [uid] + [u for u in self.pinned if u != uid]

    def skip(self, uid: int) -> None:
        with self._lock:
            p = self._check_waiting(uid, allow_serving=True)
            if self._serving is not None and self._serving.uid == uid:
                self._serving = None
            p.status, p.served_at = "skipped", self.now
            self.pinned = [u for u in self.pinned if u != uid]
            if self.on_served is not None:
                self.on_served(uid)

    def done(self) -> None:
        """The current handover is over now."""
        with self._lock:
            if self._serving is None:
                raise ValueError("done: nobody is being served")
            self._finish(self._serving.uid)

    def set_kind(self, uid: int, kind: RequestKind) -> None:
        with self._lock:
            if kind not in ("give", "take"):
                raise ValueError(f"kind: expected 'give' or 'take', got {kind!r}")
            self._check_waiting(uid, allow_serving=True).kind = kind

    def _check_waiting(self, uid: int, allow_serving: bool = False) -> PersonState:
        p = self.people.get(uid)
        ok = ("waiting", "serving") if allow_serving else ("waiting",)
        if p is None or p.status not in ok:
            raise ValueError(f"person {uid}: not waiting in the queue")
        return p

    # ------------------------------------------------------------------ the tick
    def serve_target(self) -> np.ndarray | None:
        """Where the arm should be: the served person's hand, or None (also while the queue only advises)."""
        with self._lock:
            if self._serving is None or not self.drives_arm:
                return None
            p = self.people.get(self._serving.uid)
            return None if p is None or p.otp is None else p.otp.copy()

    def update(self, now: float, bodies: dict[int, dict[str, np.ndarray]], engine_giver: int | None = None) -> QueueView:
        """Take one tick's cleaned bodies (robot base frame) at the console's clock `now`."""
        with self._lock:
            self.now = now
            for uid, joints in bodies.items():
                p = self.people.setdefault(uid, PersonState(uid))
                self._track(p, joints, now, uid == engine_giver)
            for uid, p in self.people.items():
                if uid not in bodies and p.status in ("waiting", "serving", "none"):
                    p.status = "left" if p.status != "none" else "none"
                    if self._serving is not None and self._serving.uid == uid:
                        self._serving = None
            self.pinned = [u for u in self.pinned if self.people.get(u) is not None and self.people[u].status == "waiting"]
            if self._serving is not None and now >= self._serving.ends:
                self._finish(self._serving.uid)
            waiting = [p for p in self.people.values() if p.status == "waiting"]
            if self._serving is None and waiting and not self.paused:
                self._start_next(waiting, now)
            self._last_order = self._order()
            # Forget people long gone (the tracker gives a returning person a new id).
            for uid in [
                u for u, p in self.people.items() if u not in bodies and p.status in ("none", "left", "served", "skipped")
            ]:
                del self.people[uid]
            return self.view()

    def _track(self, p: PersonState, joints: dict[str, np.ndarray], now: float, engine_follows: bool) -> None:
        hand = _held_out_hand(joints)
        if p.status in ("served", "skipped"):
            if hand is None:
                p.status = "none"  # hand lowered: a new request can start later
            return
        if p.status == "none":
            if hand is None:
                p._held_since = None
                return
            p._held_since = p._held_since if p._held_since is not None else now
            if now - p._held_since < HOLD_S:
                return
            hinted = self.hint(p.uid) if self.hint is not None else None
            p.kind = hinted or ("give" if engine_follows else "take")
            p.status, p.since, p.served_at = "waiting", now, None
            self._requests_at.append(now)
        if hand is not None and p.status == "waiting" and (p.otp is None or np.linalg.norm(hand - p.otp) > RETARGET_M):
            p.otp = hand.copy()
            p.q, p.clamped = self.service.joints_for(hand)

    def _order(self) -> tuple[int, ...]:
        waiting = [p for p in self.people.values() if p.status == "waiting" and p.q is not None]
        if not waiting:
            return ()
        pinned = [u for u in self.pinned if any(p.uid == u for p in waiting)]
        rest = [p for p in waiting if p.uid not in pinned]
        q_from = self._arm_after_current()
        order = list(pinned)
        if rest:
            inst = self.service.instance(
                self.now,
                q_from,
                [p.request() for p in rest],
                [p.q for p in rest],  # type: ignore[misc]  # `waiting` keeps only people whose q is set
                self.arrival_rate_hz(),
            )
            self._last_plan = plan(inst)
            order += [rest[k].uid for k in self._last_plan.order]
        return tuple(order)

    def arrival_rate_hz(self) -> float:
        """New requests per second over the recent ones (0 before two)."""
        return observed_arrival_rate(list(self._requests_at), self.now)

    def _arm_after_current(self) -> np.ndarray:
        if self._serving is not None:
            p = self.people.get(self._serving.uid)
            if p is not None and p.q is not None:
                return p.q
        return self._arm_q

    def _start_next(self, waiting: list[PersonState], now: float) -> None:
        order = self._order()
        if not order:
            return
        p = self.people[order[0]]
        assert p.q is not None and p.kind is not None
        travel = float(self.service.travel_matrix(self._arm_q, [p.q])[0, 1])
        p.status = "serving"
        self._serving = _Serving(p.uid, now + travel + DWELL_S[p.kind])
        self.pinned = [u for u in self.pinned if u != p.uid]

    def _finish(self, uid: int) -> None:
        p = self.people[uid]
        p.status, p.served_at = "served", self.now
        if p.q is not None:
            self._arm_q = p.q
        self._serving = None
        self._served = (self._served + [(uid, p.kind or "take", float(p.wait_s(self.now) or 0.0))])[-SERVED_KEPT:]
        if self.on_served is not None:
            self.on_served(uid)
        if self.on_handover is not None and p.otp is not None and p.since is not None:
            self.on_handover(uid, p.kind or "take", p.since, p.otp.copy())

    def view(self) -> QueueView:
        with self._lock:
            people = tuple(_copy(p) for p in sorted(self.people.values(), key=lambda p: p.uid))
            return QueueView(
                self.now,
                people,
                self._last_order,
                self._serving.uid if self._serving is not None else None,
                self._serving.ends if self._serving is not None else None,
                tuple(self.pinned),
                tuple(self._served),
                self._last_plan.method if self._last_plan is not None else "",
                self.paused,
                self.arrival_rate_hz(),
            )


def _copy(p: PersonState) -> PersonState:
    return PersonState(
        p.uid, p.status, p.kind, p.since, None if p.otp is None else p.otp.copy(), p.q, p.clamped, p.served_at, p.priority
    )


def _held_out_hand(joints: dict[str, np.ndarray]) -> np.ndarray | None:
    """The hand held furthest out toward the robot (base origin), if HELD_OUT_M ahead of the shoulders."""
    ls, rs = joints.get("left_shoulder"), joints.get("right_shoulder")
    if ls is None or rs is None:
        return None
    mid = 0.5 * (np.asarray(ls) + np.asarray(rs))
    gap = float(np.linalg.norm(mid[:2]))
    if gap < 1e-6:
        return None
    toward = -mid[:2] / gap
    best, best_reach = None, HELD_OUT_M
    for name in ("right_hand", "left_hand"):
        h = joints.get(name)
        if h is None or not np.all(np.isfinite(h)):
            continue
        reach = float(np.dot(np.asarray(h)[:2] - mid[:2], toward))
        if reach >= best_reach:
            best, best_reach = np.asarray(h, dtype=float), reach
    return best


__all__ = ["HELD_OUT_M", "HOLD_S", "PersonState", "QueueManager", "QueueView"]
