"""Sensor calibration on the real demonstrations, and recovery of a known pose."""

from __future__ import annotations

import numpy as np
from conftest import DEMOS
from scipy.spatial.transform import Rotation

from estimators.geometry.sensor_pose import default_sensor_pose, handover_end_pairs
from estimators.io.recordings import read_recordings
from robot.calibration import calibrate_sensor_pose
from robot.transforms import Pose


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(Rotation.from_matrix(a.T @ b).magnitude()))


def test_calibration_on_shared_demonstrations_matches_the_shipped_default() -> None:
    hands, poses, used = handover_end_pairs(read_recordings(DEMOS))
    assert len(used) == 25
    result = calibrate_sensor_pose(hands, poses)
    # The object sits between hand and gripper: residuals of a few cm are expected.
    assert 0.03 < result.mean_residual < 0.10
    default = default_sensor_pose()
    assert np.linalg.norm(result.sensor_pose.translation - default.translation) < 1e-4
    assert _angle_deg(result.sensor_pose.rotation, default.rotation) < 0.01
    # A Kinect on the chest looks forward: sensor z maps mostly to robot +x.
    assert result.sensor_pose.rotation[0, 2] > 0.8


def test_calibration_recovers_a_known_pose() -> None:
    """Move the real hands by a known sensor displacement; the fit must undo it."""
    hands, poses, _ = handover_end_pairs(read_recordings(DEMOS))
    reference = calibrate_sensor_pose(hands, poses).sensor_pose
    shift = Pose.from_rotation_translation(
        Rotation.from_euler("xyz", [12, -20, 35], degrees=True).as_matrix(), np.array([0.3, -0.1, 0.25])
    )
    moved_hands = shift.apply(hands)  # the same points seen by a sensor displaced by `shift`
    expected = reference.compose(shift.inverse())
    got = calibrate_sensor_pose(moved_hands, poses).sensor_pose
    assert np.linalg.norm(got.translation - expected.translation) < 0.01
    assert _angle_deg(got.rotation, expected.rotation) < 1.0


def test_calibration_recovers_an_exact_synthetic_setup() -> None:
    """Noise-free hands generated from a pose and offset are fitted with ~zero residual."""
    _, poses, _ = handover_end_pairs(read_recordings(DEMOS))
    truth = Pose.from_rotation_translation(
        Rotation.from_euler("zyx", [80, 5, 100], degrees=True).as_matrix(), np.array([0.1, -0.2, 0.7])
    )
    offset = np.array([0.05, -0.08, 0.1])
    hands_base = poses[:, :3, 3] + np.einsum("nij,j->ni", poses[:, :3, :3], offset)
    result = calibrate_sensor_pose(truth.inverse().apply(hands_base), poses)
    assert result.max_residual < 1e-6
    np.testing.assert_allclose(result.sensor_pose.translation, truth.translation, atol=1e-5)
    np.testing.assert_allclose(result.hand_offset_gripper, offset, atol=1e-5)
