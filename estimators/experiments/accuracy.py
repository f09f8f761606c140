"""Experiment 1 of the thesis (6.1, Fig. 6.1): OTP error against the share of the reach observed.

Leave-one-recording-out (`estimators.evaluation.scoring.leave_one_out`): for each recording, the
models are trained on the others and the engine runs over it as if live; at the moments
10 %, 20 %, ... 90 % of its reach (onset -> arrival) have passed, each estimate's distance to
the recording's final hand position is its error. Estimates compared:

- **baseline**: the thesis' baseline, the dynamic OTP of a ProMP learned in the robot frame
  (`frame_mode="robot"`), no static OTP;
- **static**, **dynamic**, **integrated**: the proposed models in the giver frame;
- **matched_dynamic**, **matched**: the default estimator's dynamic and integrated OTP, and
  **matched_static** the static OTP of that run. The static model is the same in both runs,
  but a handover holds the static OTP of its start, and the two estimators' handovers end (an
  end at rest needs the phase) and start again at different moments: each integrated OTP is
  shown beside the static OTP of its own run;
- floors: the **current hand position** (what a robot that only follows the hand would aim
  at) and the **mean OTP** of the training recordings (a constant guess).

Medians and quartiles are over recordings; an estimate that is not defined yet at a moment
(no handover detected) is left out of that moment's statistics and counted in `n`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from estimators.evaluation.annotated_streams import evaluate_streams
from estimators.evaluation.scoring import FRACTIONS, leave_one_out, scored_recordings
from estimators.evaluation.tables import Cell, Summary, Table, error_summary_table, quartiles_markdown, summarize
from estimators.geometry.frames import recording_in_robot_frame, shoulder_midpoint
from estimators.io.model_folder import HandoverModel
from estimators.io.recordings import Recording
from estimators.learning.reach_segments import before_withdrawal

# Columns of the per-recording table in this order: a new estimate is appended (tools read them).
ESTIMATES = (
    "baseline",
    "static",
    "dynamic",
    "integrated",
    "matched_dynamic",
    "matched",
    "hand",
    "nearest",
    "mean_otp",
    "nearest_robot",
    "matched_static",
)
# Rows of the Markdown tables: each robot-frame variant beside its giver-frame rule, and each
# estimator's static OTP beside its integrated one.
SHOWN = (*ESTIMATES[:5], "matched_static", *ESTIMATES[5:8], "nearest_robot", "mean_otp")
LABELS = {
    "baseline": "baseline (ProMP, robot frame)",
    "static": "static OTP (thesis' estimator's run)",
    "dynamic": "dynamic OTP (thesis' ProMP, giver frame)",
    "integrated": "integrated OTP (thesis' estimator)",
    "matched_dynamic": "dynamic OTP (matched demonstrations)",
    "matched": "integrated OTP (default: matched + evidence gate)",
    "hand": "the hand now",
    "nearest": "nearest demonstration",
    "mean_otp": "mean OTP of the training set",
    "nearest_robot": "nearest demonstration (robot frame)",
    "matched_static": "static OTP (default estimator's run)",
}
# Thesis 6.1: the proposed method is 32.5 % more accurate than the baseline at the start.
THESIS_EARLY_IMPROVEMENT = 0.325
Progress = Callable[[str], None]


@dataclass(frozen=True)
class AccuracyResult:
    """Errors (m) of every estimate, shape (n_recordings, n_fractions) each, NaN where undefined.

    Attributes:
        names: recording names, in row order.
        fractions: shares of the reach observed, in column order.
        errors: estimate name (see `ESTIMATES`) -> errors.
    """

    names: tuple[str, ...]
    fractions: tuple[float, ...]
    errors: dict[str, np.ndarray]
    coverage: dict[str, np.ndarray] | None = None
    detection: tuple[int, int] | None = None
    idle_active: tuple[int, int] | None = None
    under_way: tuple[int, int] | None = None  # detected, or in a handover the engine started earlier (annotated_streams)
    idle_excursion: int | None = None  # idle frames in outward excursions like a handover's (annotated_streams)
    skipped: tuple[str, ...] = ()  # recordings without an observed reach, not scored (scoring.has_observed_reach)

    def coverage_share(self, estimate: str = "integrated") -> float:
        """Share of (recording, fraction) errors inside that integrated OTP's 2-sigma ellipsoid.

        Args:
            estimate: "integrated" or "matched".
        """
        c = None if self.coverage is None else self.coverage.get(estimate)
        if c is None or not np.any(np.isfinite(c)):
            return float("nan")
        return float(np.nanmean(c))

    def summary(self, estimate: str) -> list[Summary]:
        """Median and quartiles over recordings at each fraction."""
        e = self.errors[estimate]
        return [summarize(e[:, j]) for j in range(e.shape[1])]

    def medians(self, estimate: str) -> np.ndarray:
        """Median error at each fraction, shape (n_fractions,)."""
        return np.array([s.median for s in self.summary(estimate)])

    def early_improvement(self) -> float:
        """1 - integrated / baseline median error at the first fraction (thesis: 0.325)."""
        base, ours = self.medians("baseline")[0], self.medians("integrated")[0]
        return float(1.0 - ours / base) if base > 0 else float("nan")

    def table(self) -> Table:
        """Long format: estimate, fraction, median, q25, q75, n."""
        return error_summary_table(self.errors, self.fractions, ESTIMATES)

    def per_recording_table(self) -> Table:
        """One row per recording and fraction, every estimate's error as a column."""
        rows: list[tuple[Cell, ...]] = []
        for i, name in enumerate(self.names):
            for j, f in enumerate(self.fractions):
                rows.append((name, f"{f:.2f}", *(float(self.errors[e][i, j]) for e in ESTIMATES)))
        return Table(("recording", "fraction_observed", *(f"{e}_m" for e in ESTIMATES)), tuple(rows))

    def markdown_table(self) -> str:
        """Medians with quartiles in brackets: one row per estimate, one column per fraction."""
        return quartiles_markdown(self.errors, self.fractions, {e: LABELS[e] for e in SHOWN})

    def headline_table(self) -> str:
        """Medians only (m), the README's table."""
        head = "| estimate | " + " | ".join(f"{round(f * 100)}%" for f in self.fractions) + " |"
        sep = "|---|" + "---|" * len(self.fractions)
        rows = [f"| {LABELS[e]} | " + " | ".join(_median_cell(v) for v in self.medians(e)) + " |" for e in SHOWN]
        return "\n".join([head, sep, *rows])


