"""Level of collaboration (thesis ch. 8), evaluated leave-one-subject-out on the Kinect study.

For each subject, the per-handover classifier (`estimators.collaboration.estimate`) is fitted on the
other subjects' handovers; each of the held-out subject's sessions is then replayed handover
by handover through the per-giver Bayesian estimate. Reported:

- per-session accuracy after 3, 6 and 12 handovers (a session with fewer distinct handovers
  is judged after its last one), beside chance: always answering the majority condition of
  the sessions (4 of 7 are collaborative);
- ROC AUC of the per-handover probabilities (pooled over all held-out handovers) and of the
  running estimate, beside chance (0.5) and an exact permutation null: the same LOSO run
  with the conditions swapped within every subject that did both (2^3 label
  sets; the true one included);
- per cue, Cohen's d (collaborative minus non-collaborative, pooled SD) over all handovers
  and within each subject that did both conditions, beside the thesis' statements.

Two estimators, the same Beta soft-count update per giver, both leave-one-subject-out:

- *learned*: the logistic regression of `estimators.collaboration.estimate` (weights fitted on the
  training subjects);
- *thesis prior* (`ThesisPriorClassifier`): directions and sizes fixed by the thesis' statements,
  only each cue's centre and within-subject scale fitted on the training subjects. Three
  normalisations: the training subjects' centre (*population*); the giver's own running
  baseline from the session's first handovers (*giver, fresh*: what the console sees of a new
  person); and the giver's baseline carried over from their other session(s) of the study
  (*giver, carried*: judged only on subjects with two sessions; conditions balanced, chance 0.5).

Nothing is chosen on the held-out subject; the prior's constants were fixed before it was run.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from sklearn.metrics import roc_auc_score

from estimators.collaboration.cues import CUE_NAMES, SessionCues
from estimators.collaboration.estimate import (
    CLASSIFIER_CUES,
    CollaborationClassifier,
    CollaborationEstimate,
    GiverBaseline,
    ThesisPriorClassifier,
    cue_matrix,
    running_estimates,
)
from estimators.evaluation.tables import Cell, Table

CHECKPOINTS = (3, 6, 12)
LEARNED = "learned (logistic regression)"
PRIOR_POPULATION = "thesis prior, population centre"
PRIOR_FRESH = "thesis prior, giver baseline (fresh)"
PRIOR_CARRIED = "thesis prior, giver baseline (carried from their other session)"
PRIOR_MODES = (PRIOR_POPULATION, PRIOR_FRESH, PRIOR_CARRIED)
NEGLIGIBLE_D = 0.2  # Cohen's "small" effect: below it the direction is not read as agreeing or not
# The thesis' observations (ch. 8) and the sign of d (collaborative - non-collaborative) they imply.
THESIS_STATEMENTS: dict[str, tuple[str, int]] = {
    "height_shoulder_m": ("non-collaborative OTP lower", +1),
    "height_eye_m": ("non-collaborative OTP lower", +1),
    "reach_m": ("non-collaborative OTP nearer the giver", +1),
    "reach_share": ("non-collaborative OTP nearer the giver", +1),
    "duration_s": ("non-collaborative reactions slower", -1),
    "peak_speed_mps": ("(no statement)", 0),
    "pause_s": ("non-collaborative reactions slower", -1),
    "interval_s": ("non-collaborative reactions slower", -1),
    "duration_sd_s": ("non-collaborative less regular", -1),
    "interval_cv": ("non-collaborative less regular", -1),
}


@dataclass(frozen=True)
class HandoverResult:
    """One held-out handover."""

    session: str
    subject: str
    collaborative: bool
    index: int  # 1-based, within its session
    p_handover: float
    estimate: CollaborationEstimate


@dataclass(frozen=True)
class EffectSize:
    """Cohen's d of one cue (collaborative - non-collaborative)."""

    cue: str
    mean_collaborative: float
    mean_noncollaborative: float
    d_pooled: float
    d_within: dict[str, float]

    @property
    def d_within_mean(self) -> float:
        v = [x for x in self.d_within.values() if math.isfinite(x)]
        return float(np.mean(v)) if v else math.nan


