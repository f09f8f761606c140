"""Response time of the robot's reach: handover start -> gripper settled at the final OTP.

Three strategies drive the same simulated arm through the same recording, replayed at its
own clock (`frames.seconds_of`: `t`, or rows at SECONDS_PER_SAMPLE):

- **integrated**: the arm starts when the handover starts and re-plans every new estimate
  toward the integrated OTP (direct feedback once the hand has stopped).
- **baseline** (the thesis' ProMP baseline): dynamic OTP only, and the arm waits until the
  estimate is trusted to within `TRUST_RADIUS` (0.2 m). The thesis judged trust by the measured
  error; live, only the estimate's own uncertainty is known, so the rule is: 2 sigma along
  its largest axis (sqrt of the covariance's largest eigenvalue, doubled) below 0.2 m, or
  the hand has stopped (direct feedback).
- **oracle**: knows the final OTP at the start and goes there as fast as the speed limits
  allow (the arm's own limit).

The integrated and baseline arms keep the giver's pace (`reach.ReachDriver`): the rest of the
robot's reach takes the rest of a giver-paced reach, so a baseline that starts late does not
rush to catch up, as the thesis' baseline did not (its robot took 2.8 s to plan and execute).

The response time is the time from the handover's start until the gripper comes within
`SETTLE_RADIUS` (5 cm) of the gripper target for the final OTP and stays there.

After the recording's last row the giver keeps holding the object where it ended, as a live
tracker would report it: new samples at 30 Hz with 1 mm of seeded jitter (the shipped
recordings end in repeated rows, which carry no measurement).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimators.engine import Engine, Estimate
from estimators.geometry.frames import Frame, frames_of, recording_in_robot_frame, shoulder_midpoint
from estimators.geometry.sensor_pose import default_hand_offset_gripper
from estimators.io.model_folder import HandoverModel
from estimators.io.recordings import Recording
from estimators.learning.reach_segments import before_withdrawal
from estimators.planning.reach import MIN_TIME_TO_GO, ReachDriver, ReachPlanner, collaboration_pace_scale, collaboration_target
from robot.baxter import check_arm
from robot.kinematics import ArmKinematics
from robot.simulated_arm import SimulatedArm

TRUST_RADIUS = 0.2
SETTLE_RADIUS = 0.05
ARRIVED_RADIUS = 0.02  # the giver's hand has arrived at the OTP
CONTROL_DT = 1.0 / 30.0
TAIL_S = 6.0  # simulated time after the recording ends, for the arm to settle
HOLD_JITTER = 0.001
STRATEGIES = ("integrated", "baseline", "oracle")


@dataclass(frozen=True)
class ResponseResult:
    """One recording, one strategy.

    Attributes:
        response_time: seconds from handover start to settled at the final OTP (inf if never).
        reach_duration: the giver's own reach time: from the handover's start until the hand
            has stopped (the engine's end) and has been seen within ARRIVED_RADIUS of the final
            OTP, whichever is later (an end detected while the hand is frozen in a tracking
            dropout is not the giver's arrival).
        start_delay: seconds from handover start until the arm first moved.
        clamped: the final target was outside the arm's reach.
    """

    response_time: float
    reach_duration: float
    start_delay: float
    clamped: bool


def trusted(estimate: Estimate) -> bool:
    """The baseline's go signal: dynamic OTP's 2-sigma radius under TRUST_RADIUS, or the hand stopped."""
    if estimate.direct_feedback:
        return True
    if estimate.dynamic_cov is None:
        return False
    return 2.0 * float(np.sqrt(max(np.linalg.eigvalsh(estimate.dynamic_cov)[-1], 0.0))) < TRUST_RADIUS


def _target_of(strategy: str, e: Estimate, final_otp: np.ndarray) -> np.ndarray | None:
    if strategy == "oracle":
        return final_otp
    if strategy == "integrated":
        return e.integrated_otp
    return e.hand_position if e.direct_feedback else e.dynamic_otp


def _holding_frames(last: Frame, seconds: float, seed: int = 0) -> list[Frame]:
    """The last frame's skeleton held still for `seconds`, as new jittery samples at 30 Hz."""
    rng = np.random.default_rng(seed)
    n = int(round(seconds / CONTROL_DT))
    return [
        Frame(
            last.t + (k + 1) * CONTROL_DT,
            {j: p + rng.normal(0.0, HOLD_JITTER, 3) for j, p in last.joints.items()},
            dict(last.points),
            last.frame,
        )
        for k in range(n)
    ]


def _near(p: np.ndarray | None, target: np.ndarray, radius: float) -> bool:
    return p is not None and bool(np.all(np.isfinite(p))) and float(np.linalg.norm(p - target)) <= radius


def simulate_response(
    rec: Recording,
    model: HandoverModel,
    strategy: str,
    kinematics: ArmKinematics | None = None,
    collaboration: tuple[float, float] | None = None,
) -> ResponseResult | None:
    """Run one strategy over a recording; None if the engine never detects a handover.

    Args:
        collaboration: the giver's collaboration estimate (P(collaborative), SD); with it the
            integrated strategy's target follows the reach planner's collaboration policy
            (`reach.collaboration_target`: a less collaborative giver is met further toward them)
            and the arm keeps a faster pace (`reach.collaboration_pace_scale`).
    """
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy: expected one of {', '.join(STRATEGIES)}, got {strategy!r}")
    kin = kinematics or ArmKinematics(check_arm(model.dynamic.arm or "right"))
    planner = ReachPlanner(model.dynamic, kin, default_hand_offset_gripper())
    home = planner.model_start_joints()
    arm = SimulatedArm(kin, home)
    pose = rec.meta.sensor_pose if rec.meta.sensor_pose is not None else model.sensor_pose
    engine = Engine(model, pose, giver_hand=rec.meta.giver_hand, skeleton_labels=rec.meta.skeleton_labels)
    frames = list(frames_of(rec, pose))
    frames += _holding_frames(frames[-1], TAIL_S)
    estimates = [engine.step(f) for f in frames]
    start_i = next((i for i, e in enumerate(estimates) if e.started), None)
    if start_i is None:
        return None
    hand_name = estimates[start_i].hand or "right"
    positions = recording_in_robot_frame(rec, pose)
    hand = before_withdrawal(positions[f"{hand_name}_hand"], shoulder_midpoint(positions))
    final_otp = hand[np.flatnonzero(np.all(np.isfinite(hand), axis=1))[-1]]
    end_i = next((i for i in range(start_i + 1, len(estimates)) if estimates[i].ended), len(estimates) - 1)
    t_start = estimates[start_i].t
    _, final_target, clamped = planner.end_configuration(final_otp, home)

    driver = ReachDriver(planner, arm)
    if collaboration is not None and strategy == "integrated":
        driver.pace_scale = collaboration_pace_scale(*collaboration)
    distances: list[tuple[float, float]] = []
    moving_since: float | None = None
    t_arm = t_start
    i = start_i
    t_end = frames[-1].t
    while t_arm < t_end:
        # The newest estimate at the arm's time (the recording's clock drives the engine).
        while i + 1 < len(estimates) and estimates[i + 1].t <= t_arm:
            i += 1
        e = estimates[i]
        go = strategy != "baseline" or moving_since is not None or trusted(e) or i >= end_i
        target = _target_of(strategy, e, final_otp)
        if collaboration is not None and strategy == "integrated" and target is not None and not e.direct_feedback:
            giver_xy = e.giver_frame.origin[:2] if e.giver_frame is not None else None
            target = collaboration_target(target, giver_xy, e.lam, collaboration[0], collaboration[1]).target
        if strategy == "oracle":
            # The arm's own limit: the right target at once, as fast as its speed limits allow.
            aimed = driver.aim(final_otp, t_arm, t_start, MIN_TIME_TO_GO, e.posterior, arrived=True)
        else:
            aimed = (
                go
                and target is not None
                and driver.aim(target, t_arm, t_start, e.duration, e.posterior, arrived=e.direct_feedback)
            )
        if aimed and moving_since is None:
            moving_since = t_arm
        arm.step(CONTROL_DT)
        t_arm += CONTROL_DT
        distances.append((t_arm, float(np.linalg.norm(arm.gripper_position() - final_target))))
    outside = [t for t, d in distances if d > SETTLE_RADIUS]
    settled_at = outside[-1] + CONTROL_DT if outside else t_start
    response = settled_at - t_start if not outside or outside[-1] < distances[-1][0] else float("inf")
    arrived = next(f.t for f in frames if f.t >= t_start and _near(f.joints.get(f"{hand_name}_hand"), final_otp, ARRIVED_RADIUS))
    reach = max(estimates[end_i].t, arrived) - t_start
    return ResponseResult(response, reach, (moving_since - t_start) if moving_since is not None else float("inf"), clamped)


__all__ = [
    "ARRIVED_RADIUS",
    "CONTROL_DT",
    "HOLD_JITTER",
    "ResponseResult",
    "SETTLE_RADIUS",
    "STRATEGIES",
    "TAIL_S",
    "TRUST_RADIUS",
    "simulate_response",
    "trusted",
]
