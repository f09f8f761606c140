"""Reach-to-grasp planning: a human-taught, elbow-down joint trajectory toward the OTP.

The robot channels of the Interaction ProMP, conditioned on the giver's observed hand, give
the shape of the reach: the model's mean joint trajectory from the robot's current phase to
the end. The end configuration that puts the gripper at the OTP comes from damped-least-squares
IK warm-started at the model's own predicted end joints, so it keeps the demonstrations'
elbow-down posture. The plan is the model's trajectory with two minimum-jerk blends added:
one that takes it from the arm's current joints (fading out) and one into the IK end
configuration (fading in) — "IK blended into the model's trajectory". (Conditioning the
ProMP itself on hard start and end joints was tried first: with the strongly coupled
posterior of 22 demonstrations it bent the middle of the reach far from any demonstration.)
An OTP the arm cannot reach is clamped to the closest reachable gripper position and flagged.

Collaboration policy (`collaboration_target`): a less collaborative giver presents the object
nearer their own side (thesis ch. 8), so the robot takes more of the distance: see below.

Timing: the reach lasts the giver's estimated remaining reach time, but never less than the
arm needs at its speed limits (with margin), so commanded speeds stay within the limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimators.otp.dynamic_otp import DynamicModel
from estimators.promp import ProMP
from robot.arm import Arm, JointTrajectory
from robot.kinematics import ArmKinematics
from robot.workspace import ReachableWorkspace, reachable_workspace

CLAMP_TOLERANCE = 0.01  # m: IK residual above which the target counts as unreachable
# Re-plan only when the target moved this far: re-planning on every millimetre of jitter
# restarts the reach's smooth start each frame and the arm never quite arrives.
REPLAN_DISTANCE = 0.01
MIN_TIME_TO_GO = 0.3  # s: a plan never aims to arrive sooner than this
# Fraction of the velocity limit a plan may use: leaves room for the controller's corrections.
PLAN_SPEED_FRACTION = 0.9


@dataclass(frozen=True)
class ReachPlan:
    """A planned reach.

    Attributes:
        times: shape (n,), absolute seconds.
        q: shape (n, 7), joints within the URDF limits.
        phases: shape (n,), the robot's phase at each point (from its current phase to 1).
        gripper_target: shape (3,), where the gripper should end (robot frame).
        otp: shape (3,), the OTP the plan was made for.
        clamped: the OTP was outside the arm's reach; `gripper_target` is the nearest reachable point.
        end_error: distance from the plan's final gripper position to `gripper_target` (m).
    """

    times: np.ndarray
    q: np.ndarray
    phases: np.ndarray
    gripper_target: np.ndarray
    otp: np.ndarray
    clamped: bool
    end_error: float


def smooth_ramp(n: int) -> np.ndarray:
    """Minimum-jerk ramp from 0 to 1 over n points, shape (n,)."""
    s = np.linspace(0.0, 1.0, n)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


class ReachPlanner:
    """Plans reaches for one arm with one interaction model.

    Args:
        dynamic: the trained dynamic model (must have robot channels of `kinematics.arm`, or none).
        kinematics: the arm's kinematics.
        hand_offset_gripper: the giver's hand relative to the gripper at the handover, gripper frame (3,).
        n_points: points per planned trajectory.
    """

    def __init__(
        self, dynamic: DynamicModel, kinematics: ArmKinematics, hand_offset_gripper: np.ndarray, n_points: int = 30
    ) -> None:
        self.dynamic = dynamic
        self.kin = kinematics
        self.offset = np.asarray(hand_offset_gripper, dtype=float)
        self.n_points = n_points
        self._robot_dims = dynamic.robot_dims if dynamic.arm == kinematics.arm else []
        # The hand-to-gripper offset in base axes at the demonstrations' mean final posture:
        # a fixed offset keeps the gripper target a function of the OTP alone.
        self.offset_base = self.kin.forward(self.model_end_joints(dynamic.promp))[:3, :3] @ self.offset

    def model_end_joints(self, promp: ProMP) -> np.ndarray:
        """The model's predicted final joints (7,) (the arm's neutral pose for a human-only model)."""
        return self._model_joints_at(promp, 1.0)

    def model_start_joints(self) -> np.ndarray:
        """Where the taught reaches start (7,): the arm's home pose."""
        return self._model_joints_at(self.dynamic.promp, 0.0)

    def _model_joints_at(self, promp: ProMP, phase: float) -> np.ndarray:
        if not self._robot_dims:
            return self.kin.neutral.copy()
        return self.kin.clip(promp.mean_trajectory(np.array([phase]))[0, self._robot_dims])

    def gripper_target_for(self, otp: np.ndarray) -> np.ndarray:
        """Where the gripper goes to take an object presented at `otp` (3,)."""
        return np.asarray(otp, dtype=float) - self.offset_base

    def end_configuration(self, otp: np.ndarray, q_hint: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        """(joints (7,), gripper target (3,), clamped) for taking the object at `otp`; IK starts at q_hint."""
        target = self.gripper_target_for(otp)
        # No random restarts: the solution nearest the model's posture keeps the taught
        # elbow-down style and does not flip between IK branches from one frame to the next.
        result = self.kin.inverse(target, q_hint, tolerance=1e-3, restarts=0)
        clamped = result.position_error > CLAMP_TOLERANCE
        if not clamped:
            return result.q, target, False
        # Out of reach: from the model's posture DLS stops at a local optimum, which can be far
        # from the nearest reachable point (a target across the body). The workspace sample's
        # nearest configuration, polished by IK toward the target, finds a nearer point; IK
        # from the model's posture to that point then keeps the taught style where it can.
        # (Far from its target DLS does not descend monotonically, so every candidate is kept.)
        q_near, _ = self._workspace().nearest(target)
        polished = self.kin.inverse(target, q_near, tolerance=1e-3, restarts=0)
        candidates = [result.q, q_near, polished.q]
        q_best = min(candidates, key=lambda q: float(np.linalg.norm(self.kin.position(q) - target)))
        if q_best is not result.q:
            styled = self.kin.inverse(self.kin.position(q_best), q_hint, tolerance=1e-3, restarts=0)
            q_best = styled.q if styled.success else q_best
        reached = self.kin.position(q_best)
        # The local IK from the model's posture may simply have missed a reachable target.
        clamped = float(np.linalg.norm(reached - target)) > CLAMP_TOLERANCE
        return q_best, target if not clamped else reached, clamped

    def _workspace(self) -> ReachableWorkspace:
        return reachable_workspace(self.kin.arm)

    def plan(
        self,
        t_now: float,
        q_now: np.ndarray,
        otp: np.ndarray,
        time_to_go: float,
        posterior: ProMP | None = None,
        robot_phase: float = 0.0,
    ) -> ReachPlan:
        """A trajectory from `q_now` (7,) at `t_now` to taking the object at `otp` (3,).

        Args:
            time_to_go: the giver's estimated remaining reach time (s); the arm may take longer.
            posterior: the dynamic model conditioned on the giver's hand; default its prior.
            robot_phase: how far along its reach the robot already is, in [0, 1).
        """
        q_now = self.kin.clip(np.asarray(q_now, dtype=float))
        otp = np.asarray(otp, dtype=float)
        if not np.all(np.isfinite(otp)):
            raise ValueError(f"otp: expected 3 finite numbers, got {otp!r}")
        promp = posterior if posterior is not None else self.dynamic.promp
        phi0 = float(np.clip(robot_phase, 0.0, 0.95))
        phases = np.linspace(phi0, 1.0, self.n_points)
        q_hint = self.model_end_joints(promp) if self._robot_dims else q_now
        q_end, target, clamped = self.end_configuration(otp, q_hint)
        q_traj = self._shaped_trajectory(promp, phases, q_now, q_end)
        q_traj = np.clip(q_traj, self.kin.lower, self.kin.upper)
        duration = max(float(time_to_go), self.minimum_duration(q_traj))
        times = t_now + np.linspace(0.0, duration, self.n_points)
        end_error = float(np.linalg.norm(self.kin.position(q_traj[-1]) - target))
        return ReachPlan(times, q_traj, phases, target, otp.copy(), clamped, end_error)

    @staticmethod
    def phase_at(plan: ReachPlan | None, t: float) -> float:
        """The robot's phase at time t along a plan (0 without one)."""
        if plan is None:
            return 0.0
        return float(np.interp(t, plan.times, plan.phases))

    def _shaped_trajectory(self, promp: ProMP, phases: np.ndarray, q_now: np.ndarray, q_end: np.ndarray) -> np.ndarray:
        """The model's joint trajectory through q_now (at phases[0]) and q_end (at 1), shape (n, 7)."""
        n = phases.shape[0]
        ramp = smooth_ramp(n)[:, None]
        if not self._robot_dims:
            return q_now + ramp * (q_end - q_now)
        # The mean only: the trajectory's covariance (16 x 16 per point from the factored
        # posterior) cost more than the rest of the plan and was never used.
        q = promp.mean_trajectory(phases)[:, self._robot_dims]
        return q + (1.0 - ramp) * (q_now - q[0]) + ramp * (q_end - q[-1])

    def minimum_duration(self, q_traj: np.ndarray) -> float:
        """Shortest time to run through q_traj (n, 7) at PLAN_SPEED_FRACTION of the speed limits."""
        steps = np.abs(np.diff(q_traj, axis=0)) / (PLAN_SPEED_FRACTION * self.kin.velocity_limit)
        # The minimum-jerk blends peak at ~1.9x their mean speed, the model's shape less so.
        return float(1.6 * np.sum(np.max(steps, axis=1))) if steps.size else 0.0


# --------------------------------------------------------------------------- travel between targets
def travel_time_s(planner: ReachPlanner, q_from: np.ndarray, q_to: np.ndarray) -> float:
    """The arm's time (s) from joints q_from (7,) to q_to (7,) on a minimum-jerk joint path.

    The planner's own timing (`ReachPlanner.minimum_duration`, at PLAN_SPEED_FRACTION of the
    speed limits), never under MIN_TIME_TO_GO: what the one-to-many scheduler charges per move.
    """
    q_path = np.asarray(q_from, dtype=float) + smooth_ramp(planner.n_points)[:, None] * (
        np.asarray(q_to, dtype=float) - np.asarray(q_from, dtype=float)
    )
    return max(planner.minimum_duration(q_path), MIN_TIME_TO_GO)


# --------------------------------------------------------------------------- collaboration policy
# A less collaborative giver stops nearer their own side (thesis ch. 8): the robot takes more of
# the distance. The static OTP behind the early estimate assumes the giver meets the robot about
# halfway, so while it still weighs in (1 - lambda of the integrated OTP) the target moves toward
# the giver along the robot->giver line by up to COLLABORATION_MAX_SHARE of their horizontal
# distance. The share grows linearly as the giver's P(collaborative) + 1 SD (benefit of the doubt:
# an uncertain estimate moves little) falls below 0.5, reaching the maximum at 0. As the dynamic OTP
# takes over (lambda -> 1) the shift fades and the arm goes where the hand actually is; the planner
# then clamps the target to the reachable workspace as any other.
# It also takes more of the time: the arm keeps the giver's pace (ReachDriver), and a reluctant
# giver's pace is slow, so the pace is shortened by up to COLLABORATION_PACE_CUT (at the same
# rate as the share grows). The planner never goes faster than the speed limits allow.
COLLABORATION_MAX_SHARE = 0.2
COLLABORATION_PACE_CUT = 0.6
COLLABORATION_NEUTRAL = 0.5


@dataclass(frozen=True)
class CollaborationShift:
    """The policy's effect on one target.

    Attributes:
        target: shape (3,), the target to reach for (robot base frame).
        shift_m: how far it moved toward the giver (m, >= 0).
        share: the extra share of the robot-giver distance the robot takes (before fading by lambda).
    """

    target: np.ndarray
    shift_m: float
    share: float


def collaboration_share(p_collaborative: float | None, sd: float = 0.0) -> float:
    """Extra share of the robot-giver distance for a giver with this estimate (0 when unknown)."""
    if p_collaborative is None or not np.isfinite(p_collaborative):
        return 0.0
    upper = float(p_collaborative) + (float(sd) if np.isfinite(sd) else 0.0)
    return COLLABORATION_MAX_SHARE * float(np.clip((COLLABORATION_NEUTRAL - upper) / COLLABORATION_NEUTRAL, 0.0, 1.0))


def collaboration_pace_scale(p_collaborative: float | None, sd: float = 0.0) -> float:
    """Factor (0.4-1] on the giver's pace the arm keeps (1 when unknown or collaborative)."""
    return 1.0 - COLLABORATION_PACE_CUT * collaboration_share(p_collaborative, sd) / COLLABORATION_MAX_SHARE


def collaboration_target(
    otp: np.ndarray,
    giver_xy: np.ndarray | None,
    lam: float,
    p_collaborative: float | None,
    sd: float = 0.0,
    robot_xy: np.ndarray | None = None,
) -> CollaborationShift:
    """The reach target for `otp` (3,) under the collaboration policy (see above).

    Args:
        giver_xy: the giver's horizontal position (2,) (shoulder midpoint), or None (no shift).
        lam: the integrated OTP's weight of the dynamic OTP, in [0, 1].
        p_collaborative, sd: the giver's collaboration estimate, or None when unknown.
        robot_xy: the robot's horizontal position (2,); default the base frame's origin.
    """
    otp = np.asarray(otp, dtype=float)
    share = collaboration_share(p_collaborative, sd)
    if giver_xy is None or share <= 0.0 or not np.all(np.isfinite(giver_xy)):
        return CollaborationShift(otp.copy(), 0.0, share)
    robot = np.zeros(2) if robot_xy is None else np.asarray(robot_xy, dtype=float)
    toward = np.asarray(giver_xy, dtype=float)[:2] - robot
    distance = float(np.linalg.norm(toward))
    if distance < 1e-6:
        return CollaborationShift(otp.copy(), 0.0, share)
    fade = 1.0 - float(np.clip(lam, 0.0, 1.0))
    shift = share * distance * fade
    target = otp.copy()
    target[:2] += shift * toward / distance
    return CollaborationShift(target, shift, share)


class ReachDriver:
    """Keeps an arm (`robot.arm.Arm`) reaching for a moving OTP: re-plans when the target has moved.

    Args:
        planner: the reach planner.
        arm: the arm to command (plans are made on the arm's clock).
    """

    def __init__(self, planner: ReachPlanner, arm: Arm) -> None:
        self.planner = planner
        self.arm = arm
        self.plan: ReachPlan | None = None
        self.last_target: np.ndarray | None = None
        self.pace_scale = 1.0  # < 1: keep a faster pace than the giver's (collaboration policy)

    def aim(
        self,
        target: np.ndarray,
        now: float,
        start_time: float | None,
        duration: float | None,
        posterior: ProMP | None,
        arrived: bool = False,
    ) -> bool:
        """Re-plan toward `target` (3,) unless it is within REPLAN_DISTANCE of the last one.

        Args:
            now: the giver's clock (s); with `start_time` and `duration` it gives the time to go.
            start_time: when the handover started (s), or None.
            duration: the giver's estimated reach duration (s), or None (1 s is assumed).
            posterior: the dynamic model conditioned on the giver's hand.
            arrived: the giver's hand has stopped at the OTP (the reach is over: no time is
                left to wait for, and its pace is the time it actually took).

        Returns:
            True when a new plan was commanded.
        """
        if self.last_target is not None and np.linalg.norm(target - self.last_target) <= REPLAN_DISTANCE:
            return False
        elapsed = now - (start_time if start_time is not None else now)
        pace = (duration or 1.0) * self.pace_scale
        giver_remaining = pace - elapsed
        if arrived:
            pace, giver_remaining = min(pace, max(elapsed, MIN_TIME_TO_GO)), 0.0
        t_arm = self.arm.state.t
        robot_phase = ReachPlanner.phase_at(self.plan, t_arm)
        # The robot keeps the giver's pace: the rest of its own reach takes the rest of a
        # giver-paced reach, so an arm that starts late does not rush to catch up.
        remaining = max(giver_remaining, (1.0 - robot_phase) * pace, MIN_TIME_TO_GO)
        self.plan = self.planner.plan(t_arm, self.arm.state.q, target, remaining, posterior, robot_phase)
        self.arm.command(JointTrajectory(self.plan.times, self.plan.q))
        self.last_target = np.asarray(target, dtype=float).copy()
        return True


__all__ = [
    "CLAMP_TOLERANCE",
    "COLLABORATION_MAX_SHARE",
    "COLLABORATION_NEUTRAL",
    "COLLABORATION_PACE_CUT",
    "CollaborationShift",
    "MIN_TIME_TO_GO",
    "PLAN_SPEED_FRACTION",
    "REPLAN_DISTANCE",
    "ReachDriver",
    "ReachPlan",
    "ReachPlanner",
    "collaboration_pace_scale",
    "collaboration_share",
    "collaboration_target",
    "smooth_ramp",
    "travel_time_s",
]
