"""Recording kinesthetic demonstrations in the console, and listing a folder of recordings.

While the operator records, every frame of the source (skeleton in the sensor frame) and the
simulated arm's joint angles become one row in memory; `stop()` writes the recording once,
atomically, with `estimators.io.recordings.write_recording` (CSV + JSON sidecar), and
`stop_in_background()` hands the write to a writer thread so the console loop never waits
for the disk. Names are numbered when taken: `take`, `take-2`, `take-3`, ... A crash while
recording loses only the recording in progress, never a saved one, and a half-written file is
never visible under a recording's name (only as a hidden `.NAME.csv.*.tmp`, which listings skip).
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from console.storage.user_folders import path_inside
from estimators.geometry.frames import Frame, seconds_of
from estimators.io.recordings import (
    POINT_NAMES,
    SKELETON_JOINTS,
    Recording,
    RecordingMeta,
    list_recordings,
    read_recording,
    write_recording,
)
from estimators.learning.demonstrations import choose_hand
from robot.baxter import arm_joint_names, check_arm
from robot.transforms import Pose

MAX_DURATION_S = 600.0
PREVIEW_POINTS = 50
RECORDED_NOTE = "recorded in the console: kinesthetic teaching with a simulated arm"
DEFAULT_NAME = "take"


@dataclass(frozen=True)
class RecordingSummary:
    """One recording of a folder, as the Recording panel lists it.

    Attributes:
        name: file stem.
        path: the CSV file.
        n_rows: rows (0 when unreadable).
        duration_s: last minus first time, seconds (sample rows scaled as the engine does).
        has_robot_joints: all 7 joints of one robot arm are recorded.
        preview: the handing hand's tracked path subsampled to <= PREVIEW_POINTS points,
            shape (k, 3), in the file's frame (the sensor frame unless `sensor_pose` is the identity).
        sensor_pose: the sidecar's sensor pose, None for the project default.
        error: one line saying why the file cannot be read, None when it can.
    """

    name: str
    path: Path
    n_rows: int = 0
    duration_s: float = 0.0
    has_robot_joints: bool = False
    preview: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)), compare=False, repr=False)
    sensor_pose: Pose | None = None
    error: str | None = None


def one_line(err: BaseException) -> str:
    """An exception as a single line (the first line of its message, else its type)."""
    text = str(err).strip().splitlines()
    return text[0] if text else type(err).__name__


def preview_path(points: np.ndarray, max_points: int = PREVIEW_POINTS) -> np.ndarray:
    """Tracked rows of `points` (n, 3) subsampled evenly to at most `max_points`, shape (k, 3)."""
    tracked = points[np.all(np.isfinite(points), axis=1)]
    if len(tracked) <= max_points:
        return tracked.copy()
    return tracked[np.unique(np.linspace(0, len(tracked) - 1, max_points).round().astype(int))]


def summarize_recording(path: Path) -> RecordingSummary:
    """Summary of one recording file; a file that cannot be read gets `error`, never an exception."""
    try:
        rec = read_recording(path)
    except Exception as err:  # RecordingError, OSError, ...: listed, not raised (one bad file must not hide the rest)
        return RecordingSummary(path.stem, path, error=one_line(err))
    return summary_of(rec, path)


def summary_of(rec: Recording, path: Path) -> RecordingSummary:
    """Summary of a recording in memory, saved as `path`."""
    times = seconds_of(rec)
    hand = rec.joints.get(f"{choose_hand(rec)}_hand")
    return RecordingSummary(
        name=rec.name,
        path=path,
        n_rows=rec.n_rows,
        duration_s=float(times[-1] - times[0]) if rec.n_rows else 0.0,
        has_robot_joints=rec.arm_trajectory() is not None,
        preview=preview_path(hand) if hand is not None else np.zeros((0, 3)),
        sensor_pose=rec.meta.sensor_pose,
    )


class DemonstrationRecorder:
    """Records frames plus robot joints into `folder`, one recording per start/stop.

    Thread-safe: the console loop calls `add` while GUI callbacks call `start` / `stop`.
    The file is written outside the lock, so `add` never waits for a save (a 10-minute
    recording at 30 Hz, 14 MB, takes 0.7-1.0 s to write here).

    Args:
        folder: where recordings are saved (created when needed).
        sensor_pose: the sensor's pose in the robot base frame, written to each sidecar;
            robot-frame frames are mapped back into the sensor frame with it.
        arm: the robot arm whose joints `add` receives.
        max_duration_s: a recording stops and saves itself when it reaches this length.
    """

    def __init__(
        self,
        folder: str | os.PathLike[str],
        sensor_pose: Pose,
        arm: Literal["right", "left"] = "right",
        max_duration_s: float = MAX_DURATION_S,
    ) -> None:
        self.folder = Path(folder)
        self.sensor_pose = sensor_pose
        self.arm: Literal["right", "left"] = check_arm(arm)
        self.max_duration_s = float(max_duration_s)
        self._joint_names = arm_joint_names(self.arm)
        self._lock = threading.Lock()
        self._name: str | None = None
        self._source = ""
        self._giver_hand: str | None = None
        self._t0: float | None = None
        self._times: list[float] = []
        self._positions: dict[str, list[np.ndarray]] = {}  # joint or point name -> rows of (3,)
        self._arm_rows: list[np.ndarray] = []
        self._has_arm = False
        self._full = False
        self._pending: Recording | None = None  # stopped but not saved (the write failed): `stop` retries
        self._saver: threading.Thread | None = None
        self._last_saved: RecordingSummary | None = None
        self._last_error: str | None = None
        self._cache: dict[Path, tuple[tuple[int, int, int], RecordingSummary]] = {}
        self._reserved: set[str] = set()  # names of recordings stopped but still being written
        self._write_lock = threading.Lock()  # one write at a time, in the order stopped
        self._writers: list[threading.Thread] = []

    # ------------------------------------------------------------------ state

    @property
    def recording(self) -> bool:
        """True between `start` and `stop` / `discard` (or the automatic stop at max length)."""
        with self._lock:
            return self._name is not None

    @property
    def name(self) -> str | None:
        """Name of the recording in progress."""
        with self._lock:
            return self._name

    @property
    def n_rows(self) -> int:
        with self._lock:
            return len(self._times)

    @property
    def elapsed(self) -> float:
        """Seconds of data recorded so far (time of the last row; frame clock, not wall clock)."""
        with self._lock:
            return self._times[-1] if self._times else 0.0

    @property
    def last_saved(self) -> RecordingSummary | None:
        """The recording saved last (by `stop` or by the automatic stop at max length)."""
        with self._lock:
            return self._last_saved

    @property
    def last_error(self) -> str | None:
        """Why the last automatic stop could not save (the rows are kept; call `stop` again)."""
        with self._lock:
            return self._last_error

    @property
    def unsaved(self) -> str | None:
        """Name of a stopped recording whose save failed (kept in memory), else None."""
        with self._lock:
            return self._pending.name if self._pending is not None else None

    def wait_saved(self, timeout: float | None = None) -> bool:
        """Wait for a save started by the automatic stop; True when none is running."""
        threads = [t for t in (self._saver, *self._writers) if t is not None]
        for t in threads:
            t.join(timeout)
        return not any(t.is_alive() for t in threads)

    # ------------------------------------------------------------------ recording

    def start(
        self, name: str | None = None, *, source: str = "console", giver_hand: Literal["right", "left"] | None = None
    ) -> str:
        """Begin a new recording.

        Args:
            name: file stem (see `console.storage.user_folders.safe_name`); default `take`. A name
                already used in the folder (or by a recording still being written) gets the
                first free number: `take-2`, `take-3`, ...
            source: label of the frame source, saved in the sidecar (e.g. "simulated giver").
            giver_hand: the giver's handing hand; None decides at `stop` (the hand that travels further).

        Returns:
            The name the recording will be saved under.

        Raises:
            ValueError: for a bad name, or while recording.
        """
        if giver_hand not in (None, "right", "left"):
            raise ValueError(f"giver_hand: expected 'right', 'left' or None, got {giver_hand!r}")
        chosen = name if name is not None else DEFAULT_NAME
        path_inside(self.folder, chosen, ".csv")  # a bad name fails here, before numbering
        with self._lock:
            csv_path = self._free_path(chosen)
            if self._name is not None:
                raise ValueError(f"already recording {self._name!r}; stop or discard it first")
            if self._pending is not None:
                raise ValueError(f"recording {self._pending.name!r} is not saved yet; stop (to retry saving) or discard it first")
            self._reset()
            self._name = csv_path.stem
            self._source = str(source)
            self._giver_hand = giver_hand
            return self._name

    def add(self, frame: Frame, arm_q: np.ndarray | None) -> bool:
        """Append one row: the frame's skeleton joints / points and the arm's joint angles.

        Args:
            frame: the source's frame (sensor frame; a robot-frame frame is mapped back).
            arm_q: shape (7,), the arm's joints s0..w2 in radians, or None when unknown (NaN row).

        Returns:
            True if the row was recorded; False when not recording, when the frame's time
            goes backwards (the source restarted), or past the maximum length.

        Raises:
            ValueError: if `arm_q` does not have shape (7,).
        """
        q = None
        if arm_q is not None:
            q = np.asarray(arm_q, dtype=float)
            if q.shape != (7,):
                raise ValueError(f"arm_q: expected shape (7,) (joints {', '.join(self._joint_names)}), got {q.shape}")
        save = False
        with self._lock:
            if self._name is None or self._full or not math.isfinite(frame.t):
                return False
            if self._t0 is None:
                self._t0 = float(frame.t)
            t = float(frame.t) - self._t0
            if self._times and t < self._times[-1]:
                return False  # the format needs non-decreasing time
            if t > self.max_duration_s:
                self._full = True
                save = True
            else:
                self._append(frame, q, t)
        if save:
            # Saved on a thread of its own so the console loop calling `add` does not stall;
            # not a daemon: an exiting console waits for the file rather than losing it.
            self._saver = threading.Thread(target=self._auto_stop, name="recorder-save", daemon=False)
            self._saver.start()
        return not save

    def _auto_stop(self) -> None:
        try:
            self.stop()
        except Exception as err:  # the rows stay in `_pending`; say why, the operator can stop again
            with self._lock:
                self._last_error = one_line(err)

    def _append(self, frame: Frame, q: np.ndarray | None, t: float) -> None:
        if frame.frame == "robot":
            frame = _to_sensor_frame(frame, self.sensor_pose)
        n = len(self._times)
        for name, value in (*frame.joints.items(), *frame.points.items()):
            if name not in SKELETON_JOINTS and name not in POINT_NAMES:
                continue  # the format has no column for it
            rows = self._positions.get(name)
            if rows is None:
                rows = self._positions[name] = [_NAN3] * n  # joint seen for the first time
            v = np.asarray(value, dtype=float)
            rows.append(v.reshape(3).copy() if v.size == 3 else _NAN3)  # a malformed joint counts as untracked
        for rows in self._positions.values():
            if len(rows) == n:
                rows.append(_NAN3)  # untracked in this frame
        self._arm_rows.append(q.copy() if q is not None else _NAN7)
        self._has_arm = self._has_arm or q is not None
        self._times.append(t)

    def stop(self) -> RecordingSummary:
        """Save the recording in progress and return its summary.

        If the name got taken meanwhile (a file copied in), the recording is saved as
        `NAME-2`, `NAME-3`, ... instead: nothing is overwritten.

        Raises:
            ValueError: when not recording, or when no frame was recorded (nothing saved).
            OSError: when the disk refuses the write; the rows are kept (`unsaved`), call
                `stop` again to retry or `discard`.
        """
        with self._lock:
            if self._name is not None:
                if not self._times:
                    self._reset()
                    raise ValueError("no frames were recorded; nothing saved")
                rec = self._build(self._take())
            elif self._pending is not None:
                rec = self._pending
            else:
                raise ValueError("not recording")
            self._pending = None
        try:
            path = self._free_path(rec.name)
            rec.name = path.stem
            write_recording(rec, path)
        except BaseException:
            with self._lock:
                self._pending = rec
            raise
        summary = summary_of(rec, path)
        with self._lock:
            self._last_saved = summary
            self._last_error = None
        return summary

    def stop_in_background(self, on_saved: Callable[[RecordingSummary | None, str | None], None] | None = None) -> str:
        """Stop and save on a writer thread; returns the name it is saved under.

        `on_saved(summary, None)` is called from that thread once the file is written, or
        `on_saved(None, error)` when the write failed (the rows are then kept: `stop` retries).

        Raises:
            ValueError: when not recording, or when no frame was recorded (nothing saved).
        """
        with self._lock:
            if self._name is None:
                raise ValueError("not recording")
            if not self._times:
                self._reset()
                raise ValueError("no frames were recorded; nothing saved")
            take = self._take()  # O(1): the rows are turned into arrays on the writer thread
            path = self._free_path(take.name)
            take.name = path.stem
            self._reserved.add(take.name)

        def write() -> None:
            rec = self._build(take)
            try:
                with self._write_lock:
                    write_recording(rec, path)
            except Exception as err:  # kept for a retry; said once, not raised on a thread nobody joins
                with self._lock:
                    self._reserved.discard(rec.name)
                    self._pending, self._last_error = rec, one_line(err)
                if on_saved is not None:
                    on_saved(None, one_line(err))
                return
            summary = summary_of(rec, path)
            with self._lock:
                self._reserved.discard(rec.name)
                self._last_saved, self._last_error = summary, None
            if on_saved is not None:
                on_saved(summary, None)

        # Not a daemon: an exiting console waits for the file rather than losing it.
        thread = threading.Thread(target=write, name=f"recorder-write-{take.name}", daemon=False)
        self._writers = [t for t in self._writers if t.is_alive()] + [thread]
        thread.start()
        return take.name

    def discard(self) -> None:
        """Drop the recording in progress, or a stopped one that could not be saved (nothing is written)."""
        with self._lock:
            self._reset()
            self._pending = None

    def _reset(self) -> None:
        self._name = None
        self._t0 = None
        self._times = []
        self._positions = {}
        self._arm_rows = []
        self._has_arm = False
        self._full = False

    def _take(self) -> _Take:
        """The recording in progress as its raw rows (no copies), and a fresh start (under the lock)."""
        assert self._name is not None
        take = _Take(
            self._name,
            self._times,
            self._positions,
            self._arm_rows,
            self._has_arm,
            self._giver_hand,
            self._source,
            self.sensor_pose,
        )
        self._reset()
        return take

    def _build(self, take: _Take) -> Recording:
        """The rows as a `Recording` (for 10 minutes ~0.1 s: done off the console loop where it can be)."""
        joints = {k: np.array(v) for k, v in take.positions.items() if k in SKELETON_JOINTS}
        points = {k: np.array(v) for k, v in take.positions.items() if k in POINT_NAMES}
        arm_joints: dict[str, np.ndarray] = {}
        if take.has_arm:
            q = np.array(take.arm_rows)
            arm_joints = {name: q[:, i].copy() for i, name in enumerate(self._joint_names)}
        rec = Recording(take.name, np.array(take.times), "t", joints, points, arm_joints)
        hand = take.giver_hand or (choose_hand(rec) if any(f"{h}_hand" in joints for h in ("right", "left")) else None)
        rec.meta = RecordingMeta(
            sensor_pose=take.sensor_pose,
            arm=self.arm if take.has_arm else None,
            giver_hand=hand,  # type: ignore[arg-type]  # take.giver_hand and choose_hand give 'right', 'left' or None
            extra={"source": take.source, "note": RECORDED_NOTE},
        )
        return rec

    def _free_path(self, name: str) -> Path:
        """The first of NAME, NAME-2, NAME-3, ... with no file and no save in progress."""
        for k in range(1, 1000):
            path = path_inside(self.folder, name if k == 1 else f"{name}-{k}", ".csv")
            if path.stem not in self._reserved and not any(
                p.exists() or p.is_symlink() for p in (path, path.with_suffix(".json"))
            ):
                return path
        raise OSError(f"{self.folder}: no free name for {name!r}")

    # ------------------------------------------------------------------ listing

    def list(self) -> list[RecordingSummary]:
        """Every recording of the folder, sorted by name; unreadable ones carry `error`.

        Hidden files (temporary files of a save in progress or interrupted) are not listed.
        Summaries are cached by file size and modification time.
        """
        if not self.folder.is_dir():
            return []
        out: list[RecordingSummary] = []
        cache: dict[Path, tuple[tuple[int, int, int], RecordingSummary]] = {}
        for path in list_recordings(self.folder):
            try:
                st = path.stat()
                side = path.with_suffix(".json")
                side_mtime = side.stat().st_mtime_ns if side.exists() else 0
                key = (st.st_size, st.st_mtime_ns, side_mtime)
            except OSError as err:  # e.g. a dangling symlink
                out.append(RecordingSummary(path.stem, path, error=one_line(err)))
                continue
            hit = self._cache.get(path)
            summary = hit[1] if hit is not None and hit[0] == key else summarize_recording(path)
            cache[path] = (key, summary)
            out.append(summary)
        self._cache = cache
        return out


@dataclass
class _Take:
    """A stopped recording's raw rows, handed from the recording thread to the writer."""

    name: str
    times: list[float]
    positions: dict[str, list[np.ndarray]]
    arm_rows: list[np.ndarray]
    has_arm: bool
    giver_hand: str | None
    source: str
    sensor_pose: Pose


_NAN3 = np.full(3, np.nan)
_NAN7 = np.full(7, np.nan)


def _to_sensor_frame(frame: Frame, sensor_pose: Pose) -> Frame:
    inv = sensor_pose.inverse()
    return Frame(
        frame.t, {k: inv.apply(v) for k, v in frame.joints.items()}, {k: inv.apply(v) for k, v in frame.points.items()}, "sensor"
    )


__all__ = ["MAX_DURATION_S", "DemonstrationRecorder", "RecordingSummary", "preview_path", "summarize_recording", "summary_of"]
