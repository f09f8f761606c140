"""`handover bench --train-on DIR`: training time and engine latency with a model trained on a
folder of real recordings (e.g. the 163 ipromps handovers), beside the synthetic benchmark.

Issue 13's targets for such a model: training under 30 s, and the engine step with a handover
active at p50 <= 1 ms and p99 <= 3 ms. The engine is stepped through the folder's own
recordings (latency does not depend on whether a recording was trained on), every frame with
`Engine.step`, after one warm-up pass, without reach planning.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from estimators.evaluation.tables import markdown_document, write_text
from estimators.experiments.bench import StageTiming, frame_streams, time_engine
from estimators.io.recordings import read_recordings
from estimators.learning.training import train_model

TARGETS_MS = (1.0, 3.0)  # (p50, p99) of the active step with a model of many recordings (issue 13)
TRAIN_TARGET_S = 30.0
STEP_STAGES = ("engine step, handover active", "engine step, every frame")


@dataclass(frozen=True)
class TrainedOnBench:
    """One folder's measures.

    Attributes:
        folder: the recordings' folder.
        n_recordings: recordings read.
        n_reaches: reaches the model learned from (the rest were skipped, `model.info`).
        read_s: seconds to read the folder.
        train_s: seconds of `train_model` on it.
        steps: the engine step timings, in `STEP_STAGES` order.
        load_average: 1-minute load average before and after.
    """

    folder: Path
    n_recordings: int
    n_reaches: int
    read_s: float
    train_s: float
    steps: tuple[StageTiming, ...]
    load_average: tuple[float, float]

    def step(self, name: str) -> StageTiming:
        return next(s for s in self.steps if s.stage == name)

    def met(self) -> bool:
        return self.step(STEP_STAGES[0]).meets(TARGETS_MS)

    def lines(self) -> list[str]:
        """The measures as Markdown table rows (`| measure | value |`)."""
        rows = [
            f"| recordings read | {self.n_recordings} in {self.read_s:.2f} s |",
            f"| training (`train_model`, {self.n_reaches} reaches) | {self.train_s:.2f} s "
            f"(target < {TRAIN_TARGET_S:g} s: {'met' if self.train_s < TRAIN_TARGET_S else 'NOT met'}) |",
        ]
        for s in self.steps:
            rows.append(
                f"| {s.stage}, p50 / p90 / p99 / max | {s.percentile(50):.3f} / {s.percentile(90):.3f} / "
                f"{s.percentile(99):.3f} / {s.max:.3f} ms ({s.samples_ms.size} frames) |"
            )
        rows.append(
            f"| active step target: p50 <= {TARGETS_MS[0]:g} ms, p99 <= {TARGETS_MS[1]:g} ms | {'met' if self.met() else 'NOT met'} |"
        )
        return rows


def bench_trained_on(
    folder: str | Path, seed: int = 0, repeats: int = 1, progress: Callable[[str], None] | None = None
) -> TrainedOnBench:
    """Read `folder`, train on every recording in it, and step the engine through them."""
    report = progress or (lambda line: None)
    load_before = os.getloadavg()[0]
    folder = Path(folder)
    import sklearn.ensemble  # noqa: F401  # loaded by the first fit only: time training, not the import

    report(f"reading {folder}")
    t0 = time.perf_counter()
    recordings = read_recordings(folder)
    read_s = time.perf_counter() - t0
    report(f"training on {len(recordings)} recordings")
    t0 = time.perf_counter()
    model = train_model(recordings, seed=seed)
    train_s = time.perf_counter() - t0
    report(f"stepping the engine through them x {repeats}")
    timings = time_engine(model, frame_streams(recordings, model), repeats, plan=False)
    steps = tuple(StageTiming(name, timings.get(name, np.zeros(0)), "") for name in STEP_STAGES)
    n_reaches = len(model.info.get("recordings", []))  # type: ignore[arg-type]  # a list by `train_model`
    return TrainedOnBench(folder, len(recordings), n_reaches, read_s, train_s, steps, (load_before, os.getloadavg()[0]))


def write_trained_on(results: list[TrainedOnBench], out: str | Path) -> Path:
    """`bench_trained_on.md` in `out` (which exists: `write_bench` made it)."""
    sections = [(f"Model trained on `{r.folder}`", "\n".join(["| measure | value |", "|---|---|", *r.lines()])) for r in results]
    notes = [
        "One core (OPENBLAS_NUM_THREADS=1), wall-clock; the engine steps every frame of the folder's recordings "
        "(real tracker rates, repeated rows included), without reach planning.",
        *(
            f"`{r.folder.name}`: load average (1 min) {r.load_average[0]:.2f} before, {r.load_average[1]:.2f} after, "
            f"on {os.cpu_count()} cores."
            for r in results
        ),
    ]
    return write_text(
        Path(out) / "bench_trained_on.md",
        markdown_document("Benchmark: training and engine latency with models of real recordings", sections, notes),
    )


__all__ = ["STEP_STAGES", "TARGETS_MS", "TRAIN_TARGET_S", "TrainedOnBench", "bench_trained_on", "write_trained_on"]
