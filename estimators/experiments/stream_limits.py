"""What well-chosen alternatives reach on annotated streams, beside the default engine.

`handover eval accuracy` measures the engine on streams with hand-picked OTPs (the Kinect
study, `estimators.evaluation.annotated_streams`). Where it misses a target, this experiment
asks whether something else, measured on the same streams with the same protocol, meets it.
Every alternative here is given more than the engine has live, so each reads optimistically.
They are measurements of alternatives, not proofs about every possible method:

**Start detection.** A per-frame classifier (scikit-learn's gradient-boosted trees) learns to
tell a reach's first `DETECT_SHARE` (*onset frames*) from *idle* frames, on the hand's position
and its recent motion relative to the giver's shoulders and the receiver, and the head's
orientation where the tracker gives it (`onset_features`). It is trained leave-one-giver-out
(the giver is a stream name's part before its first underscore: `subject01_collaborative` ->
`subject01`) on the labelled frames of the other givers, then scored on every frame of the
held-out giver's streams. For each probability threshold (`onset_frontier`): how many reaches
have a frame over it within their detection window (the engine's detection rule), and what
share of idle frames are over it. That is the most favourable reading of the classifier as a
detector: a start on every frame over the threshold, active on those frames only (the engine,
once started, stays active for the reach). `LimitsResult.idle_bound` is the threshold detecting
`DETECTION_TARGET` of the reaches with the fewest idle frames over it, `detection_bound` the one
keeping `IDLE_TARGET` of idle frames or fewer with the most reaches detected.

**Where the hand stops.** At each share of the reach (the accuracy protocol's moments):

- *minimum jerk*: the minimum-jerk reach that best fits the hand observed since the reach's
  annotated start (a model-free extrapolation, as Meyer zu Borgsen & Wachsmuth 2019 use), its
  start delay and duration free (`minimum_jerk_endpoint`); the protocol's start is given, which
  the engine must find for itself;
- *this session's mean OTP*: the mean of the same stream's other annotated OTPs, a static OTP
  that knows this giver's other handovers of the session (an oracle for the static estimate);
- *a learned gate*: the engine's own three hypotheses at that moment, weighed not by the
  gate's rule but by trees trained on the other givers' annotated moments to predict each
  hypothesis' error (`estimators.evaluation.learned_gate`), leave-one-giver-out.

The default engine's integrated OTP, the hand now and the nearest demonstration are measured
in the same run, with the model given (`evaluate_streams`).

The files (`write_limits`):

| file | content |
|---|---|
| `limits_endpoints.csv` | median [quartiles] error of each estimate at each share of the reach (as `accuracy.csv`) |
| `limits_frontier.csv` | start detection against idle frames at each classifier threshold |
| `limits.md` | the tables above, readable, with the targets beside |
| `limits.png` | the start-detection frontier, the engine's point and the target region |
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from scipy.spatial.transform import Rotation

from estimators.evaluation.annotated_streams import (
    StreamResult,
    StreamView,
    detection_window,
    evaluate_streams,
    idle_frames,
    moment_row,
    otp_table_path,
    stream_view,
)
from estimators.evaluation.learned_gate import learned_gate_errors
from estimators.evaluation.plots import BASELINE, PROPOSED, save_png
from estimators.evaluation.tables import (
    Table,
    check_out_dir,
    error_summary_table,
    markdown_document,
    quartiles_markdown,
    write_text,
)
from estimators.geometry.frames import shoulder_midpoint
from estimators.io.model_folder import HandoverModel
from estimators.io.recordings import Recording, read_otp_table

# Issue 13's targets for the engine's start detection: shares of reaches detected and of idle frames active.
DETECTION_TARGET = 0.9
IDLE_TARGET = 0.1
THRESHOLDS: tuple[float, ...] = tuple(round(0.01 * k, 2) for k in range(1, 100))
# The hand's recent motion enters as its displacement over these spans (s): a reach covers
# 0.3-0.7 m in about a second, a tracker glitch lasts a frame or two.
MOTION_SPANS_S = (0.1, 0.2, 0.5)
HEAD_QUATERNION = ("head_qw", "head_qx", "head_qy", "head_qz")
# The minimum-jerk fit's grid: durations (s) and the start delay's step (s, a 30 Hz frame).
DURATIONS_S = np.linspace(0.3, 3.0, 28)
DELAY_STEP_S = 1.0 / 30.0
MAX_DELAY_STEPS = 90
# The classifier's settings: fixed, not tuned on these streams.
CLASSIFIER_SETTINGS = dict(max_iter=200, learning_rate=0.05, max_leaf_nodes=15, l2_regularization=1.0)


def giver_of(stream_name: str) -> str:
    """The giver of a stream: its name up to the first underscore (the whole name without one)."""
    return stream_name.split("_", 1)[0]


@dataclass(frozen=True)
class StreamFrames:
    """One stream's frames for the start-detection bound.

    Attributes:
        name: the stream's name.
        times: shape (n,), seconds.
        features: shape (n, f), `onset_features`; NaN where a joint is untracked.
        labels: shape (n,): 1 onset frame, 0 idle frame, -1 neither (not trained on).
        idle: shape (n,) bool, idle frames (`annotated_streams.idle_frames`).
        windows: shape (r, 2), each reach's detection window (s).
    """

    name: str
    times: np.ndarray
    features: np.ndarray
    labels: np.ndarray
    idle: np.ndarray
    windows: np.ndarray


def _lagged(times: np.ndarray, values: np.ndarray, span_s: float) -> np.ndarray:
    """values[k] - values[j], j the last row at least `span_s` before row k; shape as values (n, d)."""
    j = np.maximum(np.searchsorted(times, times - span_s, side="right") - 1, 0)
    return values - values[j]


def onset_features(rec: Recording, view: StreamView) -> np.ndarray:
    """Per-frame features, shape (n, 3 + 3 * len(MOTION_SPANS_S) + 2 + 7), from the past only.

    The hand relative to the shoulder midpoint along the giver's axes (toward the receiver at
    the robot's origin, to the side, up), its displacement over each of `MOTION_SPANS_S`, its
    speed over 0.2 s and distance from the shoulders; the head's three axes' components toward
    the receiver and up, and the head ahead of the shoulders (NaN without a head orientation).
    """
    times = view.times
    hand = view.positions[f"{view.hand_name}_hand"]
    shoulders = shoulder_midpoint(view.positions)
    n = len(times)
    if shoulders is None:
        shoulders = np.full((n, 3), np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        toward = -shoulders[:, :2] / np.linalg.norm(shoulders[:, :2], axis=1, keepdims=True)
    side = np.c_[-toward[:, 1], toward[:, 0]]
    rel = hand - shoulders
    body = np.c_[np.sum(rel[:, :2] * toward, axis=1), np.sum(rel[:, :2] * side, axis=1), rel[:, 2]]
    motion = [_lagged(times, body, s) for s in MOTION_SPANS_S]
    speed = np.linalg.norm(_lagged(times, body, 0.2), axis=1) / 0.2
    reach_out = np.linalg.norm(rel, axis=1)
    head = np.full((n, 7), np.nan)
    if all(c in rec.extra_columns for c in HEAD_QUATERNION):
        q = np.stack([rec.extra_columns[c] for c in HEAD_QUATERNION], axis=1)  # w, x, y, z
        ok = np.all(np.isfinite(q), axis=1) & (np.linalg.norm(q, axis=1) > 0.5)
        if ok.any():
            axes = np.einsum("ij,njk->nik", view.pose.rotation, Rotation.from_quat(q[ok][:, [1, 2, 3, 0]]).as_matrix())
            t = toward[ok]
            cols = [np.c_[np.sum(axes[:, :2, c] * t, axis=1), axes[:, 2, c]] for c in range(3)]
            head[ok, :6] = np.hstack(cols)
        head_pos = view.positions.get("head")
        if head_pos is not None:
            head[:, 6] = np.sum((head_pos - shoulders)[:, :2] * toward, axis=1)
    return np.column_stack([body, *motion, speed, reach_out, head])


def stream_frames(rec: Recording, view: StreamView) -> StreamFrames:
    """The stream's features, labels and detection windows (see `StreamFrames`)."""
    times = view.times
    idle = idle_frames(times, view.reaches)
    labels = np.where(idle, 0, -1)
    windows = np.array([detection_window(times, r) for r in view.reaches], dtype=float).reshape(-1, 2)
    for r, (_, late) in zip(view.reaches, windows):
        labels[(times >= times[r.start_row]) & (times <= late)] = 1
    return StreamFrames(rec.name, times, onset_features(rec, view), labels, idle, windows)