@dataclass(frozen=True)
class CollaborationResult:
    """Everything the evaluation measured."""

    sessions: tuple[SessionCues, ...]
    handovers: tuple[HandoverResult, ...]
    effects: tuple[EffectSize, ...]
    null_aucs: tuple[float, ...]  # per-handover AUC under each label set of the permutation null
    weights: dict[str, float]  # classifier weights fitted on all sessions
    prior: dict[str, tuple[HandoverResult, ...]] = field(default_factory=dict)  # thesis prior, per normalisation (PRIOR_MODES)
    prior_weights: dict[str, float] = field(default_factory=dict)  # log-odds per within-subject SD of each cue
    prior_null_aucs: dict[str, tuple[float, ...]] = field(default_factory=dict)  # the permutation null per prior mode

    def session_names(self) -> list[str]:
        return [s.name for s in self.sessions if s.collaborative is not None]

    def rows_of(self, estimator: str = LEARNED) -> tuple[HandoverResult, ...]:
        """The held-out handovers of one estimator (`LEARNED` or one of `PRIOR_MODES`)."""
        return self.handovers if estimator == LEARNED else self.prior.get(estimator, ())

    def estimate_after(self, session: str, k: int, estimator: str = LEARNED) -> HandoverResult:
        """The held-out result after min(k, n) handovers of `session`."""
        rows = [h for h in self.rows_of(estimator) if h.session == session]
        return rows[min(k, len(rows)) - 1]

    def accuracy_after(self, k: int, estimator: str = LEARNED) -> float:
        """Share of the estimator's judged sessions whose estimate after k handovers names their condition."""
        names = sorted({h.session for h in self.rows_of(estimator)})
        hits = [
            self.estimate_after(n, k, estimator).estimate.collaborative == self.estimate_after(n, k, estimator).collaborative
            for n in names
        ]
        return float(np.mean(hits)) if hits else math.nan

    @property
    def chance_accuracy(self) -> float:
        """Always answering the sessions' majority condition."""
        return self.chance_accuracy_of(LEARNED)

    def chance_accuracy_of(self, estimator: str) -> float:
        """Always answering the majority condition of the sessions this estimator is judged on."""
        labels = [h.collaborative for h in self.rows_of(estimator) if h.index == 1]
        share = float(np.mean(labels)) if labels else math.nan
        return max(share, 1.0 - share)

    def auc_per_handover(self, estimator: str = LEARNED) -> float:
        rows = self.rows_of(estimator)
        return float(roc_auc_score([h.collaborative for h in rows], [h.p_handover for h in rows]))

    def auc_running(self, estimator: str = LEARNED) -> float:
        rows = self.rows_of(estimator)
        return float(roc_auc_score([h.collaborative for h in rows], [h.estimate.probability for h in rows]))

    def null_p_value(self) -> float:
        """Share of the permutation null's label sets with an AUC at least the true one's."""
        true = self.auc_per_handover()
        return float(np.mean([a >= true - 1e-12 for a in self.null_aucs])) if self.null_aucs else math.nan

    # ------------------------------------------------------------------ tables
    def handover_table(self) -> Table:
        cues = {(s.name, i + 1): c for s in self.sessions for i, c in enumerate(s.cues)}
        rows = []
        for h in self.handovers:
            c = cues[(h.session, h.index)]
            rows.append(
                (
                    h.session,
                    h.subject,
                    int(h.collaborative),
                    h.index,
                    c.t,
                    *c.vector(CUE_NAMES),
                    h.p_handover,
                    h.estimate.probability,
                    h.estimate.sd,
                )
            )
        return Table(
            ("session", "subject", "collaborative", "handover", "t", *CUE_NAMES, "p_handover", "estimate", "estimate_sd"),
            tuple(rows),
        )

    def summary_table(self) -> Table:
        rows: list[tuple[Cell, ...]] = [
            (f"session accuracy after {k} handovers", self.accuracy_after(k), self.chance_accuracy) for k in CHECKPOINTS
        ]
        rows.append(("ROC AUC, per handover", self.auc_per_handover(), 0.5))
        rows.append(("ROC AUC, running estimate", self.auc_running(), 0.5))
        rows.append(("permutation null: share of label sets with AUC >= ours", self.null_p_value(), math.nan))
        return Table(("measure", "value", "chance"), tuple(rows))

    def comparison_table(self) -> Table:
        """Every estimator's LOSO measures side by side, each with its chance level."""
        rows: list[tuple[Cell, ...]] = []
        for estimator in (LEARNED, *PRIOR_MODES):
            if not self.rows_of(estimator):
                continue
            n = len({h.session for h in self.rows_of(estimator)})
            for k in CHECKPOINTS:
                rows.append(
                    (
                        estimator,
                        n,
                        f"session accuracy after {k} handovers",
                        self.accuracy_after(k, estimator),
                        self.chance_accuracy_of(estimator),
                    )
                )
            rows.append((estimator, n, "ROC AUC, per handover", self.auc_per_handover(estimator), 0.5))
            rows.append((estimator, n, "ROC AUC, running estimate", self.auc_running(estimator), 0.5))
            null = self.null_aucs if estimator == LEARNED else self.prior_null_aucs.get(estimator, ())
            if null:
                true = self.auc_per_handover(estimator)
                rows.append(
                    (
                        estimator,
                        n,
                        f"permutation null: share of {len(null)} label sets with AUC >= this",
                        float(np.mean([a >= true - 1e-12 for a in null])),
                        math.nan,
                    )
                )
        return Table(("estimator", "sessions judged", "measure", "value", "chance"), tuple(rows))

    def session_cues_table(self) -> Table:
        """Per session: the mean of every cue (the evidence for what separates givers and conditions)."""
        rows = []
        for s in self.sessions:
            if s.collaborative is None:
                continue
            with np.errstate(all="ignore"):
                means = np.nanmean(cue_matrix(s.cues, CUE_NAMES), axis=0)
            rows.append((s.name, "collaborative" if s.collaborative else "non-collaborative", len(s.cues), *means))
        return Table(("session", "condition", "handovers", *CUE_NAMES), tuple(rows))

    def sessions_table(self) -> Table:
        rows = []
        for s in self.sessions:
            if s.collaborative is None:
                continue
            after = [self.estimate_after(s.name, k).estimate for k in CHECKPOINTS]
            rows.append(
                (
                    s.name,
                    "collaborative" if s.collaborative else "non-collaborative",
                    len(s.cues),
                    s.duplicates,
                    *(f"{e.probability:.2f} ± {e.sd:.2f}" for e in after),
                )
            )
        return Table(
            ("session", "condition", "handovers", "duplicate annotations", *(f"after {k}" for k in CHECKPOINTS)), tuple(rows)
        )

    def effects_table(self) -> Table:
        rows = []
        for e in self.effects:
            statement, sign = THESIS_STATEMENTS[e.cue]
            if sign == 0 or not math.isfinite(e.d_pooled):
                agree = "—"
            elif abs(e.d_pooled) < NEGLIGIBLE_D:
                agree = "negligible"
            else:
                agree = "yes" if np.sign(e.d_pooled) == sign else "no"
            rows.append(
                (
                    e.cue,
                    e.mean_collaborative,
                    e.mean_noncollaborative,
                    e.d_pooled,
                    e.d_within_mean,
                    statement,
                    agree,
                    self.weights.get(e.cue, math.nan),
                    self.prior_weights.get(e.cue, math.nan),
                )
            )
        return Table(
            (
                "cue",
                "mean, collaborative",
                "mean, non-collaborative",
                "Cohen's d (pooled)",
                "d within subject (mean)",
                "thesis",
                "same sign",
                "classifier weight",
                "thesis-prior log-odds per SD",
            ),
            tuple(rows),
        )


