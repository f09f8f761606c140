"""One robot, several people: which handover next (thesis ch. 8, "one-to-many").

Each waiting person has one request: they want to **give** the robot an object (the robot's
action is *Take from i*) or to **take** one (*Give to j*). Serving a request means: the arm
travels from where it is to the person's OTP (`travel_s`, from the reach planner), then the
handover dwells there (`dwell_s`: grasp and release; fetching or stowing the object at the
robot's side is part of it). Serving is not pre-empted.

The cost of serving the pending requests in the order pi, from time t0, is the thesis'

    J(pi) = sum_i (C_G_i + C_D_i) * t_w_i + t_total

with t_w_i = (end of i's handover) - (i's request time), the person's waiting time, and
t_total = (end of the last handover) - t0, the robot's time to serve everyone. C_G_i weighs
the effort of waiting (a giver holds an object out), C_D_i the person's delay cost (their
priority); both are per person (`Request`).

Search (`plan`):
- **exact** for up to `EXACT_MAX` (6) requests: depth-first branch and bound over orders.
  Lower bound of a partial order at time t and arm position p: every remaining request j ends
  no earlier than t + (its cheapest incoming travel) + dwell_j, and the robot's last handover
  ends no earlier than t plus the sum of those; children are tried cheapest-first by the
  greedy rule below, so a good incumbent prunes early. It returns the same cost as trying all
  n! orders (`brute_force`), which the tests and `handover eval scheduling` check.
- **heuristic** beyond: the greedy order (next = the request with the largest weight /
  (travel from the current position + dwell) ratio — Smith's rule with set-up times), then
  best-improvement local search over moves (remove one request and re-insert it elsewhere;
  swap two), the whole neighbourhood costed at once with numpy, while a move lowers J. Not guaranteed optimal; its gap to brute force is reported by the evaluation.

Only the first action of the plan is executed; the plan is recomputed whenever the robot
becomes free or the queue changes (`estimators.synthetic.scheduling_sim`, `console.panels.queue_panel`).

**People still to come** (optional, `Instance.arrival_rate_hz` > 0): planning over the queue
alone ignores that the queue keeps filling; a long route costs the people who arrive while it
runs. `arrivals_cost` adds their expected weighted waiting, lambda * w * T^2 / 2 for a plan of
makespan T (Poisson arrivals at rate lambda with the waiting requests' mean weight w, each
waiting at least until the plan is done). The exact search's bound and brute force include
it, so exact still equals brute force. The simulation and the console's queue pass the rate
observed so far (`observed_arrival_rate`); with 0 the cost is the thesis' J unchanged.
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

RequestKind = Literal["give", "take"]
EXACT_MAX = 6
MAX_LOCAL_SEARCH_ROUNDS = 20


@dataclass(frozen=True)
class Request:
    """One person's pending request.

    Attributes:
        person: the tracker's id of the person.
        kind: "give" (the person gives; the robot Takes) or "take" (the robot Gives).
        since: when the request was made (s, the console's / simulation's clock).
        c_g: effort weight C_G per second of waiting.
        c_d: delay weight C_D per second of waiting (priority).
    """

    person: int
    kind: RequestKind
    since: float
    c_g: float = 1.0
    c_d: float = 1.0

    @property
    def weight(self) -> float:
        return self.c_g + self.c_d


@dataclass(frozen=True)
class Instance:
    """A decision: pending requests, where serving each takes the arm and how long.

    Attributes:
        t0: now (s).
        requests: the pending requests (n,).
        travel_s: shape (n + 1, n + 1): travel_s[a, b] is the arm's time from position a to b;
            position 0 is the arm now, position k + 1 is request k's OTP.
        dwell_s: shape (n,), each handover's duration at the person.
        arrival_rate_hz: expected rate of requests still to come (0: plan over the queue alone);
            see `arrivals_cost`.
    """

    t0: float
    requests: tuple[Request, ...]
    travel_s: np.ndarray
    dwell_s: np.ndarray
    arrival_rate_hz: float = 0.0

    def __post_init__(self) -> None:
        n = len(self.requests)
        if np.shape(self.travel_s) != (n + 1, n + 1) or np.shape(self.dwell_s) != (n,):
            raise ValueError(
                f"instance: {n} requests need travel_s of shape ({n + 1}, {n + 1}) and dwell_s ({n},), got {np.shape(self.travel_s)} and {np.shape(self.dwell_s)}"
            )
        if not (
            np.all(np.isfinite(self.travel_s))
            and np.all(np.isfinite(self.dwell_s))
            and np.all(self.travel_s >= 0)
            and np.all(self.dwell_s >= 0)
        ):
            raise ValueError("instance: travel and dwell times must be finite and >= 0")
        if not (np.isfinite(self.arrival_rate_hz) and self.arrival_rate_hz >= 0):
            raise ValueError(f"instance: arrival_rate_hz must be finite and >= 0, got {self.arrival_rate_hz}")

    @property
    def arrival_weight(self) -> float:
        """lambda * mean weight of the waiting requests: the coefficient of `arrivals_cost`."""
        return (
            self.arrival_rate_hz * float(np.mean([r.weight for r in self.requests]))
            if self.requests and self.arrival_rate_hz > 0
            else 0.0
        )

    @property
    def n(self) -> int:
        return len(self.requests)


@dataclass(frozen=True)
class Plan:
    """A chosen order.

    Attributes:
        order: indices into the instance's requests, in service order.
        cost: J of that order.
        ends: shape (n,), when each request's handover ends, in `order`'s order (s).
        method: "exact", "heuristic" or a baseline's name.
    """

    order: tuple[int, ...]
    cost: float
    ends: tuple[float, ...]
    method: str


def arrivals_cost(coefficient: float, makespan: float) -> float:
    """Expected weighted waiting of requests still to come while a plan of `makespan` s runs.

    Requests arrive at rate lambda (Poisson) with the mean weight w of those waiting now; one
    arriving s seconds into the plan waits at least until the plan is done, T - s. Their
    expected weighted waiting is ``lambda * w * integral_0^T (T - s) ds = lambda w T^2 / 2``
    (`coefficient` = lambda w). It grows with the makespan, so it favours orders with less
    travel -- what a queue that keeps filling rewards and the queue alone does not see.
    """
    return 0.5 * coefficient * makespan * makespan


def cost_of(inst: Instance, order: Sequence[int]) -> tuple[float, list[float]]:
    """(J, handover end times in order) of serving `order` (every request once)."""
    t, pos, cost = inst.t0, 0, 0.0
    ends = []
    travel = inst.travel_s
    for k in order:
        t += float(travel[pos, k + 1]) + float(inst.dwell_s[k])
        r = inst.requests[k]
        cost += r.weight * (t - r.since)
        ends.append(t)
        pos = k + 1
    makespan = t - inst.t0 if order else 0.0
    return cost + makespan + arrivals_cost(inst.arrival_weight, makespan), ends


def _plan_of(inst: Instance, order: Sequence[int], method: str) -> Plan:
    cost, ends = cost_of(inst, order)
    return Plan(tuple(order), cost, tuple(ends), method)


def costs_of(inst: Instance, orders: np.ndarray) -> np.ndarray:
    """J of many complete orders at once: orders (m, n) of request indices -> costs (m,)."""
    orders = np.asarray(orders, dtype=np.intp)
    prev = np.concatenate([np.zeros((orders.shape[0], 1), np.intp), orders[:, :-1] + 1], axis=1)
    ends = inst.t0 + np.cumsum(inst.travel_s[prev, orders + 1] + inst.dwell_s[orders], axis=1)
    weight = np.array([r.weight for r in inst.requests])
    since = np.array([r.since for r in inst.requests])
    makespan = ends[:, -1] - inst.t0
    return np.sum(weight[orders] * (ends - since[orders]), axis=1) + makespan + 0.5 * inst.arrival_weight * makespan**2


def brute_force(inst: Instance) -> Plan:
    """The best order by evaluating all n! of them at once (numpy; for checking, n <= 9)."""
    if inst.n == 0:
        return Plan((), 0.0, (), "brute force")
    perms = np.array(list(itertools.permutations(range(inst.n))), dtype=np.intp)  # (n!, n)
    return _plan_of(inst, perms[int(np.argmin(costs_of(inst, perms)))].tolist(), "brute force")


def greedy_order(inst: Instance) -> list[int]:
    """Smith's rule with set-up times: next the largest weight / (travel from here + dwell)."""
    left = list(range(inst.n))
    pos, order = 0, []
    while left:
        k = max(left, key=lambda j: inst.requests[j].weight / max(float(inst.travel_s[pos, j + 1] + inst.dwell_s[j]), 1e-9))
        order.append(k)
        left.remove(k)
        pos = k + 1
    return order