def onset_probabilities(streams: Sequence[StreamFrames], seed: int = 0) -> list[np.ndarray]:
    """Each frame's onset probability, shape (n,) per stream, from a classifier trained on the other givers.

    Raises:
        ValueError: with fewer than two givers, or when a fold has no onset or no idle frame to learn from.
    """
    from sklearn.ensemble import HistGradientBoostingClassifier  # imported when the experiment runs

    givers = sorted({giver_of(s.name) for s in streams})
    if len(givers) < 2:
        raise ValueError(f"leave-one-giver-out needs streams of 2 or more givers, got {givers}")
    out: list[np.ndarray | None] = [None] * len(streams)
    for giver in givers:
        train = [s for s in streams if giver_of(s.name) != giver]
        x = np.vstack([s.features[s.labels >= 0] for s in train])
        y = np.concatenate([s.labels[s.labels >= 0] for s in train])
        if not (np.any(y == 1) and np.any(y == 0)):
            raise ValueError(f"without {giver}: the other givers' streams need both onset and idle frames")
        clf = HistGradientBoostingClassifier(class_weight="balanced", random_state=seed, **CLASSIFIER_SETTINGS)
        clf.fit(x, y)
        for k, s in enumerate(streams):
            if giver_of(s.name) == giver:
                out[k] = clf.predict_proba(s.features)[:, 1]
    return [p for p in out if p is not None]


