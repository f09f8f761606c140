"""The `handover` command: one subcommand per job, each with --help.

Every subcommand exits non-zero with a one-line reason on bad input (no traceback).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from estimators.recordings import RecordingError

Handler = Callable[[argparse.Namespace], int]


class CliError(Exception):
    """A user-facing error: printed as one line, exit status 2."""


def _cmd_check(args: argparse.Namespace) -> int:
    from estimators.recordings import list_recordings, read_recording

    paths: list[Path] = []
    for p in args.paths:
        path = Path(p)
        if path.is_dir():
            paths += list_recordings(path)
        elif path.exists():
            paths.append(path)
        else:
            raise CliError(f"{path}: no such file or folder")
    if not paths:
        raise CliError("no recordings found")
    for path in paths:
        rec = read_recording(path)
        arm = rec.arm_trajectory()
        span = rec.times[-1] - rec.times[0] if rec.n_rows else 0.0
        unit = "s" if rec.time_column == "t" else "samples"
        print(
            f"{path}: {rec.n_rows} rows over {span:g} {unit}; joints: {', '.join(sorted(rec.joints)) or '-'}"
            f"; robot arm: {rec.arm + ' (7 joints)' if arm is not None else '-'}"
            f"; sensor pose: {'sidecar' if rec.meta.sensor_pose is not None else 'default'}"
        )
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from estimators.recordings import read_recordings
    from estimators.sensor_pose import handover_end_pairs, save_calibration
    from robot.calibration import calibrate_sensor_pose

    folder = Path(args.recordings)
    if not folder.is_dir():
        raise CliError(f"{folder}: not a folder of recordings")
    hands, poses, used = handover_end_pairs(read_recordings(folder), hand=f"{args.hand}_hand")
    if len(used) < 4:
        raise CliError(f"{folder}: {len(used)} recordings with robot joints and a tracked {args.hand} hand; calibration needs at least 4")
    result = calibrate_sensor_pose(hands, poses)
    pose = result.sensor_pose
    print(f"sensor pose from {len(used)} demonstrations in {folder}")
    print(f"  xyz       = [{pose.xyz[0]:.4f}, {pose.xyz[1]:.4f}, {pose.xyz[2]:.4f}] m")
    print(f"  quat_wxyz = [{', '.join(f'{v:.5f}' for v in pose.quat_wxyz)}]")
    print(f"  hand offset in gripper frame = [{', '.join(f'{v:.4f}' for v in result.hand_offset_gripper)}] m")
    print(f"  residual: mean {result.mean_residual * 100:.1f} cm, max {result.max_residual * 100:.1f} cm")
    if args.save:
        save_calibration(result, args.save, used)
        print(f"saved to {args.save}")
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from estimators.model_folder import save_model
    from estimators.recordings import read_recordings
    from estimators.training import train_model

    folder = Path(args.recordings)
    if not folder.is_dir():
        raise CliError(f"{folder}: not a folder of recordings")
    out = Path(args.out)
    model = train_model(
        read_recordings(folder),
        name=args.name or out.name,
        synthetic_static_rows=args.synthetic_static,
        seed=args.seed,
        progress=(lambda f, what: print(f"[{f * 100:3.0f}%] {what}", file=sys.stderr)) if args.verbose else None,
    )
    save_model(model, out)
    info = model.info
    print(
        f"trained {info['model_kind']} model on {len(info['recordings'])} reaches "  # type: ignore[arg-type]
        f"({len(info['skipped_recordings'])} skipped) + {info['synthetic_static_rows']} synthetic static rows "  # type: ignore[arg-type]
        f"in {info['train_seconds']:.2f} s -> {out}"
    )
    return 0


def _cmd_predict(args: argparse.Namespace) -> int:
    from estimators.model_folder import DEFAULT_MODEL_DIR, load_model
    from estimators.predict import prediction_table, run_engine, write_prediction
    from estimators.recordings import read_recording

    model = load_model(args.models or DEFAULT_MODEL_DIR)
    if args.intent_distance is not None:
        if not 0.0 < args.intent_distance < 10.0:
            raise CliError(f"--intent-distance: expected metres between 0 and 10, got {args.intent_distance}")
        model.intent = dataclasses.replace(model.intent, max_distance=args.intent_distance)
    rec = read_recording(args.recording)
    started = time.perf_counter()
    estimates = run_engine(rec, model)
    seconds = time.perf_counter() - started
    write_prediction(args.out, rec, prediction_table(rec, estimates, args.frame, rec.meta.sensor_pose or model.sensor_pose))
    handovers = sum(e.started for e in estimates)
    print(f"{rec.n_rows} rows, {handovers} handover(s) detected, {rec.n_rows / max(seconds, 1e-9):.0f} frames/s -> {args.out}")
    return 0


def _cmd_console(args: argparse.Namespace) -> int:
    from console.app import ConsoleApp, run_console
    from console.sources import replay_source, simulated_source
    from estimators.model_folder import DEFAULT_MODEL_DIR, load_model

    model = load_model(args.models or DEFAULT_MODEL_DIR)
    source_spec: str = args.source
    if source_spec == "sim":
        source = simulated_source(model.sensor_pose)
    elif source_spec.startswith("replay:"):
        source = replay_source(source_spec[len("replay:") :], model.sensor_pose)
    elif source_spec == "osc" or source_spec.startswith("osc:"):
        raise CliError("--source osc: the NI mate OSC listener is not available in this version (use sim or replay:FILE)")
    else:
        raise CliError(f"--source: expected sim, osc[:HOST:PORT] or replay:FILE, got {source_spec!r}")
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        print(f"warning: serving the console on {args.host}: anyone who can reach this address can see and stop the arm", file=sys.stderr)
    run_console(ConsoleApp(source, model, args.host, args.port, light=args.light))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="handover",
        description="Object-transfer-point estimation and an operator console for prompt human-to-robot handovers (Baxter).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser(
        "console",
        help="start the operator console (web page with the robot, the giver and the live OTP)",
        description="Start the operator console: a viser web page showing Baxter, the tracked giver and the static / dynamic / integrated OTP, with the simulated arm reaching for the integrated OTP.",
    )
    p.add_argument("--source", default="sim", help="sim (simulated givers, default), replay:FILE, or osc[:HOST:PORT]")
    p.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8080, help="port to serve on (default 8080)")
    p.add_argument("--models", metavar="DIR", help="model folder (default: the shipped model)")
    p.add_argument("--recordings", metavar="DIR", help="recordings folder (for demonstrations recorded in the console)")
    p.add_argument("--light", action="store_true", help="draw Baxter's collision meshes instead of the ~12 MB visual meshes")
    p.set_defaults(handler=_cmd_console)

    p = sub.add_parser("check", help="validate recordings and print a one-line summary of each", description="Validate recordings (CSV + optional JSON sidecar) and summarise them.")
    p.add_argument("paths", nargs="+", metavar="PATH", help="recording files or folders of recordings")
    p.set_defaults(handler=_cmd_check)

    p = sub.add_parser(
        "calibrate",
        help="estimate the sensor's pose in the robot base frame from demonstrations",
        description="Fit the sensor pose (sensor frame -> robot base frame) from recordings with robot joints: at each demonstration's end the gripper holds the object next to the giver's hand.",
    )
    p.add_argument("recordings", metavar="RECORDINGS_DIR", help="folder of recordings with robot arm joints")
    p.add_argument("--hand", choices=("right", "left"), default="right", help="the giver's handing hand (default: right)")
    p.add_argument("--save", metavar="FILE.json", help="also write the pose as JSON (sidecar 'sensor_pose' layout)")
    p.set_defaults(handler=_cmd_calibrate)

    p = sub.add_parser(
        "train",
        help="fit every model the engine uses from a folder of recordings",
        description="Fit the dynamic (Interaction ProMP), static (tree ensemble) and intent models from a folder of recordings. With robot joints: the full interaction model; without: the human part alone.",
    )
    p.add_argument("recordings", metavar="RECORDINGS_DIR", help="folder of recordings (*.csv + optional *.json)")
    p.add_argument("--out", required=True, metavar="MODEL_DIR", help="model folder to write (replaced atomically)")
    p.add_argument("--name", help="model name shown in the console (default: the folder name)")
    p.add_argument("--synthetic-static", type=int, default=150, metavar="N", help="simulated givers added to the static OTP table (default: 150; 0 for none)")
    p.add_argument("--seed", type=int, default=0, help="seed of the simulated givers and trees (default: 0)")
    p.add_argument("-v", "--verbose", action="store_true", help="print progress")
    p.set_defaults(handler=_cmd_train)

    p = sub.add_parser(
        "predict",
        help="run the engine over a recording as if live and write the estimates",
        description="Run the engine over a recording, frame by frame, as if live. One output row per input row: t (or sample), active, phase, lambda, static_x/y/z, dynamic_x/y/z, integrated_x/y/z (empty where not defined).",
    )
    p.add_argument("recording", metavar="RECORDING.csv")
    p.add_argument("--models", metavar="MODEL_DIR", help="model folder (default: the shipped model)")
    p.add_argument("--frame", choices=("robot", "sensor"), default="robot", help="frame of the output positions (default: robot)")
    p.add_argument("--out", required=True, metavar="FILE.csv", help="output CSV")
    p.add_argument(
        "--intent-distance",
        type=float,
        metavar="M",
        help="largest giver-robot distance at which a handover may start (default: the model's, 1.5 m as in the thesis; the shipped Kinect study's giver stood ~1.7 m away)",
    )
    p.set_defaults(handler=_cmd_predict)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Handler = args.handler
    try:
        return handler(args)
    except (CliError, RecordingError, ValueError, FileNotFoundError, PermissionError, IsADirectoryError) as err:
        print(f"handover {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