def cohens_d(a: np.ndarray, b: np.ndarray) -> float:
    """(mean a - mean b) / pooled SD over the finite values; NaN with fewer than 2 in either."""
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    if a.size < 2 or b.size < 2:
        return math.nan
    pooled = math.sqrt(((a.size - 1) * a.var(ddof=1) + (b.size - 1) * b.var(ddof=1)) / (a.size + b.size - 2))
    return float((a.mean() - b.mean()) / pooled) if pooled > 0 else math.nan


def effect_sizes(sessions: Sequence[SessionCues]) -> list[EffectSize]:
    """Cohen's d of every cue, pooled and within each subject with both conditions."""
    known = [s for s in sessions if s.collaborative is not None]
    out = []
    for j, name in enumerate(CUE_NAMES):
        col = {s.name: cue_matrix(s.cues, CUE_NAMES)[:, j] for s in known}
        a = np.concatenate([col[s.name] for s in known if s.collaborative])
        b = np.concatenate([col[s.name] for s in known if not s.collaborative])
        within = {}
        for subject in sorted({s.subject for s in known}):
            mine = [s for s in known if s.subject == subject]
            if {s.collaborative for s in mine} == {True, False}:
                within[subject] = cohens_d(
                    np.concatenate([col[s.name] for s in mine if s.collaborative]),
                    np.concatenate([col[s.name] for s in mine if not s.collaborative]),
                )
        out.append(EffectSize(name, float(np.nanmean(a)), float(np.nanmean(b)), cohens_d(a, b), within))
    return out


def leave_one_subject_out(sessions: Sequence[SessionCues], names: Sequence[str] = CLASSIFIER_CUES) -> list[HandoverResult]:
    """Held-out results of every handover of every session with a known condition.

    Raises:
        ValueError: with fewer than 2 subjects, or when a fold's training set lacks a condition.
    """
    known = [s for s in sessions if s.collaborative is not None]
    subjects = sorted({s.subject for s in known})
    if len(subjects) < 2:
        raise ValueError(f"leave-one-subject-out needs sessions of at least 2 subjects, got {len(subjects)}")
    results: list[HandoverResult] = []
    for subject in subjects:
        train = [s for s in known if s.subject != subject]
        clf = CollaborationClassifier(names).fit_sessions(train)
        for s in (s for s in known if s.subject == subject):
            p = clf.probabilities(cue_matrix(s.cues, names))
            for k, (pk, est) in enumerate(zip(p, running_estimates(p.tolist())), start=1):
                results.append(HandoverResult(s.name, s.subject, bool(s.collaborative), k, float(pk), est))
    return results


