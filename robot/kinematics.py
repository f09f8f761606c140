"""Pinocchio kinematics of one Baxter arm: FK, Jacobian, damped-least-squares IK, limits.

The full URDF (19 configuration variables with head and fingers) is reduced to the 7
joints of one arm; every other joint is locked at zero. Joints are always addressed by
their URDF names (`right_s0 ... right_w2`), never by an index of another library.
"""

from __future__ import annotations

import functools
import threading
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robot.baxter import Arm, arm_joint_names, check_arm
from robot.urdf_paths import baxter_urdf_path, example_robot_data_share

# Damped least squares stops when its error (position m + rotation rad) has not fallen by
# STALL_PROGRESS in STALL_ITERATIONS steps: the arm is as near an unreachable target as it
# gets from there (before this, half the IK runs of a Kinect study replay ran all 200 steps).
STALL_ITERATIONS = 20
STALL_PROGRESS = 1e-5


@functools.cache
def full_model() -> pin.Model:
    """Pinocchio model of the whole Baxter URDF (cached; read-only by convention)."""
    return pin.buildModelFromUrdf(str(baxter_urdf_path()))


@dataclass(frozen=True)
class IkResult:
    """Outcome of an inverse-kinematics solve.

    Attributes:
        q: joint angles, shape (7,), always within the joint limits.
        success: whether the target was reached within tolerance.
        position_error: remaining distance to the target position (m).
        rotation_error: remaining rotation angle to the target (rad; 0 for position-only).
        iterations: iterations used.
    """

    q: np.ndarray
    success: bool
    position_error: float
    rotation_error: float
    iterations: int


