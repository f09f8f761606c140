"""Response time (thesis 6.2, Fig. 6.2): handover start -> robot gripper settled at the final OTP.

Leave-one-recording-out: for each recording, giver-frame models and robot-frame models are
trained on the others, and the simulated Baxter arm (`estimators.evaluation.response_time.simulate_response`)
is driven through the held-out recording at its own clock by three strategies:

- **integrated** (proposed): moves at once toward the integrated OTP, re-planning as it changes;
- **baseline** (the thesis' ProMP baseline, robot-frame model): waits until its dynamic OTP is
  trusted to 0.2 m, then follows it;
- **oracle**: knows the final OTP at the start (the arm's own limit).

Reference lines: the human receivers' response time in the thesis' study (1.212 s) and the
giver's own reach time in each recording (onset to the end of the handover by the engine).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from estimators.evaluation.response_time import STRATEGIES, simulate_response
from estimators.evaluation.tables import Summary, Table, summarize
from estimators.io.recordings import Recording
from estimators.learning.training import train_model
from robot.baxter import check_arm
from robot.kinematics import ArmKinematics

HUMAN_RESPONSE_S = 1.212  # thesis 6 (METHOD.md): human receivers, 1.212 +/- 0.051 s
THESIS_RESPONSE_S = {"integrated": 3.105, "baseline": 3.842}
THESIS_PLAN_EXECUTE_S = 2.816  # robot plan + execute time alone (the thesis' dotted line)
Progress = Callable[[str], None]


@dataclass(frozen=True)
class ResponseRow:
    """One recording, one strategy (times in seconds; inf = never settled or never moved)."""

    recording: str
    strategy: str
    response_time: float
    start_delay: float
    reach_duration: float
    clamped: bool


@dataclass(frozen=True)
class ResponseExperiment:
    """All rows, and the recordings where no handover was detected (left out)."""

    rows: tuple[ResponseRow, ...]
    undetected: tuple[str, ...]

    def values(self, strategy: str, field: str = "response_time") -> np.ndarray:
        """`field` of every row of `strategy`, shape (n,)."""
        return np.array([getattr(r, field) for r in self.rows if r.strategy == strategy], dtype=float)

    def summary(self, strategy: str, field: str = "response_time") -> Summary:
        return summarize(self.values(strategy, field))

    def reach_summary(self) -> Summary:
        """The giver's own reach time, one value per recording."""
        return summarize(self.values(STRATEGIES[0], "reach_duration"))

    def table(self) -> Table:
        """Per recording and strategy."""
        rows = tuple(
            (r.recording, r.strategy, r.response_time, r.start_delay, r.reach_duration, int(r.clamped)) for r in self.rows
        )
        return Table(("recording", "strategy", "response_s", "start_delay_s", "giver_reach_s", "target_clamped"), rows)

    def markdown_table(self) -> str:
        """Median [quartiles], mean and count per strategy, with the references."""
        lines = [
            "| strategy | response (s), median [quartiles] | mean (s) | start delay (s), median | never settled | thesis (mean, s) |",
            "|---|---|---|---|---|---|",
        ]
        for strategy in STRATEGIES:
            s = self.summary(strategy)
            v = self.values(strategy)
            finite = v[np.isfinite(v)]
            mean = f"{finite.mean():.3f}" if finite.size else "—"
            delay = self.summary(strategy, "start_delay").median
            thesis = THESIS_RESPONSE_S.get(strategy)
            lines.append(
                f"| {strategy} | {s.median:.3f} [{s.q25:.3f}–{s.q75:.3f}] | {mean} | {delay:.3f} | {int(np.sum(~np.isfinite(v)))} of {v.size} | "
                + (f"{thesis:.3f}" if thesis is not None else "—")
                + " |"
            )
        r = self.reach_summary()
        lines.append(f"| giver's own reach | {r.median:.3f} [{r.q25:.3f}–{r.q75:.3f}] | — | — | — | — |")
        lines.append(f"| human receiver (thesis' study) | {HUMAN_RESPONSE_S:.3f} | — | — | — | {HUMAN_RESPONSE_S:.3f} |")
        return "\n".join(lines)

    def improvement(self) -> float:
        """1 - integrated / baseline median response time (thesis: 19.17 % on means)."""
        a, b = self.summary("integrated").median, self.summary("baseline").median
        return 1.0 - a / b if math.isfinite(a) and math.isfinite(b) and b > 0 else math.nan


def run_response(
    recordings: Sequence[Recording],
    *,
    synthetic_static_rows: int = 150,
    seed: int = 0,
    progress: Progress | None = None,
) -> ResponseExperiment:
    """Leave-one-out response times of the three strategies on `recordings` (at least 3).

    Raises:
        ValueError: on fewer than 3 recordings.
    """
    if len(recordings) < 3:
        raise ValueError(f"{len(recordings)} recordings: leave-one-out needs at least 3")
    report = progress or (lambda line: None)
    rows: list[ResponseRow] = []
    undetected: list[str] = []
    kinematics: dict[str, ArmKinematics] = {}
    for i, held_out in enumerate(recordings):
        report(f"[{i + 1}/{len(recordings)}] {held_out.name}")
        train = [r for j, r in enumerate(recordings) if j != i]
        giver = train_model(train, synthetic_static_rows=synthetic_static_rows, seed=seed, frame_mode="giver")
        robot = train_model(train, synthetic_static_rows=synthetic_static_rows, seed=seed, frame_mode="robot")
        arm = check_arm(giver.dynamic.arm or "right")
        kin = kinematics.setdefault(arm, ArmKinematics(arm))
        results = {}
        for strategy in STRATEGIES:
            results[strategy] = simulate_response(held_out, robot if strategy == "baseline" else giver, strategy, kin)
        if any(r is None for r in results.values()):
            undetected.append(held_out.name)
            continue
        for strategy, r in results.items():
            assert r is not None
            rows.append(ResponseRow(held_out.name, strategy, r.response_time, r.start_delay, r.reach_duration, r.clamped))
    return ResponseExperiment(tuple(rows), tuple(undetected))


__all__ = ["HUMAN_RESPONSE_S", "THESIS_PLAN_EXECUTE_S", "THESIS_RESPONSE_S", "ResponseExperiment", "ResponseRow", "run_response"]
