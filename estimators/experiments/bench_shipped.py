"""`handover bench`: the engine step with the shipped model, on the shipped recordings.

Issue 13's speed target for the model the console runs on its defaults (`static/default_model`)
is an active step of p50 <= 0.5 ms and p99 <= 2 ms. The synthetic benchmark (`bench`) times a
16-channel model on synthetic givers; this one times the shipped model itself on two kinds of
real input:

- the **shipped demonstrations** (the reaches it was taught: the learned estimate decides);
- the **shipped Kinect study streams** (the thesis' Kinect study, 30 Hz, every frame a new
  sample, motion unlike the taught reaches: the evidence gate's model-free path and the
  covariance caps run on every frame).

Each set is stepped `passes` times after one warm-up pass, every frame with `Engine.step`,
without reach planning, the two sets' passes taking turns (a slow spell of the shared VM, which
lasts seconds to minutes, then seldom covers every pass of one set). Counted are the active
steps (after a handover's first frame) of frames that bring a new tracker sample: the
demonstrations repeat each hand sample over 17 rows on average (their arm joints are logged
faster), and a repeated row costs about a sixth of a new one. Beside the usual percentiles of
every such call, it reports the per-frame minimum over the passes: the engine is
deterministic, so the same frames are counted in every pass, and the fastest of a frame's
passes is its cost with the least interference from other processes (the shared 2-core VM's
speed swings up to 2x within minutes; `timeit` reports minima for the same reason).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from estimators.evaluation.tables import markdown_document, write_text
from estimators.experiments.bench import TARGETS_MS, StageTiming, frame_streams, recording_engine
from estimators.geometry.frames import Frame
from estimators.geometry.sensor_pose import STATIC_DIR
from estimators.io.model_folder import DEFAULT_MODEL_DIR, HandoverModel, load_model
from estimators.io.recordings import Recording, read_recordings

ACTIVE = "engine step, handover active"
SHIPPED_SETS = (
    ("shipped demonstrations", STATIC_DIR / "demonstrations"),
    ("shipped Kinect study streams", STATIC_DIR / "kinect_study"),
)


def _sample(frame: Frame) -> list[list[float]]:
    """The frame's tracked positions, to tell a new tracker sample from a repeated row."""
    return [np.asarray(v, dtype=float).tolist() for v in (*frame.joints.values(), *frame.points.values())]


def time_new_samples(model: HandoverModel, streams: list[tuple[Recording, list[Frame]]]) -> np.ndarray:
    """One pass: milliseconds of the active steps (after a handover's first frame) of frames with a new sample, shape (n,)."""
    samples: list[float] = []
    for rec, frames in streams:
        engine = recording_engine(model, rec)
        last: list[list[float]] | None = None
        for frame in frames:
            t0 = time.perf_counter()
            e = engine.step(frame)
            ms = (time.perf_counter() - t0) * 1e3
            sample = _sample(frame)
            if e.active and not e.started and sample != last:
                samples.append(ms)
            last = sample
    return np.asarray(samples, dtype=float)


def per_frame_minimum(samples_ms: np.ndarray, passes: int) -> np.ndarray:
    """The fastest of each frame's passes, shape (n,), from `passes` passes in order, shape (passes * n,).

    Raises:
        ValueError: when the samples do not split into `passes` equal passes.
    """
    samples = np.asarray(samples_ms, dtype=float)
    if passes < 1 or samples.size % passes:
        raise ValueError(f"samples_ms: expected {passes} passes of equal length, got {samples.size} samples")
    return samples.reshape(passes, -1).min(axis=0)


