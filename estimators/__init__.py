"""The headless estimator engine: recordings in, OTP estimates out, and the models it learns.

The public API, importable from here (`from estimators import Engine, load_model`); each name
loads its module on first use (PEP 562), so importing one stage (`estimators.io.recordings`)
does not import the rest:

- running: `Engine`, `Estimate`, `HandoverState`, `run_engine`, `prediction_table`, `write_prediction`
- models: `HandoverModel`, `load_model`, `save_model`, `ModelFolderError`, `DEFAULT_MODEL_DIR`, `train_model`
- recordings: `Recording`, `RecordingError`, `read_recording`, `read_recordings`, `write_recording`
- frames: `Frame`, `frames_of`

The stages themselves live in the subpackages (see docs/architecture.md).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

_WHERE = {
    "Engine": "estimators.engine",
    "Estimate": "estimators.engine",
    "HandoverState": "estimators.otp.intent",
    "run_engine": "estimators.predict",
    "prediction_table": "estimators.predict",
    "write_prediction": "estimators.predict",
    "HandoverModel": "estimators.io.model_folder",
    "load_model": "estimators.io.model_folder",
    "save_model": "estimators.io.model_folder",
    "ModelFolderError": "estimators.io.model_folder",
    "DEFAULT_MODEL_DIR": "estimators.io.model_folder",
    "train_model": "estimators.learning.training",
    "Recording": "estimators.io.recordings",
    "RecordingError": "estimators.io.recordings",
    "read_recording": "estimators.io.recordings",
    "read_recordings": "estimators.io.recordings",
    "write_recording": "estimators.io.recordings",
    "Frame": "estimators.geometry.frames",
    "frames_of": "estimators.geometry.frames",
}

__all__ = [
    "DEFAULT_MODEL_DIR",
    "Engine",
    "Estimate",
    "Frame",
    "HandoverModel",
    "HandoverState",
    "ModelFolderError",
    "Recording",
    "RecordingError",
    "frames_of",
    "load_model",
    "prediction_table",
    "read_recording",
    "read_recordings",
    "run_engine",
    "save_model",
    "train_model",
    "write_prediction",
    "write_recording",
]
assert sorted(__all__) == sorted(_WHERE)  # one list of names

if TYPE_CHECKING:  # what type checkers and editors see
    from estimators.engine import Engine, Estimate
    from estimators.geometry.frames import Frame, frames_of
    from estimators.io.model_folder import DEFAULT_MODEL_DIR, HandoverModel, ModelFolderError, load_model, save_model
    from estimators.io.recordings import Recording, RecordingError, read_recording, read_recordings, write_recording
    from estimators.learning.training import train_model
    from estimators.otp.intent import HandoverState
    from estimators.predict import prediction_table, run_engine, write_prediction


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'estimators' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
