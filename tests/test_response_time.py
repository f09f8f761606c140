"""Response time on the simulated arm: integrated vs the thesis' baseline vs an oracle."""

from __future__ import annotations

import numpy as np

from estimators.evaluation.response_time import simulate_response, trusted
from estimators.learning.training import train_model
from estimators.synthetic.synthetic_giver import synthesize_dataset


def test_integrated_beats_the_robot_frame_baseline_when_taught_at_b() -> None:
    """The thesis' setting: taught with the giver at B, tested at A, B and C (synthetic givers)."""
    taught = synthesize_dataset(20, seed=1, positions=("B",))
    model = train_model(taught, synthetic_static_rows=60)
    baseline_model = train_model(taught, synthetic_static_rows=60, frame_mode="robot")
    results = {"integrated": [], "baseline": [], "oracle": [], "reach": []}
    for rec in synthesize_dataset(12, seed=11):
        a = simulate_response(rec, model, "integrated")
        b = simulate_response(rec, baseline_model, "baseline")
        c = simulate_response(rec, model, "oracle")
        assert a is not None and b is not None and c is not None
        assert a.start_delay == 0.0 and c.start_delay == 0.0 and b.start_delay >= 0.0
        results["integrated"].append(a.response_time)
        results["baseline"].append(b.response_time)
        results["oracle"].append(c.response_time)
        results["reach"].append(a.reach_duration)
    med = {k: float(np.median(v)) for k, v in results.items()}
    assert np.isfinite(med["integrated"])
    assert med["oracle"] <= med["integrated"] < med["baseline"]
    assert med["integrated"] <= 1.25 * med["reach"]


def test_trust_rule_uses_the_estimates_own_uncertainty() -> None:
    from estimators.engine import Estimate
    from estimators.otp.intent import HandoverState

    wide = Estimate(0.0, HandoverState.ACTIVE, dynamic_otp=np.zeros(3), dynamic_cov=np.diag([0.02, 0.001, 0.001]))
    narrow = Estimate(0.0, HandoverState.ACTIVE, dynamic_otp=np.zeros(3), dynamic_cov=np.diag([0.009, 0.001, 0.001]))
    assert not trusted(wide)  # 2 * sqrt(0.02) = 0.28 m
    assert trusted(narrow)  # 2 * sqrt(0.009) = 0.19 m
    assert not trusted(Estimate(0.0, HandoverState.IDLE))


def test_integrated_beats_the_baseline_on_the_shared_demonstrations() -> None:
    """The 25 kinesthetic demonstrations at their documented replay clock (8.3 ms a row).

    Shipped model for the integrated strategy; the baseline is the same data in the robot frame.
    Measured: medians 2.17 s (integrated), 3.10 s (baseline), giver's reach 2.07 s.
    """
    from estimators.io.model_folder import DEFAULT_MODEL_DIR, STATIC_DIR, load_model
    from estimators.io.recordings import read_recordings

    recs = read_recordings(STATIC_DIR / "demonstrations")
    model = load_model(DEFAULT_MODEL_DIR)
    baseline_model = train_model(recs, frame_mode="robot")
    integrated, baseline, reach = [], [], []
    for rec in recs:
        a = simulate_response(rec, model, "integrated")
        b = simulate_response(rec, baseline_model, "baseline")
        assert a is not None and b is not None
        integrated.append(a.response_time)
        baseline.append(b.response_time)
        reach.append(a.reach_duration)
    med_a, med_b, med_reach = np.median(integrated), np.median(baseline), np.median(reach)
    assert med_a <= (1.0 - 0.19) * med_b
    assert med_a <= 1.25 * med_reach
