"""One robot serving several people: SYNTHETIC scenarios, the service model and the online simulation.

**Service model** (`ServiceModel`): each person's OTP is turned into the arm's joints by the
reach planner's IK (`ReachPlanner.end_configuration`, clamped to the reachable workspace);
moving between two targets takes the planner's own timing (`reach.travel_time_s`: a
minimum-jerk joint path at 90 % of the speed limits, never under 0.3 s); a handover then
dwells `DWELL_S[kind]` at the person (grasp and release, and fetching or stowing the object at
the robot's side).

**Scenarios** (`synthetic_scenario`, labelled synthetic): n people (2-8) arrive one after
another (the first at t = 0, then exponential gaps of mean `MEAN_GAP_S`), stand 0.9-1.6 m
from the robot between -75 and +45 degrees of its forward axis (Baxter's right arm serves),
and ask to give (60 %) or to take an object. Their OTP follows the thesis' static rule
(about halfway, 0.05-0.35 m above the base). Weights: C_G = 1.0 for a giver (holding an
object out is effort), 0.5 for a taker; C_D (priority) is 0.5, 1 or 2.

**Simulation** (`simulate`): whenever the robot is free it asks its policy for an order over
the requests made so far and serves the first; it idles until the next arrival when nobody
waits. A person's waiting time is from their request to the end of their handover, for every
policy alike. With `expect_arrivals` each decision also gets the arrival rate observed so far.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from estimators.planning.reach import MIN_TIME_TO_GO, PLAN_SPEED_FRACTION, ReachPlanner
from estimators.planning.scheduler import POLICIES, Instance, Plan, Request, RequestKind, brute_force, observed_arrival_rate, plan

DWELL_S: dict[str, float] = {"give": 1.2, "take": 1.5}
C_G: dict[str, float] = {"give": 1.0, "take": 0.5}
PRIORITIES = (0.5, 1.0, 2.0)
MEAN_GAP_S = 1.5
ANGLE_RANGE_DEG = (-75.0, 45.0)
DISTANCE_RANGE_M = (0.9, 1.6)
OTP_HEIGHT_RANGE_M = (0.05, 0.35)
GIVE_SHARE = 0.6
# `ReachPlanner.minimum_duration` of a minimum-jerk joint path: 1.6 * max_j |dq_j| / (0.9 v_j)
# (every joint follows the same ramp, so the slowest joint is the same at every step).
_RAMP_PEAK_FACTOR = 1.6


@dataclass(frozen=True)
class Person:
    """One SYNTHETIC person of a scenario (robot base frame)."""

    person: int
    arrives: float
    kind: RequestKind
    position_xy: tuple[float, float]
    otp: tuple[float, float, float]
    c_g: float
    c_d: float

    def request(self) -> Request:
        return Request(self.person, self.kind, self.arrives, self.c_g, self.c_d)


@dataclass(frozen=True)
class Scenario:
    """A seeded SYNTHETIC scenario."""

    seed: int
    people: tuple[Person, ...]


def synthetic_scenario(n_people: int, seed: int, mean_gap_s: float = MEAN_GAP_S) -> Scenario:
    """n people arriving over time with requests (see the module docstring). SYNTHETIC."""
    if n_people < 1:
        raise ValueError(f"n_people: expected at least 1, got {n_people}")
    rng = np.random.default_rng(seed)
    people = []
    t = 0.0
    for i in range(n_people):
        if i:
            t += float(rng.exponential(mean_gap_s))
        angle = math.radians(rng.uniform(*ANGLE_RANGE_DEG))
        d = float(rng.uniform(*DISTANCE_RANGE_M))
        xy = (d * math.cos(angle), d * math.sin(angle))
        otp = (0.5 * xy[0], 0.5 * xy[1], float(rng.uniform(*OTP_HEIGHT_RANGE_M)))
        kind: RequestKind = "give" if rng.random() < GIVE_SHARE else "take"
        people.append(Person(i + 1, t, kind, xy, otp, C_G[kind], float(rng.choice(PRIORITIES))))
    return Scenario(seed, tuple(people))


class ServiceModel:
    """Travel and dwell times of serving people, from the reach planner (see the module docstring).

    Args:
        planner: the reach planner of the arm that serves.
    """

    def __init__(self, planner: ReachPlanner) -> None:
        self.planner = planner
        self.kin = planner.kin
        self.home = planner.model_start_joints()
        self._q_hint = planner.model_end_joints(planner.dynamic.promp)
        self._scale = _RAMP_PEAK_FACTOR / (PLAN_SPEED_FRACTION * np.asarray(self.kin.velocity_limit, dtype=float))

    def joints_for(self, otp: Sequence[float]) -> tuple[np.ndarray, bool]:
        """(joints (7,), clamped) to take or hand over an object at `otp` (3,)."""
        q, _, clamped = self.planner.end_configuration(np.asarray(otp, dtype=float), self._q_hint)
        return q, clamped

    def travel_matrix(self, q_now: np.ndarray, q_targets: Sequence[np.ndarray]) -> np.ndarray:
        """Travel times (n + 1, n + 1) between the arm now (7,) and the targets' joints (7,) each.

        Equal to `reach.travel_time_s` pair by pair (tests check it), vectorised: one scheduling
        decision must stay well under 5 ms for 8 people.
        """
        qs = np.vstack([np.asarray(q_now, dtype=float)[None, :], *(np.asarray(q, dtype=float)[None, :] for q in q_targets)])
        dq = np.abs(qs[:, None, :] - qs[None, :, :]) * self._scale
        out = np.maximum(dq.max(axis=2), MIN_TIME_TO_GO)
        np.fill_diagonal(out, 0.0)
        return out

    def instance(
        self,
        t0: float,
        q_now: np.ndarray,
        requests: Sequence[Request],
        q_targets: Sequence[np.ndarray],
        arrival_rate_hz: float = 0.0,
    ) -> Instance:
        """The decision at t0 over `requests`, whose targets' joints are `q_targets`."""
        dwell = np.array([DWELL_S[r.kind] for r in requests], dtype=float)
        return Instance(t0, tuple(requests), self.travel_matrix(q_now, q_targets), dwell, arrival_rate_hz)