class ArmKinematics:
    """Kinematics of one arm's gripper frame in Baxter's `base` frame.

    Args:
        arm: 'right' or 'left'.
        tip_frame: frame to control; default `<arm>_gripper`.
    """

    def __init__(self, arm: Arm = "right", tip_frame: str | None = None) -> None:
        self.arm: Arm = check_arm(arm)
        self.joint_names = arm_joint_names(arm)
        full = full_model()
        keep = set(self.joint_names)
        lock_ids = [jid for jid in range(1, full.njoints) if full.names[jid] not in keep]
        self.model: pin.Model = pin.buildReducedModel(full, lock_ids, pin.neutral(full))
        self._per_thread = threading.local()  # Pinocchio's Data is scratch space: one per thread
        # The reduced model keeps URDF order; map names explicitly anyway.
        self._q_index = np.array([self.model.joints[self.model.getJointId(n)].idx_q for n in self.joint_names])
        if self.model.nq != 7 or sorted(self._q_index.tolist()) != list(range(7)):
            raise RuntimeError(f"reduced model of the {arm} arm has nq={self.model.nq}, expected 7")
        self.tip_frame = tip_frame or f"{arm}_gripper"
        if not self.model.existFrame(self.tip_frame):
            raise ValueError(f"tip_frame: no frame {self.tip_frame!r} in the Baxter URDF")
        self._frame_id = self.model.getFrameId(self.tip_frame)
        self.lower = self._from_pin(self.model.lowerPositionLimit)
        self.upper = self._from_pin(self.model.upperPositionLimit)
        self.velocity_limit = self._from_pin(self.model.velocityLimit)
        self.neutral = np.clip(np.array([0.0, -0.55, 0.0, 1.28, 0.0, 0.26, 0.0]), self.lower, self.upper)

    @property
    def data(self) -> pin.Data:
        """This thread's Pinocchio Data (made on first use): the console loop, GUI callbacks and
        training threads may use one `ArmKinematics` at once, and Data is written by every call."""
        data = getattr(self._per_thread, "data", None)
        if data is None:
            data = self._per_thread.data = self.model.createData()
        return data

    # Joint order of this class is `joint_names`; Pinocchio's may differ in principle.
    def _to_pin(self, q: np.ndarray) -> np.ndarray:
        out = np.empty(7)
        out[self._q_index] = q
        return out

    def _from_pin(self, q_pin: np.ndarray) -> np.ndarray:
        return np.asarray(q_pin, dtype=float)[self._q_index].copy()

    def clip(self, q: np.ndarray) -> np.ndarray:
        """Joint angles (7,) clipped into the URDF position limits."""
        return np.clip(q, self.lower, self.upper)

    def within_limits(self, q: np.ndarray, atol: float = 1e-9) -> bool:
        return bool(np.all(q >= self.lower - atol) and np.all(q <= self.upper + atol))

    def forward(self, q: np.ndarray) -> np.ndarray:
        """Pose of the tip frame in `base`, homogeneous matrix shape (4, 4), for q (7,)."""
        pin.framesForwardKinematics(self.model, self.data, self._to_pin(np.asarray(q, dtype=float)))
        return self.data.oMf[self._frame_id].homogeneous.copy()

    def position(self, q: np.ndarray) -> np.ndarray:
        """Tip position in `base`, shape (3,)."""
        return self.forward(q)[:3, 3]

    def positions(self, q_traj: np.ndarray) -> np.ndarray:
        """Tip positions for a joint trajectory (n, 7) -> (n, 3)."""
        return np.array([self.position(q) for q in np.atleast_2d(q_traj)]).reshape(-1, 3)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Tip Jacobian in the world-aligned frame, shape (6, 7): rows (v, omega), columns as joint_names."""
        qp = self._to_pin(np.asarray(q, dtype=float))
        pin.computeJointJacobians(self.model, self.data, qp)
        pin.updateFramePlacements(self.model, self.data)
        j = pin.getFrameJacobian(self.model, self.data, self._frame_id, pin.LOCAL_WORLD_ALIGNED)
        return j[:, self._q_index]

    def inverse(
        self,
        target: np.ndarray,
        q_start: np.ndarray | None = None,
        *,
        orientation: bool = False,
        tolerance: float = 1e-4,
        rotation_tolerance: float = 1e-3,
        max_iterations: int = 200,
        damping: float = 1e-3,
        restarts: int = 4,
        seed: int = 0,
    ) -> IkResult:
        """Damped-least-squares IK with joint limits (clipping after every step).

        Args:
            target: position (3,) or, with `orientation=True`, a pose (4, 4) in `base`.
            q_start: initial joints (7,); default the elbow-down neutral pose.
            orientation: also match the rotation of a (4, 4) target.
            tolerance: position tolerance for success (m).
            rotation_tolerance: rotation tolerance for success (rad).
            max_iterations: iterations per attempt.
            damping: Levenberg damping of the least-squares step.
            restarts: extra attempts from seeded random starts when the first fails.
            seed: seed of those random starts (results are deterministic).

        Returns:
            The best attempt, with `success` False when the target was not reached.
        """
        target = np.asarray(target, dtype=float)
        if orientation:
            if target.shape != (4, 4):
                raise ValueError(f"target: expected a (4, 4) pose with orientation=True, got shape {target.shape}")
            goal = pin.SE3(target[:3, :3], target[:3, 3])
        else:
            if target.shape != (3,):
                raise ValueError(f"target: expected a position of shape (3,), got shape {target.shape}")
            goal = None
        if not np.all(np.isfinite(target)):
            return IkResult(self.clip(self.neutral if q_start is None else q_start), False, np.inf, np.inf, 0)
        rng = np.random.default_rng(seed)
        starts = [self.neutral if q_start is None else self.clip(np.asarray(q_start, dtype=float))]
        starts += [rng.uniform(self.lower, self.upper) for _ in range(restarts)]
        best: IkResult | None = None
        for q0 in starts:
            result = self._solve_from(q0, target, goal, tolerance, rotation_tolerance, max_iterations, damping)
            if result.success:
                return result
            if best is None or result.position_error + result.rotation_error < best.position_error + best.rotation_error:
                best = result
        assert best is not None
        return best

    def _error(self, q: np.ndarray, target: np.ndarray, goal: pin.SE3 | None) -> tuple[np.ndarray, np.ndarray, float, float]:
        """(error vector (3,) or (6,), matching Jacobian rows, position error, rotation error) at q."""
        pose = self.forward(q)
        if goal is None:
            err = target - pose[:3, 3]
            return err, self.jacobian(q)[:3], float(np.linalg.norm(err)), 0.0
        # Both parts in world axes, like the LOCAL_WORLD_ALIGNED Jacobian.
        err_lin = goal.translation - pose[:3, 3]
        err_ang = pose[:3, :3] @ pin.log3(pose[:3, :3].T @ goal.rotation)
        err = np.concatenate([err_lin, err_ang])
        return err, self.jacobian(q), float(np.linalg.norm(err_lin)), float(np.linalg.norm(err_ang))

    def _solve_from(
        self,
        q0: np.ndarray,
        target: np.ndarray,
        goal: pin.SE3 | None,
        tolerance: float,
        rotation_tolerance: float,
        max_iterations: int,
        damping: float,
    ) -> IkResult:
        q = self.clip(q0.copy())
        iteration = 0
        err, jac, pos_err, rot_err = self._error(q, target, goal)
        best, last_better = pos_err + rot_err, 0
        while iteration < max_iterations and not (pos_err < tolerance and rot_err < rotation_tolerance):
            if iteration - last_better >= STALL_ITERATIONS:
                break  # converged short of an unreachable target: more iterations only cost time
            iteration += 1
            step = jac.T @ np.linalg.solve(jac @ jac.T + damping * np.eye(jac.shape[0]), err)
            # Limit the step so the linearisation stays valid far from the target.
            step_norm = float(np.linalg.norm(step))
            if step_norm > 0.5:
                step *= 0.5 / step_norm
            q_new = self.clip(q + step)
            # Stuck at a joint limit or a singularity: np.allclose(q_new, q, atol=1e-12) (its
            # default rtol 1e-5 included), written out: allclose's generality cost more than the step.
            if bool(np.all(np.abs(q_new - q) <= 1e-12 + 1e-5 * np.abs(q))):
                break
            q = q_new
            err, jac, pos_err, rot_err = self._error(q, target, goal)
            if pos_err + rot_err < best - STALL_PROGRESS:
                best, last_better = pos_err + rot_err, iteration
        return IkResult(q, pos_err < tolerance and rot_err < rotation_tolerance, pos_err, rot_err, iteration)


@functools.cache
def arm_kinematics(arm: Arm = "right") -> ArmKinematics:
    """Shared kinematics per arm (thread-safe: each thread computes in its own Pinocchio Data)."""
    return ArmKinematics(arm)


def mesh_package_dirs() -> list[str]:
    """`package_dirs` for Pinocchio geometry loading."""
    return [str(example_robot_data_share())]


__all__ = ["ArmKinematics", "IkResult", "arm_kinematics", "full_model", "mesh_package_dirs"]
