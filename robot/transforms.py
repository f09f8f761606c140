"""Rigid transforms: a small pose type and quaternion conversions (scipy underneath)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation


def check_quaternion_wxyz(quat_wxyz: np.ndarray | list[float], name: str = "quat_wxyz") -> np.ndarray:
    """Validate a unit quaternion given as (w, x, y, z).

    Args:
        quat_wxyz: array, shape (4,).
        name: what to call the value in the error message.

    Returns:
        The quaternion normalised, array shape (4,).

    Raises:
        ValueError: if it is not 4 finite numbers with a norm near 1.
    """
    q = np.asarray(quat_wxyz, dtype=float)
    if q.shape != (4,) or not np.all(np.isfinite(q)):
        raise ValueError(f"{name}: expected 4 finite numbers [w, x, y, z], got {quat_wxyz!r}")
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > 1e-3:
        raise ValueError(f"{name}: expected a unit quaternion, got norm {norm:.6f}")
    return q / norm


def matrix_from_quaternion_wxyz(quat_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrix, shape (3, 3), from a quaternion (w, x, y, z)."""
    w, x, y, z = quat_wxyz
    return Rotation.from_quat([x, y, z, w]).as_matrix()


def quaternion_wxyz_from_matrix(rotation: np.ndarray) -> np.ndarray:
    """Quaternion (w, x, y, z), shape (4,), with w >= 0, from a rotation matrix (3, 3)."""
    x, y, z, w = Rotation.from_matrix(rotation).as_quat()
    q = np.array([w, x, y, z])
    return -q if q[0] < 0 else q


@dataclass(frozen=True)
class Pose:
    """A rigid transform that maps points from a child frame into a parent frame.

    Attributes:
        xyz: translation, shape (3,), metres.
        quat_wxyz: unit quaternion (w, x, y, z), shape (4,).
    """

    xyz: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float]

    @staticmethod
    def identity() -> Pose:
        return Pose((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))

    @staticmethod
    def from_matrix(transform: np.ndarray) -> Pose:
        """Pose from a homogeneous matrix, shape (4, 4)."""
        q = quaternion_wxyz_from_matrix(transform[:3, :3])
        t = transform[:3, 3]
        return Pose((float(t[0]), float(t[1]), float(t[2])), (float(q[0]), float(q[1]), float(q[2]), float(q[3])))

    @staticmethod
    def from_rotation_translation(rotation: np.ndarray, translation: np.ndarray) -> Pose:
        m = np.eye(4)
        m[:3, :3] = rotation
        m[:3, 3] = translation
        return Pose.from_matrix(m)

    @property
    def rotation(self) -> np.ndarray:
        """Rotation matrix, shape (3, 3)."""
        return matrix_from_quaternion_wxyz(np.asarray(self.quat_wxyz))

    @property
    def translation(self) -> np.ndarray:
        """Translation, shape (3,)."""
        return np.asarray(self.xyz, dtype=float)

    def as_matrix(self) -> np.ndarray:
        """Homogeneous matrix, shape (4, 4)."""
        m = np.eye(4)
        m[:3, :3] = self.rotation
        m[:3, 3] = self.translation
        return m

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Map points from the child frame into the parent frame.

        Args:
            points: array, shape (..., 3); NaN rows stay NaN.

        Returns:
            array, shape (..., 3).
        """
        p = np.asarray(points, dtype=float)
        return p @ self.rotation.T + self.translation

    def inverse(self) -> Pose:
        r = self.rotation
        return Pose.from_rotation_translation(r.T, -r.T @ self.translation)

    def compose(self, other: Pose) -> Pose:
        """self * other: first apply `other`, then `self`."""
        return Pose.from_matrix(self.as_matrix() @ other.as_matrix())

    def is_identity(self, atol: float = 1e-9) -> bool:
        return bool(np.allclose(self.as_matrix(), np.eye(4), atol=atol))

    def to_json(self) -> dict[str, list[float]]:
        return {"xyz": [float(v) for v in self.xyz], "quat_wxyz": [float(v) for v in self.quat_wxyz]}

    @staticmethod
    def from_json(data: object, where: str = "sensor_pose") -> Pose:
        """Parse `{"xyz": [x, y, z], "quat_wxyz": [w, x, y, z]}`.

        Raises:
            ValueError: naming `where` and the field that is wrong.
        """
        if not isinstance(data, dict):
            raise ValueError(f"{where}: expected an object with 'xyz' and 'quat_wxyz', got {type(data).__name__}")
        xyz = data.get("xyz")
        quat = data.get("quat_wxyz")
        try:
            t = np.asarray(xyz, dtype=float)
        except (TypeError, ValueError):
            t = np.zeros(0)
        if t.shape != (3,) or not np.all(np.isfinite(t)):
            raise ValueError(f"{where}.xyz: expected 3 finite numbers [x, y, z], got {xyz!r}")
        try:
            q = check_quaternion_wxyz(quat if quat is not None else [], f"{where}.quat_wxyz")
        except (TypeError, ValueError) as err:
            raise ValueError(str(err) if str(err).startswith(where) else f"{where}.quat_wxyz: {err}") from None
        return Pose((float(t[0]), float(t[1]), float(t[2])), (float(q[0]), float(q[1]), float(q[2]), float(q[3])))


__all__ = ["Pose", "check_quaternion_wxyz", "matrix_from_quaternion_wxyz", "quaternion_wxyz_from_matrix"]