@dataclass(frozen=True)
class FrontierPoint:
    """Start detection from frames over one probability threshold, pooled over the streams."""

    threshold: float
    detected: int
    reaches: int
    idle_over: int
    idle_frames: int
    false_onsets: int  # runs of frames over the threshold that begin on an idle frame

    @property
    def detected_share(self) -> float:
        return self.detected / max(self.reaches, 1)

    @property
    def idle_share(self) -> float:
        return self.idle_over / max(self.idle_frames, 1)


def onset_frontier(
    streams: Sequence[StreamFrames], probabilities: Sequence[np.ndarray], thresholds: Sequence[float] = THRESHOLDS
) -> list[FrontierPoint]:
    """Detection against idle frames over each threshold (see the module docstring)."""
    points = []
    for thr in thresholds:
        detected = reaches = idle_over = idle_total = onsets = 0
        for s, p in zip(streams, probabilities):
            over = p > thr
            for early, late in s.windows:
                reaches += 1
                detected += bool(np.any(over[(s.times >= early) & (s.times <= late)]))
            idle_over += int(np.sum(over & s.idle))
            idle_total += int(np.sum(s.idle))
            begins = over & ~np.r_[False, over[:-1]]
            onsets += int(np.sum(begins & s.idle))
        points.append(FrontierPoint(float(thr), detected, reaches, idle_over, idle_total, onsets))
    return points


