"""`handover eval scheduling`: the one-to-many scheduler against FIFO and nearest-first (SYNTHETIC scenarios).

Two seeded scenario sets (`estimators.synthetic.scheduling_sim`), 2-8 people each, people arriving over
time:

- **weighted** (the default set): C_G by request (giver 1.0, taker 0.5) and a random priority
  C_D in {0.5, 1, 2} per person;
- **equal weights**: the same people with C_G = C_D = 1 (the cost's waiting term is then the
  plain total waiting time).

Policies: the scheduler planning over the queue alone (`optimal`), the same planner with the
expected cost of people still to come (`optimal + arrivals`: `scheduler.arrivals_cost` at the
arrival rate observed so far, nothing tuned), first-come-first-served and nearest-first. All
four are served by the same simulation, and every person's waiting time is measured the same
way (request to the end of their handover).

Per scenario and policy: total waiting time (sum over people, s), the weighted total the
scheduler minimises (sum (C_G + C_D) t_w), the worst waiting time, and the thesis' cost J.
Checks: every exact decision (<= 6 waiting) equals brute force over all orders; the
heuristic's gap to brute force on decisions with 7-8 waiting (in the runs, and on
100 seeded instances with 7 or 8 people all waiting at once); one decision's time for 8
people (benchmark, printed; not a timed test). Each ratio of means comes with a 95 %
bootstrap interval over the scenarios (paired: the same scenarios resampled for both policies).
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from estimators.evaluation.tables import Cell, Table
from estimators.planning.scheduler import POLICIES, brute_force, heuristic_plan, plan
from estimators.synthetic.scheduling_sim import (
    Scenario,
    ServiceModel,
    check_exact,
    decision_benchmark,
    simulate,
    synthetic_scenario,
)

SETS = ("weighted", "equal weights")
PEOPLE = tuple(range(2, 9))
MEASURES = ("total_wait_s", "weighted_wait", "worst_wait_s", "cost_j")
ARRIVALS = "optimal + arrivals"
# policy -> (plan function, whether the simulation passes it the observed arrival rate)
EVAL_POLICIES = {
    "optimal": (plan, False),
    ARRIVALS: (plan, True),
    "fifo": (POLICIES["fifo"], False),
    "nearest": (POLICIES["nearest"], False),
}
SCHEDULERS = ("optimal", ARRIVALS)
BOOTSTRAP = 2000
Progress = Callable[[str], None]


@dataclass(frozen=True)
class ScenarioRow:
    """One scenario of one set served by one policy."""

    scenario_set: str
    n_people: int
    seed: int
    policy: str
    total_wait_s: float
    weighted_wait: float
    worst_wait_s: float
    cost_j: float


@dataclass(frozen=True)
class SchedulingResult:
    """Everything `run_scheduling` measured."""

    rows: tuple[ScenarioRow, ...]
    exact_checked: int
    exact_max_diff: float
    heuristic_checked: int
    online_heuristic: int  # decisions of the runs with more than EXACT_MAX waiting
    heuristic_gap_mean: float
    heuristic_gap_max: float
    decision_s: np.ndarray  # one decision for 8 people, wall-clock seconds per repeat
    decision_cpu_s: np.ndarray  # the same, thread CPU seconds
    load_average: tuple[float, float]  # 1-minute load average before and after the benchmark

    def mean(self, scenario_set: str, policy: str, measure: str, n_people: int | None = None) -> float:
        v = [
            getattr(r, measure)
            for r in self.rows
            if r.scenario_set == scenario_set and r.policy == policy and (n_people is None or r.n_people == n_people)
        ]
        return float(np.mean(v)) if v else math.nan

    def ratio(self, scenario_set: str, other: str, measure: str = "total_wait_s", policy: str = "optimal") -> float:
        """Mean of `policy` (a scheduler) over the mean of `other`."""
        return self.mean(scenario_set, policy, measure) / self.mean(scenario_set, other, measure)

    def ratio_interval(
        self, scenario_set: str, other: str, measure: str = "total_wait_s", policy: str = "optimal", seed: int = 0
    ) -> tuple[float, float]:
        """95 % paired bootstrap interval of `ratio` over the set's scenarios."""

        def values(p: str) -> np.ndarray:
            rows = sorted(
                (r.n_people, r.seed, getattr(r, measure)) for r in self.rows if r.scenario_set == scenario_set and r.policy == p
            )
            return np.array([v for _, _, v in rows])

        a, b = values(policy), values(other)
        if a.size == 0 or a.size != b.size:
            return math.nan, math.nan
        idx = np.random.default_rng(seed).integers(0, a.size, size=(BOOTSTRAP, a.size))
        ratios = a[idx].mean(axis=1) / b[idx].mean(axis=1)
        return float(np.percentile(ratios, 2.5)), float(np.percentile(ratios, 97.5))

    def table(self) -> Table:
        return Table(("set", "people", "seed", "policy", *MEASURES), tuple(dataclasses.astuple(r) for r in self.rows))

    def summary_table(self) -> Table:
        rows: list[tuple[Cell, ...]] = []
        for s in SETS:
            for policy in EVAL_POLICIES:
                rows.append((s, policy, *(self.mean(s, policy, m) for m in MEASURES)))
        return Table(("set", "policy", "total waiting (s)", "weighted waiting", "worst waiting (s)", "cost J"), tuple(rows))

    def ratios_table(self) -> Table:
        rows: list[tuple[Cell, ...]] = []
        for s in SETS:
            for policy in SCHEDULERS:
                for other in ("fifo", "nearest"):
                    rows.append((s, f"{policy} / {other}", *(self.ratio(s, other, m, policy) for m in MEASURES)))
        return Table(("set", "ratio of means", "total waiting", "weighted waiting", "worst waiting", "cost J"), tuple(rows))

    def intervals_table(self) -> Table:
        """The ratios of total and weighted waiting with their 95 % bootstrap intervals."""
        rows: list[tuple[Cell, ...]] = []
        for s in SETS:
            for policy in SCHEDULERS:
                for other in ("fifo", "nearest"):
                    cells = []
                    for m in ("total_wait_s", "weighted_wait"):
                        lo, hi = self.ratio_interval(s, other, m, policy)
                        cells.append(f"{self.ratio(s, other, m, policy):.3f} [{lo:.3f}, {hi:.3f}]")
                    rows.append((s, f"{policy} / {other}", *cells))
        return Table(("set", "ratio of means", "total waiting [95% CI]", "weighted waiting [95% CI]"), tuple(rows))

    def per_n_table(self, scenario_set: str, measure: str = "total_wait_s") -> Table:
        rows = [(n, *(self.mean(scenario_set, p, measure, n) for p in EVAL_POLICIES)) for n in PEOPLE]
        return Table(("people", *EVAL_POLICIES), tuple(rows))


