"""A giver's level of collaboration: per-handover classifiers (learned, thesis prior) and a per-giver Bayesian estimate.

**Per handover.** A scikit-learn logistic regression on the cues of `CLASSIFIER_CUES`
(`estimators.collaboration.cues`), median-imputed (the regularity cues are undefined for a
giver's first handovers) and standardised, gives p_k = P(collaborative | cues of handover k).

**Per giver** (`GiverCollaboration`), a documented Bayesian update: the giver's collaboration
level is a rate theta in [0, 1] (the share of their handovers that look collaborative) with
a Beta(1, 1) prior; each handover is one soft Bernoulli observation with weight p_k:
``alpha += p_k, beta += 1 - p_k``. The estimate is the posterior mean
``alpha / (alpha + beta)`` with its posterior standard deviation
``sqrt(alpha beta / ((alpha + beta)^2 (alpha + beta + 1)))``, which shrinks as handovers
accumulate (from 0.29 with none to about 0.1 after 12). Soft counts rather than summed
log-odds: a session's handovers are not independent evidence (same giver, same table), and
summed log-odds would reach near-certainty after a few handovers of a weak classifier. The
giver counts as collaborative while the mean is above 0.5.

**Thesis prior** (`ThesisPriorClassifier`), the alternative to the learned weights: each of the
thesis' statements (OTP lower, nearer the giver, reactions slower, less regular) is a fixed
log-likelihood ratio of `PRIOR_EFFECT_D` within-subject SDs in the stated direction; only
each cue's centre and within-subject scale are fitted. Against the population centre, or
against the giver's own running baseline (`GiverBaseline`). It feeds the same Beta update.

The classifier can be stored as its training table (`cues_table_csv` / `read_cues_table`)
and refit on load (milliseconds), as DESIGN.md allows for small models; no pickle.
"""

from __future__ import annotations

import csv
import io
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from sklearn.impute import SimpleImputer
from sklearn.linear_model import LogisticRegression
from sklearn.pipeline import Pipeline, make_pipeline
from sklearn.preprocessing import StandardScaler

from estimators.collaboration.cues import CUE_NAMES, HandoverCues, SessionCues

# Every cue but the two that restate another (eye height ~ shoulder height, reach ~ its share).
CLASSIFIER_CUES: tuple[str, ...] = tuple(c for c in CUE_NAMES if c not in ("height_eye_m", "reach_m"))
REGULARIZATION_C = 0.5  # 60-odd training handovers: keep the weights small
PRIOR_ALPHA = 1.0
PRIOR_BETA = 1.0


def cue_matrix(cues: Sequence[HandoverCues], names: Sequence[str] = CLASSIFIER_CUES) -> np.ndarray:
    """Cues as shape (n, len(names)), NaN where undefined."""
    return np.array([c.vector(names) for c in cues], dtype=float).reshape(len(cues), len(names))


