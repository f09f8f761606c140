"""`handover eval collaboration` and `handover eval scheduling` (thesis ch. 8's two proposals).

Registered on the `eval` subcommand by `console.cli` with one call (`add_hri_eval_parsers`).
Each exits non-zero with a one-line reason on bad input (the caller prints it).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from console.commands.common import report_files
from console.commands.scheduling_command import add_scheduling_parser


def _cmd_eval_collaboration(args: argparse.Namespace) -> int:
    from estimators.collaboration.cues import study_sessions
    from estimators.evaluation.tables import check_out_dir
    from estimators.experiments.collaboration import CHECKPOINTS, run_collaboration
    from estimators.experiments.collaboration_outputs import write_collaboration
    from estimators.geometry.sensor_pose import STATIC_DIR

    started = time.perf_counter()
    folder = Path(args.sessions) if args.sessions else STATIC_DIR / "kinect_study"
    if not folder.is_dir():
        raise ValueError(f"{folder}: not a folder of annotated sessions")
    source = str(folder) if args.sessions else "static/kinect_study (shipped)"
    check_out_dir(args.out)
    sessions = study_sessions(folder)
    result = run_collaboration(sessions)
    paths = write_collaboration(result, args.out, source)
    if args.reach_givers < 0:
        raise ValueError(f"--reach-givers: expected a number of synthetic givers >= 0, got {args.reach_givers}")
    policy = None
    if args.reach_givers:
        from estimators.experiments.collaboration_outputs import write_reach_policy
        from estimators.experiments.collaboration_reach import run_policy_simulation
        from estimators.io.model_folder import DEFAULT_MODEL_DIR, load_model

        policy = run_policy_simulation(load_model(DEFAULT_MODEL_DIR), args.reach_givers, args.seed)
        paths += write_reach_policy(policy, args.out, args.seed)
    print(
        f"Level of collaboration on {len(result.session_names())} sessions ({len(result.handovers)} handovers) from {source}, leave-one-subject-out"
    )
    for k in CHECKPOINTS:
        print(f"  session accuracy after {k:2d} handovers: {result.accuracy_after(k):.3f} (chance {result.chance_accuracy:.3f})")
    print(
        f"  ROC AUC per handover {result.auc_per_handover():.3f}, running estimate {result.auc_running():.3f} (chance 0.5; "
        f"{result.null_p_value():.3f} of {len(result.null_aucs)} permuted label sets reach it)"
    )
    from estimators.experiments.collaboration import PRIOR_MODES

    for mode in PRIOR_MODES:
        acc = " / ".join(f"{result.accuracy_after(k, mode):.3f}" for k in CHECKPOINTS)
        print(
            f"  {mode}: accuracy after {'/'.join(map(str, CHECKPOINTS))} {acc} (chance {result.chance_accuracy_of(mode):.3f}), AUC per handover {result.auc_per_handover(mode):.3f}"
        )
    strongest = sorted(result.effects, key=lambda e: -abs(e.d_pooled))[:3]
    print(
        "  strongest cues (Cohen's d, collaborative - non-collaborative): "
        + ", ".join(f"{e.cue} {e.d_pooled:+.2f}" for e in strongest)
    )
    if policy is not None:
        from estimators.evaluation.tables import summarize

        med = {
            (b, c): summarize(policy.waits(b, c)).median
            for b in ("collaborative", "non-collaborative")
            for c in ("policy off", "policy on")
        }
        print(
            f"  reach policy, SYNTHETIC givers ({args.reach_givers}): median giver wait, non-collaborative {med[('non-collaborative', 'policy off')]:.3f} s "
            f"without -> {med[('non-collaborative', 'policy on')]:.3f} s with; collaborative {med[('collaborative', 'policy off')]:.3f} -> {med[('collaborative', 'policy on')]:.3f} s; "
            f"collaborative judged non-collaborative {policy.median_change('collaborative', 'policy on, estimate wrong'):+.3f} s"
        )
    report_files(paths, started)
    return 0


def add_hri_eval_parsers(esub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add `collaboration` and `scheduling` to the `eval` subcommands."""
    e = esub.add_parser(
        "collaboration",
        help="level of collaboration from the giver's handovers: leave-one-subject-out on the Kinect study (thesis ch. 8)",
        description="Per annotated handover: OTP height and distance from the giver, reach duration, peak hand speed, rest before the reach, "
        "regularity; a per-handover logistic regression and a per-giver Bayesian estimate, evaluated leave-one-subject-out "
        "(accuracy after 3/6/12 handovers, ROC AUC, Cohen's d per cue beside the thesis' statements, chance beside).",
    )
    e.add_argument(
        "sessions",
        nargs="?",
        metavar="SESSIONS_DIR",
        help="folder of sessions NAME.csv + NAME_otp.csv (+ NAME.json) (default: static/kinect_study)",
    )
    e.add_argument("--out", required=True, metavar="DIR", help="folder for the CSV, Markdown and PNG files (created if missing)")
    e.add_argument(
        "--reach-givers",
        type=int,
        default=12,
        metavar="N",
        help="SYNTHETIC givers for the reach policy's wait-time simulation (default: 12; 0 skips it)",
    )
    e.add_argument("--seed", type=int, default=0, help="seed of the synthetic givers (default: 0)")
    e.set_defaults(handler=_cmd_eval_collaboration)
    add_scheduling_parser(esub)


__all__ = ["add_hri_eval_parsers"]
