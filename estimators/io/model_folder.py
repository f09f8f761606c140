"""The model folder: everything the engine uses, as JSON + NPZ + CSV (never pickle).

    model.json            format, name, creation date, channels, arm, intent settings,
                          sensor pose, training summary
    dynamic.npz           the ProMP's arrays and the training reach durations (allow_pickle=False)
    static_training.csv   the static OTP's training table (targets in the giver frame)
    static_settings.json  the static ensemble's settings
    static_trees.npz      its fitted trees as arrays (loaded without scikit-learn; refit from the table when absent)

A file from elsewhere cannot run code: NPZ is read with `allow_pickle=False`, JSON and CSV are
parsed as data, and every field is validated with an error naming the file and the field.
"""

from __future__ import annotations

import ctypes
import errno
import json
import os
import shutil
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from estimators.geometry.sensor_pose import STATIC_DIR, default_sensor_pose
from estimators.io.files import atomic_write_text, read_json_object
from estimators.otp.dynamic_otp import DynamicModel
from estimators.otp.intent import IntentSettings
from estimators.otp.static_features import giver_features
from estimators.otp.static_otp import FEATURES_FRAME, StaticOtpModel
from estimators.sensing.skeleton_labels import SkeletonLabels, check_skeleton_labels
from robot.transforms import Pose

MODEL_FORMAT = "handover-console/model"
MODEL_VERSION = 1
MODEL_FILE = "model.json"
DYNAMIC_FILE = "dynamic.npz"
DEFAULT_MODEL_DIR = STATIC_DIR / "default_model"
ESTIMATORS = ("matched", "thesis")
# static_settings.json's "frame": the static ensemble's targets are in the frame the model works in.
GIVER_TARGETS_FRAME = f"targets (otp_x/y/z): giver frame (origin between the shoulders, x horizontal toward the robot, y left, z up); features: {FEATURES_FRAME}"
ROBOT_TARGETS_FRAME = f"targets (otp_x/y/z) and features: {FEATURES_FRAME}"


class ModelFolderError(ValueError):
    """A model folder is missing a file or holds a malformed one; the message names it."""


@dataclass
class HandoverModel:
    """All trained parts the engine needs.

    Attributes:
        dynamic: the Interaction ProMP (giver frame).
        static: the static OTP ensemble (targets in the giver frame).
        intent: intent thresholds.
        sensor_pose: default sensor pose for sensor-frame input.
        name: display name.
        info: free-form training summary (created, recordings, timings, ...).
        frame_mode: "giver" (user-adaptive frame) or "robot" (the thesis' baseline frame).
        skeleton_labels: the tracker's left/right convention the engine assumes by default
            ("auto", "as_labelled", "mirrored"; a recording's sidecar or the operator may override).
        estimator: "thesis" (the thesis' ProMP dynamic OTP and lambda blend, as published) or
            "matched" (matched-demonstration mixture behind the evidence gate).
    """

    dynamic: DynamicModel
    static: StaticOtpModel
    intent: IntentSettings = field(default_factory=IntentSettings)
    sensor_pose: Pose = field(default_factory=default_sensor_pose)
    name: str = "model"
    info: dict[str, object] = field(default_factory=dict)
    frame_mode: str = "giver"
    skeleton_labels: SkeletonLabels = "auto"
    estimator: str = "thesis"

    def static_otp(self, joints: dict[str, np.ndarray], hand: str) -> tuple[np.ndarray, np.ndarray]:
        """Static OTP in the model's frame (the giver's): mean (3,), covariance (3, 3) from the trees' spread."""
        mean, std = self.static.predict_with_spread(giver_features(joints, hand))
        # Floor the spread: trees that agree still leave the study's person-to-person scatter.
        var = np.maximum(np.asarray(std, dtype=float) ** 2, 0.02**2)
        return np.asarray(mean, dtype=float), np.diag(var)


