"""Where the console's frames come from: a replay, the simulated givers, or NI mate over OSC.

Every source has the same small interface (`FrameSource`): `poll(now)` returns the
`BodiesFrame`s that arrived since the last call (never blocks, never raises on bad data),
and each source says which frame its positions are in. The console sends them all down the
same path: skeleton cleaning -> engine -> reach.

- `ReplaySource`: recordings played on their own clock, at a speed, paused, stepped, looped.
- `SimulatedSource` (the default): SYNTHETIC givers at positions A, B and C, one handover each,
  with tracker faults added (`estimators.synthetic.tracker_realism`): jitter, dropped frames, one-frame
  jumps, a bystander, givers arriving and leaving.
- `OscSource`: NI mate's skeleton stream over UDP (`console.sources.osc_listener`).
- `console.sources.multi_source.MultiPersonSource` (`sim-multi`): SYNTHETIC people arriving with
  requests to give or take, for the one-to-many queue.
"""

from __future__ import annotations

import math
import queue
import threading
import traceback
import weakref
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from console.sources.osc_listener import ListenerStats, OscListener
from console.storage.user_folders import missing_file
from estimators.geometry.frames import RECORDED_BODY_ID, BodiesFrame, Frame, frames_of
from estimators.io.recordings import Recording, read_otp_table, read_recording
from estimators.synthetic.synthetic_giver import synthesize_dataset
from estimators.synthetic.tracker_realism import TrackerRealism, realistic_bodies
from robot.transforms import Pose

SPEED_RANGE = (0.1, 4.0)
DEFAULT_OSC_PORT = 7000
SEEK_WARMUP_S = 0.5


class FrameSource(Protocol):
    """What the console reads frames from."""

    label: str
    kind: str  # "replay" | "sim" | "osc"

    def poll(self, now: float) -> list[BodiesFrame]:
        """Frames that arrived up to the console's clock `now` (s), oldest first."""
        ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class PlaybackState:
    """What a replay's controls show.

    Attributes:
        playing: the clock runs.
        speed: playback speed (1 = real time).
        loop: start again after the last recording.
        position_s: time into the playlist (s).
        length_s: the playlist's length (s), gaps included.
        finished: played to the end without looping.
    """

    playing: bool
    speed: float
    loop: bool
    position_s: float
    length_s: float
    finished: bool