class CollaborationClassifier:
    """P(collaborative | one handover's cues), a logistic regression (see the module docstring).

    Args:
        names: the cues used, in order.
        c: inverse regularization strength of the logistic regression.
    """

    def __init__(self, names: Sequence[str] = CLASSIFIER_CUES, c: float = REGULARIZATION_C) -> None:
        self.names = tuple(names)
        self.c = c
        self._pipe: Pipeline | None = None

    def fit(self, x: np.ndarray, y: np.ndarray) -> CollaborationClassifier:
        """Fit on cues x (n, len(names)) and labels y (n,) (1 = collaborative).

        Raises:
            ValueError: without both classes or with mismatched shapes.
        """
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=int)
        if x.ndim != 2 or x.shape[1] != len(self.names) or y.shape != (x.shape[0],):
            raise ValueError(f"fit: expected cues of shape (n, {len(self.names)}) and labels (n,), got {x.shape} and {y.shape}")
        if len(set(y.tolist())) < 2:
            raise ValueError(
                "fit: the training handovers hold only one condition; both collaborative and non-collaborative are needed"
            )
        # keep_empty_features: a cue missing from every training row stays a (constant) column.
        self._pipe = make_pipeline(
            SimpleImputer(strategy="median", keep_empty_features=True),
            StandardScaler(),
            LogisticRegression(C=self.c, max_iter=1000),
        )
        self._pipe.fit(x, y)
        return self

    def fit_sessions(self, sessions: Sequence[SessionCues]) -> CollaborationClassifier:
        """Fit on every handover of the sessions with a known condition."""
        known = [s for s in sessions if s.collaborative is not None]
        x = np.vstack([cue_matrix(s.cues, self.names) for s in known])
        y = np.concatenate([np.full(len(s.cues), int(bool(s.collaborative))) for s in known])
        return self.fit(x, y)

    def probabilities(self, x: np.ndarray) -> np.ndarray:
        """P(collaborative) per row of x (n, len(names)), shape (n,); always finite."""
        if self._pipe is None:
            raise ValueError("probabilities: the classifier is not fitted")
        x = np.asarray(x, dtype=float).reshape(-1, len(self.names))
        x = np.where(np.isfinite(x), x, np.nan)  # inf (a zero-length interval) counts as unknown
        return self._pipe.predict_proba(x)[:, 1]

    def probability(self, cues: HandoverCues) -> float:
        """P(collaborative) of one handover."""
        return float(self.probabilities(cues.vector(self.names)[None, :])[0])

    def weights(self) -> dict[str, float]:
        """Standardised logistic weights per cue (positive: more of it looks collaborative)."""
        if self._pipe is None:
            raise ValueError("weights: the classifier is not fitted")
        coef = self._pipe[-1].coef_[0]
        return {n: float(w) for n, w in zip(self.names, coef)}


@dataclass(frozen=True)
class CollaborationEstimate:
    """A giver's collaboration level after some handovers.

    Attributes:
        probability: posterior mean of the collaboration rate (0.5 before any handover).
        sd: its posterior standard deviation.
        n_handovers: handovers seen.
        last_handover: P(collaborative) of the newest handover alone, or None before any.
    """

    probability: float
    sd: float
    n_handovers: int
    last_handover: float | None = None

    @property
    def collaborative(self) -> bool:
        return self.probability > 0.5

    def label(self) -> str:
        """A short text for the operator, e.g. 'collab 0.72 ± 0.11 (5)'."""
        if self.n_handovers == 0:
            return "collab ? (no handover yet)"
        return f"collab {self.probability:.2f} ± {self.sd:.2f} ({self.n_handovers})"


def beta_estimate(alpha: float, beta: float, n: int, last: float | None = None) -> CollaborationEstimate:
    """The estimate of a Beta(alpha, beta) posterior."""
    total = alpha + beta
    return CollaborationEstimate(alpha / total, math.sqrt(alpha * beta / (total * total * (total + 1.0))), n, last)


@dataclass
class GiverCollaboration:
    """One giver's running estimate (the Beta soft-count update of the module docstring)."""

    alpha: float = PRIOR_ALPHA
    beta: float = PRIOR_BETA
    history: list[float] = field(default_factory=list)  # p_k of every handover, oldest first

    def update(self, p_handover: float) -> CollaborationEstimate:
        """Add one handover's P(collaborative); a non-finite value is ignored."""
        if math.isfinite(p_handover):
            p = min(max(float(p_handover), 0.0), 1.0)
            self.alpha += p
            self.beta += 1.0 - p
            self.history.append(p)
        return self.estimate

    @property
    def estimate(self) -> CollaborationEstimate:
        return beta_estimate(self.alpha, self.beta, len(self.history), self.history[-1] if self.history else None)


def running_estimates(p_handovers: Sequence[float]) -> list[CollaborationEstimate]:
    """The estimate after each of a giver's handovers, oldest first."""
    g = GiverCollaboration()
    return [g.update(p) for p in p_handovers]


# --------------------------------------------------------------------------- the thesis-prior estimator
# The thesis' statements (ch. 8): each names cues and the sign of (collaborative - non-collaborative).
THESIS_PRIOR_STATEMENTS: dict[str, tuple[tuple[str, ...], int]] = {
    "non-collaborative OTP lower": (("height_shoulder_m",), +1),
    "non-collaborative OTP nearer the giver": (("reach_share",), +1),
    "non-collaborative reactions slower": (("duration_s", "pause_s", "interval_s"), -1),
    "non-collaborative less regular": (("duration_sd_s", "interval_cv"), -1),
}
PRIOR_EFFECT_D = 0.5  # the thesis gives directions, no sizes: Cohen's "medium" separation per statement
BASELINE_PRIOR_N = 3.0  # a giver's running baseline starts as this many pseudo-handovers at the population centre
Z_CLIP = 3.0  # one glitchy handover moves the log-odds by at most D * Z_CLIP per statement


