"""`handover eval accuracy|generalization|response` and `handover bench`: the experiments' handlers.

Each imports its experiment only when it runs, so `handover --help` stays fast.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from pathlib import Path

from console.commands.common import CliError, check_intent_distance, plural, progress_printer, report_files

__all__ = [
    "bench_console",
    "bench_ros",
    "cmd_bench",
    "cmd_eval_accuracy",
    "cmd_eval_generalization",
    "cmd_eval_response",
    "eval_recordings",
]


def eval_recordings(args: argparse.Namespace, minimum: int = 3) -> tuple[list, str]:
    """The recordings of an `eval` experiment (default: the shipped demonstrations) and their folder's name."""
    from estimators.geometry.sensor_pose import STATIC_DIR
    from estimators.io.recordings import read_recordings

    folder = Path(args.recordings) if args.recordings else STATIC_DIR / "demonstrations"
    if not folder.is_dir():
        raise CliError(f"{folder}: not a folder of recordings")
    recordings = read_recordings(folder)
    if len(recordings) < minimum:
        raise CliError(f"{folder}: {len(recordings)} recording(s); leave-one-out needs at least {minimum}")
    if args.synthetic_static < 0:
        raise CliError(f"--synthetic-static: expected a number of simulated givers >= 0, got {args.synthetic_static}")
    # The name written into the Markdown: no machine-specific path for the shipped set.
    return recordings, str(folder) if args.recordings else "static/demonstrations (shipped)"


def print_skipped(skipped: tuple[str, ...]) -> None:
    """The line naming the recordings an evaluation left unscored (no observed reach), if any."""
    if skipped:
        print(f"  not scored, no observed reach (tracking dropout or frozen skeleton): {', '.join(skipped)}")


