"""`handover eval limits`: what well-chosen alternatives reach on annotated streams, beside the default engine."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from console.commands.common import CliError, float_list, report_files


def _cmd_eval_limits(args: argparse.Namespace) -> int:
    from estimators.evaluation.scoring import FRACTIONS
    from estimators.evaluation.tables import check_out_dir
    from estimators.experiments.stream_limits import DETECTION_TARGET, IDLE_TARGET, LABELS, run_limits, write_limits
    from estimators.geometry.sensor_pose import STATIC_DIR
    from estimators.io.model_folder import DEFAULT_MODEL_DIR, load_model
    from estimators.io.recordings import list_recordings, read_recordings

    started = time.perf_counter()
    folder = Path(args.streams) if args.streams else STATIC_DIR / "kinect_study"
    if not folder.is_dir():
        raise CliError(f"{folder}: not a folder of annotated streams")
    source = str(folder) if args.streams else "static/kinect_study (shipped)"
    fractions = args.fractions or FRACTIONS
    if not all(0.0 < f < 1.0 for f in fractions):
        raise CliError(f"--fractions: expected shares of the reach between 0 and 1, got {list(fractions)}")
    check_out_dir(args.out)
    model = load_model(args.models or DEFAULT_MODEL_DIR)
    result = run_limits(list_recordings(folder), read_recordings(folder), model, fractions, args.seed)
    paths = write_limits(result, args.out, source, args.seed)
    mid = len(fractions) // 2
    print(
        f"Limits on {len(result.names)} annotated reaches from {source} (givers {', '.join(result.givers)}): "
        f"median OTP error (m) at {round(100 * fractions[0])}% / {round(100 * fractions[mid])}% / {round(100 * fractions[-1])}% of the reach"
    )
    for est, label in LABELS.items():
        med = result.medians(est)
        print(f"  {label:58s} {med[0]:.3f} / {med[mid]:.3f} / {med[-1]:.3f}")
    (hit, reaches), (active, idle) = result.engine_detected, result.engine_idle
    print(
        f"  default engine: {hit} of {reaches} reaches detected within 30%, {100 * active / max(idle, 1):.1f}% of idle frames active"
    )
    bound = result.idle_bound()
    if bound is not None:
        print(
            f"  per-frame classifier (leave-one-giver-out) detecting >= {100 * DETECTION_TARGET:.0f}%: {bound.detected} of {bound.reaches} "
            f"at threshold {bound.threshold:.2f}, {100 * bound.idle_share:.1f}% of idle frames over it"
        )
    bound = result.detection_bound()
    if bound is not None:
        print(
            f"  the same with <= {100 * IDLE_TARGET:.0f}% of idle frames over the threshold: {bound.detected} of {bound.reaches} detected "
            f"(threshold {bound.threshold:.2f}, {100 * bound.idle_share:.1f}%)"
        )
    report_files(paths, started)
    return 0


def add_limits_parser(esub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add `limits` to the `eval` subcommands."""
    e = esub.add_parser(
        "limits",
        help="what well-chosen alternatives reach on annotated streams (start detection, where the hand stops), beside the default",
        description="On streams with annotated OTPs (NAME_otp.csv beside NAME.csv): a per-frame classifier of reach onsets, "
        "trained leave-one-giver-out, as a bound on start detection against idle frames; a minimum-jerk fit from the annotated "
        "start and the session's other OTPs as alternatives for where the hand stops; the default engine, the hand now and the "
        "nearest demonstration beside them.",
    )
    e.add_argument(
        "streams",
        nargs="?",
        metavar="STREAMS_DIR",
        help="folder of streams NAME.csv + NAME_otp.csv (+ NAME.json) (default: static/kinect_study)",
    )
    e.add_argument("--out", required=True, metavar="DIR", help="folder for the CSV, Markdown and PNG files (created if missing)")
    e.add_argument("--models", metavar="DIR", help="model folder the engine runs (default: the shipped model)")
    e.add_argument(
        "--fractions", type=float_list, metavar="F,F,...", help="shares of the reach observed (default: 0.1,0.2,...,0.9)"
    )
    e.add_argument("--seed", type=int, default=0, help="seed of the classifier (default: 0); the same seed gives the same files")
    e.set_defaults(handler=_cmd_eval_limits)


__all__ = ["add_limits_parser"]