class ReplaySource:
    """Recordings played one after another on their own clock (robot-frame bodies, user 1).

    The output clock keeps increasing across loops and restarts, as a live tracker's does, so
    the engine never sees time going backwards.

    Args:
        recordings: what to play (each with its own sensor pose, else `sensor_pose`).
        sensor_pose: pose for recordings without one in their sidecar.
        label: what the console shows as the source.
        gap_s: pause between recordings (the giver steps back; nobody is in view).
        speed: initial playback speed, within SPEED_RANGE.
        loop: start again after the last recording.
    """

    kind = "replay"

    def __init__(
        self,
        recordings: list[Recording],
        sensor_pose: Pose,
        label: str,
        gap_s: float = 1.0,
        speed: float = 1.0,
        loop: bool = True,
        path: Path | None = None,
    ) -> None:
        if not recordings:
            raise ValueError(f"{label}: nothing to play")
        self.label = label
        self.path = path
        self.recordings = recordings
        self.gap_s = gap_s
        self._lock = threading.Lock()
        self._fallback_pose = sensor_pose
        # A one-recording replay carries its sensor pose (the sidecar's, else `sensor_pose`) and
        # giver hand to the session; a playlist maps each recording with its own.
        single = recordings[0] if len(recordings) == 1 else None
        self.sensor_pose: Pose | None = (single.meta.sensor_pose or sensor_pose) if single is not None else None
        self.pose_from_sidecar = single is not None and single.meta.sensor_pose is not None
        self.giver_hand: str | None = single.meta.giver_hand if single is not None else None
        self.skeleton_labels: str | None = getattr(single.meta, "skeleton_labels", None) if single is not None else None
        self._timeline: list[Frame] = []  # playlist time
        self.starts_s: list[float] = []  # playlist time at which each recording starts
        self._build(self.sensor_pose or sensor_pose)
        self.jumps = 0  # seeks and restarts so far: the session resets its engine on a change
        self._speed = check_speed(speed)
        self._loop = loop
        self._playing = True
        self._position = 0.0  # playlist time
        self._next = 0  # index of the next frame to deliver
        self._out_offset = 0.0  # output time = playlist time + this
        self._last_now: float | None = None
        self._finished = False

    def _build(self, sensor_pose: Pose) -> None:
        timeline: list[Frame] = []
        starts: list[float] = []
        offset = 0.0
        for rec in self.recordings:
            frames = list(frames_of(rec, sensor_pose if len(self.recordings) == 1 else rec.meta.sensor_pose or sensor_pose))
            if not frames:
                continue
            start = frames[0].t
            starts.append(offset)
            timeline += [Frame(f.t - start + offset, f.joints, f.points, f.frame) for f in frames]
            offset += frames[-1].t - start + self.gap_s
        if not timeline:
            raise ValueError(f"{self.label}: the recordings have no rows")
        self._timeline, self.starts_s, self.length_s = timeline, starts, offset
        self._times = np.array([f.t for f in timeline])

    def set_sensor_pose(self, pose: Pose) -> None:
        """Map the recording(s) into the robot frame with `pose` from now on (the set-up panel's edit)."""
        with self._lock:
            if len(self.recordings) == 1:
                self.sensor_pose = pose
            self._build(pose)

    @property
    def name(self) -> str:
        """The recording's name (file stem), or the label for a playlist."""
        return self.path.stem if self.path is not None else self.label

    # ------------------------------------------------------------------ controls
    def seek(self, position_s: float) -> None:
        """Jump to `position_s` of the playlist; the frame there is delivered on the next poll (also when paused)."""
        with self._lock:
            if not math.isfinite(position_s):
                raise ValueError(f"time: expected seconds from 0 to {self.length_s:.1f}, got {position_s!r}")
            t = min(max(float(position_s), 0.0), self.length_s)
            # The frames of the SEEK_WARMUP_S before `t` are delivered too: the skeleton cleaner
            # confirms a body over a few frames, so a lone frame would show nobody.
            first = max(0, int(np.searchsorted(self._times, t - SEEK_WARMUP_S, side="left")))
            first = min(first, max(0, int(np.searchsorted(self._times, t, side="right")) - 1))
            # The output clock keeps increasing (a live tracker's never goes back).
            last_out = (self._timeline[self._next - 1].t if self._next else 0.0) + self._out_offset
            self._out_offset = max(self._out_offset, last_out + 0.5 - self._timeline[first].t)
            self._next = first
            self._position = max(t, self._timeline[first].t)
            self._finished = False
            self.jumps += 1

    def playlist_time(self, t_out: float) -> float:
        """The playlist time of an output time `t_out` delivered since the last jump or loop."""
        with self._lock:
            return t_out - self._out_offset

    def play(self) -> None:
        with self._lock:
            if self._finished:
                self._rewind()
            self._playing = True

    def pause(self) -> None:
        with self._lock:
            self._playing = False

    def set_speed(self, speed: float) -> None:
        with self._lock:
            self._speed = check_speed(speed)

    def set_loop(self, loop: bool) -> None:
        with self._lock:
            self._loop = loop

    def step(self) -> None:
        """Paused: deliver the next frame on the next poll."""
        with self._lock:
            self._playing = False
            if self._next < len(self._timeline):
                self._position = self._timeline[self._next].t

    def restart(self) -> None:
        """Play from the start, also when paused or finished (a media player's Restart)."""
        with self._lock:
            self._rewind()
            self._playing = True
            self.jumps += 1

    @property
    def state(self) -> PlaybackState:
        with self._lock:
            return PlaybackState(self._playing, self._speed, self._loop, self._position, self.length_s, self._finished)

    def _rewind(self) -> None:
        self._out_offset += max(self._position, self._timeline[self._next - 1].t if self._next else 0.0) + 1.0
        self._position, self._next, self._finished = 0.0, 0, False

    # ------------------------------------------------------------------ frames
    def poll(self, now: float) -> list[BodiesFrame]:
        with self._lock:
            if self._last_now is not None and self._playing and not self._finished:
                self._position += max(0.0, now - self._last_now) * self._speed
            self._last_now = now
            out: list[BodiesFrame] = []
            while True:
                while self._next < len(self._timeline) and self._timeline[self._next].t <= self._position:
                    f = self._timeline[self._next]
                    out.append(BodiesFrame(f.t + self._out_offset, {RECORDED_BODY_ID: f.joints}, f.frame))
                    self._next += 1
                if self._position < self.length_s:
                    break
                if not self._loop:
                    self._finished, self._playing = True, False
                    break
                self._out_offset += self.length_s
                self._position -= self.length_s
                self._next = 0
            return out

    def close(self) -> None:
        pass


