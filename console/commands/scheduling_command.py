"""`handover eval scheduling`: the one-to-many scheduler against FIFO and nearest-first (SYNTHETIC)."""

from __future__ import annotations

import argparse
import time

from console.commands.common import report_files

DECISION_TARGET_MS = 5.0


def _cmd_eval_scheduling(args: argparse.Namespace) -> int:
    import numpy as np

    from estimators.evaluation.tables import check_out_dir
    from estimators.experiments.scheduling import SCHEDULERS, SETS, run_scheduling
    from estimators.experiments.scheduling_outputs import write_scheduling
    from estimators.geometry.sensor_pose import default_hand_offset_gripper
    from estimators.io.model_folder import DEFAULT_MODEL_DIR, load_model
    from estimators.planning.reach import ReachPlanner
    from estimators.planning.scheduler import EXACT_MAX
    from estimators.synthetic.scheduling_sim import ServiceModel
    from robot.kinematics import ArmKinematics

    started = time.perf_counter()
    if args.seeds < 1:
        raise ValueError(f"--seeds: expected at least 1 scenario per size, got {args.seeds}")
    check_out_dir(args.out)
    model = load_model(args.models or DEFAULT_MODEL_DIR)
    planner = ReachPlanner(model.dynamic, ArmKinematics(model.dynamic.arm or "right"), default_hand_offset_gripper())
    result = run_scheduling(
        ServiceModel(planner), seeds=args.seeds, seed=args.seed, progress=(lambda line: print(line)) if args.verbose else None
    )
    paths = write_scheduling(result, args.out, args.seeds, args.seed)
    print(
        f"Scheduling on SYNTHETIC scenarios ({args.seeds} per size, 2-8 people, seed {args.seed}): ratio of mean waiting, optimal / baseline"
    )
    for policy in SCHEDULERS:
        for s in SETS:
            print(
                f"  {policy:18s} {s:13s} total: /FIFO {result.ratio(s, 'fifo', policy=policy):.3f}  /nearest {result.ratio(s, 'nearest', policy=policy):.3f}   "
                f"weighted: /FIFO {result.ratio(s, 'fifo', 'weighted_wait', policy):.3f}  /nearest {result.ratio(s, 'nearest', 'weighted_wait', policy):.3f}   "
                f"worst: /FIFO {result.ratio(s, 'fifo', 'worst_wait_s', policy):.3f}  /nearest {result.ratio(s, 'nearest', 'worst_wait_s', policy):.3f}"
            )
    print(
        f"  exact (<= {EXACT_MAX} waiting) vs brute force: {result.exact_checked} decisions, largest difference {result.exact_max_diff:.1e}"
    )
    print(
        f"  heuristic vs brute force: {result.heuristic_checked} decisions, mean gap {100 * result.heuristic_gap_mean:.2f}%, worst {100 * result.heuristic_gap_max:.2f}%"
    )
    ms, cpu = result.decision_s * 1e3, result.decision_cpu_s * 1e3
    for name, v in (("wall clock", ms), ("thread CPU", cpu)):
        met = "met" if np.percentile(v, 99) < DECISION_TARGET_MS else "NOT met"
        print(
            f"  one decision, 8 people, {name}: median {np.median(v):.3f} ms, p99 {np.percentile(v, 99):.3f} ms, max {v.max():.3f} ms (p99 < {DECISION_TARGET_MS:g} ms: {met})"
        )
    print(
        f"  load average (1 min) {result.load_average[0]:.1f} before, {result.load_average[1]:.1f} after the benchmark (2 cores, shared)"
    )
    report_files(paths, started)
    return 0


def add_scheduling_parser(esub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add `scheduling` to the `eval` subcommands."""
    e = esub.add_parser(
        "scheduling",
        help="one robot serving several people: the scheduler vs FIFO and nearest-first on SYNTHETIC scenarios (thesis ch. 8)",
        description="Seeded SYNTHETIC scenarios of 2-8 people arriving with requests to give or take; the scheduler minimising "
        "sum_i (C_G_i + C_D_i) t_w_i + t_total (exact up to 6 waiting, a heuristic beyond) against first-come-first-served and "
        "nearest-first: total and worst waiting as tables and a plot; exact search checked against brute force; decision time.",
    )
    e.add_argument("--out", required=True, metavar="DIR", help="folder for the CSV, Markdown and PNG files (created if missing)")
    e.add_argument("--seeds", type=int, default=40, metavar="N", help="scenarios per number of people (default: 40)")
    e.add_argument("--seed", type=int, default=0, help="seed of the scenarios (default: 0); the same seed gives the same files")
    e.add_argument("--models", metavar="DIR", help="model folder whose reach planner times the arm (default: the shipped model)")
    e.add_argument("-v", "--verbose", action="store_true", help="print progress")
    e.set_defaults(handler=_cmd_eval_scheduling)


__all__ = ["add_scheduling_parser"]