def exact_plan(inst: Instance) -> Plan:
    """The optimal order by branch and bound (see the module docstring)."""
    n = inst.n
    if n == 0:
        return Plan((), 0.0, (), "exact")
    travel = inst.travel_s.tolist()
    dwell = inst.dwell_s.tolist()
    weight = [r.weight for r in inst.requests]
    since = [r.since for r in inst.requests]
    arrivals = inst.arrival_weight
    # The cheapest way into each request (from the arm or any other request) plus its dwell.
    min_in = [min(travel[a][k + 1] for a in range(n + 1) if a != k + 1) + dwell[k] for k in range(n)]
    start_order = greedy_order(inst)
    best_cost, _ = cost_of(inst, start_order)
    best_order = list(start_order)
    path: list[int] = []

    def search(t: float, pos: int, cost: float, left: list[int]) -> None:
        nonlocal best_cost, best_order
        if not left:
            total = cost + (t - inst.t0) + arrivals_cost(arrivals, t - inst.t0)
            if total < best_cost - 1e-12:
                best_cost, best_order = total, list(path)
            return
        rest = sum(min_in[j] for j in left)
        bound = (
            cost
            + (t - inst.t0)
            + rest
            + arrivals_cost(arrivals, t - inst.t0 + rest)
            + sum(weight[j] * (t + min_in[j] - since[j]) for j in left)
        )
        if bound >= best_cost - 1e-12:
            return
        row = travel[pos]
        children = sorted(left, key=lambda j: -weight[j] / max(row[j + 1] + dwell[j], 1e-9))
        for j in children:
            end = t + row[j + 1] + dwell[j]
            path.append(j)
            search(end, j + 1, cost + weight[j] * (end - since[j]), [k for k in left if k != j])
            path.pop()

    search(inst.t0, 0, 0.0, list(range(n)))
    return _plan_of(inst, best_order, "exact")


