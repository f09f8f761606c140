"""Training in the background: recordings -> new model -> evaluation -> saved in the model store.

The Training panel starts a `TrainingJob` and polls it (`progress`, `stage`, `done`, `error`,
`result`); the job never raises out of its thread. Stages:

1. read the recordings (a malformed file fails the job with its one-line `RecordingError`);
2. train the new model with `train_model` (the same settings as `handover train`);
3. both models scored by the same protocol on the same recordings, leave-one-out: per
   held-out recording, the new model is retrained on the others, and so is the current model
   when that recording was in its training set (from its own training recordings, found by
   name in `current_sources`); a recording the current model never saw is scored on it as it
   is. The errors are read at 10 / 50 / 80 % of the reach
   (`estimators.evaluation.scoring.errors_at_fractions`). The folds use LOO_SYNTHETIC_STATIC_ROWS
   simulated givers in the static table instead of the saved model's 150: generating them
   dominates a fold's cost (0.55 s vs 0.25 s a fold). The dynamic estimate does not depend on
   them; on the 25 shipped demonstrations the integrated and static medians move by at most
   2.1 cm, so the rows describe the saved model closely but not exactly. A recording that
   cannot be scored for both models is listed in `not_scored` with the reason, and left out
   of both;
4. (nothing: the current model's folds are part of 3);
5. save the new model, with its evaluation in `info["evaluation"]`, via the store.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from console.storage.model_store import ModelEntry, ModelStore
from console.storage.recorder import one_line
from console.storage.user_folders import safe_name
from estimators.evaluation.scoring import KINDS, LooResult, errors_at_fractions
from estimators.geometry.frames import recording_in_robot_frame, shoulder_midpoint
from estimators.io.model_folder import HandoverModel
from estimators.io.recordings import Recording, list_recordings, read_recording
from estimators.learning.demonstrations import MIN_REACH_SAMPLES, choose_hand
from estimators.learning.reach_segments import before_withdrawal, find_reach, new_sample_mask
from estimators.learning.training import train_model

EVAL_FRACTIONS: tuple[float, ...] = (0.1, 0.5, 0.8)
EVAL_KINDS: tuple[str, ...] = ("integrated", "dynamic", "static")
LOO_SYNTHETIC_STATIC_ROWS = 20
# Share of the progress bar per stage (measured cost on the 25 shipped demonstrations).
_READ, _TRAIN, _LOO, _CURRENT = 0.02, 0.07, 0.76, 0.13


@dataclass(frozen=True)
class EvaluationRow:
    """Median OTP error of one estimate of one model over the recordings.

    Attributes:
        model: "new: NAME" or "current: NAME" (both scored leave-one-out, `PROTOCOL`).
        estimate: "integrated", "dynamic" or "static".
        median_error_m: median distance to the final hand position at each of
            `TrainingResult.fractions` of the reach, metres; NaN where never defined.
        n_recordings: recordings where the estimate was defined at least once.
    """

    model: str
    estimate: str
    median_error_m: tuple[float, ...]
    n_recordings: int


@dataclass(frozen=True)
class TrainingResult:
    """What a finished job produced.

    Attributes:
        entry: the saved model in the store.
        fractions: moments of the reach evaluated, e.g. (0.1, 0.5, 0.8).
        new_rows: the new model's leave-one-out rows, one per EVAL_KINDS.
        current_rows: the current model's rows on the same recordings (empty without one).
        new_errors: per-recording errors of the new model (leave-one-out).
        current_errors: per-recording errors of the current model, or None.
        current_in_sample: how many of the recordings the current model was trained on (each
            of them scored by a copy retrained without it).
        n_recordings: recordings read.
        seconds: wall time of the whole job.
        not_scored: (recording, reason) for every recording left out of the comparison.
        skipped: (recording, reason) for every recording the new model could not learn from.
    """

    entry: ModelEntry
    fractions: tuple[float, ...]
    new_rows: tuple[EvaluationRow, ...]
    current_rows: tuple[EvaluationRow, ...]
    new_errors: LooResult
    current_errors: LooResult | None
    current_in_sample: int
    n_recordings: int
    seconds: float
    not_scored: tuple[tuple[str, str], ...] = ()
    skipped: tuple[tuple[str, str], ...] = ()

    @property
    def n_scored(self) -> int:
        return self.n_recordings - len(self.not_scored)

    def protocol(self) -> str:
        """One sentence saying how both models were scored."""
        return (
            f"Both models scored the same way: leave-one-out over the same {self.n_scored} recordings "
            f"(each recording scored by a model that was not trained on it; {self.current_in_sample} were in the current model's "
            "training set, so it was retrained without each of them). Median distance (m) to where the hand stopped."
        )

    def table(self) -> str:
        """Markdown: the protocol, the table of the rows (metres), and what was left out and why."""
        head = "| model | estimate | " + " | ".join(f"{round(f * 100)} % of reach" for f in self.fractions) + " |"
        sep = "|---|---|" + "---|" * len(self.fractions)
        cells = [
            f"| {r.model} | {r.estimate} | " + " | ".join("-" if math.isnan(v) else f"{v:.3f}" for v in r.median_error_m) + " |"
            for r in (*self.new_rows, *self.current_rows)
        ]
        out = [self.protocol(), "", head, sep, *cells]
        if self.skipped:
            out += ["", f"Not learnt from ({len(self.skipped)}): " + "; ".join(f"{n}: {why}" for n, why in self.skipped)]
        if self.not_scored:
            out += ["", f"Not scored ({len(self.not_scored)}): " + "; ".join(f"{n}: {why}" for n, why in self.not_scored)]
        return "\n".join(out)


class JobCancelled(Exception):
    """Raised inside the job's thread to unwind when `cancel()` was called."""