def _load_npz(path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {k: np.array(npz[k]) for k in npz.files}
    except FileNotFoundError:
        raise ModelFolderError(f"{path}: missing") from None
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as err:
        raise ModelFolderError(f"{path}: not a readable NPZ archive ({err})") from None
    for k, v in arrays.items():
        # Scalars may be NaN ("not set", e.g. a default basis width); arrays must be finite.
        if v.dtype.kind not in "fiub" or not (np.all(np.isfinite(v)) or (v.ndim == 0 and np.isnan(v))):
            raise ModelFolderError(f"{path}: array {k!r} must hold finite numbers")
    return arrays


def load_model(folder: str | os.PathLike[str] = DEFAULT_MODEL_DIR) -> HandoverModel:
    """Load a model folder.

    Raises:
        ModelFolderError: naming the file (and field) that is missing or wrong.
    """
    folder = Path(folder)
    if not folder.exists():
        _recover_interrupted_save(folder)
    if not folder.is_dir():
        raise ModelFolderError(f"{folder}: not a model folder (no such directory)")
    meta_path = folder / MODEL_FILE
    meta = read_json_object(meta_path, ModelFolderError)
    if meta.get("format") != MODEL_FORMAT:
        raise ModelFolderError(f"{meta_path}: field 'format': expected {MODEL_FORMAT!r}, got {meta.get('format')!r}")
    if meta.get("version") != MODEL_VERSION:
        raise ModelFolderError(f"{meta_path}: field 'version': expected {MODEL_VERSION}, got {meta.get('version')!r}")
    channels = meta.get("channels")
    if (
        not isinstance(channels, list)
        or not all(isinstance(c, str) for c in channels)
        or channels[:3] != ["hand_x", "hand_y", "hand_z"]
    ):
        raise ModelFolderError(f"{meta_path}: field 'channels': expected a list of names starting with hand_x, hand_y, hand_z")
    arm = meta.get("arm")
    if arm not in (None, "right", "left"):
        raise ModelFolderError(f"{meta_path}: field 'arm': expected 'right', 'left' or null, got {arm!r}")
    intent_json = meta.get("intent") or {}
    if not isinstance(intent_json, dict):
        raise ModelFolderError(
            f"{meta_path}: field 'intent': expected an object of intent settings, got {type(intent_json).__name__}"
        )
    try:
        sensor_pose = Pose.from_json(meta.get("sensor_pose"), "sensor_pose")
        intent = IntentSettings.from_json(intent_json)
    except (ValueError, TypeError) as err:
        raise ModelFolderError(f"{meta_path}: field {err}") from None
    arrays = _load_npz(folder / DYNAMIC_FILE)
    try:
        dynamic = DynamicModel.from_arrays(arrays, tuple(channels), arm)
    except (KeyError, ValueError, np.linalg.LinAlgError) as err:
        raise ModelFolderError(f"{folder / DYNAMIC_FILE}: {err}") from None
    try:
        static = StaticOtpModel.load(folder)
    except (ValueError, OSError, KeyError) as err:
        raise ModelFolderError(f"{folder}: static model: {err}") from None
    raw_info = meta.get("info")
    info: dict[str, object] = raw_info if isinstance(raw_info, dict) else {}
    frame_mode = meta.get("frame_mode", "giver")
    if frame_mode not in ("giver", "robot"):
        raise ModelFolderError(f"{meta_path}: field 'frame_mode': expected 'giver' or 'robot', got {frame_mode!r}")
    try:
        labels = check_skeleton_labels(meta.get("skeleton_labels", "auto"), "skeleton_labels")
    except ValueError as err:
        raise ModelFolderError(f"{meta_path}: field {err}") from None
    estimator = meta.get("estimator", "thesis")
    if estimator not in ESTIMATORS or (estimator == "matched" and dynamic.library is None):
        raise ModelFolderError(
            f"{meta_path}: field 'estimator': expected 'thesis', or 'matched' with reach_paths in {DYNAMIC_FILE}, got {estimator!r}"
        )
    return HandoverModel(
        dynamic, static, intent, sensor_pose, str(meta.get("name", folder.name)), info, str(frame_mode), labels, str(estimator)
    )


def save_model(model: HandoverModel, folder: str | os.PathLike[str]) -> Path:
    """Write a model folder; an existing folder is replaced only once the new one is complete.

    The new folder is written beside the old one (hidden name), flushed to disk, then swapped
    in with one atomic exchange (`renameat2(RENAME_EXCHANGE)`), so `folder` always holds a
    complete model, the old or the new. Where the file system cannot exchange, the old folder
    is first renamed to `.NAME.old`, which `load_model` and `save_model` move back if a crash
    came before the new one was in place. The parent directory is fsynced after each rename.
    """
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    _recover_interrupted_save(folder)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    try:
        tmp.chmod(0o755)  # mkdtemp makes 0700
        meta = {
            "format": MODEL_FORMAT,
            "version": MODEL_VERSION,
            "name": model.name,
            "channels": list(model.dynamic.channels),
            "arm": model.dynamic.arm,
            "sensor_pose": model.sensor_pose.to_json(),
            "intent": model.intent.to_json(),
            "frame_mode": model.frame_mode,
            "skeleton_labels": model.skeleton_labels,
            "estimator": model.estimator,
            "info": model.info,
        }
        np.savez(tmp / DYNAMIC_FILE, **model.dynamic.to_arrays())  # type: ignore[arg-type]  # numpy's stub checks **arrays against its allow_pickle flag
        model.static.save(tmp, GIVER_TARGETS_FRAME if model.frame_mode == "giver" else ROBOT_TARGETS_FRAME)
        atomic_write_text(tmp / MODEL_FILE, json.dumps(meta, indent=2) + "\n")
        _fsync_tree(tmp)
        if not (folder.exists() or folder.is_symlink()):
            os.rename(tmp, folder)
            _fsync_dir(folder.parent)
        elif _exchange(tmp, folder):
            _fsync_dir(folder.parent)
            _remove(tmp)  # now the old model
        else:
            old = _displaced(folder)
            if old.exists() or old.is_symlink():
                _remove(old)
            os.rename(folder, old)
            _fsync_dir(folder.parent)
            os.rename(tmp, folder)  # a crash before this: `_recover_interrupted_save` moves `old` back
            _fsync_dir(folder.parent)
            _remove(old)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return folder


RENAME_EXCHANGE = 2  # linux/fs.h: swap two paths atomically
AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap the paths `a` and `b` in one atomic step; False where the system cannot (nothing changed)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):  # not glibc >= 2.28 (or not Linux)
        return False
    renameat2.argtypes = (ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint)
    if renameat2(AT_FDCWD, os.fsencode(a), AT_FDCWD, os.fsencode(b), RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.EXDEV):  # this file system cannot exchange
        return False
    raise OSError(err, f"{b}: could not switch to the new model folder ({os.strerror(err)})")