@dataclass(frozen=True)
class Decision:
    """One scheduling decision of a simulation (kept for checking the exact search)."""

    instance: Instance
    plan: Plan
    seconds: float


@dataclass(frozen=True)
class ScenarioResult:
    """One scenario served by one policy.

    Attributes:
        waits: person id -> waiting time (request to the end of their handover, s).
        cost: the thesis' J over the whole scenario: sum_i (C_G_i + C_D_i) t_w_i + t_total,
            t_total from the first request to the last handover's end.
        order: person ids in the order served.
        decisions: every decision made.
    """

    waits: dict[int, float]
    cost: float
    order: tuple[int, ...]
    decisions: tuple[Decision, ...]

    @property
    def total_wait(self) -> float:
        return float(sum(self.waits.values()))

    @property
    def worst_wait(self) -> float:
        return float(max(self.waits.values()))


PlanFn = Callable[[Instance], Plan]


def simulate(scenario: Scenario, policy: PlanFn, service: ServiceModel, expect_arrivals: bool = False) -> ScenarioResult:
    """Serve every person of the scenario with `policy` (see the module docstring).

    Args:
        expect_arrivals: give each decision the arrival rate observed so far
            (`observed_arrival_rate`), so the planner's `arrivals_cost` counts people still to come.
    """
    people = sorted(scenario.people, key=lambda p: (p.arrives, p.person))
    joints = {p.person: service.joints_for(p.otp)[0] for p in people}
    q_now = service.home
    t = people[0].arrives
    waiting: list[Person] = []
    upcoming = list(people)
    waits: dict[int, float] = {}
    order: list[int] = []
    decisions: list[Decision] = []
    cost = 0.0
    while upcoming or waiting:
        while upcoming and upcoming[0].arrives <= t + 1e-12:
            waiting.append(upcoming.pop(0))
        if not waiting:
            t = upcoming[0].arrives  # idle until the next request
            continue
        requests = [p.request() for p in waiting]
        rate = observed_arrival_rate([p.arrives for p in people], t) if expect_arrivals else 0.0
        inst = service.instance(t, q_now, requests, [joints[p.person] for p in waiting], rate)
        started = time.perf_counter()
        chosen = policy(inst)
        decisions.append(Decision(inst, chosen, time.perf_counter() - started))
        k = chosen.order[0]
        person = waiting.pop(k)
        t += float(inst.travel_s[0, k + 1] + inst.dwell_s[k])
        waits[person.person] = t - person.arrives
        cost += (person.c_g + person.c_d) * waits[person.person]
        order.append(person.person)
        q_now = joints[person.person]
    return ScenarioResult(waits, cost + (t - people[0].arrives), tuple(order), tuple(decisions))


def check_exact(result: ScenarioResult) -> tuple[int, float]:
    """(decisions checked, largest |exact - brute force| cost) over the exact decisions of a run."""
    checked, worst = 0, 0.0
    for d in result.decisions:
        if d.plan.method != "exact" or d.instance.n < 2:
            continue
        checked += 1
        worst = max(worst, abs(d.plan.cost - brute_force(d.instance).cost))
    return checked, worst


def decision_benchmark(
    service: ServiceModel, n_people: int = 8, repeats: int = 200, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """(wall-clock, thread CPU) seconds per scheduling decision (instance from cached joints + search), each (repeats,).

    The CPU time leaves out the time the OS gave other processes (the development machine is
    shared); both are reported.

    Each repeat: a new seeded set of n pending requests (all waiting at once); the IK of each
    person's target is done when their request appears (not timed), as in the console.
    """
    out = np.empty(repeats)
    cpu = np.empty(repeats)
    for r in range(repeats):
        scen = synthetic_scenario(n_people, seed * 100_000 + r)
        q_targets = [service.joints_for(p.otp)[0] for p in scen.people]
        requests = [p.request() for p in scen.people]
        t0 = max(p.arrives for p in scen.people)
        started, started_cpu = time.perf_counter(), time.thread_time()
        inst = service.instance(t0, service.home, requests, q_targets)
        plan(inst)
        out[r], cpu[r] = time.perf_counter() - started, time.thread_time() - started_cpu
    return out, cpu


__all__ = [
    "C_G",
    "DWELL_S",
    "POLICIES",
    "Decision",
    "Person",
    "Scenario",
    "ScenarioResult",
    "ServiceModel",
    "check_exact",
    "decision_benchmark",
    "observed_arrival_rate",
    "simulate",
    "synthetic_scenario",
]
