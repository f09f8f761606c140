"""Files of `handover eval collaboration`: CSV tables, a Markdown report and two PNG figures.

| file | content |
|---|---|
| `collaboration.csv` | accuracy after 3 / 6 / 12 handovers, ROC AUCs, the permutation null, with chance (learned estimator) |
| `collaboration_estimators.csv` | the same measures for the learned and the thesis-prior estimators, each with its chance |
| `collaboration_session_cues.csv` | every session's mean cues (what separates givers and conditions) |
| `collaboration_handovers.csv` | every held-out handover: cues, P(collaborative), running estimate ± SD |
| `collaboration_effects.csv` | Cohen's d per cue beside the thesis' statements |
| `collaboration.md` | the tables above, readable |
| `collaboration.png` | each session's running estimate against the number of handovers, per estimator |
| `collaboration_cues.png` | the cue distributions per condition |
| `collaboration_reach.csv`, `collaboration_reach.md` | the reach policy: SYNTHETIC givers' wait with and without it |
"""

from __future__ import annotations

from pathlib import Path
from typing import cast

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from estimators.collaboration.cues import CUE_NAMES
from estimators.evaluation.plots import BASELINE, PROPOSED, save_png
from estimators.evaluation.tables import Cell, check_out_dir, markdown_document, write_text
from estimators.experiments.collaboration import CHECKPOINTS, LEARNED, PRIOR_CARRIED, PRIOR_POPULATION, CollaborationResult
from estimators.experiments.collaboration_reach import LOWER_M, NEARER_SHARE, SLOWER, PolicyResult

COLLABORATIVE = PROPOSED
NONCOLLABORATIVE = BASELINE
CUE_LABELS = {
    "height_shoulder_m": "OTP height − shoulders (m)",
    "height_eye_m": "OTP height − head (m)",
    "reach_m": "OTP distance from giver (m)",
    "reach_share": "share of giver–receiver distance",
    "duration_s": "reach duration (s)",
    "peak_speed_mps": "peak hand speed (m/s)",
    "pause_s": "rest before the reach (s)",
    "interval_s": "time since last handover (s)",
    "duration_sd_s": "SD of reach duration, last 4 (s)",
    "interval_cv": "CV of interval, last 4",
}


def estimate_figure(result: CollaborationResult) -> Figure:
    """Each held-out session's running estimate (± 1 SD) against the handovers seen: learned, thesis prior (two normalisations)."""
    estimators = [e for e in (LEARNED, PRIOR_POPULATION, PRIOR_CARRIED) if result.rows_of(e)]
    fig = Figure(figsize=(6.2 * len(estimators), 4.8))
    for ax, estimator in zip(np.atleast_1d(fig.subplots(1, len(estimators))), estimators):
        _estimate_axes(ax, result, estimator)
    fig.tight_layout()
    return fig


