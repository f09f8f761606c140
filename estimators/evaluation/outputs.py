"""Write each experiment's CSV, Markdown and PNG into an output folder.

| experiment | files |
|---|---|
| accuracy (Exp. 1, Fig. 6.1) | `accuracy.csv` (medians / quartiles), `accuracy_per_recording.csv`, `accuracy.md`, `accuracy.png` |
| generalization (Exp. 2, Fig. 6.3) | `generalization.csv`, `generalization.md`, `generalization.png` |
| response time (Fig. 6.2) | `response.csv` (per recording), `response.md`, `response.png` |
"""

from __future__ import annotations

import platform
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from estimators.evaluation.plots import accuracy_figure, generalization_figure, response_figure, save_png
from estimators.evaluation.tables import check_out_dir, markdown_document, write_text
from estimators.experiments.accuracy import THESIS_EARLY_IMPROVEMENT, AccuracyResult
from estimators.experiments.generalization import POSITION_ANGLES_DEG, THESIS_ERRORS_M, GeneralizationResult
from estimators.experiments.response import HUMAN_RESPONSE_S, THESIS_PLAN_EXECUTE_S, THESIS_RESPONSE_S, ResponseExperiment


def skipped_note(skipped: tuple[str, ...]) -> str:
    """The line naming the recordings an evaluation could not score (`scoring.has_observed_reach`)."""
    return (
        f"Not scored: {len(skipped)} recording(s) whose reach was not observed (fewer than 3 new hand samples between its "
        f"onset and arrival: it happened during a tracking dropout, or the skeleton froze), so every share of it is the "
        f"same row; training skips them too: {', '.join(skipped)}."
    )


def environment_note() -> str:
    """The line naming what the numbers were computed with.

    The static OTP's trees split between neighbouring feature values, so a last-digit difference
    in the simulated givers' features (another machine's floating point) moves a split, and a
    median by a few millimetres: the shipped tables were one machine's, this line says which.
    """
    names = ("handover-console", "numpy", "scipy", "scikit-learn")
    versions = []
    for name in names:
        try:
            versions.append(f"{name} {version(name)}")
        except PackageNotFoundError:
            versions.append(f"{name} (not installed as a package)")
    return f"Computed with Python {platform.python_version()}, {', '.join(versions)}, on {platform.machine()} ({_processor()})."


def _processor() -> str:
    """The CPU's model name (Linux reports it only in /proc/cpuinfo), else what `platform` knows."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as info:
            for line in info:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "processor not reported"


def write_accuracy(
    result: AccuracyResult, out: str | Path, source: str, seed: int, protocol: str = "leave-one-recording-out"
) -> list[Path]:
    """Experiment 1's files in `out`; returns their paths."""
    folder = check_out_dir(out)
    first = round(result.fractions[0] * 100)
    unit = "annotated reaches" if result.detection is not None else "recordings"
    truth = "its annotated OTP" if result.detection is not None else "its final hand position"
    notes = [
        f"{len(result.names)} {unit} from {source}; {protocol}; seed {seed}.",
        f"Error: distance (m) from the estimate at that moment of the held-out reach to {truth} (robot frame); "
        "median [quartiles] over reaches.",
        "Plain baselines: *the hand now* (the hand's current position) and *nearest demonstration* (the training reach passing "
        "closest to the hand, its end point shifted by the hand's offset from it, in the giver frame; and the same rule in the "
        "robot frame, on the reaches where they were taught).",
        f"At {first}% observed the integrated OTP's median error is {100 * result.early_improvement():.1f}% below the baseline's "
        f"(thesis: {100 * THESIS_EARLY_IMPROVEMENT:.1f}% at the start of the handover).",
        f"Errors inside the integrated OTP's 2-sigma ellipsoid: {100 * result.coverage_share('matched'):.1f}% (default: matched "
        f"+ evidence gate), {100 * result.coverage_share('integrated'):.1f}% (thesis' estimator).",
    ]
    if result.skipped:
        notes.append(skipped_note(result.skipped))
    notes.append(environment_note())
    if result.detection is not None and result.idle_active is not None:
        (hit, total), (active, idle) = result.detection, result.idle_active
        notes.append(
            f"Handovers detected within the first 30% of their reach: {hit} of {total}; frames more than 2 s from every annotated "
            f"reach marked active: {active} of {idle} ({100 * active / max(idle, 1):.1f}%)."
        )
        if result.under_way is not None:
            notes.append(
                f"Under way by 30% of the reach (detected, or in a handover the engine started within the annotation's 3 s "
                f"look-back, when the giver first moved toward the receiver before a pause): {result.under_way[0]} of {result.under_way[1]}."
            )
        if result.idle_excursion is not None:
            notes.append(
                f"Idle frames inside an outward excursion of the hand like a handover's (from under 0.25 m to 0.45 m or more in "
                f"front of the shoulders, and back under 0.35 m): {result.idle_excursion} of {idle} "
                f"({100 * result.idle_excursion / max(idle, 1):.1f}%). The hand's path alone does not tell these from handing "
                "(the givers also take objects and sort them across the table)."
            )
    text = markdown_document(
        "Experiment 1: OTP error against the share of the reach observed",
        [("Median error (m) [quartiles]", result.markdown_table()), ("Medians only (m)", result.headline_table())],
        notes,
    )
    return [
        write_text(folder / "accuracy.csv", result.table().to_csv()),
        write_text(folder / "accuracy_per_recording.csv", result.per_recording_table().to_csv()),
        write_text(folder / "accuracy.md", text),
        save_png(accuracy_figure(result), folder / "accuracy.png"),
    ]