def _median_cell(v: float) -> str:
    """A median (m) as a table cell; "—" for an estimate the protocol does not define (a shipped
    model's training-set mean OTP)."""
    return f"{v:.3f}" if np.isfinite(v) else "—"


def final_hand_positions(recordings: Sequence[Recording]) -> np.ndarray:
    """Each recording's last tracked position of the handing hand (robot frame), shape (n, 3),
    before it withdraws to the body (`before_withdrawal`).

    The handing hand is the sidecar's `giver_hand`, else the right hand if tracked, else the left.
    """
    out = np.full((len(recordings), 3), np.nan)
    for i, rec in enumerate(recordings):
        positions = recording_in_robot_frame(rec)
        names = [f"{rec.meta.giver_hand}_hand"] if rec.meta.giver_hand else ["right_hand", "left_hand"]
        for name in names:
            hand = positions.get(name)
            if hand is None:
                continue
            hand = before_withdrawal(hand, shoulder_midpoint(positions))
            finite = np.flatnonzero(np.all(np.isfinite(hand), axis=1))
            if finite.size:
                out[i] = hand[finite[-1]]
                break
    return out


def mean_otp_errors(recordings: Sequence[Recording], n_fractions: int, holdout: Sequence[bool] | None = None) -> np.ndarray:
    """Error of the training recordings' mean final hand position, shape (n_tested, n_fractions).

    Leave-one-out, or with `holdout` the unflagged recordings' mean for each flagged one; rows
    for the recordings the other estimates are scored on (`scored_recordings`).
    """
    finals = final_hand_positions(recordings)
    tested, _ = scored_recordings(recordings, holdout)
    out = np.full((len(tested), n_fractions), np.nan)
    for row, i in enumerate(tested):
        others = np.delete(finals, i, axis=0) if holdout is None else finals[[j for j, h in enumerate(holdout) if not h]]
        others = others[np.all(np.isfinite(others), axis=1)]
        if others.size and np.all(np.isfinite(finals[i])):
            out[row] = float(np.linalg.norm(others.mean(axis=0) - finals[i]))
    return out