class ThesisPriorClassifier:
    """P(collaborative | one handover's cues) with directions and sizes fixed a priori by the thesis.

    Each statement s of `THESIS_PRIOR_STATEMENTS` is an equal-variance Gaussian likelihood ratio
    with separation `PRIOR_EFFECT_D` standard deviations in the stated direction, on the mean
    z-score of its cues: ``log-odds = sum_s sign_s * D * mean_j z_j`` with
    ``z_j = (x_j - centre_j) / scale_j`` (clipped to ±`Z_CLIP`; an undefined cue adds 0).
    Only two numbers per cue come from data (the training subjects): ``scale_j``, the
    within-subject SD (each training subject's mean removed), and the population centre
    ``centre_j``, the midpoint of the collaborative and non-collaborative session means.

    With a giver's own baseline (`baseline` of `probability`, from `GiverBaseline`) the cue is
    measured against it instead of the population centre: ``z_j = (x_j - b_j) / scale_j``.
    """

    def __init__(self, d: float = PRIOR_EFFECT_D) -> None:
        self.d = d
        self.names = tuple(n for cues, _ in THESIS_PRIOR_STATEMENTS.values() for n in cues)
        self.centre: np.ndarray | None = None  # (len(names),)
        self.scale: np.ndarray | None = None  # (len(names),)

    def fit_sessions(self, sessions: Sequence[SessionCues]) -> ThesisPriorClassifier:
        """Fit the centres and scales on the sessions with a known condition (training subjects only).

        Raises:
            ValueError: without both conditions among the sessions.
        """
        known = [s for s in sessions if s.collaborative is not None and s.cues]
        if {bool(s.collaborative) for s in known} != {True, False}:
            raise ValueError(
                "fit: the training sessions hold only one condition; both collaborative and non-collaborative are needed"
            )
        x = {s.name: cue_matrix(s.cues, self.names) for s in known}
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)  # a cue undefined in a whole session (e.g. too short for regularity)
            means = {n: np.nanmean(m, axis=0) for n, m in x.items()}
            centre = 0.5 * (
                np.nanmean([means[s.name] for s in known if s.collaborative], axis=0)
                + np.nanmean([means[s.name] for s in known if not s.collaborative], axis=0)
            )
            residuals = []
            for subject in sorted({s.subject for s in known}):
                rows = np.vstack([x[s.name] for s in known if s.subject == subject])
                residuals.append(rows - np.nanmean(rows, axis=0))
            scale = np.nanstd(np.vstack(residuals), axis=0, ddof=1)
        self.centre = np.where(np.isfinite(centre), centre, 0.0)
        self.scale = np.where(np.isfinite(scale) & (scale > 1e-9), scale, np.inf)  # an unmeasurable cue adds nothing
        return self

    def log_odds(self, cues: HandoverCues, baseline: np.ndarray | None = None) -> float:
        """The log-odds of one handover (see the class docstring); always finite."""
        if self.centre is None or self.scale is None:
            raise ValueError("log_odds: the classifier is not fitted")
        ref = self.centre if baseline is None else np.where(np.isfinite(baseline), baseline, self.centre)
        with np.errstate(invalid="ignore"):  # inf / inf (an unmeasurable cue) is NaN: no evidence
            z = np.clip((cues.vector(self.names) - ref) / self.scale, -Z_CLIP, Z_CLIP)
        total, j = 0.0, 0
        for names, sign in THESIS_PRIOR_STATEMENTS.values():
            zs = z[j : j + len(names)]
            j += len(names)
            zs = zs[np.isfinite(zs)]
            if zs.size:
                total += sign * self.d * float(np.mean(zs))
        return total

    def probability(self, cues: HandoverCues, baseline: np.ndarray | None = None) -> float:
        """P(collaborative) of one handover, against the population centre or the giver's `baseline`."""
        return 1.0 / (1.0 + math.exp(-self.log_odds(cues, baseline)))

    def contributions(self) -> dict[str, float]:
        """Log-odds per within-subject SD of each cue (sign_s * D / number of cues in its statement)."""
        return {n: sign * self.d / len(names) for names, sign in THESIS_PRIOR_STATEMENTS.values() for n in names}