def minimum_jerk_profile(tau: np.ndarray) -> np.ndarray:
    """Share of a minimum-jerk reach covered at normalised time tau (clipped to [0, 1]), same shape."""
    s = np.clip(tau, 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def minimum_jerk_endpoint(times: np.ndarray, hand: np.ndarray) -> np.ndarray:
    """Where the minimum-jerk reach fitting the observed hand ends (3,).

    The reach starts at hand[0] (times[0]) after a delay and lasts a duration, both searched on
    a grid (`DELAY_STEP_S`, `DURATIONS_S`) among those not over by the last sample; for each the
    end point is the least-squares fit, and the fit with the smallest residual wins. Rows with
    an untracked hand are left out. The last tracked hand without a fit (too few samples, or no
    motion yet).

    Args:
        times: shape (m,), seconds, from the reach's start.
        hand: shape (m, 3).
    """
    ok = np.all(np.isfinite(hand), axis=1)
    t, h = times[ok] - times[0], hand[ok]
    if len(t) < 3:
        return h[-1] if len(h) else np.full(3, np.nan)
    elapsed = float(t[-1])
    delays = DELAY_STEP_S * np.arange(min(int(elapsed / DELAY_STEP_S) + 1, MAX_DELAY_STEPS))
    delay, duration = (g.ravel() for g in np.meshgrid(delays, DURATIONS_S, indexing="ij"))
    live = delay + duration >= elapsed
    delay, duration = delay[live], duration[live]
    if delay.size == 0:
        return h[-1]
    shape = minimum_jerk_profile((t[None, :] - delay[:, None]) / duration[:, None])  # (g, m)
    d = h - h[0]
    dot = shape @ d  # (g, 3)
    norm = np.sum(shape * shape, axis=1)
    usable = norm > 1e-9
    if not np.any(usable):
        return h[-1]
    residual = np.where(usable, np.sum(d * d) - np.sum(dot * dot, axis=1) / np.where(usable, norm, 1.0), np.inf)
    k = int(np.argmin(residual))
    return h[0] + dot[k] / norm[k]


ALTERNATIVES = ("minimum_jerk", "session_mean_otp")


def endpoint_alternatives(view: StreamView, fractions: Sequence[float]) -> dict[str, np.ndarray]:
    """Errors (m) of the alternatives at each share of each scored reach: name -> shape (r, len(fractions))."""
    hand = view.positions[f"{view.hand_name}_hand"]
    otps = np.array([r.otp for r in view.reaches], dtype=float).reshape(-1, 3)
    errors = {k: np.full((len(view.reaches), len(fractions)), np.nan) for k in ALTERNATIVES}
    for i, r in enumerate(view.reaches):
        others = np.delete(otps, i, axis=0)
        session_mean = others.mean(axis=0) if len(others) else np.full(3, np.nan)
        for j, f in enumerate(fractions):
            row = moment_row(view.times, r, f)
            rows = slice(r.start_row, row + 1)
            errors["minimum_jerk"][i, j] = np.linalg.norm(minimum_jerk_endpoint(view.times[rows], hand[rows]) - r.otp)
            errors["session_mean_otp"][i, j] = np.linalg.norm(session_mean - r.otp)
    return errors


@dataclass(frozen=True)
class LimitsResult:
    """The experiment's results.

    Attributes:
        names: reach labels `stream#k`, shape (r,).
        fractions: shares of the reach.
        errors: estimate -> shape (r, len(fractions)) (m): the default's "integrated", "static",
            "hand", "nearest", the `ALTERNATIVES` and "learned_gate".
        frontier: the start-detection bound at each threshold.
        engine_detected: (detected, reaches) of the default engine.
        engine_idle: (idle frames active, idle frames) of the default engine.
        givers: the givers, in the order held out.
    """

    names: tuple[str, ...]
    fractions: tuple[float, ...]
    errors: dict[str, np.ndarray]
    frontier: list[FrontierPoint]
    engine_detected: tuple[int, int]
    engine_idle: tuple[int, int]
    givers: tuple[str, ...]

    def medians(self, estimate: str) -> np.ndarray:
        """Median error per share, shape (len(fractions),)."""
        return np.nanmedian(self.errors[estimate], axis=0)

    def idle_bound(self) -> FrontierPoint | None:
        """The highest threshold detecting `DETECTION_TARGET` of the reaches (fewest idle frames over it)."""
        meeting = [p for p in self.frontier if p.detected_share >= DETECTION_TARGET]
        return max(meeting, key=lambda p: p.threshold) if meeting else None

    def detection_bound(self) -> FrontierPoint | None:
        """The lowest threshold keeping `IDLE_TARGET` of idle frames or fewer over it (most reaches detected)."""
        meeting = [p for p in self.frontier if p.idle_share <= IDLE_TARGET]
        return min(meeting, key=lambda p: p.threshold) if meeting else None


def run_limits(
    paths: Sequence[Path], recordings: Sequence[Recording], model: HandoverModel, fractions: Sequence[float], seed: int = 0
) -> LimitsResult:
    """The experiment on the annotated streams among `paths` / `recordings` (see the module docstring).

    Raises:
        ValueError: when no recording has an OTP table, or the streams hold fewer than two givers.
    """
    annotated = [(p, r) for p, r in zip(paths, recordings) if otp_table_path(p).is_file()]
    if not annotated:
        raise ValueError("no recording has an OTP table (NAME_otp.csv) beside it")
    givers = sorted({giver_of(r.name) for _, r in annotated})
    if len(givers) < 2:
        raise ValueError(f"leave-one-giver-out needs streams of 2 or more givers (the name before '_'), got {givers}")
    engine = evaluate_streams([p for p, _ in annotated], [r for _, r in annotated], model, fractions)
    views, frames = [], []
    for path, rec in annotated:
        t, xyz = read_otp_table(otp_table_path(path))
        view = stream_view(rec, t, xyz, model)
        views.append(view)
        frames.append(stream_frames(rec, view))
    probabilities = onset_probabilities(frames, seed)
    alternatives = [endpoint_alternatives(v, fractions) for v in views]
    errors = {k: engine.errors[k] for k in ("integrated", "static", "hand", "nearest")}
    errors.update({k: np.vstack([a[k] for a in alternatives]) for k in ALTERNATIVES})
    errors["learned_gate"] = _learned_gate(engine, seed)
    return LimitsResult(
        engine.names,
        tuple(float(f) for f in fractions),
        errors,
        onset_frontier(frames, probabilities),
        (int(engine.detected.sum()), len(engine.detected)),
        (engine.idle_active, engine.idle_frames),
        tuple(givers),
    )


def _learned_gate(engine: StreamResult, seed: int) -> np.ndarray:
    """The learned gate's errors at the engine's scored moments, shape (r, len(fractions))."""
    shape = engine.errors["integrated"].shape
    readings = [g for reach in engine.gates for g in reach]
    otps = np.repeat(engine.otps, shape[1], axis=0)
    givers = [giver_of(name.split("#", 1)[0]) for name in engine.names for _ in range(shape[1])]
    return learned_gate_errors(readings, otps, givers, engine.errors["integrated"].ravel(), seed).reshape(shape)


# --------------------------------------------------------------------------- files

LABELS = {
    "integrated": "integrated OTP (default engine)",
    "static": "its static OTP",
    "hand": "the hand now",
    "nearest": "nearest demonstration",
    "minimum_jerk": "minimum-jerk fit from the annotated start",
    "session_mean_otp": "this session's other OTPs, their mean (oracle static OTP)",
    "learned_gate": "the engine's hypotheses weighed by trees trained on the other givers (learned gate)",
}
# Thresholds shown in the Markdown (the CSV has them all).
SHOWN_THRESHOLDS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)