def run_accuracy(
    recordings: Sequence[Recording],
    *,
    fractions: Sequence[float] = FRACTIONS,
    synthetic_static_rows: int = 150,
    seed: int = 0,
    progress: Progress | None = None,
    holdout: Sequence[bool] | None = None,
    clean: bool = False,
) -> AccuracyResult:
    """Experiment 1 on `recordings` (at least 3, so that every fold trains on 2 or more).

    With `holdout` (one flag per recording), the models are trained once on the unflagged
    recordings and tested on the flagged ones (e.g. one session against another).

    Args:
        fractions: shares of the reach observed, in (0, 1).
        synthetic_static_rows: simulated givers added to each fold's static OTP table.
        seed: seed of the simulated givers and the tree ensembles.
        progress: called with a line of text before each phase of the work.
        clean: the engine reads the test recordings through the console's skeleton cleaner,
            as it reads a live tracker (`estimators.predict.run_engine`).

    Raises:
        ValueError: on fewer than 3 recordings or a fraction outside (0, 1).
    """
    if len(recordings) < 3:
        raise ValueError(f"{len(recordings)} recordings: leave-one-out needs at least 3")
    if not fractions or not all(0.0 < f < 1.0 for f in fractions):
        raise ValueError(f"fractions: expected shares of the reach in (0, 1), got {list(fractions)}")
    report = progress or (lambda line: None)
    how = (
        f"trained on {holdout.count(False)}, tested on {holdout.count(True)}"
        if holdout is not None
        else f"leave-one-out over {len(recordings)}"
    )
    loo = functools.partial(
        leave_one_out,
        fractions=fractions,
        synthetic_static_rows=synthetic_static_rows,
        seed=seed,
        holdout=list(holdout) if holdout is not None else None,
        clean=clean,
    )
    report(f"{how} recordings, giver-frame models, thesis' estimator (static, dynamic, integrated)")
    giver = loo(recordings, frame_mode="giver", estimator="thesis")
    report(f"{how} recordings, giver-frame models, matched estimator")
    matched = loo(recordings, frame_mode="giver", estimator="matched")
    report(f"{how} recordings, robot-frame models (baseline)")
    robot = loo(recordings, frame_mode="robot", estimator="thesis")
    errors = {
        "baseline": robot.errors["dynamic"],
        "static": giver.errors["static"],
        "dynamic": giver.errors["dynamic"],
        "integrated": giver.errors["integrated"],
        "matched_dynamic": matched.errors["dynamic"],
        "matched_static": matched.errors["static"],
        "matched": matched.errors["integrated"],
        "hand": giver.errors["hand"],
        "nearest": giver.errors["nearest"],
        "nearest_robot": giver.errors["nearest_robot"],
        "mean_otp": mean_otp_errors(recordings, len(fractions), holdout),
    }
    return AccuracyResult(
        giver.names,
        tuple(float(f) for f in fractions),
        errors,
        {"integrated": giver.errors["coverage"], "matched": matched.errors["coverage"]},
        skipped=giver.skipped,
    )


def run_stream_accuracy(
    paths: Sequence[Path],
    recordings: Sequence[Recording],
    model: HandoverModel,
    baseline_model: HandoverModel,
    *,
    fractions: Sequence[float] = FRACTIONS,
    progress: Progress | None = None,
    clean: bool = False,
) -> AccuracyResult:
    """Experiment 1 on annotated streams (`estimators.evaluation.annotated_streams`) with a given model.

    Args:
        paths: the streams' CSV paths (their `_otp.csv` tables sit beside them).
        model: the model to test (run with the thesis' and with the matched estimator).
        baseline_model: the thesis' robot-frame model trained on the same recordings as `model`.
        clean: the engine reads the streams through the console's skeleton cleaner.
    """
    report = progress or (lambda line: None)
    report(f"{len(recordings)} annotated streams, thesis' estimator (static, dynamic, integrated)")
    giver = evaluate_streams(paths, recordings, replace(model, estimator="thesis"), fractions, clean)
    report(f"{len(recordings)} annotated streams, matched estimator")
    matched = (
        evaluate_streams(paths, recordings, replace(model, estimator="matched"), fractions, clean)
        if model.dynamic.library is not None
        else None
    )
    report(f"{len(recordings)} annotated streams, robot-frame model (baseline)")
    robot = evaluate_streams(paths, recordings, baseline_model, fractions, clean)
    undefined = np.full_like(giver.errors["hand"], np.nan)
    errors = {
        "baseline": robot.errors["dynamic"],
        "static": giver.errors["static"],
        "dynamic": giver.errors["dynamic"],
        "integrated": giver.errors["integrated"],
        "matched_dynamic": matched.errors["dynamic"] if matched else undefined,
        "matched_static": matched.errors["static"] if matched else undefined,
        "matched": matched.errors["integrated"] if matched else undefined,
        "hand": giver.errors["hand"],
        "nearest": giver.errors["nearest"],
        "nearest_robot": giver.errors["nearest_robot"],
        "mean_otp": undefined,
    }
    coverage = {"integrated": giver.errors["coverage"], "matched": matched.errors["coverage"] if matched else undefined}
    default = matched if matched is not None else giver  # detection as the default estimator runs it
    under_way = default.under_way if default.under_way is not None else default.detected
    return AccuracyResult(
        giver.names,
        tuple(float(f) for f in fractions),
        errors,
        coverage,
        (int(default.detected.sum()), len(default.detected)),
        (default.idle_active, default.idle_frames),
        (int(under_way.sum()), len(under_way)),
        default.idle_excursion,
    )


__all__ = [
    "ESTIMATES",
    "LABELS",
    "SHOWN",
    "THESIS_EARLY_IMPROVEMENT",
    "AccuracyResult",
    "final_hand_positions",
    "mean_otp_errors",
    "run_accuracy",
    "run_stream_accuracy",
]
