"""The `handover` command: one subcommand per job, each with --help.

Every subcommand exits non-zero with a one-line reason on bad input (no traceback).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from console.commands.common import CliError, check_intent_distance, float_list, plural
from console.commands.eval_commands import cmd_bench, cmd_eval_accuracy, cmd_eval_generalization, cmd_eval_response
from console.commands.grasp_command import add_grasp_parser
from console.commands.hri_commands import add_hri_eval_parsers
from console.commands.limits_command import add_limits_parser
from console.storage.user_folders import missing_file

CLEAN_HELP = (
    "run the engine on the rows after the skeleton cleaner (jumps held back, lost joints extrapolated and held, "
    "One Euro smoothing), as the console does by default"
)

Handler = Callable[[argparse.Namespace], int]


def _cmd_check(args: argparse.Namespace) -> int:
    from estimators.io.recordings import list_recordings, read_recording

    paths: list[Path] = []
    for p in args.paths:
        path = Path(p)
        if path.is_dir():
            paths += list_recordings(path)
        elif path.exists():
            paths.append(path)
        else:
            raise CliError(missing_file(path, folder_too=path.suffix.lower() != ".csv"))
    if not paths:
        raise CliError("no recordings found")
    for path in paths:
        rec = read_recording(path)
        arm = rec.arm_trajectory()
        if rec.time_column == "t":
            clock = f"over {rec.times[-1] - rec.times[0]:.2f} s" if rec.n_rows else "no time"
        else:
            clock = f"(samples {rec.times[0]:g}-{rec.times[-1]:g}, no timestamps)" if rec.n_rows else ""
        print(
            f"{path}: {plural(rec.n_rows, 'row')} {clock}; joints: {', '.join(sorted(rec.joints)) or '-'}"
            f"; robot arm: {rec.arm + ' (7 joints)' if arm is not None else '-'}"
            f"; sensor pose: {'sidecar' if rec.meta.sensor_pose is not None else 'default'}"
        )
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from estimators.geometry.sensor_pose import handover_end_pairs, save_calibration
    from estimators.io.recordings import read_recordings
    from robot.calibration import calibrate_sensor_pose

    folder = Path(args.recordings)
    if not folder.is_dir():
        raise CliError(f"{folder}: not a folder of recordings")
    hands, poses, used = handover_end_pairs(read_recordings(folder), hand=f"{args.hand}_hand")
    if len(used) < 4:
        raise CliError(
            f"{folder}: {len(used)} recordings with robot joints and a tracked {args.hand} hand; calibration needs at least 4"
        )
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
    from estimators.io.model_folder import save_model
    from estimators.io.recordings import read_recordings
    from estimators.learning.training import train_model

    folder = Path(args.recordings)
    if not folder.is_dir():
        raise CliError(f"{folder}: not a folder of recordings" if folder.exists() else f"{folder}: no such folder")
    out = Path(args.out)
    recordings = read_recordings(folder)
    model = train_model(
        recordings,
        name=args.name or out.name,
        synthetic_static_rows=args.synthetic_static,
        seed=args.seed,
        estimator=args.estimator,
        progress=(lambda f, what: print(f"[{f * 100:3.0f}%] {what}", file=sys.stderr)) if args.verbose else None,
    )
    model.skeleton_labels = args.skeleton_labels
    if args.intent_distance is not None:
        model.intent = dataclasses.replace(model.intent, max_distance=check_intent_distance(args.intent_distance))
    save_model(model, out)
    info = model.info
    skipped: list[str] = info["skipped_recordings"]  # type: ignore[assignment]  # model.info is free-form; train_model stores a list of names
    print(
        f"trained {info['model_kind']} model on {plural(len(info['recordings']), 'reach', 'reaches')} "  # type: ignore[arg-type]  # model.info is free-form; train_model stores a list here
        f"+ {plural(int(info['synthetic_static_rows']), 'synthetic static row')} in {info['train_seconds']:.2f} s -> {out}"  # type: ignore[call-overload]  # model.info is free-form; train_model stores an int here
    )
    if skipped:
        from console.storage.training_job import skip_reason

        by_name = {r.name: r for r in recordings}
        print(f"skipped {plural(len(skipped), 'recording')} (no reach to learn from):")
        for name in skipped:
            print(f"  {name}: {skip_reason(by_name[name], model) if name in by_name else 'no usable reach'}")
    return 0


def _cmd_predict(args: argparse.Namespace) -> int:
    from estimators.io.model_folder import DEFAULT_MODEL_DIR, load_model
    from estimators.io.recordings import read_recording
    from estimators.predict import prediction_table, run_engine, write_prediction

    if not Path(args.recording).is_file():
        raise CliError(missing_file(args.recording))
    model = load_model(args.models or DEFAULT_MODEL_DIR)
    if args.intent_distance is not None:
        model.intent = dataclasses.replace(model.intent, max_distance=check_intent_distance(args.intent_distance))
    if args.estimator == "matched" and model.dynamic.library is None:
        raise CliError(
            f"--estimator matched: the model {args.models or DEFAULT_MODEL_DIR} has no reach paths (retrain it with this version)"
        )
    if args.estimator:
        model.estimator = args.estimator
    if args.skeleton_labels:
        model.skeleton_labels = args.skeleton_labels
    rec = read_recording(args.recording)
    if args.skeleton_labels:
        rec = dataclasses.replace(rec, meta=dataclasses.replace(rec.meta, skeleton_labels=args.skeleton_labels))
    started = time.perf_counter()
    estimates = run_engine(rec, model, clean=args.clean)
    seconds = time.perf_counter() - started
    pose = rec.meta.sensor_pose or model.sensor_pose
    write_prediction(args.out, rec, prediction_table(rec, estimates, args.frame, pose, gate=args.gate_columns))
    handovers = sum(e.started for e in estimates)
    print(
        f"{plural(rec.n_rows, 'row')}, {plural(handovers, 'handover')} detected, {rec.n_rows / max(seconds, 1e-9):.0f} frames/s -> {args.out}"
    )
    return 0


def _cmd_console(args: argparse.Namespace) -> int:
    from console.access import check_token, is_loopback
    from console.app import ConsoleApp, run_console
    from console.sources.frame_sources import source_from_spec
    from estimators.geometry.sensor_pose import default_sensor_pose
    from estimators.io.model_folder import load_model

    if args.token is not None:
        check_token(args.token)
    model = load_model(args.models) if args.models else None  # None: the default for the source
    if not is_loopback(args.host):
        print(
            f"warning: serving the console on {args.host}: every browser needs the access token of the URL printed below",
            file=sys.stderr,
        )
    if args.source.startswith("osc:") and args.source.count(":") == 2 and not is_loopback(args.source.split(":")[1]):
        print(
            f"warning: listening for OSC on {args.source.split(':')[1]}: any host on that network can send skeletons",
            file=sys.stderr,
        )
    robot = None
    if args.robot != "sim" or args.arm is not None or args.source.startswith("ros-tf"):
        from console.commands.ros_cli import robot_choice

        robot = robot_choice(args.robot, args.arm, args.source, model if model is not None else load_model())
    source = source_from_spec(args.source, model.sensor_pose if model is not None else default_sensor_pose())
    app = ConsoleApp(
        source, model, args.host, args.port, light=args.light, recordings_dir=_recordings_dir(args), models_dir=_models_dir(args),
        token=args.token, arm_factory=robot.arm_factory if robot else None, arm_side=robot.arm_side if robot else None,
        engine_input=args.engine_input,
    )  # fmt: skip
    if robot is not None and robot.ros_master is not None:
        from console.commands.ros_cli import attach_estimate_publisher

        attach_estimate_publisher(app, robot.ros_master)
    run_console(app)
    return 0


def _recordings_dir(args: argparse.Namespace) -> Path:
    from console.storage.user_folders import default_recordings_dir

    return Path(args.recordings) if args.recordings else default_recordings_dir()


def _models_dir(args: argparse.Namespace) -> Path:
    from console.storage.user_folders import default_models_dir

    return Path(args.models_dir) if args.models_dir else default_models_dir()


def _add_eval_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "recordings",
        nargs="?",
        metavar="RECORDINGS_DIR",
        help="folder of recordings (default: the shipped demonstrations, static/demonstrations)",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the CSV, Markdown and PNG files (created if missing)")
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of the simulated givers and trees (default: 0); the same seed gives the same files",
    )
    p.add_argument(
        "--synthetic-static",
        type=int,
        default=150,
        metavar="N",
        help="simulated givers added to each fold's static OTP table (default: 150)",
    )
    p.add_argument("-v", "--verbose", action="store_true", help="print progress")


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
    p.add_argument(
        "--source",
        default="sim",
        help="sim (simulated givers, default), sim-multi (simulated people with requests, for the queue), replay:FILE, osc[:HOST:PORT], or ros-tf[:MASTER_URI] (OpenNI skeleton TF frames)",
    )
    p.add_argument(
        "--robot",
        default="sim",
        metavar="sim|ros[:MASTER_URI]",
        help="the arm to drive: sim (default) or a Baxter through ROS 1 (default master $ROS_MASTER_URI); README: Real robot",
    )
    p.add_argument("--arm", choices=("left", "right"), help="the limb to drive (default: the model's arm)")
    p.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8080, help="port to serve on (default 8080)")
    p.add_argument("--models", metavar="DIR", help="model folder (default: the shipped model)")
    p.add_argument(
        "--recordings",
        metavar="DIR",
        help="where demonstrations recorded in the console are saved (default: the user data folder, ~/.local/share/handover-console/recordings)",
    )
    p.add_argument(
        "--models-dir",
        metavar="DIR",
        help="where models trained in the console are saved (default: ~/.local/share/handover-console/models)",
    )
    p.add_argument("--light", action="store_true", help="draw Baxter's collision meshes instead of the ~12 MB visual meshes")
    p.add_argument(
        "--engine-input",
        choices=("cleaned", "tracked"),
        default="cleaned",
        help="what the engine reads of the giver: the skeleton cleaner's output, jumps held back and smoothed (default; "
        "`handover predict --clean` measures it), or the joints as tracked, validated (what `handover predict` and the "
        "accuracy tables measure)",
    )
    p.add_argument(
        "--token",
        metavar="TEXT",
        help="access token browsers must give (?token=TEXT); default: none on 127.0.0.1, a random one (printed in the URL) on any other address",
    )
    p.set_defaults(handler=_cmd_console)

    p = sub.add_parser(
        "check",
        help="validate recordings and print a one-line summary of each",
        description="Validate recordings (CSV + optional JSON sidecar) and summarise them.",
    )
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
    p.add_argument(
        "--synthetic-static",
        type=int,
        default=150,
        metavar="N",
        help="simulated givers added to the static OTP table (default: 150; 0 for none)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the simulated givers and trees (default: 0)")
    p.add_argument(
        "--estimator",
        choices=("matched", "thesis"),
        default="matched",
        help="how the engine estimates the OTP: the matched-demonstration mixture behind the evidence gate (default), or the thesis' ProMP and lambda blend",
    )
    p.add_argument(
        "--intent-distance",
        type=float,
        metavar="M",
        help="largest giver-robot distance at which a handover may start, saved in the model (default: 1.8 m; the thesis used 1.5 m)",
    )
    p.add_argument(
        "--skeleton-labels",
        choices=("auto", "as_labelled", "mirrored"),
        default="auto",
        help="the tracker's left/right convention the engine assumes: decided from the body (auto, default), as labelled, or mirrored (OpenNI); a recording's sidecar overrides it",
    )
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
        "--estimator",
        choices=("thesis", "matched"),
        help="override the model's estimator (the matched one needs a model trained with reach paths)",
    )
    p.add_argument(
        "--skeleton-labels",
        choices=("auto", "as_labelled", "mirrored"),
        help="override the left/right convention (default: the sidecar's, else the model's)",
    )
    p.add_argument(
        "--intent-distance",
        type=float,
        metavar="M",
        help="largest giver-robot distance at which a handover may start (default: the model's, 1.8 m; the thesis used 1.5 m)",
    )
    p.add_argument("--clean", action="store_true", help=CLEAN_HELP)
    p.add_argument(
        "--gate-columns",
        action="store_true",
        help="also write what the evidence gate weighed for each integrated OTP, after the columns above: "
        "learned_share, model_free_share, hand_share (summing to 1), novelty_m, and the three hypotheses "
        "learned_x/y/z, model_free_x/y/z, hand_x/y/z (empty where no gate weighed: idle, direct feedback, the thesis' estimator)",
    )
    p.set_defaults(handler=_cmd_predict)

    p = sub.add_parser(
        "eval",
        help="the thesis' experiments (accuracy, generalization, response time) as CSV, Markdown and PNG",
        description="Re-run the thesis' experiments on a folder of recordings, leave-one-recording-out, and write CSV, Markdown and PNG files.",
    )
    esub = p.add_subparsers(dest="experiment", metavar="EXPERIMENT")
    esub.required = True
    e = esub.add_parser(
        "accuracy",
        help="Experiment 1: OTP error against the share of the reach observed (Fig. 6.1)",
        description="Experiment 1 (Fig. 6.1): OTP error at 10%...90% of the reach for the baseline (ProMP in the robot frame), "
        "the static, dynamic (giver frame) and integrated OTP, the matched estimator, and two plain baselines: the hand now and the "
        "nearest demonstration (in the giver frame, and in the robot frame where the reaches were taught); leave-one-out, one set against another (--holdout), or, for annotated streams (NAME_otp.csv beside "
        "NAME.csv), against each annotated OTP with handover detection counted.",
    )
    _add_eval_options(e)
    e.add_argument(
        "--holdout",
        metavar="GLOB",
        help="train once on the recordings whose names do not match GLOB and test those that do (e.g. '20171228_*': one session against another) instead of leave-one-out",
    )
    e.add_argument(
        "--train",
        metavar="DIR",
        help="for a folder of annotated streams (NAME_otp.csv beside NAME.csv): the recordings to train on (default: the shipped demonstrations, i.e. the shipped model)",
    )
    e.add_argument(
        "--intent-distance",
        type=float,
        metavar="M",
        help="for annotated streams: the largest giver-robot distance at which a handover may start (default: the model's, 1.8 m)",
    )
    e.add_argument(
        "--fractions", type=float_list, metavar="F,F,...", help="shares of the reach observed (default: 0.1,0.2,...,0.9)"
    )
    e.add_argument("--clean", action="store_true", help=CLEAN_HELP + "; the reaches and the baselines stay on the recorded hand")
    e.set_defaults(handler=cmd_eval_accuracy)
    e = esub.add_parser(
        "generalization",
        help="Experiment 2: the OTP error with the giver at positions A, B, C and other angles / distances (Fig. 6.3)",
        description="Experiment 2 (Fig. 6.3): models taught where the recordings were made (B); the held-out giver moved rigidly "
        "to positions A (-40 deg) and C (+30 deg) about the robot and along angle and distance sweeps; baseline vs proposed.",
    )
    _add_eval_options(e)
    e.add_argument(
        "--angles",
        type=float_list,
        default=(-60.0, -40.0, -20.0, 0.0, 20.0, 30.0, 40.0, 60.0),
        metavar="DEG,...",
        help="angle sweep in degrees about the robot (default: -60,-40,-20,0,20,30,40,60; write --angles=-60,0,60)",
    )
    e.add_argument(
        "--distances",
        type=float_list,
        default=(-0.3, -0.15, 0.0, 0.15, 0.3),
        metavar="M,...",
        help="distance sweep: metres away from the robot (default: -0.3,-0.15,0,0.15,0.3; write --distances=-0.2,0.2)",
    )
    e.set_defaults(handler=cmd_eval_generalization)
    e = esub.add_parser(
        "response",
        help="response time of integrated vs baseline vs oracle on the simulated arm (Fig. 6.2)",
        description="Response time (Fig. 6.2): handover start until the simulated Baxter gripper settles at the final OTP, "
        "for the integrated OTP, the thesis' baseline and an oracle; leave-one-out, with the human receiver's 1.212 s for reference.",
    )
    _add_eval_options(e)
    e.set_defaults(handler=cmd_eval_response)
    add_hri_eval_parsers(esub)
    add_limits_parser(esub)

    p = sub.add_parser(
        "bench",
        help="engine latency per stage, training time, memory; conditioning vs movement_primitives",
        description="Time the engine per stage on a 16-channel model (synthetic givers), training and memory, and the conditioning "
        "step against movement_primitives on the same task (their predictions must agree within 1e-6).",
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="folder for bench.csv, bench.md, bench.png and bench_shipped.md (the shipped model on the shipped recordings; created if missing)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the synthetic givers (default: 0)")
    p.add_argument(
        "--handovers", type=int, default=15, metavar="N", help="synthetic handovers streamed through the engine (default: 15)"
    )
    p.add_argument(
        "--repeats", type=int, default=3, metavar="N", help="timed passes over them, and over the shipped recordings (default: 3)"
    )
    p.add_argument(
        "--console",
        action="store_true",
        help="instead: the running console with headless Chromium clients (update rate reaching the browser, frame-to-markers latency, first-minute download)",
    )
    p.add_argument("--browsers", type=int, default=2, metavar="N", help="browsers connected in --console (default: 2)")
    p.add_argument("--full", action="store_true", help="--console with Baxter's visual meshes instead of the collision meshes")
    p.add_argument(
        "--no-nice-browsers",
        action="store_true",
        help="--console: run the browsers at normal priority (default: nice 10, as stand-ins for the operators' own machines)",
    )
    p.add_argument("--console-seconds", type=float, default=20.0, metavar="S", help="measured window of --console (default: 20)")
    p.add_argument(
        "--ros",
        action="store_true",
        help="instead: frame-to-command latency and the command stream over ROS 1, against the Baxter stand-in (starts its own roscore on loopback)",
    )
    p.add_argument("--ros-seconds", type=float, default=60.0, metavar="S", help="replay length of --ros (default: 60)")
    p.add_argument(
        "--train-on",
        action="append",
        default=[],
        metavar="DIR",
        help="also train on DIR's recordings (e.g. ../shared/data/ipromps; repeatable): the training time and the engine "
        "step with that model, in bench_trained_on.md",
    )
    p.add_argument("-v", "--verbose", action="store_true", help="print progress")
    p.set_defaults(handler=cmd_bench)

    add_grasp_parser(sub)
    return parser


def _remember_parsers(parser: argparse.ArgumentParser) -> None:
    """Give every subcommand's namespace its own parser (`_parser`), for its usage on a bad flag."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                sub.set_defaults(_parser=sub)
                _remember_parsers(sub)


def single_threaded_blas() -> None:
    """One OpenBLAS thread for this process, unless the user chose otherwise.

    The engine's per-frame matrices are small: OpenBLAS' threads only add stalls (measured
    9-40 ms at p90 with two threads on two busy cores, ~0.5 ms with one). Effective only
    before numpy is first imported, which is why the command's modules import it lazily.
    """
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def main(argv: Sequence[str] | None = None) -> int:
    single_threaded_blas()
    parser = build_parser()
    _remember_parsers(parser)
    args, unknown = parser.parse_known_args(argv)
    if unknown:  # the subcommand's usage, not the top level's
        getattr(args, "_parser", parser).error(f"unrecognized arguments: {' '.join(unknown)}")
    handler: Handler = args.handler
    try:
        return handler(args)
    except FileNotFoundError as err:
        reason = missing_file(err.filename) if err.filename else str(err)
        print(f"handover {args.command}: error: {reason}", file=sys.stderr)
        return 2
    except (CliError, ValueError, PermissionError, IsADirectoryError) as err:  # RecordingError is a ValueError
        print(f"handover {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["Handler", "build_parser", "main", "single_threaded_blas"]