def check_speed(speed: float) -> float:
    """Raise ValueError unless `speed` lies in SPEED_RANGE."""
    lo, hi = SPEED_RANGE
    if not lo <= float(speed) <= hi:
        raise ValueError(f"speed: expected {lo} to {hi} (1 = real time), got {speed!r}")
    return float(speed)


def replay_source(path: str | Path, sensor_pose: Pose, speed: float = 1.0, loop: bool = True) -> ReplaySource:
    """A replay of one recording file, in the frame its sidecar gives (else `sensor_pose`).

    The error names the file if it cannot be read.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(missing_file(path))
    rec = read_recording(path)
    return ReplaySource([rec], rec.meta.sensor_pose or sensor_pose, f"replay of {path.name}", speed=speed, loop=loop, path=path)


def annotated_otp_times(path: Path | None) -> np.ndarray:
    """Times (s from the recording's first row) of the OTPs annotated in `NAME_otp.csv` beside
    the recording `NAME.csv`, shape (k,); empty without such a file.

    Raises:
        RecordingError: for a malformed table (naming it).
    """
    if path is None:
        return np.zeros(0)
    table = path.with_name(f"{path.stem}_otp.csv")
    if not table.is_file():
        return np.zeros(0)
    times, _ = read_otp_table(table)
    return np.asarray(times, dtype=float)


class SimulatedSource:
    """SYNTHETIC givers (positions A, B, C; one handover each) as a paced live tracker stream.

    The givers are generated on a thread of their own (`SIM_BUFFER_FRAMES` ahead), never in
    `poll`: a new round of givers costs ~0.1-0.2 s, and `poll` runs in the console's tick. The
    first frames are ready when the constructor returns; `poll` would wait for the generator
    only under a clock hundreds of times faster than real time.

    Args:
        seed: seed of the givers and of the tracker faults.
        n_givers: givers per round; the round repeats with new seeds.
        realism: the tracker faults added (default `TrackerRealism()`); None-like
            `TrackerRealism` with zero faults gives the noiseless givers.
        gap_s: time between two givers (longer than the realism's new-giver gap).
    """

    kind = "sim"
    label = "simulated givers (synthetic, with tracker faults)"

    def __init__(self, seed: int = 0, n_givers: int = 12, realism: TrackerRealism | None = None, gap_s: float = 3.0) -> None:
        self.seed = seed
        self.n_givers = n_givers
        self.gap_s = gap_s
        self._t0: float | None = None
        self._lock = threading.Lock()
        self._buffer: queue.Queue[BodiesFrame | None] = queue.Queue(maxsize=SIM_BUFFER_FRAMES)
        self._stop = threading.Event()
        stream = realistic_bodies(_simulated_frames(n_givers, seed, gap_s), realism, seed)
        # The thread holds the stream and the buffer, not the source: an unclosed source is still collected.
        threading.Thread(target=_produce, args=(stream, self._buffer, self._stop), name="simulated-givers", daemon=True).start()
        weakref.finalize(self, self._stop.set)
        self._pending: BodiesFrame | None = self._buffer.get()  # the first giver, before the first poll
        self._failed = self._pending is None

    def poll(self, now: float) -> list[BodiesFrame]:
        with self._lock:
            if self._t0 is None:
                self._t0 = now
            t = now - self._t0
            out: list[BodiesFrame] = []
            while not self._failed:
                frame = self._pending if self._pending is not None else self._buffer.get()
                if frame is None:  # the generator failed (it printed why): no more frames
                    self._failed = True
                    break
                if frame.t > t:
                    self._pending = frame
                    return out
                self._pending = None
                out.append(frame)
            return out

    def close(self) -> None:
        self._stop.set()


SIM_BUFFER_FRAMES = 1800  # about a minute of the simulated stream, generated ahead


def _simulated_frames(n_givers: int, seed: int, gap_s: float) -> Iterator[Frame]:
    """The clean SYNTHETIC givers, one after another, rounds of `n_givers` with new seeds, forever."""
    offset, round_ = 0.0, 0
    while True:
        for rec in synthesize_dataset(n_givers, seed + round_, robot_demo=False):
            frames = list(frames_of(rec))
            start = frames[0].t
            for f in frames:
                yield Frame(f.t - start + offset, f.joints, f.points, "robot")
            offset += frames[-1].t - start + gap_s
        round_ += 1


def _produce(stream: Iterator[BodiesFrame], buffer: queue.Queue[BodiesFrame | None], stop: threading.Event) -> None:
    """Fill `buffer` from `stream` until `stop` (the simulated source's generator thread)."""
    try:
        for frame in stream:
            while not stop.is_set():
                try:
                    buffer.put(frame, timeout=0.5)
                    break
                except queue.Full:
                    continue
            if stop.is_set():
                return
    except Exception:
        traceback.print_exc()
        buffer.put(None)


class OscSource:
    """NI mate's skeletons over UDP (sensor frame; times on the console's clock).

    Args:
        host, port: where to listen (127.0.0.1 unless told otherwise).
    """

    kind = "osc"

    def __init__(self, host: str = "127.0.0.1", port: int = DEFAULT_OSC_PORT) -> None:
        self.listener = OscListener(host, port).start()
        self.label = f"NI mate OSC on {host}:{port}"

    @property
    def stats(self) -> ListenerStats:
        return self.listener.stats

    def poll(self, now: float) -> list[BodiesFrame]:
        return self.listener.poll()

    def close(self) -> None:
        self.listener.close()


def parse_osc_spec(spec: str) -> tuple[str, int]:
    """("host", port) from "osc", "osc:PORT" or "osc:HOST:PORT" (ValueError naming the spec)."""
    parts = spec.split(":")
    if parts[0] != "osc" or len(parts) > 3:
        raise ValueError(f"--source {spec!r}: expected osc, osc:PORT or osc:HOST:PORT")
    host = parts[1] if len(parts) == 3 else "127.0.0.1"
    port_text = parts[-1] if len(parts) >= 2 else str(DEFAULT_OSC_PORT)
    if not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise ValueError(f"--source {spec!r}: expected a UDP port 1-65535, got {port_text!r}")
    if not host:
        raise ValueError(f"--source {spec!r}: empty host")
    return host, int(port_text)


def source_from_spec(spec: str, sensor_pose: Pose, seed: int = 0) -> FrameSource:
    """The source a `--source` value names: sim, replay:FILE, osc[:HOST:PORT], ros-tf[:MASTER_URI]."""
    if spec == "sim":
        return SimulatedSource(seed)
    if spec == "sim-multi":
        from console.sources.multi_source import MultiPersonSource

        return MultiPersonSource(seed)
    if spec.startswith("replay:"):
        return replay_source(spec[len("replay:") :], sensor_pose)
    if spec == "osc" or spec.startswith("osc:"):
        host, port = parse_osc_spec(spec)
        try:
            return OscSource(host, port)
        except OSError as err:
            raise ValueError(f"--source {spec}: cannot listen on {host}:{port} ({err.strerror or err})") from err
    if spec == "ros-tf" or spec.startswith("ros-tf:"):
        from console.sources.ros_sources import ros_tf_source  # ROS only when asked for

        return ros_tf_source(spec)
    raise ValueError(f"--source: expected sim, sim-multi, osc[:HOST:PORT], replay:FILE or ros-tf[:MASTER_URI], got {spec!r}")


__all__ = [
    "DEFAULT_OSC_PORT",
    "FrameSource",
    "OscSource",
    "PlaybackState",
    "ReplaySource",
    "SEEK_WARMUP_S",
    "SIM_BUFFER_FRAMES",
    "SPEED_RANGE",
    "SimulatedSource",
    "annotated_otp_times",
    "check_speed",
    "parse_osc_spec",
    "replay_source",
    "source_from_spec",
]