@dataclass(frozen=True)
class ShippedBench:
    """One set's measures.

    Attributes:
        name: which shipped recordings.
        folder: their folder.
        n_recordings: recordings stepped.
        passes: passes timed (after one warm-up).
        active: every active call of every pass (ms).
        fastest: the per-frame minimum over the passes (ms), one per active frame.
        load_average: 1-minute load average before and after all the sets' passes.
    """

    name: str
    folder: Path
    n_recordings: int
    passes: int
    active: StageTiming
    fastest: StageTiming
    load_average: tuple[float, float]

    def lines(self) -> list[str]:
        """The measures as Markdown table rows (`| measure | value |`)."""
        p50, p99 = TARGETS_MS[ACTIVE]
        rows = []
        for label, s in (("every pass", self.active), (f"fastest of {self.passes} passes per frame", self.fastest)):
            rows.append(
                f"| {ACTIVE}, {label}: p50 / p90 / p99 / max | {s.percentile(50):.3f} / {s.percentile(90):.3f} / "
                f"{s.percentile(99):.3f} / {s.max:.3f} ms ({s.samples_ms.size} calls) |"
            )
        rows.append(
            f"| target p50 <= {p50:g} ms, p99 <= {p99:g} ms | every pass {'met' if self.active.meets(TARGETS_MS[ACTIVE]) else 'NOT met'}; "
            f"fastest per frame {'met' if self.fastest.meets(TARGETS_MS[ACTIVE]) else 'NOT met'} |"
        )
        return rows


def bench_shipped(
    passes: int = 3, model_dir: str | Path = DEFAULT_MODEL_DIR, progress: Callable[[str], None] | None = None
) -> list[ShippedBench]:
    """Time the shipped model's active step on each of `SHIPPED_SETS`, the sets' passes interleaved."""
    report = progress or (lambda line: None)
    model = load_model(model_dir)
    load_before = os.getloadavg()[0]
    sets = [(name, folder, read_recordings(folder)) for name, folder in SHIPPED_SETS]
    streams = [frame_streams(recordings, model) for _, _, recordings in sets]
    runs: list[list[np.ndarray]] = [[] for _ in sets]
    for rep in range(passes + 1):  # the first is a warm-up
        report(f"stepping the shipped model through the shipped recordings: pass {rep} of {passes}")
        for k, set_streams in enumerate(streams):
            ms = time_new_samples(model, set_streams)
            if rep:
                runs[k].append(ms)
    load = (load_before, os.getloadavg()[0])
    out = []
    for (name, folder, recordings), passes_ms in zip(sets, runs):
        samples = np.concatenate(passes_ms)
        active = StageTiming(ACTIVE, samples, "every pass")
        fastest = StageTiming(ACTIVE, per_frame_minimum(samples, passes), f"fastest of {passes} passes per frame")
        out.append(ShippedBench(name, folder, len(recordings), passes, active, fastest, load))
    return out


def write_shipped(results: list[ShippedBench], out: str | Path) -> Path:
    """`bench_shipped.md` in `out` (which exists: `write_bench` made it)."""
    sections = [
        (
            f"{r.name} (`{r.folder.name}`, {r.n_recordings} recordings)",
            "\n".join(["| measure | value |", "|---|---|", *r.lines()]),
        )
        for r in results
    ]
    notes = [
        "The shipped model (`static/default_model`, what `handover console` runs on its defaults); one core "
        "(OPENBLAS_NUM_THREADS=1), wall-clock, every frame of each recording with `Engine.step`, without reach planning. "
        "Counted: the active steps after a handover's first frame (as in bench.md) of frames with a new tracker sample "
        "(a repeated row costs about a sixth of a new one).",
        "The per-frame minimum is the cost of a frame with the least interference from other processes: every pass "
        "steps the same frames, and the engine is deterministic.",
        *(
            f"Load average (1 min) {r.load_average[0]:.2f} before, {r.load_average[1]:.2f} after, on {os.cpu_count()} cores."
            for r in results[:1]
        ),
    ]
    return write_text(
        Path(out) / "bench_shipped.md", markdown_document("Benchmark: the engine step with the shipped model", sections, notes)
    )


__all__ = ["SHIPPED_SETS", "ShippedBench", "bench_shipped", "per_frame_minimum", "time_new_samples", "write_shipped"]