def endpoints_table(result: LimitsResult) -> Table:
    return error_summary_table(result.errors, result.fractions, tuple(LABELS))


def frontier_table(points: list[FrontierPoint]) -> Table:
    return Table(
        ("threshold", "detected", "reaches", "detected_share", "idle_over", "idle_frames", "idle_share", "false_onsets"),
        tuple(
            (
                f"{p.threshold:.2f}",
                p.detected,
                p.reaches,
                p.detected_share,
                p.idle_over,
                p.idle_frames,
                p.idle_share,
                p.false_onsets,
            )
            for p in points
        ),
    )


def _share(count: int, total: int) -> str:
    return f"{count} of {total} ({100 * count / max(total, 1):.1f}%)"


def _frontier_markdown(result: LimitsResult) -> str:
    (hit, reaches), (active, idle) = result.engine_detected, result.engine_idle
    lines = [
        "| detector | reaches detected within 30% | idle frames active (or over the threshold) | false onsets in idle frames |",
        "|---|---|---|---|",
        f"| default engine | {_share(hit, reaches)} | {_share(active, idle)} | — |",
    ]
    for label, point in (
        (f"classifier, highest threshold detecting ≥ {100 * DETECTION_TARGET:.0f}%", result.idle_bound()),
        (f"classifier, lowest threshold with ≤ {100 * IDLE_TARGET:.0f}% idle", result.detection_bound()),
    ):
        if point is None:
            lines.append(f"| {label} | none | — | — |")
        else:
            lines.append(
                f"| {label} ({point.threshold:.2f}) | {_share(point.detected, point.reaches)} | "
                f"{_share(point.idle_over, point.idle_frames)} | {point.false_onsets} |"
            )
    lines += [
        "",
        "| threshold | " + " | ".join(f"{t:.1f}" for t in SHOWN_THRESHOLDS) + " |",
        "|---|" + "---|" * len(SHOWN_THRESHOLDS),
    ]
    shown = [p for t in SHOWN_THRESHOLDS for p in result.frontier if abs(p.threshold - t) < 1e-9]
    lines.append("| reaches detected | " + " | ".join(f"{100 * p.detected_share:.0f}%" for p in shown) + " |")
    lines.append("| idle frames over it | " + " | ".join(f"{100 * p.idle_share:.1f}%" for p in shown) + " |")
    return "\n".join(lines)


