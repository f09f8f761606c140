"""Read and write recordings: `NAME.csv` plus an optional `NAME.json` sidecar (DESIGN.md).

A recording holds skeleton joints (sensor frame unless the sidecar says otherwise),
optional object and grasp points, optional robot arm joints, and metadata. Reading is
strict about what the format promises (header, numbers, increasing time, xyz triples) and
lenient about everything else (column order, unknown columns, untracked joints as NaN).
Writing is atomic: a crash never leaves a half-written recording under the final name.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

import numpy as np

from estimators.io.files import atomic_write_text, read_json_object
from estimators.sensing.skeleton_labels import SKELETON_LABELS
from robot.baxter import ARM_JOINT_SUFFIXES, ARMS
from robot.transforms import Pose

SKELETON_JOINTS: tuple[str, ...] = (
    "head",
    "neck",
    "torso",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_hand",
    "right_hand",
    "left_hip",
    "right_hip",
)
POINT_NAMES: tuple[str, ...] = ("object", "grasp1", "grasp2")
AXES = ("x", "y", "z")
HANDS = ("right", "left")
TimeColumn = Literal["t", "sample"]
MAX_RECORDING_BYTES = 256 * 2**20


class RecordingError(ValueError):
    """A recording file is malformed; the message names file, line and column."""


@dataclass(frozen=True)
class GiverInfo:
    """Body measurements of the giver from the sidecar (metres); None when unknown."""

    height: float | None = None
    arm_length: float | None = None


@dataclass(frozen=True)
class RecordingMeta:
    """Sidecar metadata; every field is optional.

    Attributes:
        sensor_pose: the sensor's pose in the robot base frame; None means the project default.
        arm: robot arm of the recorded joints.
        giver_hand: the hand the giver hands over with, by its tracker label; None lets the engine decide.
        skeleton_labels: the tracker's left/right convention ("auto", "as_labelled",
            "mirrored"; `estimators.sensing.skeleton_labels`); None: the model's setting.
        giver: body measurements.
        extra: sidecar keys this version does not interpret, kept for round trips.
    """

    sensor_pose: Pose | None = None
    arm: Literal["right", "left"] | None = None
    giver_hand: Literal["right", "left"] | None = None
    giver: GiverInfo = field(default_factory=GiverInfo)
    extra: dict[str, object] = field(default_factory=dict)
    skeleton_labels: Literal["auto", "as_labelled", "mirrored"] | None = None


@dataclass
class Recording:
    """One recording in memory.

    Attributes:
        name: file stem.
        times: shape (n,), seconds when `time_column == "t"`, row numbers for `"sample"`.
        time_column: which column the file's clock came from.
        joints: skeleton joint name -> positions, shape (n, 3), NaN where untracked.
        points: "object" / "grasp1" / "grasp2" -> positions, shape (n, 3).
        arm_joints: URDF joint name (e.g. `right_s0`) -> angles, shape (n,), radians.
        extra_columns: other numeric columns by header name, shape (n,), kept for round trips.
        meta: sidecar metadata.
    """

    name: str
    times: np.ndarray
    time_column: TimeColumn = "t"
    joints: dict[str, np.ndarray] = field(default_factory=dict)
    points: dict[str, np.ndarray] = field(default_factory=dict)
    arm_joints: dict[str, np.ndarray] = field(default_factory=dict)
    extra_columns: dict[str, np.ndarray] = field(default_factory=dict)
    meta: RecordingMeta = field(default_factory=RecordingMeta)

    @property
    def n_rows(self) -> int:
        return int(self.times.shape[0])

    @property
    def arm(self) -> Literal["right", "left"] | None:
        """The robot arm whose joints are recorded (sidecar first, else from the columns)."""
        if self.meta.arm is not None:
            return self.meta.arm
        for arm in ARMS:
            if any(name.startswith(f"{arm}_") for name in self.arm_joints):
                return arm
        return None

    def arm_trajectory(self) -> np.ndarray | None:
        """Robot arm joints as shape (n, 7) in URDF order s0..w2, or None without all 7."""
        arm = self.arm
        if arm is None:
            return None
        names = [f"{arm}_{s}" for s in ARM_JOINT_SUFFIXES]
        if not all(n in self.arm_joints for n in names):
            return None
        return np.stack([self.arm_joints[n] for n in names], axis=1)

    def joint(self, name: str) -> np.ndarray | None:
        """Positions of a skeleton joint, shape (n, 3), or None if absent."""
        return self.joints.get(name)

    def with_sensor_pose(self, pose: Pose) -> Recording:
        return replace(self, meta=replace(self.meta, sensor_pose=pose))


# --------------------------------------------------------------------------- reading


def _parse_float(text: str) -> float:
    s = text.strip()
    if s == "" or s.lower() == "nan":
        return math.nan
    return float(s)  # raises ValueError for non-numeric cells


def _classify_header(header: list[str], path: Path) -> tuple[dict[str, dict[str, int]], dict[str, int], dict[str, int]]:
    """Group header columns into xyz triples, arm joints and other numeric columns.

    Returns:
        (triples name -> {axis: column}, arm joint name -> column, other name -> column).
    """
    triples: dict[str, dict[str, int]] = {}
    arm_cols: dict[str, int] = {}
    other: dict[str, int] = {}
    seen: dict[str, int] = {}
    arm_names = {f"{a}_{s}" for a in ARMS for s in ARM_JOINT_SUFFIXES}
    for col, raw in enumerate(header):
        name = raw.strip()
        if name in seen:
            raise RecordingError(
                f"{path}: line 1, column {col + 1}: duplicate column {name!r} (first in column {seen[name] + 1})"
            )
        seen[name] = col
        base, _, axis = name.rpartition("_")
        if axis in AXES and (base in SKELETON_JOINTS or base in POINT_NAMES):
            triples.setdefault(base, {})[axis] = col
        elif name in arm_names:
            arm_cols[name] = col
        elif name not in ("t", "sample"):
            other[name] = col
    for base, axes in triples.items():
        missing = [a for a in AXES if a not in axes]
        if missing:
            present = min(axes.values())
            raise RecordingError(
                f"{path}: line 1, column {present + 1}: joint {base!r} has "
                f"{', '.join(f'{base}_{a}' for a in AXES if a in axes)} but no "
                f"{', '.join(f'{base}_{a}' for a in missing)} (expected x, y and z)"
            )
    return triples, arm_cols, other


def _looks_numeric(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def read_recording(path: str | os.PathLike[str], sidecar: bool = True) -> Recording:
    """Read `NAME.csv` and, if present, `NAME.json`.

    Args:
        path: the CSV file.
        sidecar: read the JSON sidecar beside it when it exists.

    Raises:
        RecordingError: for a malformed file, naming file, line and column.
        FileNotFoundError: if the CSV does not exist.
    """
    path = Path(path)
    size = path.stat().st_size
    if size > MAX_RECORDING_BYTES:
        # A 10-minute console recording is ~14 MB; reading gigabytes would exhaust memory.
        raise RecordingError(f"{path}: {size / 2**20:.0f} MB; recordings of at most {MAX_RECORDING_BYTES // 2**20} MB are read")
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as err:
        line = path.read_bytes()[: err.start].count(b"\n") + 1
        raise RecordingError(f"{path}: line {line}: not UTF-8 text (byte 0x{err.object[err.start]:02x})") from None
    rows = list(csv.reader(io.StringIO(text)))
    if not rows or not any(c.strip() for c in rows[0]):
        raise RecordingError(f"{path}: line 1: empty file, expected a header row with 't' or 'sample'")
    header = rows[0]
    if all(_looks_numeric(c) for c in header if c.strip()):
        raise RecordingError(
            f"{path}: line 1, column 1: missing header row (found numbers {header[0]!r}), expected column names such as 't' and 'right_hand_x'"
        )
    names = [h.strip() for h in header]
    if "t" in names:
        time_column: TimeColumn = "t"
    elif "sample" in names:
        time_column = "sample"
    else:
        raise RecordingError(f"{path}: line 1: no 't' or 'sample' column in the header")
    time_col = names.index(time_column)
    triples, arm_cols, other = _classify_header(header, path)

    body = [r for r in rows[1:] if any(c.strip() for c in r)]
    line_numbers = [i + 2 for i, r in enumerate(rows[1:]) if any(c.strip() for c in r)]
    if not body:
        raise RecordingError(f"{path}: line 2: no data rows after the header, expected at least one row of samples")
    n_cols = len(header)
    strict = sorted({time_col, *arm_cols.values(), *(c for axes in triples.values() for c in axes.values())})
    values = np.full((len(body), n_cols), np.nan)
    for r, (row, line) in enumerate(zip(body, line_numbers)):
        if len(row) > n_cols:
            raise RecordingError(
                f"{path}: line {line}, column {n_cols + 1}: {len(row)} cells but the header has {n_cols} columns"
            )
        if len(row) < n_cols:
            # Untracked values are empty cells; a short row is a file cut off mid-write.
            raise RecordingError(
                f"{path}: line {line}: {len(row)} cells but the header has {n_cols} columns (is the file truncated?)"
            )
        for c in strict:
            cell = row[c] if c < len(row) else ""
            try:
                values[r, c] = _parse_float(cell)
            except ValueError:
                raise RecordingError(
                    f"{path}: line {line}, column {c + 1} ({names[c]}): expected a number, got {cell.strip()!r}"
                ) from None
    # Unknown columns are kept only when they are entirely numeric (for round trips); others are ignored.
    for name, c in list(other.items()):
        try:
            values[:, c] = [_parse_float(row[c] if c < len(row) else "") for row in body]
        except ValueError:
            del other[name]
    times = values[:, time_col]
    for r in range(len(body)):
        if not math.isfinite(times[r]):
            raise RecordingError(
                f"{path}: line {line_numbers[r]}, column {time_col + 1} ({time_column}): expected a finite time, got {body[r][time_col].strip() if time_col < len(body[r]) else ''!r}"
            )
        if r and times[r] < times[r - 1]:
            raise RecordingError(
                f"{path}: line {line_numbers[r]}, column {time_col + 1} ({time_column}): time decreases from {float(times[r - 1])!r} to {float(times[r])!r}"
            )

    joints = {b: values[:, [cols["x"], cols["y"], cols["z"]]].copy() for b, cols in triples.items() if b in SKELETON_JOINTS}
    points = {b: values[:, [cols["x"], cols["y"], cols["z"]]].copy() for b, cols in triples.items() if b in POINT_NAMES}
    arm_joints = {n: values[:, c].copy() for n, c in arm_cols.items()}
    extra = {n: values[:, c].copy() for n, c in other.items() if n}
    meta = read_sidecar(path.with_suffix(".json")) if sidecar and path.with_suffix(".json").exists() else RecordingMeta()
    rec = Recording(path.stem, times.copy(), time_column, joints, points, arm_joints, extra, meta)
    if meta.arm is not None and arm_joints and not any(n.startswith(f"{meta.arm}_") for n in arm_joints):
        raise RecordingError(f"{path.with_suffix('.json')}: field 'arm' is {meta.arm!r} but the CSV has joints of the other arm")
    return rec


def _optional_choice(data: dict[str, object], key: str, choices: tuple[str, ...], path: Path) -> str | None:
    value = data.get(key)
    if value is None:
        return None
    if value not in choices:
        raise RecordingError(f"{path}: field '{key}': expected one of {', '.join(repr(c) for c in choices)}, got {value!r}")
    return str(value)


def _optional_length(data: dict[str, object], key: str, path: Path) -> float | None:
    value = data.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or not 0.0 < value < 3.0:
        raise RecordingError(f"{path}: field 'giver.{key}': expected a length in metres between 0 and 3, got {value!r}")
    return float(value)


def read_sidecar(path: str | os.PathLike[str]) -> RecordingMeta:
    """Parse a sidecar JSON file into RecordingMeta.

    Raises:
        RecordingError: naming the file and the field that is wrong.
    """
    path = Path(path)
    data = read_json_object(path, RecordingError)
    pose = None
    if data.get("sensor_pose") is not None:
        try:
            pose = Pose.from_json(data["sensor_pose"], "sensor_pose")
        except ValueError as err:
            raise RecordingError(f"{path}: field {err}") from None
    arm = _optional_choice(data, "arm", ARMS, path)
    hand = _optional_choice(data, "giver_hand", HANDS, path)
    giver_raw = data.get("giver") or {}
    if not isinstance(giver_raw, dict):
        raise RecordingError(f"{path}: field 'giver': expected an object with 'height' and 'arm_length', got {giver_raw!r}")
    giver = GiverInfo(_optional_length(giver_raw, "height", path), _optional_length(giver_raw, "arm_length", path))
    labels = _optional_choice(data, "skeleton_labels", SKELETON_LABELS, path)
    known = {"sensor_pose", "arm", "giver_hand", "giver", "skeleton_labels"}
    extra = {k: v for k, v in data.items() if k not in known}
    return RecordingMeta(pose, arm, hand, giver, extra=extra, skeleton_labels=labels)  # type: ignore[arg-type]  # _optional_choice checked each against its Literal's values


# --------------------------------------------------------------------------- writing


def _format(value: float) -> str:
    # repr gives the shortest string that parses back to the same double: exact round trips.
    return "" if math.isnan(value) else repr(float(value))


def _columns_of(rec: Recording) -> list[tuple[str, np.ndarray]]:
    cols: list[tuple[str, np.ndarray]] = [(rec.time_column, rec.times)]
    for group in (rec.joints, rec.points):
        for name in (*SKELETON_JOINTS, *POINT_NAMES):
            if name in group:
                arr = np.asarray(group[name], dtype=float)
                cols += [(f"{name}_{a}", arr[:, i]) for i, a in enumerate(AXES)]
    for arm in ARMS:
        for s in ARM_JOINT_SUFFIXES:
            name = f"{arm}_{s}"
            if name in rec.arm_joints:
                cols.append((name, np.asarray(rec.arm_joints[name], dtype=float)))
    cols += [(n, np.asarray(v, dtype=float)) for n, v in rec.extra_columns.items()]
    return cols


def check_recording(rec: Recording) -> None:
    """Raise ValueError if the in-memory recording could not be written and read back."""
    n = rec.n_rows
    if rec.times.ndim != 1 or not np.all(np.isfinite(rec.times)):
        raise ValueError(f"recording {rec.name!r}: times must be a finite 1-D array")
    if n > 1 and np.any(np.diff(rec.times) < 0):
        raise ValueError(f"recording {rec.name!r}: times must not decrease")
    for group_name, group in (("joints", rec.joints), ("points", rec.points)):
        for name, arr in group.items():
            if np.shape(arr) != (n, 3):
                raise ValueError(f"recording {rec.name!r}: {group_name}[{name!r}] has shape {np.shape(arr)}, expected ({n}, 3)")
    for name, arr in (*rec.arm_joints.items(), *rec.extra_columns.items()):
        if np.shape(arr) != (n,):
            raise ValueError(f"recording {rec.name!r}: column {name!r} has shape {np.shape(arr)}, expected ({n},)")


def recording_csv_text(rec: Recording) -> str:
    """The CSV text of a recording (header + one line per row)."""
    check_recording(rec)
    cols = _columns_of(rec)
    out = io.StringIO()
    out.write(",".join(name for name, _ in cols) + "\n")
    data = np.column_stack([v for _, v in cols]) if cols else np.zeros((0, 0))
    for row in data:
        out.write(",".join(_format(v) for v in row) + "\n")
    return out.getvalue()


def sidecar_json(meta: RecordingMeta) -> dict[str, object] | None:
    """The sidecar as a JSON-ready dict, or None when there is nothing to say."""
    data: dict[str, object] = dict(meta.extra)
    if meta.sensor_pose is not None:
        data["sensor_pose"] = meta.sensor_pose.to_json()
    if meta.arm is not None:
        data["arm"] = meta.arm
    if meta.giver_hand is not None:
        data["giver_hand"] = meta.giver_hand
    if meta.skeleton_labels is not None:
        data["skeleton_labels"] = meta.skeleton_labels
    giver = {k: v for k, v in (("height", meta.giver.height), ("arm_length", meta.giver.arm_length)) if v is not None}
    if giver:
        data["giver"] = giver
    return data or None


def write_recording(rec: Recording, path: str | os.PathLike[str]) -> Path:
    """Write `rec` as `path` (.csv) plus a sidecar `.json` when it has metadata.

    The sidecar is written first and the CSV last, each atomically, so a reader that sees
    the CSV also sees its metadata. A stale sidecar of the same name is removed when `rec`
    has none.

    Returns:
        The CSV path written.
    """
    path = Path(path)
    if path.suffix != ".csv":
        path = path.with_name(path.name + ".csv")
    text = recording_csv_text(rec)
    side = sidecar_json(rec.meta)
    json_path = path.with_suffix(".json")
    if side is not None:
        atomic_write_text(json_path, json.dumps(side, indent=2) + "\n")
    elif json_path.exists():
        json_path.unlink()
    atomic_write_text(path, text)
    return path


def list_recordings(folder: str | os.PathLike[str]) -> list[Path]:
    """CSV recordings in `folder` (sorted; OTP tables `*_otp.csv` excluded)."""
    return sorted(p for p in Path(folder).glob("*.csv") if not p.name.startswith(".") and not p.stem.endswith("_otp"))


def read_recordings(folder: str | os.PathLike[str]) -> list[Recording]:
    """Read every recording of a folder; raise RecordingError if there is none."""
    paths = list_recordings(folder)
    if not paths:
        raise RecordingError(f"{folder}: no recordings (*.csv) in this folder")
    return [read_recording(p) for p in paths]


def read_otp_table(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray]:
    """Read a hand-picked OTP table (`t,x,y,z`).

    Returns:
        (times shape (k,), points shape (k, 3)).
    """
    path = Path(path)
    rows = list(csv.reader(path.read_text(encoding="utf-8").splitlines()))
    if not rows or [c.strip() for c in rows[0]][:4] != ["t", "x", "y", "z"]:
        raise RecordingError(f"{path}: line 1: expected the header 't,x,y,z'")
    data = []
    for i, row in enumerate(rows[1:], start=2):
        if not any(c.strip() for c in row):
            continue
        try:
            data.append([float(c) for c in row[:4]])
        except ValueError:
            raise RecordingError(f"{path}: line {i}: expected four numbers t,x,y,z, got {row!r}") from None
    arr = np.array(data, dtype=float).reshape(-1, 4)
    return arr[:, 0], arr[:, 1:]


__all__ = [
    "AXES",
    "GiverInfo",
    "HANDS",
    "MAX_RECORDING_BYTES",
    "POINT_NAMES",
    "Recording",
    "RecordingError",
    "RecordingMeta",
    "SKELETON_JOINTS",
    "TimeColumn",
    "check_recording",
    "list_recordings",
    "read_otp_table",
    "read_recording",
    "read_recordings",
    "read_sidecar",
    "recording_csv_text",
    "sidecar_json",
    "write_recording",
]
