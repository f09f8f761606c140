"""The arm's reachable workspace as a seeded sample, for clamping targets it cannot reach.

Damped-least-squares IK toward an unreachable point stops at a local optimum, often against a
joint limit and far from the nearest reachable point (a target across the body). A dense
sample of gripper positions over the joint box, searched with a k-d tree, gives a nearby
reachable point and the joints that reach it, from which IK can polish.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.spatial import cKDTree

from robot.baxter import Arm
from robot.kinematics import ArmKinematics, arm_kinematics

N_SAMPLES = 20000


class ReachableWorkspace:
    """Gripper positions of `n` seeded random configurations within the URDF limits.

    Args:
        kinematics: the arm.
        n: how many configurations to sample.
        seed: seed of the sample (the workspace is deterministic).
    """

    def __init__(self, kinematics: ArmKinematics, n: int = N_SAMPLES, seed: int = 0) -> None:
        rng = np.random.default_rng(seed)
        self.kin = kinematics
        self.q = kinematics.lower + rng.random((n, 7)) * (kinematics.upper - kinematics.lower)
        self.positions = kinematics.positions(self.q)
        self._tree = cKDTree(self.positions)

    def nearest(self, point: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(joints (7,), gripper position (3,)) of the sampled configuration nearest `point` (3,)."""
        _, i = self._tree.query(np.asarray(point, dtype=float))
        return self.q[i].copy(), self.positions[i].copy()


@functools.cache
def reachable_workspace(arm: Arm = "right") -> ReachableWorkspace:
    """The shared workspace sample of one arm (built once, about 0.2 s)."""
    return ReachableWorkspace(arm_kinematics(arm))


__all__ = ["N_SAMPLES", "ReachableWorkspace", "reachable_workspace"]