def _estimate_axes(ax: Axes, result: CollaborationResult, estimator: str) -> None:
    judged = {h.session for h in result.rows_of(estimator)}
    for name in (n for n in result.session_names() if n in judged):
        rows = [h for h in result.rows_of(estimator) if h.session == name]
        k = np.array([h.index for h in rows])
        mean = np.array([h.estimate.probability for h in rows])
        sd = np.array([h.estimate.sd for h in rows])
        color = COLLABORATIVE if rows[0].collaborative else NONCOLLABORATIVE
        ax.fill_between(k, mean - sd, mean + sd, color=color, alpha=0.07, lw=0)
        ax.plot(k, mean, color=color, lw=1.8, marker="o", ms=3, ls="-" if rows[0].collaborative else "--", label=name)
    ax.axhline(0.5, color="#555555", lw=1.0, ls=":", label="decision threshold 0.5")
    for c in CHECKPOINTS:
        ax.axvline(c, color="#bbbbbb", lw=0.8)
    ax.set_xlabel("handovers of the held-out giver seen")
    ax.set_ylabel("P(collaborative), posterior mean ± SD")
    ax.set_title(f"{estimator}\nleave-one-subject-out, AUC per handover {result.auc_per_handover(estimator):.2f}", fontsize=9)
    ax.set_ylim(0.0, 1.0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower left", ncol=2)


def cues_figure(result: CollaborationResult) -> Figure:
    """Box plots of every cue per condition, with Cohen's d in each title."""
    fig = Figure(figsize=(14.0, 5.8))
    axes = fig.subplots(2, 5).ravel()
    table = result.handover_table()
    col = {n: i for i, n in enumerate(table.columns)}
    labels = np.array([r[col["collaborative"]] for r in table.rows], dtype=int)
    d = {e.cue: e.d_pooled for e in result.effects}
    for ax, name in zip(axes, CUE_NAMES):
        values = np.array([r[col[name]] for r in table.rows], dtype=float)
        groups = [values[(labels == 1) & np.isfinite(values)], values[(labels == 0) & np.isfinite(values)]]
        box = ax.boxplot(groups, patch_artist=True, widths=0.55)
        for patch, color in zip(box["boxes"], (COLLABORATIVE, NONCOLLABORATIVE)):
            patch.set_facecolor(color)
            patch.set_alpha(0.5)
        ax.set_xticks([1, 2], [f"collab.\n(n={groups[0].size})", f"non-collab.\n(n={groups[1].size})"], fontsize=8)
        ax.set_title(f"{CUE_LABELS[name]}\nd = {d[name]:+.2f}", fontsize=8.5)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle("Collaboration cues per condition (Kinect study, 4 subjects, real data)", fontsize=11)
    fig.tight_layout()
    return fig


def _number(cell: Cell) -> float:
    """A cue column's cell as a float: `session_cues_table` fills them with per-session means."""
    return float(cast(float, cell))


def _between_givers_note(result: CollaborationResult) -> str:
    """What the per-session cue means show: the slowest collaborative session against the non-collaborative ones."""
    table = result.session_cues_table()
    col = table.columns.index("interval_s")
    collab = [(r[0], _number(r[col])) for r in table.rows if r[1] == "collaborative" and np.isfinite(_number(r[col]))]
    non = [(r[0], _number(r[col])) for r in table.rows if r[1] == "non-collaborative" and np.isfinite(_number(r[col]))]
    text = "Per-session cue means (last table): the differences between givers are as large as those between conditions"
    if collab and non:
        name, slowest = max(collab, key=lambda x: x[1])
        faster = [f"{n} {v:.2f} s" for n, v in non if v <= slowest + 0.05]
        if faster:
            text += f" -- e.g. the mean interval of {name}, {slowest:.2f} s, is as long as or longer than that of " + ", ".join(
                faster
            )
    return text + "; no estimator here generalises reliably from three training subjects."


def write_collaboration(result: CollaborationResult, out: str | Path, source: str) -> list[Path]:
    """The evaluation's files in `out`; returns their paths."""
    folder = check_out_dir(out)
    n_handovers = len(result.handovers)
    dupes = sum(s.duplicates for s in result.sessions)
    notes = [
        f"Data: {len(result.session_names())} sessions of {len({s.subject for s in result.sessions})} subjects from {source} (real Kinect "
        f"tracking); {n_handovers} distinct annotated handovers ({dupes} annotations dropped as the same handover picked twice, within 1 s).",
        "Leave-one-subject-out: the per-handover logistic regression is fitted on the other subjects; the held-out giver's estimate is "
        "the Beta soft-count posterior (prior Beta(1, 1)) after each handover. A session with fewer than 12 distinct handovers is "
        "judged after its last one.",
        f"Chance: always answering the majority condition ({result.chance_accuracy:.3f} of the sessions); AUC 0.5. Permutation null: "
        f"{len(result.null_aucs)} label sets (conditions swapped within subjects 01, 03, 04); per-handover AUCs "
        + ", ".join(f"{a:.3f}" for a in sorted(result.null_aucs))
        + ".",
        "Cohen's d: collaborative minus non-collaborative over all handovers (pooled SD); 'within subject' averages d over the subjects "
        "that did both conditions. 'same sign' compares d with the direction the thesis' statement implies ('negligible': |d| < 0.2).",
        "Thesis prior (estimators/collaboration/estimate.py, ThesisPriorClassifier): per thesis statement (OTP lower; OTP nearer the giver; "
        "reactions slower: reach duration, rest before the reach, interval; less regular: SD of the duration, CV of the interval) a "
        "fixed separation of 0.5 within-subject SD in the stated direction, on the mean z-score of its cues; only each cue's centre "
        "(midpoint of the training conditions) and within-subject SD come from the training subjects of each fold. 'Giver baseline': "
        "the cue is measured against the giver's running mean (3 pseudo-handovers at the population centre, then their own); 'fresh' "
        "starts with the session, 'carried' first takes in the subject's other session (judged on the 6 sessions of subjects 01, 03 "
        "and 04; 3 of each condition, chance 0.5). Its constants were fixed before it was first run and not changed after.",
        _between_givers_note(result),
    ]
    text = markdown_document(
        "Level of collaboration: leave-one-subject-out on the Kinect study",
        [
            ("Accuracy and AUC, with chance", result.summary_table().to_markdown()),
            ("Learned and thesis-prior estimators, each with its chance", result.comparison_table().to_markdown()),
            ("Estimate per session (posterior mean ± SD)", result.sessions_table().to_markdown()),
            ("Which cues carry the signal", result.effects_table().to_markdown()),
            ("Mean cues per session", result.session_cues_table().to_markdown()),
        ],
        notes,
    )
    return [
        write_text(folder / "collaboration.csv", result.summary_table().to_csv()),
        write_text(folder / "collaboration_handovers.csv", result.handover_table().to_csv()),
        write_text(folder / "collaboration_effects.csv", result.effects_table().to_csv()),
        write_text(folder / "collaboration_estimators.csv", result.comparison_table().to_csv()),
        write_text(folder / "collaboration_session_cues.csv", result.session_cues_table().to_csv()),
        write_text(folder / "collaboration.md", text),
        save_png(estimate_figure(result), folder / "collaboration.png"),
        save_png(cues_figure(result), folder / "collaboration_cues.png"),
    ]


def write_reach_policy(result: PolicyResult, out: str | Path, seed: int) -> list[Path]:
    """The reach policy's files in `out` (SYNTHETIC givers); returns their paths."""
    folder = check_out_dir(out)
    n = len({r.giver for r in result.rows})
    notes = [
        f"SYNTHETIC givers: {n} (positions A, B, C; seed {seed}), each as generated (collaborative) and as a SYNTHETIC "
        f"non-collaborative version: OTP {NEARER_SHARE:.2f} of the giver-robot distance nearer the giver, {LOWER_M * 100:.0f} cm lower, "
        f"{SLOWER:.1f}x slower." + (f" No handover detected: {', '.join(result.undetected)}." if result.undetected else ""),
        "Giver's wait: from the hand's arrival at the OTP until the simulated gripper has settled within 5 cm of its target "
        "(response time minus the giver's own reach, at least 0); integrated strategy, shipped model.",
        f"Policy on, non-collaborative giver: median wait {result.median_change('non-collaborative'):+.3f} s. Misjudging a collaborative "
        f"giver as non-collaborative changes their median wait by {result.median_change('collaborative', 'policy on, estimate wrong'):+.3f} s "
        "(the faster pace shortens anyone's wait; what it costs -- a robot that comes closer and sooner than a willing giver "
        "expects -- is not measured here).",
    ]
    text = markdown_document(
        "Collaboration reach policy: the giver's wait with and without it (SYNTHETIC givers)",
        [("Giver's wait (s)", result.summary_table().to_markdown())],
        notes,
    )
    return [
        write_text(folder / "collaboration_reach.csv", result.table().to_csv()),
        write_text(folder / "collaboration_reach.md", text),
    ]


__all__ = ["cues_figure", "estimate_figure", "write_collaboration", "write_reach_policy"]