@dataclass
class GiverBaseline:
    """A giver's running cue baseline: `BASELINE_PRIOR_N` pseudo-handovers at the population centre, then their own.

    ``b_j = (N0 * centre_j + sum of the giver's earlier values) / (N0 + their count)``: the
    giver's first handovers set their baseline, and later handovers are judged against it, so
    the estimate moves as their cues drift from how they started.
    """

    centre: np.ndarray  # (k,) the population centre the baseline starts at
    sums: np.ndarray = field(init=False)  # (k,) of the giver's values so far
    counts: np.ndarray = field(init=False)  # (k,) how many of them were defined

    def __post_init__(self) -> None:
        self.centre = np.asarray(self.centre, dtype=float)
        self.sums = np.zeros_like(self.centre)
        self.counts = np.zeros_like(self.centre)

    @property
    def value(self) -> np.ndarray:
        """The baseline, shape (k,)."""
        return (BASELINE_PRIOR_N * self.centre + self.sums) / (BASELINE_PRIOR_N + self.counts)

    def add(self, x: np.ndarray) -> None:
        """Add one handover's cues (k,); NaN entries are skipped."""
        ok = np.isfinite(x)
        self.sums[ok] += x[ok]
        self.counts[ok] += 1.0


# --------------------------------------------------------------------------- the training table
TABLE_COLUMNS = ("session", "subject", "collaborative", "t", *CUE_NAMES)


def cues_table_csv(sessions: Sequence[SessionCues]) -> str:
    """Every handover's cues as CSV text (one row per handover; NaN as empty)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(TABLE_COLUMNS)
    for s in sessions:
        label = "" if s.collaborative is None else int(s.collaborative)
        for c in s.cues:
            w.writerow(
                [s.name, s.subject, label, f"{c.t:.6f}", *("" if math.isnan(v) else f"{v:.6f}" for v in c.vector(CUE_NAMES))]
            )
    return buf.getvalue()


def read_cues_table(path: str | Path) -> list[SessionCues]:
    """Sessions back from `cues_table_csv` text in a file.

    Raises:
        ValueError: naming the file, line and column that is wrong.
    """
    path = Path(path)
    rows = list(csv.reader(path.read_text(encoding="utf-8").splitlines()))
    if not rows or tuple(c.strip() for c in rows[0]) != TABLE_COLUMNS:
        raise ValueError(f"{path}: line 1: expected the header {','.join(TABLE_COLUMNS)}")
    by_session: dict[str, tuple[str, bool | None, list[HandoverCues]]] = {}
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(TABLE_COLUMNS):
            raise ValueError(f"{path}: line {line}: {len(row)} cells, expected {len(TABLE_COLUMNS)}")
        try:
            values = [float(v) if v.strip() else math.nan for v in row[3:]]
        except ValueError:
            raise ValueError(f"{path}: line {line}: expected numbers from column 4 on, got {row[3:]!r}") from None
        label = {"1": True, "0": False, "": None}.get(row[2].strip())
        if row[2].strip() not in ("1", "0", ""):
            raise ValueError(f"{path}: line {line}, column 3 (collaborative): expected 1, 0 or empty, got {row[2]!r}")
        entry = by_session.setdefault(row[0], (row[1], label, []))
        entry[2].append(HandoverCues(*values))
    return [SessionCues(name, subject, label, tuple(cues), 0) for name, (subject, label, cues) in by_session.items()]


__all__ = [
    "CLASSIFIER_CUES",
    "CollaborationClassifier",
    "CollaborationEstimate",
    "GiverBaseline",
    "GiverCollaboration",
    "THESIS_PRIOR_STATEMENTS",
    "ThesisPriorClassifier",
    "beta_estimate",
    "cue_matrix",
    "cues_table_csv",
    "read_cues_table",
    "running_estimates",
]