def _displaced(folder: Path) -> Path:
    """Where the fallback parks the old folder while the new one is renamed in."""
    return folder.with_name(f".{folder.name}.old")


def _recover_interrupted_save(folder: Path) -> None:
    """After a crash between the fallback's two renames: the old model goes back in place."""
    old = _displaced(folder)
    if not (folder.exists() or folder.is_symlink()) and old.is_dir() and (old / MODEL_FILE).is_file():
        os.rename(old, folder)
        _fsync_dir(folder.parent)


def _remove(path: Path) -> None:
    if path.is_symlink() or not path.is_dir():
        path.unlink()
    else:
        shutil.rmtree(path)


def _fsync_dir(folder: Path) -> None:
    """Make a rename inside `folder` durable."""
    fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_tree(folder: Path) -> None:
    """Flush every file of `folder` and the folder itself (np.savez does not fsync)."""
    for p in folder.iterdir():
        with p.open("rb") as f:
            os.fsync(f.fileno())
    _fsync_dir(folder)


__all__ = [
    "AT_FDCWD",
    "DEFAULT_MODEL_DIR",
    "DYNAMIC_FILE",
    "ESTIMATORS",
    "GIVER_TARGETS_FRAME",
    "HandoverModel",
    "MODEL_FILE",
    "MODEL_FORMAT",
    "MODEL_VERSION",
    "ModelFolderError",
    "RENAME_EXCHANGE",
    "ROBOT_TARGETS_FRAME",
    "load_model",
    "save_model",
]
