"""Training: a folder of recordings -> every model the engine uses.

Recordings with robot joints give the full interaction model (hand + robot arm); without
them, the human part alone. The static OTP is trained on rows from the recordings that have
a skeleton (features before the reach, the reach's end point as target, in the giver frame)
plus rows from the simulated giver (labelled "synthetic" in the saved table).
"""

from __future__ import annotations

import datetime as dt
import time
from collections.abc import Callable

import numpy as np

from estimators.geometry.sensor_pose import default_sensor_pose
from estimators.io.model_folder import HandoverModel
from estimators.io.recordings import Recording
from estimators.learning.demonstrations import Demonstration, demonstration_from_recording
from estimators.otp.dynamic_otp import DynamicModel
from estimators.otp.intent import IntentSettings
from estimators.otp.static_features import giver_features
from estimators.otp.static_otp import StaticOtpModel
from estimators.synthetic.synthetic_giver import synthesize_dataset
from robot.transforms import Pose

DEFAULT_SYNTHETIC_STATIC_ROWS = 150
DEFAULT_N_BASIS = 8
Progress = Callable[[float, str], None]


def static_row(demo: Demonstration) -> tuple[np.ndarray, np.ndarray]:
    """(features (5,), target (3,) in the giver frame) of one demonstration."""
    return giver_features(demo.rest_joints, demo.hand), demo.giver_frame.to_giver(demo.final_hand)


# Giver-frame targets do not depend on where around the robot the giver stands (the OTP stays
# on the line between the two, thesis 3.2), so each recorded row is also entered at these
# orientations: otherwise the trees learn "orientation of the recording session" as a proxy
# for "recorded, not simulated" and a giver standing elsewhere gets the simulated givers' OTPs.
ORIENTATION_COPIES_RAD = tuple(np.radians([-60.0, -30.0, 30.0, 60.0]))


def orientation_copies(row: tuple[np.ndarray, np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
    """The row and copies with the orientation feature shifted by ORIENTATION_COPIES_RAD."""
    features, target = row
    out = [row]
    for shift in ORIENTATION_COPIES_RAD:
        moved = features.copy()
        moved[0] = (moved[0] + shift + np.pi) % (2 * np.pi) - np.pi
        out.append((moved, target))
    return out


def train_model(
    recordings: list[Recording],
    *,
    name: str = "model",
    sensor_pose: Pose | None = None,
    synthetic_static_rows: int = DEFAULT_SYNTHETIC_STATIC_ROWS,
    seed: int = 0,
    n_basis: int | None = None,
    frame_mode: str = "giver",
    estimator: str = "matched",
    progress: Progress | None = None,
) -> HandoverModel:
    """Fit the dynamic, static and intent parts from recordings.

    Args:
        recordings: training recordings (sensor frame unless their sidecar says otherwise).
        name: model name shown in the console.
        sensor_pose: pose used for recordings without one in their sidecar; default the project's.
        synthetic_static_rows: simulated givers added to the static training table.
        seed: seed of the simulated givers and of the tree ensemble.
        n_basis: Gaussian basis functions per channel (default DEFAULT_N_BASIS).
        frame_mode: "giver" (user-adaptive frame) or "robot" (the thesis' baseline).
        estimator: "matched" (matched-demonstration mixture + evidence gate: the default, it
            measures better on every shared data set, see the README) or "thesis" (the thesis'
            ProMP and lambda blend, as published). A robot-frame model (the baseline) is always "thesis".
        progress: called with (fraction done, what is happening).

    Raises:
        ValueError: when fewer than 2 recordings hold a usable reach.
    """
    if frame_mode == "robot":
        estimator = "thesis"  # the robot-frame model is the thesis' baseline: its ProMP, as published
    report = progress or (lambda f, s: None)
    started = time.perf_counter()
    pose = sensor_pose if sensor_pose is not None else default_sensor_pose()
    report(0.0, "segmenting reaches")
    demos: list[Demonstration] = []
    skipped: list[str] = []
    for rec in recordings:
        demo = demonstration_from_recording(rec, rec.meta.sensor_pose or pose, frame_mode)
        (demos.append(demo) if demo is not None else skipped.append(rec.name))
    if len(demos) < 2:
        raise ValueError(
            f"{len(demos)} of {len(recordings)} recordings hold a usable reach (>= 3 new samples); training needs at least 2"
        )
    report(0.2, f"fitting the interaction ProMP on {len(demos)} reaches")
    n_basis = n_basis or DEFAULT_N_BASIS
    dynamic = DynamicModel.fit(demos, n_basis=n_basis)
    report(0.5, "building the static OTP table")
    rows = [static_row(d) for d in demos]
    if frame_mode == "giver":
        rows = [copy for row in rows for copy in orientation_copies(row)]
    sources = ["recording"] * len(rows)
    if synthetic_static_rows > 0:
        for rec in synthesize_dataset(synthetic_static_rows, seed, robot_demo=False):
            demo = demonstration_from_recording(rec, None, frame_mode)
            if demo is not None:
                rows.append(static_row(demo))
                sources.append("synthetic")
    report(0.7, f"fitting the static OTP ensemble on {len(rows)} rows")
    static = StaticOtpModel().fit(
        np.array([r[0] for r in rows]), np.array([r[1] for r in rows]), seed=seed, sources=sources, kind="extra_trees"
    )
    info: dict[str, object] = {
        "created": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "recordings": [d.name for d in demos],
        "skipped_recordings": skipped,
        "synthetic_static_rows": sources.count("synthetic"),
        "model_kind": "interaction (hand + robot arm)" if dynamic.arm else "human only (hand)",
        "n_basis": n_basis,
        "seed": seed,
        "frame_mode": frame_mode,
    }
    info["train_seconds"] = round(time.perf_counter() - started, 3)
    report(1.0, "done")
    info["estimator"] = estimator
    return HandoverModel(dynamic, static, IntentSettings(), pose, name, info, frame_mode, estimator=estimator)


__all__ = [
    "DEFAULT_N_BASIS",
    "DEFAULT_SYNTHETIC_STATIC_ROWS",
    "ORIENTATION_COPIES_RAD",
    "Progress",
    "orientation_copies",
    "static_row",
    "train_model",
]
