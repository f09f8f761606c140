"""Run the engine over a recording frame by frame, as if live, into the `predict` output table.

Output columns (DESIGN.md contract): `t` (or `sample`), `active`, `phase`, `lambda`,
`static_x/_y/_z`, `dynamic_x/_y/_z`, `integrated_x/_y/_z`; empty where not defined; robot
base frame unless the sensor frame is asked for. Asked for (`gate=True`), `GATE_COLUMNS`
follow them: what the evidence gate weighed for each integrated OTP (`Estimate.gate`).
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

from estimators.engine import Engine, Estimate
from estimators.geometry.frames import RECORDED_BODY_ID, BodiesFrame, Frame, frames_of
from estimators.geometry.sensor_pose import sensor_pose_of
from estimators.io.files import atomic_write_text
from estimators.io.model_folder import HandoverModel
from estimators.io.recordings import Recording
from estimators.sensing.skeleton_cleaning import SkeletonCleaner
from robot.transforms import Pose

OTP_KINDS = ("static", "dynamic", "integrated")
OUTPUT_COLUMNS = ("active", "phase", "lambda", *(f"{k}_{a}" for k in OTP_KINDS for a in "xyz"))
GATE_HYPOTHESES = ("learned", "model_free", "hand")
# The gate's shares of the integrated OTP (summing to 1), the novelty it read, and its three
# hypotheses; empty on rows where no gate weighed (idle, direct feedback, the thesis' estimator).
GATE_COLUMNS = (
    *(f"{h}_share" for h in GATE_HYPOTHESES),
    "novelty_m",
    *(f"{h}_{a}" for h in GATE_HYPOTHESES for a in "xyz"),
)


def run_engine(
    rec: Recording,
    model: HandoverModel,
    sensor_pose: Pose | None = None,
    stop_after: int | None = None,
    clean: bool = False,
) -> list[Estimate]:
    """One estimate per row of the recording (rows up to `stop_after` inclusive when given).

    Without `clean` the engine reads the rows as tracked, as the console's engine reads a live
    giver with `engine_input="tracked"`. With `clean`, each row passes through the skeleton
    cleaner first, as in the console by default (`console.session.ENGINE_INPUTS`): jumps held
    back, lost joints extrapolated and held, One Euro smoothing, a body reported once
    confirmed. A row where the cleaner reports no giver repeats the last estimate, as the
    console keeps showing it.
    """
    pose = sensor_pose if sensor_pose is not None else (rec.meta.sensor_pose or model.sensor_pose)
    engine = Engine(model, pose, giver_hand=rec.meta.giver_hand, skeleton_labels=rec.meta.skeleton_labels)
    cleaner = SkeletonCleaner(sensor_pose=pose) if clean else None
    estimates: list[Estimate] = []
    for i, frame in enumerate(frames_of(rec, pose)):
        if cleaner is None:
            estimates.append(engine.step(frame))
        else:
            estimates.append(_cleaned_step(engine, cleaner, frame, estimates[-1] if estimates else None))
        if stop_after is not None and i >= stop_after:
            break
    return estimates


def _cleaned_step(engine: Engine, cleaner: SkeletonCleaner, frame: Frame, last: Estimate | None) -> Estimate:
    """One row through the cleaner and the engine, as `LiveSession.tick` takes a live frame."""
    cleaned = cleaner.step(BodiesFrame(frame.t, {RECORDED_BODY_ID: frame.joints}, frame.frame))
    if cleaned.giver_changed:
        engine.reset()
    giver = cleaned.giver_frame()
    if giver is None:  # not confirmed yet, or lost: the console goes on showing the last estimate
        return last if last is not None else engine.step(Frame(frame.t, {}, frame.points, frame.frame))
    # The cleaner cleans people; tracked objects pass through as recorded.
    return engine.step(Frame(giver.t, giver.joints, frame.points, giver.frame))


def prediction_table(
    rec: Recording, estimates: list[Estimate], frame: str = "robot", sensor_pose: Pose | None = None, gate: bool = False
) -> np.ndarray:
    """Rows of the output (without the time column), shape (n, 12), or (n, 25) with `gate`
    (`OUTPUT_COLUMNS`, then `GATE_COLUMNS`), NaN where not defined."""
    if frame not in ("robot", "sensor"):
        raise ValueError(f"frame: expected 'robot' or 'sensor', got {frame!r}")
    to_sensor = (sensor_pose if sensor_pose is not None else sensor_pose_of(rec)).inverse()
    n = len(OUTPUT_COLUMNS)
    out = np.full((len(estimates), n + (len(GATE_COLUMNS) if gate else 0)), np.nan)
    for i, e in enumerate(estimates):
        out[i, 0:3] = [1.0 if e.active else 0.0, e.phase, e.lam]
        for k, otp in enumerate((e.static_otp, e.dynamic_otp, e.integrated_otp)):
            if otp is not None:
                out[i, 3 + 3 * k : 6 + 3 * k] = to_sensor.apply(otp) if frame == "sensor" else otp
        if gate and e.gate is not None:
            points = e.gate.hypotheses()
            out[i, n : n + 3] = e.gate.weights.shares
            out[i, n + 3] = e.gate.weights.novelty
            out[i, n + 4 :] = (to_sensor.apply(points) if frame == "sensor" else points).ravel()
    return out


def _cell(v: float) -> str:
    return "" if math.isnan(v) else repr(float(v))


def write_prediction(path: str | Path, rec: Recording, table: np.ndarray) -> None:
    """Write the output CSV atomically: time column of the input, then OUTPUT_COLUMNS (and
    GATE_COLUMNS when the table has them, `prediction_table(gate=True)`)."""
    columns = OUTPUT_COLUMNS + (GATE_COLUMNS if table.shape[1] > len(OUTPUT_COLUMNS) else ())
    buf = io.StringIO()
    buf.write(",".join((rec.time_column, *columns)) + "\n")
    for t, row in zip(rec.times, table):
        cells = [_cell(t), str(int(row[0]))] + [_cell(v) for v in row[1:]]
        buf.write(",".join(cells) + "\n")
    atomic_write_text(Path(path), buf.getvalue())


__all__ = ["GATE_COLUMNS", "GATE_HYPOTHESES", "OTP_KINDS", "OUTPUT_COLUMNS", "prediction_table", "run_engine", "write_prediction"]