def cmd_eval_accuracy(args: argparse.Namespace) -> int:
    import fnmatch

    from estimators.evaluation.annotated_streams import has_otp_table
    from estimators.evaluation.outputs import write_accuracy
    from estimators.evaluation.scoring import FRACTIONS
    from estimators.evaluation.tables import check_out_dir
    from estimators.experiments.accuracy import LABELS, run_accuracy, run_stream_accuracy
    from estimators.geometry.sensor_pose import STATIC_DIR
    from estimators.io.recordings import list_recordings, read_recordings
    from estimators.learning.training import train_model

    started = time.perf_counter()
    recordings, source = eval_recordings(args, minimum=1)
    fractions = args.fractions or FRACTIONS
    if not all(0.0 < f < 1.0 for f in fractions):
        raise CliError(f"--fractions: expected shares of the reach between 0 and 1, got {list(fractions)}")
    check_out_dir(args.out)
    folder = Path(args.recordings) if args.recordings else STATIC_DIR / "demonstrations"
    paths = list_recordings(folder)
    if any(has_otp_table(p) for p in paths):
        train_dir = Path(args.train) if args.train else STATIC_DIR / "demonstrations"
        if not train_dir.is_dir():
            raise CliError(f"{train_dir}: no such folder (--train)")
        train = read_recordings(train_dir)
        kw = dict(synthetic_static_rows=args.synthetic_static, seed=args.seed)
        model = train_model(train, name="eval", **kw)
        baseline = train_model(train, name="eval-baseline", frame_mode="robot", **kw)
        if args.intent_distance is not None:
            for m in (model, baseline):
                m.intent = dataclasses.replace(m.intent, max_distance=check_intent_distance(args.intent_distance))
        annotated = [(p, r) for p, r in zip(paths, recordings) if has_otp_table(p)]
        result = run_stream_accuracy(
            [p for p, _ in annotated],
            [r for _, r in annotated],
            model,
            baseline,
            fractions=fractions,
            progress=progress_printer(args),
            clean=args.clean,
        )
        train_name = str(train_dir) if args.train else "static/demonstrations (shipped)"
        protocol = f"annotated streams, models trained on {len(train)} recordings from {train_name}, start distance {model.intent.max_distance:g} m"
    else:
        if len(recordings) < 3:
            raise CliError(f"{folder}: {len(recordings)} recording(s); leave-one-out needs at least 3")
        holdout = None
        if args.holdout:
            holdout = [fnmatch.fnmatch(r.name, args.holdout) for r in recordings]
            if not any(holdout) or all(holdout):
                raise CliError(
                    f"--holdout {args.holdout!r}: matches {sum(holdout)} of {len(recordings)} recordings; it must match some, not all"
                )
        result = run_accuracy(
            recordings,
            fractions=fractions,
            synthetic_static_rows=args.synthetic_static,
            seed=args.seed,
            progress=progress_printer(args),
            holdout=holdout,
            clean=args.clean,
        )
        protocol = (
            f"trained on the recordings not matching {args.holdout!r}, tested on those matching"
            if holdout
            else "leave-one-recording-out"
        )
    if args.clean:
        protocol += "; the engine reads the rows through the console's skeleton cleaner (--clean)"
    out = write_accuracy(result, args.out, source, args.seed, protocol)
    n = len(result.names)
    print(
        f"Experiment 1 on {n} {'reaches' if result.detection else 'recordings'} from {source} ({protocol}): median OTP error (m) at {round(100 * fractions[0])}% / {round(100 * fractions[len(fractions) // 2])}% / {round(100 * fractions[-1])}% of the reach"
    )
    for est, label in LABELS.items():
        med = result.medians(est)
        cells = " / ".join(f"{v:.3f}" if math.isfinite(v) else "—" for v in (med[0], med[len(med) // 2], med[-1]))
        print(f"  {label:50s} {cells}")
    gain = 100 * result.early_improvement()
    print(
        f"  integrated vs baseline at {round(100 * fractions[0])}%: {abs(gain):.1f}% {'lower' if gain >= 0 else 'higher'} (thesis: 32.5% lower)"
    )
    print(
        f"  errors inside the 2-sigma ellipsoid: {100 * result.coverage_share('matched'):.1f}% (default: matched + evidence gate), {100 * result.coverage_share('integrated'):.1f}% (thesis' estimator)"
    )
    print_skipped(result.skipped)
    if result.detection is not None and result.idle_active is not None:
        (hit, total), (active, idle) = result.detection, result.idle_active
        print(
            f"  handovers detected within the first 30% of their reach: {hit} of {total}; idle frames marked active: {active} of {idle} ({100 * active / max(idle, 1):.1f}%)"
        )
        if result.under_way is not None:
            print(
                f"  under way by 30% of the reach (detected, or in a handover started in the annotation's 3 s look-back): {result.under_way[0]} of {result.under_way[1]}"
            )
        if result.idle_excursion is not None:
            print(
                f"  idle frames inside outward excursions of the hand like a handover's: {result.idle_excursion} of {idle} ({100 * result.idle_excursion / max(idle, 1):.1f}%)"
            )
    report_files(out, started)
    return 0


def cmd_eval_generalization(args: argparse.Namespace) -> int:
    from estimators.evaluation.outputs import write_generalization
    from estimators.evaluation.tables import check_out_dir
    from estimators.experiments.generalization import check_placements, run_generalization

    started = time.perf_counter()
    recordings, source = eval_recordings(args)
    check_placements(args.angles, args.distances)
    check_out_dir(args.out)
    result = run_generalization(
        recordings,
        angles_deg=args.angles,
        offsets_m=args.distances,
        synthetic_static_rows=args.synthetic_static,
        seed=args.seed,
        progress=progress_printer(args),
    )
    paths = write_generalization(result, args.out, source, args.seed)
    print(
        f"Experiment 2 on {len(result.names)} recordings from {source}: mean OTP error over the reach (m), median over recordings"
    )
    print_skipped(result.skipped)
    b = result.summary("giver", result.position("B"), "integrated").median
    for name in ("A", "B", "C"):
        pname = result.position(name)
        ours = result.summary("giver", pname, "integrated").median
        base = result.summary("robot", pname, "dynamic").median
        robot_int = result.summary("robot", pname, "integrated").median
        print(
            f"  {name}: proposed {ours:.3f} ({ours - b:+.3f} vs B)   baseline {base:.3f}   integrated with robot-frame models {robot_int:.3f}"
        )
    report_files(paths, started)
    return 0


def cmd_eval_response(args: argparse.Namespace) -> int:
    from estimators.evaluation.outputs import write_response
    from estimators.evaluation.response_time import STRATEGIES
    from estimators.evaluation.tables import check_out_dir
    from estimators.experiments.response import HUMAN_RESPONSE_S, run_response

    started = time.perf_counter()
    recordings, source = eval_recordings(args)
    check_out_dir(args.out)
    result = run_response(
        recordings, synthetic_static_rows=args.synthetic_static, seed=args.seed, progress=progress_printer(args)
    )
    paths = write_response(result, args.out, source, args.seed)
    print(f"Response time on {len({r.recording for r in result.rows})} recordings from {source}: median [quartiles] (s)")
    for strategy in STRATEGIES:
        s = result.summary(strategy)
        print(f"  {strategy:10s} {s.median:.3f} [{s.q25:.3f}-{s.q75:.3f}]")
    r = result.reach_summary()
    print(f"  giver's own reach {r.median:.3f} s; human receiver (thesis) {HUMAN_RESPONSE_S:.3f} s")
    report_files(paths, started)
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from estimators.evaluation.tables import check_out_dir
    from estimators.experiments.bench import TARGETS_MS, run_bench, write_bench
    from estimators.experiments.bench_shipped import bench_shipped, write_shipped

    if args.console:
        return bench_console(args)
    if args.ros:
        return bench_ros(args)
    started = time.perf_counter()
    if args.handovers < 1 or args.repeats < 1:
        raise CliError(f"--handovers and --repeats: expected at least 1, got {args.handovers} and {args.repeats}")
    check_out_dir(args.out)
    for folder in args.train_on:
        if not Path(folder).is_dir():
            raise CliError(f"{folder}: no such folder (--train-on)")
    result = run_bench(seed=args.seed, n_stream=args.handovers, repeats=args.repeats, progress=progress_printer(args))
    paths = write_bench(result, args.out)
    shipped = bench_shipped(args.repeats, progress=progress_printer(args))
    paths.append(write_shipped(shipped, args.out))
    trained = []
    if args.train_on:
        from estimators.experiments.bench_trained_on import bench_trained_on, write_trained_on

        trained = [bench_trained_on(folder, args.seed, progress=progress_printer(args)) for folder in args.train_on]
        paths.append(write_trained_on(trained, args.out))
    print(f"engine latency per stage, 16-channel model ({result.n_frames} frames): p50 / p90 / p99 / max (ms)")
    for s in result.stages:
        if s.available:
            print(f"  {s.stage:36s} {s.percentile(50):8.3f} {s.percentile(90):8.3f} {s.percentile(99):8.3f} {s.max:8.3f}")
        else:
            print(f"  {s.stage:36s} {s.note}")
    for what, seconds in result.train_s.items():
        print(f"training, {what}: {seconds:.2f} s")
    print(
        f"memory: model arrays {result.model_mb:.2f} MB, heap peak over one handover {result.engine_traced_mb:.2f} MB, process peak RSS {result.peak_rss_mb:.0f} MB"
    )
    p50_t, p99_t = TARGETS_MS["engine step, handover active"]
    for name in ("engine step, handover active", "engine step, handover active (CPU time)"):
        step = result.stage(name)
        print(f"target p50 <= {p50_t} ms, p99 <= {p99_t} ms, {name}: {'met' if step.meets((p50_t, p99_t)) else 'NOT met'}")
    print(f"load average (1 min): {result.load_average[0]:.2f} before, {result.load_average[1]:.2f} after")
    c = result.comparison
    if c is None:
        print(result.comparison_note)
    else:
        worst = max(c.max_abs_diff.values())
        print(
            f"conditioning vs movement_primitives: ours {c.ours_ms:.3f} ms, theirs {c.theirs_ms:.3f} ms -> {c.speedup:.1f}x faster; "
            f"predictions agree to {worst:.1e} ({'within' if c.agree else 'NOT within'} 1e-6)"
        )
    for r in shipped:
        print(f"shipped model on the {r.name} ({r.n_recordings} recordings):")
        for row in r.lines():
            print("  " + row.strip("| ").replace(" | ", ": "))
    for r in trained:
        print(f"model trained on {r.folder} ({r.n_recordings} recordings):")
        for row in r.lines():
            print("  " + row.strip("| ").replace(" | ", ": "))
    report_files(paths, started)
    return 0 if c is None or c.agree else 1


def bench_ros(args: argparse.Namespace) -> int:
    from console.commands.ros_bench import format_ros_bench, run_ros_bench
    from estimators.evaluation.tables import check_out_dir, write_text

    if args.ros_seconds <= 0:
        raise CliError(f"--ros-seconds: expected a positive number of seconds, got {args.ros_seconds}")
    folder = check_out_dir(args.out)
    result = run_ros_bench(args.ros_seconds)
    table = format_ros_bench(result)
    write_text(folder / "ros_bench.json", json.dumps(result, indent=2) + "\n")
    path = write_text(
        folder / "ros_bench.md",
        "# ROS benchmark: a shipped demonstration replayed against the Baxter stand-in\n\n" + table + "\n",
    )
    print(table)
    print(f"-> {path}")
    return 0


def bench_console(args: argparse.Namespace) -> int:
    from console.commands.console_bench import format_console_bench, run_console_bench
    from estimators.evaluation.tables import check_out_dir, write_text

    folder = check_out_dir(args.out)
    result = run_console_bench(
        args.console_seconds, light=not args.full, browsers=args.browsers, nice_browsers=not args.no_nice_browsers
    )
    table = format_console_bench(result)
    meshes = "collision meshes (--light)" if not args.full else "visual meshes"
    path = write_text(
        folder / "console_bench.md",
        f"# Console benchmark: simulated source, {plural(result['browsers'], 'headless Chromium client')}, {meshes}\n\n"
        + table
        + "\n",
    )
    print(table)
    print(f"-> {path}")
    return 0