@functools.cache
def _neighbour_positions(n: int) -> np.ndarray:
    """Position maps (m, n) of every re-insertion and swap of an n-order: neighbour = order[map]."""
    base = list(range(n))
    out = []
    for i in range(n):
        for j in range(n):
            if j != i:
                moved = base[:i] + base[i + 1 :]
                moved.insert(j, i)
                out.append(moved)
    for i in range(n - 1):
        for j in range(i + 1, n):
            swapped = list(base)
            swapped[i], swapped[j] = j, i
            out.append(swapped)
    return np.array(out, dtype=np.intp)


def _neighbours(order: np.ndarray) -> np.ndarray:
    """Every order one re-insertion or one swap away from `order` (n,), shape (m, n)."""
    return order[_neighbour_positions(order.shape[0])]


def heuristic_plan(inst: Instance) -> Plan:
    """Greedy order improved by re-insertion and swap moves (see the module docstring).

    Each round evaluates the whole neighbourhood at once (`costs_of`) and takes its best move,
    while it lowers J (at most MAX_LOCAL_SEARCH_ROUNDS rounds).
    """
    order = np.array(greedy_order(inst), dtype=np.intp)
    if inst.n < 2:
        return _plan_of(inst, order.tolist(), "heuristic")
    best, _ = cost_of(inst, order.tolist())
    for _ in range(MAX_LOCAL_SEARCH_ROUNDS):
        candidates = _neighbours(order)
        costs = costs_of(inst, candidates)
        k = int(np.argmin(costs))
        if costs[k] >= best - 1e-12:
            break
        order, best = candidates[k], float(costs[k])
    return _plan_of(inst, order.tolist(), "heuristic")


def plan(inst: Instance) -> Plan:
    """The order to serve: exact up to EXACT_MAX requests, the heuristic beyond."""
    return exact_plan(inst) if inst.n <= EXACT_MAX else heuristic_plan(inst)


def fifo_plan(inst: Instance) -> Plan:
    """First come, first served (by request time; ties by person id)."""
    return _plan_of(inst, sorted(range(inst.n), key=lambda k: (inst.requests[k].since, inst.requests[k].person)), "fifo")


def nearest_plan(inst: Instance) -> Plan:
    """Nearest first: always the request the arm reaches soonest from where it is."""
    left, pos, order = list(range(inst.n)), 0, []
    while left:
        k = min(left, key=lambda j: (float(inst.travel_s[pos, j + 1]), inst.requests[j].since))
        order.append(k)
        left.remove(k)
        pos = k + 1
    return _plan_of(inst, order, "nearest")


POLICIES = {"optimal": plan, "fifo": fifo_plan, "nearest": nearest_plan}


def travel_matrix(
    q_now: np.ndarray, q_targets: Sequence[np.ndarray], seconds_between: Callable[[np.ndarray, np.ndarray], float]
) -> np.ndarray:
    """Travel times (n + 1, n + 1) between the arm's joints now (7,) and each target's joints (7,).

    Args:
        seconds_between: (q_a (7,), q_b (7,)) -> seconds, e.g. `estimators.planning.reach.travel_time_s`.
    """
    qs = [np.asarray(q_now, dtype=float), *(np.asarray(q, dtype=float) for q in q_targets)]
    m = len(qs)
    out = np.zeros((m, m))
    for a in range(m):
        for b in range(m):
            if a != b:
                out[a, b] = seconds_between(qs[a], qs[b])
    return out


def observed_arrival_rate(arrivals: Sequence[float], now: float) -> float:
    """Requests per second seen so far: (k - 1) / (newest - first) of the k request times up to `now`; 0 before two.

    Only what has happened is used (the simulation never looks at people still to come).
    """
    seen = sorted(a for a in arrivals if a <= now + 1e-12)
    if len(seen) < 2 or seen[-1] - seen[0] <= 1e-9:
        return 0.0
    return (len(seen) - 1) / (seen[-1] - seen[0])


__all__ = [
    "EXACT_MAX",
    "POLICIES",
    "Instance",
    "Plan",
    "Request",
    "RequestKind",
    "arrivals_cost",
    "brute_force",
    "cost_of",
    "costs_of",
    "exact_plan",
    "fifo_plan",
    "greedy_order",
    "heuristic_plan",
    "nearest_plan",
    "observed_arrival_rate",
    "plan",
    "travel_matrix",
]