def prior_leave_one_subject_out(sessions: Sequence[SessionCues], mode: str) -> list[HandoverResult]:
    """Held-out results of the thesis-prior estimator under one normalisation of `PRIOR_MODES`.

    The centres and scales come from the other subjects. For `PRIOR_CARRIED` the giver's
    baseline first takes in their other sessions (name order) and only subjects with more than
    one session are judged.

    Raises:
        ValueError: with fewer than 2 subjects, or an unknown mode.
    """
    if mode not in PRIOR_MODES:
        raise ValueError(f"prior mode: expected one of {', '.join(PRIOR_MODES)}, got {mode!r}")
    known = [s for s in sessions if s.collaborative is not None]
    subjects = sorted({s.subject for s in known})
    if len(subjects) < 2:
        raise ValueError(f"leave-one-subject-out needs sessions of at least 2 subjects, got {len(subjects)}")
    results: list[HandoverResult] = []
    for subject in subjects:
        clf = ThesisPriorClassifier().fit_sessions([s for s in known if s.subject != subject])
        assert clf.centre is not None
        mine = [s for s in known if s.subject == subject]
        for s in mine:
            others = [o for o in mine if o is not s]
            if mode == PRIOR_CARRIED and not others:
                continue
            baseline = GiverBaseline(clf.centre.copy())
            for o in others if mode == PRIOR_CARRIED else ():
                for c in o.cues:
                    baseline.add(c.vector(clf.names))
            p: list[float] = []
            for c in s.cues:
                p.append(clf.probability(c) if mode == PRIOR_POPULATION else clf.probability(c, baseline.value))
                baseline.add(c.vector(clf.names))
            for k, (pk, est) in enumerate(zip(p, running_estimates(p)), start=1):
                results.append(HandoverResult(s.name, s.subject, bool(s.collaborative), k, float(pk), est))
    return results


def _relabelled(sessions: Sequence[SessionCues], swap: set[str]) -> list[SessionCues]:
    return [
        replace(s, collaborative=(not s.collaborative) if s.subject in swap and s.collaborative is not None else s.collaborative)
        for s in sessions
    ]


def permutation_null(sessions: Sequence[SessionCues], mode: str = LEARNED) -> list[float]:
    """Per-handover LOSO AUC for every within-subject swap of the conditions (the true labels included).

    Args:
        mode: `LEARNED` or one of `PRIOR_MODES` (which estimator is re-run on each label set).
    """
    both = sorted(
        {s.subject for s in sessions if s.collaborative is False} & {s.subject for s in sessions if s.collaborative is True}
    )
    aucs = []
    for r in range(len(both) + 1):
        for swap in itertools.combinations(both, r):
            relabelled = _relabelled(sessions, set(swap))
            try:
                rows = leave_one_subject_out(relabelled) if mode == LEARNED else prior_leave_one_subject_out(relabelled, mode)
            except ValueError:
                continue
            aucs.append(float(roc_auc_score([h.collaborative for h in rows], [h.p_handover for h in rows])))
    return aucs


def run_collaboration(sessions: Sequence[SessionCues]) -> CollaborationResult:
    """The whole evaluation on the sessions of the Kinect study (see the module docstring)."""
    handovers = leave_one_subject_out(sessions)
    weights = CollaborationClassifier().fit_sessions(sessions).weights()
    prior = {mode: tuple(prior_leave_one_subject_out(sessions, mode)) for mode in PRIOR_MODES}
    nulls = {mode: tuple(permutation_null(sessions, mode)) for mode in PRIOR_MODES}
    return CollaborationResult(
        tuple(sessions),
        tuple(handovers),
        tuple(effect_sizes(sessions)),
        tuple(permutation_null(sessions)),
        weights,
        prior,
        ThesisPriorClassifier().contributions(),
        nulls,
    )


__all__ = [
    "CHECKPOINTS",
    "LEARNED",
    "PRIOR_CARRIED",
    "PRIOR_FRESH",
    "PRIOR_MODES",
    "PRIOR_POPULATION",
    "prior_leave_one_subject_out",
    "THESIS_STATEMENTS",
    "CollaborationResult",
    "EffectSize",
    "HandoverResult",
    "cohens_d",
    "effect_sizes",
    "leave_one_subject_out",
    "permutation_null",
    "run_collaboration",
]