def write_generalization(result: GeneralizationResult, out: str | Path, source: str, seed: int) -> list[Path]:
    """Experiment 2's files in `out`; returns their paths."""
    folder = check_out_dir(out)
    b = result.summary("giver", result.position("B"), "integrated").median
    deltas = {n: result.summary("giver", result.position(n), "integrated").median - b for n in ("A", "C")}
    worst = max(abs(v) for v in deltas.values())
    notes = [
        f"Recordings: {len(result.names)} from {source}, taught where they were recorded (position B); "
        f"held-out recording moved rigidly; leave-one-recording-out; seed {seed}.",
        f"Positions: A and C are B turned about the robot by {POSITION_ANGLES_DEG['A']:+g}° and {POSITION_ANGLES_DEG['C']:+g}°. "
        "Error: per recording, the mean over 10–90% of the reach; median [quartiles] over recordings.",
        f"Proposed (integrated, giver frame): A {deltas['A']:+.3f} m and C {deltas['C']:+.3f} m from B "
        f"({'within' if worst <= 0.03 else 'NOT within'} the 0.03 m target).",
        "Thesis (average errors): baseline A {A:.3f} m, C {C:.3f} m; ".format(**THESIS_ERRORS_M[("robot", "dynamic")])
        + "proposed A {A:.3f} m, C {C:.3f} m.".format(**THESIS_ERRORS_M[("giver", "integrated")]),
        "'giver–robot' is the median horizontal distance from the robot to the giver's start position "
        "(shoulder midpoint, else the hand at rest).",
    ]
    if result.skipped:
        notes.append(skipped_note(result.skipped))
    notes.append(environment_note())
    text = markdown_document(
        "Experiment 2: generalization to other giver positions",
        [
            ("Positions A, B, C: mean error over the reach (m), median [quartiles]", result.positions_markdown()),
            ("Angle sweep: median of the mean error (m)", result.sweep_markdown("angle")),
            ("Distance sweep: median of the mean error (m)", result.sweep_markdown("offset")),
        ],
        notes,
    )
    return [
        write_text(folder / "generalization.csv", result.table().to_csv()),
        write_text(folder / "generalization.md", text),
        save_png(generalization_figure(result), folder / "generalization.png"),
    ]


def write_response(result: ResponseExperiment, out: str | Path, source: str, seed: int) -> list[Path]:
    """The response-time experiment's files in `out`; returns their paths."""
    folder = check_out_dir(out)
    n = len({r.recording for r in result.rows})
    notes = [
        f"Recordings: {n} from {source} replayed at their own clock; leave-one-recording-out; seed {seed}."
        + (f" No handover detected (left out): {', '.join(result.undetected)}." if result.undetected else ""),
        "Response: handover start (as detected by the engine) until the simulated gripper is within 5 cm of its target for the "
        "final OTP and stays there; the baseline moves once its dynamic OTP is trusted to 0.2 m (2 sigma).",
        f"Integrated is {100 * result.improvement():.1f}% faster than the baseline (medians); thesis: "
        f"{THESIS_RESPONSE_S['integrated']:.3f} s vs {THESIS_RESPONSE_S['baseline']:.3f} s (-19.17%), plan + execute alone "
        f"{THESIS_PLAN_EXECUTE_S:.3f} s; human receivers {HUMAN_RESPONSE_S:.3f} s.",
        environment_note(),
    ]
    text = markdown_document(
        "Response time: integrated vs baseline vs oracle", [("Response time (s)", result.markdown_table())], notes
    )
    return [
        write_text(folder / "response.csv", result.table().to_csv()),
        write_text(folder / "response.md", text),
        save_png(response_figure(result), folder / "response.png"),
    ]


__all__ = ["write_accuracy", "write_generalization", "write_response"]
