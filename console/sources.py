"""Frame sources for the console: a looping replay of a recording, and the simulated giver.

Both yield robot-frame or sensor-frame `Frame`s paced by the console's loop; a source never
blocks and never raises on bad rows (the engine treats untracked joints as missing).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

from estimators.frames import Frame, frames_of
from estimators.recordings import Recording, read_recording
from estimators.synthetic_giver import synthesize_dataset
from robot.transforms import Pose


class LoopingSource:
    """Plays a list of recordings one after another, forever, on a continuous clock.

    Args:
        recordings: what to play (each with its own sensor pose or `sensor_pose`).
        sensor_pose: pose for recordings without one in their sidecar.
        label: what the console shows as the source.
        gap_s: pause between recordings (the giver steps back).
    """

    def __init__(self, recordings: list[Recording], sensor_pose: Pose, label: str, gap_s: float = 1.0) -> None:
        if not recordings:
            raise ValueError(f"{label}: nothing to play")
        self.recordings = recordings
        self.sensor_pose = sensor_pose
        self.label = label
        self.gap_s = gap_s
        self._frames = self._all_frames()

    def _all_frames(self) -> Iterator[Frame]:
        offset = 0.0
        while True:
            for rec in self.recordings:
                frames = list(frames_of(rec, rec.meta.sensor_pose or self.sensor_pose))
                if not frames:
                    continue
                start = frames[0].t
                for f in frames:
                    yield replace(f, t=f.t - start + offset)
                offset += frames[-1].t - start + self.gap_s

    def frames_until(self, t: float) -> list[Frame]:
        """Every frame with time <= t not yet returned (at least the next one)."""
        out = [next(self._frames)]
        while out[-1].t < t:
            out.append(next(self._frames))
        return out


def replay_source(path: str | Path, sensor_pose: Pose) -> LoopingSource:
    rec = read_recording(path)
    return LoopingSource([rec], sensor_pose, f"replay of {Path(path).name}")


def simulated_source(sensor_pose: Pose, seed: int = 0, n_givers: int = 12) -> LoopingSource:
    """Simulated givers at positions A, B, C (labelled synthetic), one handover each."""
    recs = synthesize_dataset(n_givers, seed, robot_demo=False)
    return LoopingSource(recs, sensor_pose, "simulated giver (synthetic)")