def _equal(scen: Scenario) -> Scenario:
    return Scenario(scen.seed, tuple(dataclasses.replace(p, c_g=1.0, c_d=1.0) for p in scen.people))


def _static_gaps(service: ServiceModel, seed: int, per_size: int = 50) -> list[float]:
    """Heuristic / brute force - 1 on decisions with 7 and 8 people all waiting at once."""
    gaps = []
    for n in (7, 8):
        for k in range(per_size):
            scen = synthetic_scenario(n, 900_000_000 + seed * 1000 + n * 100 + k)
            q = [service.joints_for(p.otp)[0] for p in scen.people]
            inst = service.instance(max(p.arrives for p in scen.people), service.home, [p.request() for p in scen.people], q)
            gaps.append(heuristic_plan(inst).cost / brute_force(inst).cost - 1.0)
    return gaps


def run_scheduling(service: ServiceModel, seeds: int = 40, seed: int = 0, progress: Progress | None = None) -> SchedulingResult:
    """Simulate every scenario of both sets with every policy (see the module docstring)."""
    if seeds < 1:
        raise ValueError(f"seeds: expected at least 1 scenario per size, got {seeds}")
    report = progress or (lambda line: None)
    rows: list[ScenarioRow] = []
    checked, worst = 0, 0.0
    gaps: list[float] = []
    online = 0
    for n in PEOPLE:
        report(f"{n} people: {seeds} scenarios x {len(SETS)} sets x {len(EVAL_POLICIES)} policies")
        for k in range(seeds):
            base = synthetic_scenario(n, seed * 1_000_000 + n * 1000 + k)
            for name, scen in zip(SETS, (base, _equal(base))):
                weights = {p.person: p.c_g + p.c_d for p in scen.people}
                for policy, (fn, arrivals) in EVAL_POLICIES.items():
                    r = simulate(scen, fn, service, arrivals)
                    weighted = float(sum(weights[i] * w for i, w in r.waits.items()))
                    rows.append(ScenarioRow(name, n, scen.seed, policy, r.total_wait, weighted, r.worst_wait, r.cost))
                    if policy not in SCHEDULERS:
                        continue
                    c, d = check_exact(r)
                    checked, worst = checked + c, max(worst, d)
                    for dec in r.decisions:
                        if dec.plan.method == "heuristic":
                            online += 1
                            best = brute_force(dec.instance).cost
                            gaps.append(heuristic_plan(dec.instance).cost / best - 1.0)
    gaps += _static_gaps(service, seed)
    load_before = os.getloadavg()[0]
    wall, cpu = decision_benchmark(service, 8, 200, seed)
    return SchedulingResult(
        tuple(rows),
        checked,
        worst,
        len(gaps),
        online,
        float(np.mean(gaps)) if gaps else math.nan,
        float(np.max(gaps)) if gaps else math.nan,
        wall,
        cpu,
        (load_before, os.getloadavg()[0]),
    )


__all__ = [
    "ARRIVALS",
    "EVAL_POLICIES",
    "SCHEDULERS",
    "MEASURES",
    "PEOPLE",
    "SETS",
    "ScenarioRow",
    "SchedulingResult",
    "run_scheduling",
]
