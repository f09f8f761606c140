"""The `handover` command: one subcommand per job, each with --help.

Every subcommand exits non-zero with a one-line reason on bad input (no traceback).
"""

from __future__ import annotations

import argparse
import sys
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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="handover",
        description="Object-transfer-point estimation and an operator console for prompt human-to-robot handovers (Baxter).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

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