def frontier_figure(result: LimitsResult) -> Figure:
    """Detected share against the idle share, the classifier's thresholds as a curve."""
    fig = Figure(figsize=(6.4, 4.6))
    ax = fig.subplots()
    ax.axvspan(0.0, 100 * IDLE_TARGET, ymin=DETECTION_TARGET, ymax=1.0, color="#2e8b57", alpha=0.15, lw=0, label="the targets")
    x = np.array([100 * p.idle_share for p in result.frontier])
    y = np.array([100 * p.detected_share for p in result.frontier])
    ax.plot(x, y, color=PROPOSED, lw=1.8, marker=".", ms=4, label="per-frame classifier, leave-one-giver-out")
    (hit, reaches), (active, idle) = result.engine_detected, result.engine_idle
    ax.plot([100 * active / max(idle, 1)], [100 * hit / max(reaches, 1)], "o", color=BASELINE, ms=8, label="default engine")
    ax.set_xlim(0.0, 100.0)
    ax.set_ylim(0.0, 100.0)
    ax.set_xlabel("idle frames active / over the threshold (%)")
    ax.set_ylabel("reaches detected within 30% of the reach (%)")
    ax.set_title(f"Start detection on {reaches} annotated reaches")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    return fig


def write_limits(result: LimitsResult, out: str | Path, source: str, seed: int) -> list[Path]:
    """The experiment's files in `out`; returns their paths."""
    folder = check_out_dir(out)
    notes = [
        f"{len(result.names)} annotated reaches from {source}, givers {', '.join(result.givers)}; seed {seed}.",
        "Error: distance (m) from the estimate at that moment of the reach to its annotated OTP (robot frame), median "
        "[quartiles]; the reach and its moments as in `handover eval accuracy` on the same streams.",
        "Each alternative is given more than the engine has live: the minimum-jerk fit is given the reach's annotated start, "
        "the session mean the giver's other annotated OTPs of that session, the classifier and the learned gate labelled frames "
        "of the other givers.",
        "Learned gate: the default engine's three hypotheses (learned, model-free, arriving hand) at each moment, weighed by "
        "gradient-boosted trees that predict each one's error from the gate's live reading (novelty, arrival, hand speed, the "
        "hypotheses' distances), leave-one-giver-out; where no gate weighed, the engine's estimate.",
        "Classifier: scikit-learn's HistGradientBoostingClassifier (balanced classes, fixed settings) on the hand relative to "
        "the shoulders along the giver-receiver axes, its displacement over 0.1 / 0.2 / 0.5 s, its speed, and the head's "
        "orientation; onset frames are each reach's first 30%, idle frames those more than 2 s from every reach.",
        "A frame over the threshold counts as a start; a detector active on those frames only is the most favourable reading. "
        "The engine, once started, stays active for the reach, so its idle share at the same detections is higher.",
    ]
    text = markdown_document(
        "What else reaches the targets on annotated streams",
        [
            ("Where the hand stops: median error (m) [quartiles]", quartiles_markdown(result.errors, result.fractions, LABELS)),
            ("Start detection: detected reaches against idle frames", _frontier_markdown(result)),
        ],
        notes,
    )
    return [
        write_text(folder / "limits_endpoints.csv", endpoints_table(result).to_csv()),
        write_text(folder / "limits_frontier.csv", frontier_table(result.frontier).to_csv()),
        write_text(folder / "limits.md", text),
        save_png(frontier_figure(result), folder / "limits.png"),
    ]


__all__ = [
    "ALTERNATIVES",
    "LABELS",
    "DETECTION_TARGET",
    "IDLE_TARGET",
    "THRESHOLDS",
    "FrontierPoint",
    "LimitsResult",
    "StreamFrames",
    "endpoint_alternatives",
    "endpoints_table",
    "frontier_figure",
    "frontier_table",
    "giver_of",
    "minimum_jerk_endpoint",
    "minimum_jerk_profile",
    "onset_features",
    "onset_frontier",
    "onset_probabilities",
    "run_limits",
    "stream_frames",
    "write_limits",
]