def rows_of(result: LooResult, model: str, kinds: Sequence[str] = EVAL_KINDS) -> tuple[EvaluationRow, ...]:
    """Median rows of an evaluation, one per kind."""
    rows = []
    for kind in kinds:
        defined = int(np.sum(np.any(np.isfinite(result.errors[kind]), axis=1)))
        rows.append(EvaluationRow(model, kind, tuple(float(v) for v in result.median(kind)), defined))
    return tuple(rows)


class TrainingJob:
    """Train, evaluate and save a model on a background thread.

    Args:
        recording_paths: the recordings (CSV, with optional sidecar) to train on.
        name: the new model's name (see `console.storage.user_folders.safe_name`).
        store: where the model is saved.
        current_model: the model in use, evaluated on the same recordings for comparison.
        seed: seed of the simulated givers and of the trees.
        current_sources: folders where the current model's own training recordings are looked
            up by name (to retrain it without a held-out recording).

    Raises:
        ValueError: at once for a bad `name` (everything else is reported through `error`).
    """

    def __init__(
        self,
        recording_paths: Sequence[str | Path],
        name: str,
        store: ModelStore,
        current_model: HandoverModel | None,
        seed: int = 0,
        current_sources: Sequence[Path] = (),
    ) -> None:
        self.recording_paths = [Path(p) for p in recording_paths]
        self.current_sources = [Path(p) for p in current_sources]
        self.name = safe_name(name)
        self.store = store
        self.current_model = current_model
        self.seed = seed
        self._lock = threading.Lock()
        self._cancel = threading.Event()
        self._progress = 0.0
        self._stage = "waiting to start"
        self._done = False
        self._error: str | None = None
        self._result: TrainingResult | None = None
        self._started = False
        self._thread = threading.Thread(target=self._run, name=f"training-{self.name}", daemon=True)

    # ------------------------------------------------------------------ control and state

    def start(self) -> TrainingJob:
        """Start the thread (once); returns the job."""
        with self._lock:
            if self._started:
                raise RuntimeError("this training job was already started")
            self._started = True
        self._thread.start()
        return self

    def cancel(self) -> None:
        """Ask the job to stop at the next check (within one fold, ~0.6 s); nothing is saved."""
        self._cancel.set()

    def wait(self, timeout: float | None = None) -> bool:
        """Wait for the job to finish; True when it has (False at once if it was never started)."""
        if self._thread.is_alive() or self.done:
            self._thread.join(timeout)
        return self.done

    @property
    def progress(self) -> float:
        """0..1; 1.0 only once the model is saved."""
        with self._lock:
            return self._progress

    @property
    def stage(self) -> str:
        """What the job is doing, for the panel (e.g. "leave-one-out 3 / 25")."""
        with self._lock:
            return self._stage

    @property
    def done(self) -> bool:
        """Finished: saved, failed or cancelled."""
        with self._lock:
            return self._done

    @property
    def error(self) -> str | None:
        """One line saying why the job failed ("cancelled" when cancelled), else None."""
        with self._lock:
            return self._error

    @property
    def result(self) -> TrainingResult | None:
        """The result once the job has succeeded, else None."""
        with self._lock:
            return self._result

    def _report(self, fraction: float, stage: str) -> None:
        if self._cancel.is_set():
            raise JobCancelled
        with self._lock:
            self._progress = min(max(fraction, self._progress), 1.0)  # never moves back
            self._stage = stage

    # ------------------------------------------------------------------ the work

    def _run(self) -> None:
        try:
            result = self._work()
        except JobCancelled:
            self._finish(None, "cancelled", "cancelled")
        except Exception as err:  # anything: reported, never raised out of the thread
            message = one_line(err)
            self._finish(None, message, "failed")
        else:
            self._finish(result, None, "done")

    def _finish(self, result: TrainingResult | None, error: str | None, stage: str) -> None:
        with self._lock:
            self._result = result
            self._error = error
            self._stage = stage if error is None or error == "cancelled" else f"failed: {error}"
            if result is not None:
                self._progress = 1.0
            self._done = True

    def _work(self) -> TrainingResult:
        started = time.perf_counter()
        if not self.recording_paths:
            raise ValueError("no recordings selected")
        recordings: list[Recording] = []
        for i, path in enumerate(self.recording_paths):
            self._report(_READ * i / len(self.recording_paths), f"reading {path.name}")
            recordings.append(read_recording(path))  # RecordingError names file, line and column
        n = len(recordings)

        model = train_model(
            recordings,
            name=self.name,
            seed=self.seed,
            progress=lambda f, what: self._report(_READ + _TRAIN * f, f"training: {what}"),  # raises JobCancelled to unwind
        )

        fractions = EVAL_FRACTIONS
        names = tuple(r.name for r in recordings)
        skipped = tuple(
            (r.name, skip_reason(r, model))
            for r in recordings
            if r.name in set(model.info.get("skipped_recordings", []))  # type: ignore[call-overload]  # model.info is free-form; train_model stores skipped_recordings as a list of names
        )
        current = self.current_model
        trained_on = (
            set(current.info.get("recordings", []))
            if current is not None and isinstance(current.info.get("recordings"), list)
            else set()
        )
        own = self._current_training_set(trained_on) if current is not None else None
        in_sample = sum(r.name in trained_on for r in recordings)
        new_errors = {k: np.full((n, len(fractions)), np.nan) for k in KINDS}
        current_errors = {k: np.full((n, len(fractions)), np.nan) for k in KINDS}
        not_scored: list[tuple[str, str]] = []
        base = _READ + _TRAIN
        for i, held_out in enumerate(recordings):
            self._report(base + (_LOO + _CURRENT) * i / n, f"leave-one-out {i + 1} / {n}: {held_out.name}")
            others = [r for j, r in enumerate(recordings) if j != i]
            try:
                fold = train_model(others, synthetic_static_rows=LOO_SYNTHETIC_STATIC_ROWS, seed=self.seed)
                new = errors_at_fractions(held_out, fold, fractions)
            except (ValueError, IndexError, np.linalg.LinAlgError) as err:
                not_scored.append((held_out.name, f"new model: {_fold_reason(held_out, model, err)}"))
                continue
            cur = None
            if current is not None:
                if held_out.name not in trained_on:
                    scorer: HandoverModel | None = current  # it never saw this recording
                elif own is not None:
                    scorer = train_model(
                        [r for r in own if r.name != held_out.name],
                        synthetic_static_rows=LOO_SYNTHETIC_STATIC_ROWS,
                        seed=self.seed,
                        frame_mode=current.frame_mode,
                    )
                else:
                    scorer = None
                    not_scored.append(
                        (
                            held_out.name,
                            "the current model was trained on it, and its other training recordings are not available to retrain it without",
                        )
                    )
                if scorer is None:
                    continue
                try:
                    cur = errors_at_fractions(held_out, scorer, fractions)
                except (ValueError, IndexError, np.linalg.LinAlgError) as err:
                    not_scored.append((held_out.name, f"current model: {_fold_reason(held_out, model, err)}"))
                    continue
            for k, v in new.items():
                new_errors[k][i] = v
            if cur is not None:
                for k, v in cur.items():
                    current_errors[k][i] = v
        new_loo = LooResult(names, fractions, new_errors)
        current_loo = LooResult(names, fractions, current_errors) if current is not None else None
        base = _READ + _TRAIN + _LOO

        self._report(base + _CURRENT, "saving the model")
        new_rows = rows_of(new_loo, f"new: {self.name}")
        current_rows = rows_of(current_loo, f"current: {current.name}") if current_loo is not None and current is not None else ()
        model.info["evaluation"] = {
            "method": "leave-one-out over the training recordings (the current model too, retrained without each recording it was trained on)",
            "not_scored": [list(x) for x in not_scored],
            "fractions": list(fractions),
            "synthetic_static_rows_per_fold": LOO_SYNTHETIC_STATIC_ROWS,
            "median_error_m": {r.estimate: [None if math.isnan(v) else round(v, 5) for v in r.median_error_m] for r in new_rows},
        }
        model.info["trained_in"] = "console"
        # The last chance to cancel: once saving starts the model is kept.
        if self._cancel.is_set():
            raise JobCancelled
        entry = self.store.save(model, self.name)
        return TrainingResult(
            entry,
            fractions,
            new_rows,
            current_rows,
            new_loo,
            current_loo,
            in_sample,
            n,
            time.perf_counter() - started,
            tuple(not_scored),
            skipped,
        )

    def _current_training_set(self, names: set[str]) -> list[Recording] | None:
        """The current model's training recordings, found by name in `current_sources`; None if any is missing."""
        found: dict[str, Path] = {}
        for folder in self.current_sources:
            if folder.is_dir():
                for p in list_recordings(folder):
                    found.setdefault(p.stem, p)
        if not names or not names <= set(found):
            return None
        try:
            return [read_recording(found[n]) for n in sorted(names)]
        except Exception:  # unreadable now: the comparison says so instead of failing the job
            return None


