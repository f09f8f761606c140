"""The one-to-many scheduler: exact search = brute force, the baselines, the service model, `eval scheduling`."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO

from estimators.geometry.sensor_pose import default_hand_offset_gripper
from estimators.io.model_folder import load_model
from estimators.planning.reach import ReachPlanner, travel_time_s
from estimators.planning.scheduler import (
    Instance,
    Request,
    arrivals_cost,
    brute_force,
    cost_of,
    costs_of,
    exact_plan,
    fifo_plan,
    greedy_order,
    nearest_plan,
    plan,
)
from estimators.synthetic.scheduling_sim import (
    DWELL_S,
    Person,
    Scenario,
    ServiceModel,
    check_exact,
    observed_arrival_rate,
    simulate,
    synthetic_scenario,
)
from robot.kinematics import ArmKinematics


@pytest.fixture(scope="module")
def service() -> ServiceModel:
    model = load_model()
    return ServiceModel(ReachPlanner(model.dynamic, ArmKinematics("right"), default_hand_offset_gripper()))


def _random_instance(rng: np.random.Generator, n: int) -> Instance:
    pts = rng.uniform(-1.0, 1.0, (n + 1, 2))
    travel = np.linalg.norm(pts[:, None] - pts[None], axis=2) + 0.3 * (1 - np.eye(n + 1))
    requests = tuple(
        Request(
            i + 1,
            "give" if rng.random() < 0.5 else "take",
            float(rng.uniform(-5.0, 0.0)),
            float(rng.uniform(0.5, 1.0)),
            float(rng.choice([0.5, 1.0, 2.0])),
        )
        for i in range(n)
    )
    return Instance(0.0, requests, travel, rng.uniform(0.8, 1.6, n))


def test_cost_by_hand() -> None:
    travel = np.array([[0.0, 1.0, 2.0], [1.0, 0.0, 0.5], [2.0, 0.5, 0.0]])
    inst = Instance(10.0, (Request(7, "give", 9.0, 1.0, 1.0), Request(8, "take", 8.0, 0.5, 2.0)), travel, np.array([1.0, 2.0]))
    # Order (0, 1): ends 12.0 and 14.5; J = 2 (12 - 9) + 2.5 (14.5 - 8) + (14.5 - 10).
    cost, ends = cost_of(inst, (0, 1))
    assert ends == [12.0, 14.5] and cost == pytest.approx(2 * 3 + 2.5 * 6.5 + 4.5)
    # Order (1, 0): ends 14.0, 15.5; J = 2.5 * 6 + 2 * 6.5 + 5.5.
    assert cost_of(inst, (1, 0))[0] == pytest.approx(2.5 * 6 + 2 * 6.5 + 5.5)
    assert exact_plan(inst).order == (0, 1) == brute_force(inst).order
    assert fifo_plan(inst).order == (1, 0)  # person 8 asked first
    assert nearest_plan(inst).order == (0, 1)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6])
def test_exact_equals_brute_force(n: int) -> None:
    rng = np.random.default_rng(n)
    for _ in range(60):
        inst = _random_instance(rng, n)
        exact, brute = exact_plan(inst), brute_force(inst)
        assert exact.cost == pytest.approx(brute.cost, abs=1e-9)
        assert sorted(exact.order) == list(range(n))
        assert plan(inst).method == "exact"


def test_heuristic_beyond_six() -> None:
    rng = np.random.default_rng(7)
    gaps = []
    for n in (7, 8):
        for _ in range(15):
            inst = _random_instance(rng, n)
            h = plan(inst)
            assert h.method == "heuristic" and sorted(h.order) == list(range(n))
            assert h.cost <= cost_of(inst, greedy_order(inst))[0] + 1e-9  # local search never worsens the greedy start
            gaps.append(h.cost / brute_force(inst).cost - 1.0)
    assert min(gaps) >= -1e-12 and np.mean(gaps) < 0.02


def test_expected_arrivals_term_by_hand() -> None:
    travel = np.array([[0.0, 1.0, 2.0], [1.0, 0.0, 0.5], [2.0, 0.5, 0.0]])
    reqs = (Request(7, "give", 9.0, 1.0, 1.0), Request(8, "take", 8.0, 0.5, 2.0))
    inst = Instance(10.0, reqs, travel, np.array([1.0, 2.0]), arrival_rate_hz=0.5)
    # lambda * mean weight = 0.5 * (2 + 2.5) / 2; order (0, 1) has makespan 4.5 s.
    coefficient = 0.5 * 2.25
    assert inst.arrival_weight == pytest.approx(coefficient)
    assert arrivals_cost(coefficient, 4.5) == pytest.approx(0.5 * coefficient * 4.5**2)
    assert cost_of(inst, (0, 1))[0] == pytest.approx(2 * 3 + 2.5 * 6.5 + 4.5 + 0.5 * coefficient * 4.5**2)
    assert costs_of(inst, np.array([[0, 1], [1, 0]])) == pytest.approx([cost_of(inst, (0, 1))[0], cost_of(inst, (1, 0))[0]])
    with pytest.raises(ValueError, match="arrival_rate_hz"):
        Instance(10.0, reqs, travel, np.array([1.0, 2.0]), arrival_rate_hz=-1.0)


@pytest.mark.parametrize("n", [2, 4, 6])
def test_exact_equals_brute_force_with_expected_arrivals(n: int) -> None:
    rng = np.random.default_rng(100 + n)
    for _ in range(40):
        base = _random_instance(rng, n)
        inst = Instance(base.t0, base.requests, base.travel_s, base.dwell_s, float(rng.uniform(0.1, 2.0)))
        assert exact_plan(inst).cost == pytest.approx(brute_force(inst).cost, abs=1e-9)


def test_observed_arrival_rate_uses_the_past_only() -> None:
    arrivals = [0.0, 1.0, 3.0, 10.0]
    assert observed_arrival_rate(arrivals, 0.5) == 0.0  # one request seen: no rate yet
    assert observed_arrival_rate(arrivals, 1.0) == pytest.approx(1.0)
    assert observed_arrival_rate(arrivals, 5.0) == pytest.approx(2 / 3.0)  # the request at 10 s is not seen at 5 s
    assert observed_arrival_rate(arrivals, 10.0) == pytest.approx(3 / 10.0)


def test_instance_validation() -> None:
    with pytest.raises(ValueError, match=r"travel_s of shape \(2, 2\)"):
        Instance(0.0, (Request(1, "give", 0.0),), np.zeros((3, 3)), np.ones(1))
    with pytest.raises(ValueError, match="finite"):
        Instance(0.0, (Request(1, "give", 0.0),), np.array([[0.0, np.nan], [1.0, 0.0]]), np.ones(1))


def test_travel_matrix_is_the_planners_timing(service: ServiceModel) -> None:
    scen = synthetic_scenario(5, 3)
    qs = [service.joints_for(p.otp)[0] for p in scen.people]
    m = service.travel_matrix(service.home, qs)
    all_q = [service.home, *qs]
    for a in range(6):
        for b in range(6):
            expected = 0.0 if a == b else travel_time_s(service.planner, all_q[a], all_q[b])
            assert m[a, b] == pytest.approx(expected, abs=1e-12)


def test_simulation_by_hand(service: ServiceModel) -> None:
    """Two people: the second arrives while the first is served; waits follow from the travel matrix."""
    a = Person(1, 0.0, "give", (1.2, -0.3), (0.6, -0.15, 0.2), 1.0, 1.0)
    b = Person(2, 0.5, "take", (1.0, 0.4), (0.5, 0.2, 0.2), 0.5, 1.0)
    r = simulate(Scenario(0, (a, b)), fifo_plan, service)
    qa, qb = service.joints_for(a.otp)[0], service.joints_for(b.otp)[0]
    end_a = travel_time_s(service.planner, service.home, qa) + DWELL_S["give"]
    end_b = end_a + travel_time_s(service.planner, qa, qb) + DWELL_S["take"]
    assert r.order == (1, 2)
    assert r.waits[1] == pytest.approx(end_a) and r.waits[2] == pytest.approx(end_b - 0.5)
    assert r.cost == pytest.approx(2.0 * end_a + 1.5 * (end_b - 0.5) + end_b)


def test_online_exact_decisions_match_brute_force(service: ServiceModel) -> None:
    for n in (4, 6):
        for seed in range(5):
            for arrivals in (False, True):
                r = simulate(synthetic_scenario(n, 100 + seed, mean_gap_s=0.5), plan, service, arrivals)
                checked, worst = check_exact(r)
                assert checked >= 1 and worst < 1e-9
                assert any(d.instance.arrival_rate_hz > 0 for d in r.decisions) == arrivals


def test_eval_scheduling_command(tmp_path: Path) -> None:
    out = tmp_path / "out"
    run = subprocess.run(
        [sys.executable, "-m", "console.cli", "eval", "scheduling", "--out", str(out), "--seeds", "3"],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert run.returncode == 0, run.stderr
    assert (
        "SYNTHETIC" in run.stdout
        and "exact (<= 6 waiting) vs brute force" in run.stdout
        and "one decision, 8 people" in run.stdout
    )
    assert (out / "scheduling.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = (out / "scheduling.csv").read_text().splitlines()
    assert len(rows) == 1 + 7 * 3 * 2 * 4  # sizes x seeds x sets x policies (optimal, optimal + arrivals, fifo, nearest)
    assert "optimal + arrivals weighted" in run.stdout and "95% bootstrap intervals" in (out / "scheduling.md").read_text()
    assert "SYNTHETIC" in (out / "scheduling.md").read_text()
    bad = subprocess.run(
        [sys.executable, "-m", "console.cli", "eval", "scheduling", "--out", str(out), "--seeds", "0"],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert bad.returncode == 2 and "--seeds" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1
