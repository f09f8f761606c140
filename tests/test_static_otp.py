"""Tests of the static OTP estimator: features, training rows, model fit / save / load."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_array_almost_equal, assert_array_equal

from estimators.io.recordings import read_recording
from estimators.otp.static_features import (
    DEFAULT_FEATURES,
    FEATURE_NAMES,
    HAND_AHEAD_OF_BODY_M,
    giver_features,
    training_row_from_recording,
    training_rows_from_recordings,
)
from estimators.otp.static_otp import SETTINGS_FILE, TRAINING_FILE, TREES_FILE, StaticOtpModel
from estimators.synthetic.giver_population import sample_giver
from estimators.synthetic.synthetic_giver import synthesize_dataset, synthesize_handover
from robot.baxter import FLOOR_Z_FALLBACK_M, floor_z
from robot.transforms import Pose

STATIC = Path(__file__).resolve().parent.parent / "static"
DEFAULTS = np.array([DEFAULT_FEATURES[n] for n in FEATURE_NAMES])


def _rows(recordings):  # type: ignore[no-untyped-def]
    items = [
        (r, r.meta.extra["synthetic_handover"]["reach_onset_index"], r.meta.extra["synthetic_handover"]["reach_end_index"])
        for r in recordings
    ]
    return training_rows_from_recordings(items)


@pytest.fixture(scope="module")
def synthetic_split() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    train = synthesize_dataset(600, seed=100, positions=None, robot_demo=False)
    test = synthesize_dataset(150, seed=200, positions=("A", "B", "C"), robot_demo=False)
    x_train, y_train = _rows(train)
    x_test, y_test = _rows(test)
    return x_train, y_train, x_test, y_test


@pytest.fixture(scope="module")
def fitted(synthetic_split: tuple[np.ndarray, ...]) -> StaticOtpModel:
    x_train, y_train, _, _ = synthetic_split
    return StaticOtpModel().fit(x_train, y_train, seed=0, sources="synthetic")


def test_floor_comes_from_the_pedestal() -> None:
    assert floor_z() == pytest.approx(FLOOR_Z_FALLBACK_M, abs=1e-6)
    assert -1.0 < floor_z() < -0.85


def test_features_of_a_synthetic_giver_match_its_body() -> None:
    rng = np.random.default_rng(1)
    giver = sample_giver(rng, "C")
    rec = synthesize_handover(giver, rng, robot_demo=False)
    onset = rec.meta.extra["synthetic_handover"]["reach_onset_index"]
    before = {name: arr[: onset + 1] for name, arr in rec.joints.items()}
    f = giver_features(before, giver.hand)
    assert f[0] == pytest.approx(giver.orientation_from_b, abs=1e-9)
    assert f[1] == pytest.approx(giver.distance_to_robot, abs=1e-9)
    assert f[2] == pytest.approx(giver.eye_height, abs=1e-9)
    assert f[3] == pytest.approx(giver.arm_length, abs=1e-9)
    assert f[4] == pytest.approx(giver.wrist_height, abs=0.002)  # tremor
    # A single frame (3,) per joint works too.
    single = {name: arr[0] for name, arr in rec.joints.items()}
    assert_array_almost_equal(giver_features(single, giver.hand), f, decimal=2)


def test_features_fall_back_to_defaults() -> None:
    assert_array_equal(giver_features({}, "right"), DEFAULTS)
    hand = np.array([[1.0, 0.2, -0.1], [np.nan, np.nan, np.nan], [1.0, 0.2, -0.1]])
    f = giver_features({"right_hand": hand}, "right")
    assert f[0] == pytest.approx(math.atan2(0.2, 1.0))
    assert f[1] == pytest.approx(math.hypot(1.0, 0.2) + HAND_AHEAD_OF_BODY_M)
    assert f[2] == DEFAULT_FEATURES["eye_height_m"] and f[3] == DEFAULT_FEATURES["arm_length_m"]
    assert f[4] == pytest.approx(-0.1 - floor_z())
    # The other hand does not count as the handing hand.
    assert_array_equal(giver_features({"right_hand": hand}, "left")[2:], DEFAULTS[2:])
    # Untracked or absurd joints are not trusted.
    nan_only = {"head": np.full((4, 3), np.nan), "right_hand": np.full((4, 3), np.nan)}
    assert_array_equal(giver_features(nan_only, "right"), DEFAULTS)
    absurd = giver_features({"head": np.array([1.0, 0.0, 5.0])}, "right")
    assert absurd[2] == DEFAULT_FEATURES["eye_height_m"]
    custom = dict(DEFAULT_FEATURES, arm_length_m=0.7)
    assert giver_features({}, "right", custom)[3] == 0.7
    with pytest.raises(ValueError, match="hand"):
        giver_features({}, "both")
    with pytest.raises(ValueError, match="defaults"):
        giver_features({}, "right", {"distance_m": 1.0})


def test_real_demo_with_only_a_right_hand_uses_defaults() -> None:
    demo, pose_file = STATIC / "demonstrations" / "demo_01.csv", STATIC / "sensor_pose.json"
    if not demo.exists() or not pose_file.exists():
        pytest.skip("shipped demonstrations or sensor pose not present")
    rec = read_recording(demo)
    pose = Pose.from_json(json.loads(pose_file.read_text())["sensor_pose"])
    rec.joints = {name: pose.apply(arr) for name, arr in rec.joints.items()}
    assert set(rec.joints) == {"right_hand"}
    features, target = training_row_from_recording(rec, 0, rec.n_rows - 1)
    assert features[2] == DEFAULT_FEATURES["eye_height_m"]
    assert features[3] == DEFAULT_FEATURES["arm_length_m"]
    assert features[1] != DEFAULT_FEATURES["distance_m"]  # the hand still gives distance ...
    assert 0.0 < features[4] < 2.0  # ... and wrist height
    assert target.shape == (3,) and np.all(np.isfinite(target))


def test_training_row_of_a_synthetic_handover() -> None:
    rng = np.random.default_rng(5)
    giver = sample_giver(rng, "A")
    rec = synthesize_handover(giver, rng, robot_demo=False)
    info = rec.meta.extra["synthetic_handover"]
    features, target = training_row_from_recording(rec, info["reach_onset_index"], info["reach_end_index"])
    assert features.shape == (5,) and target.shape == (3,)
    assert np.linalg.norm(target - info["otp"]) < 0.002
    with pytest.raises(ValueError, match="onset_index"):
        training_row_from_recording(rec, 10, 5)
    x, y = training_rows_from_recordings([])
    assert x.shape == (0, 5) and y.shape == (0, 3)


def test_model_predicts_held_out_synthetic_otps(fitted: StaticOtpModel, synthetic_split: tuple[np.ndarray, ...]) -> None:
    _, _, x_test, y_test = synthetic_split
    errors = np.linalg.norm(fitted.predict(x_test) - y_test, axis=1)
    assert np.median(errors) < 0.05
    assert fitted.kind in ("extra_trees", "random_forest")
    assert set(fitted.cv_scores) and min(fitted.cv_scores.values()) < 0.06
    single = fitted.predict(x_test[0])
    assert single.shape == (3,)
    assert_array_almost_equal(single, fitted.predict(x_test[:1])[0])


def test_prediction_spread(fitted: StaticOtpModel, synthetic_split: tuple[np.ndarray, ...]) -> None:
    _, _, x_test, _ = synthetic_split
    mean, std = fitted.predict_with_spread(x_test[:10])
    assert mean.shape == (10, 3) and std.shape == (10, 3)
    assert_array_almost_equal(mean, fitted.predict(x_test[:10]), decimal=12)
    assert np.all(std >= 0) and np.all(std < 0.2)
    m1, s1 = fitted.predict_with_spread(x_test[0])
    assert m1.shape == (3,) and s1.shape == (3,)


def test_save_and_load_give_identical_predictions(
    fitted: StaticOtpModel, synthetic_split: tuple[np.ndarray, ...], tmp_path: Path
) -> None:
    _, _, x_test, _ = synthetic_split
    fitted.save(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([TRAINING_FILE, SETTINGS_FILE, TREES_FILE])
    header = (tmp_path / TRAINING_FILE).read_text().splitlines()[0].split(",")
    assert header == [*FEATURE_NAMES, "otp_x", "otp_y", "otp_z", "source"]
    assert (tmp_path / TRAINING_FILE).read_text().splitlines()[1].endswith(",synthetic")
    settings = json.loads((tmp_path / SETTINGS_FILE).read_text())
    assert settings["estimator"] == fitted.kind and settings["n_estimators"] == 200
    loaded = StaticOtpModel.load(tmp_path)
    assert loaded.fit_seconds == 0.0  # read from the saved trees, not refitted
    assert_array_equal(loaded.predict(x_test), fitted.predict(x_test))
    assert loaded.sources == fitted.sources


@pytest.mark.parametrize("kind", ["extra_trees", "random_forest"])
def test_saved_trees_predict_bit_for_bit_as_scikit_learn(synthetic_split: tuple[np.ndarray, ...], kind: str) -> None:
    from estimators.otp.static_otp import _make_estimator
    from estimators.otp.tree_ensemble import TreeEnsemble

    x_train, y_train, x_test, _ = synthetic_split
    forest = _make_estimator(kind, 60, 1, 3).fit(x_train, y_train)
    trees = TreeEnsemble.from_arrays(TreeEnsemble.from_sklearn(forest).to_arrays(), "test")
    assert_array_equal(trees.predict(x_test), forest.predict(x_test))  # same sums in the same order
    per_tree = np.stack([t.predict(x_test.astype(np.float32)) for t in forest.estimators_])
    assert_array_equal(trees.per_tree(x_test), per_tree)


def test_a_model_folder_without_trees_refits_to_the_same_model(
    fitted: StaticOtpModel, synthetic_split: tuple[np.ndarray, ...], tmp_path: Path
) -> None:
    _, _, x_test, _ = synthetic_split
    fitted.save(tmp_path)
    (tmp_path / TREES_FILE).unlink()  # as written before the trees were saved
    refit = StaticOtpModel.load(tmp_path)
    assert refit.fit_seconds > 0.0
    assert_array_equal(refit.predict(x_test), fitted.predict(x_test))


def test_damaged_trees_are_refused_naming_the_file(fitted: StaticOtpModel, tmp_path: Path) -> None:
    fitted.save(tmp_path)
    with np.load(tmp_path / TREES_FILE, allow_pickle=False) as npz:
        arrays = {k: np.array(npz[k]) for k in npz.files}
    arrays["left"][arrays["roots"][0]] = arrays["left"].size + 5  # a child beyond the nodes
    np.savez(tmp_path / TREES_FILE, **arrays)
    with pytest.raises(ValueError, match=r"static_trees\.npz: left / right: expected child indices"):
        StaticOtpModel.load(tmp_path)
    fitted.save(tmp_path)
    whole = (tmp_path / TREES_FILE).read_bytes()
    (tmp_path / TREES_FILE).write_bytes(whole[:200])  # a truncated archive (a BadZipFile to numpy)
    with pytest.raises(ValueError, match=r"static_trees\.npz: not a readable NPZ file"):
        StaticOtpModel.load(tmp_path)
    (tmp_path / TREES_FILE).write_bytes(b"not an npz")
    with pytest.raises(ValueError, match=r"static_trees\.npz: not a readable NPZ file"):
        StaticOtpModel.load(tmp_path)


def test_fit_is_deterministic_and_validates(synthetic_split: tuple[np.ndarray, ...]) -> None:
    x_train, y_train, x_test, _ = synthetic_split
    a = StaticOtpModel().fit(x_train[:200], y_train[:200], seed=3, n_estimators=30, kind="random_forest")
    b = StaticOtpModel().fit(x_train[:200], y_train[:200], seed=3, n_estimators=30, kind="random_forest")
    assert a.kind == "random_forest" and not a.cv_scores
    assert_array_equal(a.predict(x_test), b.predict(x_test))
    with pytest.raises(ValueError, match="not fitted"):
        StaticOtpModel().predict(x_test[0])
    with pytest.raises(ValueError, match="features"):
        a.predict(np.zeros(4))
    with pytest.raises(ValueError, match="targets"):
        StaticOtpModel().fit(x_train[:10], y_train[:9])
    with pytest.raises(ValueError, match="sources"):
        StaticOtpModel().fit(x_train[:10], y_train[:10], sources="made_up")
    with pytest.raises(ValueError, match="kind"):
        StaticOtpModel().fit(x_train[:10], y_train[:10], kind="svm")


def test_load_rejects_a_broken_folder(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        StaticOtpModel.load(tmp_path)
    (tmp_path / SETTINGS_FILE).write_text('{"format": "something else"}')
    with pytest.raises(ValueError, match="format"):
        StaticOtpModel.load(tmp_path)
