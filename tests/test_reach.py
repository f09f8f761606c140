"""Reach planning and the simulated arm: limits, clamping, operator controls, resemblance to demos."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import DEMOS
from hypothesis import given, settings
from hypothesis import strategies as st

from estimators.evaluation.scoring import reach_resemblance_loo
from estimators.geometry.sensor_pose import default_hand_offset_gripper
from estimators.io.model_folder import load_model
from estimators.io.recordings import read_recordings
from estimators.planning.reach import ReachPlan, ReachPlanner
from robot.kinematics import ArmKinematics
from robot.simulated_arm import JointTrajectory, SimulatedArm

KIN = ArmKinematics("right")
MODEL = load_model()
PLANNER = ReachPlanner(MODEL.dynamic, KIN, default_hand_offset_gripper())
DT = 1.0 / 30.0

coordinate = st.floats(min_value=-3.0, max_value=3.0, allow_nan=False)
# 3000 gripper positions of random joint configurations: a sample of the reachable workspace.
REACHABLE = KIN.positions(KIN.lower + np.random.default_rng(0).random((3000, 7)) * (KIN.upper - KIN.lower))


@settings(max_examples=40, deadline=None)
@given(
    otp=st.tuples(coordinate, coordinate, coordinate),
    start=st.lists(st.floats(min_value=0.0, max_value=1.0), min_size=7, max_size=7),
    time_to_go=st.floats(min_value=0.0, max_value=3.0),
    replan=st.tuples(coordinate, coordinate, coordinate),
)
def test_commands_stay_within_limits_for_any_otp(otp: tuple, start: list, time_to_go: float, replan: tuple) -> None:
    q0 = KIN.lower + np.array(start) * (KIN.upper - KIN.lower)
    arm = SimulatedArm(KIN, q0)
    plan = PLANNER.plan(0.0, q0, np.array(otp), time_to_go)
    assert np.all(np.isfinite(plan.q)) and KIN.within_limits(plan.q.min(axis=0)) and KIN.within_limits(plan.q.max(axis=0))
    arm.command(JointTrajectory(plan.times, plan.q))
    previous = arm.state.qd.copy()
    for k in range(int(plan.times[-1] / DT) + 30):
        if k == 15:  # a re-plan mid-reach toward another OTP
            plan = PLANNER.plan(arm.state.t, arm.state.q, np.array(replan), time_to_go, robot_phase=0.3)
            arm.command(JointTrajectory(plan.times, plan.q))
        s = arm.step(DT)
        assert np.all(np.isfinite(s.q)) and np.all(np.isfinite(s.qd))
        assert KIN.within_limits(s.q)
        assert np.all(np.abs(s.qd) <= KIN.velocity_limit + 1e-9)
        # No jumps in commanded velocity: bounded by the acceleration limit.
        assert np.all(np.abs(s.qd - previous) <= arm.acceleration_limit * DT + 1e-9)
        previous = s.qd.copy()


@settings(max_examples=25, deadline=None)
@given(direction=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)).filter(lambda v: np.linalg.norm(v) > 0.1))
def test_unreachable_otps_are_clamped_and_flagged(direction: tuple) -> None:
    d = np.array(direction) / np.linalg.norm(direction)
    otp = 2.5 * d  # 2.5 m from the base: beyond Baxter's ~1.3 m reach
    plan = PLANNER.plan(0.0, KIN.neutral, otp, 1.0)
    assert plan.clamped
    assert np.linalg.norm(KIN.position(plan.q[-1]) - plan.gripper_target) < 1e-6
    # Clamped to (nearly) the closest reachable point: within 5 cm of the best sampled one.
    best = np.min(np.linalg.norm(REACHABLE - PLANNER.gripper_target_for(otp), axis=1))
    assert np.linalg.norm(plan.gripper_target - PLANNER.gripper_target_for(otp)) <= best + 0.05


def test_reachable_otp_is_reached() -> None:
    otp = np.array([0.8, -0.1, 0.3])
    plan = PLANNER.plan(0.0, KIN.neutral, otp, 1.0)
    assert not plan.clamped and plan.end_error < 1e-3
    arm = SimulatedArm(KIN, KIN.neutral)
    arm.command(JointTrajectory(plan.times, plan.q))
    for _ in range(int(plan.times[-1] / DT) + 30):
        arm.step(DT)
    assert np.linalg.norm(arm.gripper_position() - plan.gripper_target) < 0.005


def _reaching_arm(steps: int) -> tuple[SimulatedArm, ReachPlan]:
    """An arm from neutral, commanded toward a reachable OTP, stepped `steps` times."""
    arm = SimulatedArm(KIN, KIN.neutral)
    plan = PLANNER.plan(0.0, KIN.neutral, np.array([0.8, -0.1, 0.3]), 1.0)
    arm.command(JointTrajectory(plan.times, plan.q))
    _step(arm, steps)
    return arm, plan


def _step(arm: SimulatedArm, steps: int) -> None:
    for _ in range(steps):
        arm.step(DT)


def test_stop_holds_and_reset_returns_home() -> None:
    arm, plan = _reaching_arm(10)
    arm.stop()
    _step(arm, 30)
    held = arm.state.q.copy()
    assert np.allclose(arm.state.qd, 0.0)
    arm.command(JointTrajectory(plan.times, plan.q))  # ignored while stopped
    _step(arm, 10)
    np.testing.assert_array_equal(arm.state.q, held)
    arm.reset()
    np.testing.assert_array_equal(arm.state.q, KIN.clip(KIN.neutral))


def test_pause_freezes_the_reference() -> None:
    arm, plan = _reaching_arm(8)
    arm.pause(True)
    _step(arm, 30)
    paused_at = arm.state.q.copy()
    _step(arm, 10)
    assert np.linalg.norm(arm.state.q - paused_at) < 1e-3
    arm.pause(False)
    _step(arm, int(plan.times[-1] / DT) + 60)
    assert np.linalg.norm(arm.gripper_position() - plan.gripper_target) < 0.005


def test_planned_reaches_resemble_the_taught_ones() -> None:
    """Leave-one-out: the model's joint trajectory is closer to the held-out demonstration than IK interpolation."""
    model_rms, ik_rms, names = reach_resemblance_loo(read_recordings(DEMOS))
    assert len(names) >= 20
    assert np.median(model_rms) < np.median(ik_rms)
    assert np.median(model_rms) < 0.15  # radians, measured 0.118


def test_trajectory_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="times must increase"):
        JointTrajectory(np.array([0.0, 0.0]), np.zeros((2, 7)))
    with pytest.raises(ValueError, match="finite"):
        JointTrajectory(np.array([0.0, 1.0]), np.full((2, 7), np.nan))
    with pytest.raises(ValueError, match="otp"):
        PLANNER.plan(0.0, KIN.neutral, np.array([np.nan, 0, 0]), 1.0)