def skip_reason(rec: Recording, model: HandoverModel) -> str:
    """Why training could not learn a reach from `rec` (the checks of `demonstration_from_recording`)."""
    hand = choose_hand(rec)
    positions = recording_in_robot_frame(rec, rec.meta.sensor_pose or model.sensor_pose)
    if f"{hand}_hand" not in positions:
        return "no hand tracked"
    values = before_withdrawal(positions[f"{hand}_hand"], shoulder_midpoint(positions))
    seg = find_reach(values)
    rows = np.arange(seg.onset, seg.arrival + 1)
    fresh = int(np.sum(new_sample_mask(values[rows]) & np.all(np.isfinite(values[rows]), axis=1)))
    if fresh < MIN_REACH_SAMPLES:
        return f"its reach has {fresh} new hand sample{'s' if fresh != 1 else ''} (at least {MIN_REACH_SAMPLES} needed)"
    return "its reach takes no time (hand samples without time between them)"


def _fold_reason(rec: Recording, model: HandoverModel, err: BaseException) -> str:
    """A one-line reason a recording could not be scored."""
    if rec.name in set(model.info.get("skipped_recordings", [])):  # type: ignore[call-overload]  # model.info is free-form; train_model stores skipped_recordings as a list of names
        return f"no usable reach ({skip_reason(rec, model)})"
    return one_line(err)


__all__ = [
    "EVAL_FRACTIONS",
    "EVAL_KINDS",
    "LOO_SYNTHETIC_STATIC_ROWS",
    "EvaluationRow",
    "JobCancelled",
    "TrainingJob",
    "TrainingResult",
    "rows_of",
]
