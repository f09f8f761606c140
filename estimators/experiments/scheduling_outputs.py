"""Files of `handover eval scheduling` (SYNTHETIC scenarios): CSV, Markdown and a PNG.

| file | content |
|---|---|
| `scheduling.csv` | every scenario x policy: total, weighted and worst waiting, cost J |
| `scheduling_summary.csv` | means per set and policy, and the ratios optimal / FIFO, optimal / nearest |
| `scheduling.md` | the tables, the exact-vs-brute-force check, the heuristic's gap, the decision time |
| `scheduling.png` | mean total and worst waiting against the number of people, per policy and set |
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from estimators.evaluation.plots import BASELINE, PROPOSED, save_png
from estimators.evaluation.tables import Table, check_out_dir, markdown_document, write_text
from estimators.experiments.scheduling import ARRIVALS, EVAL_POLICIES, PEOPLE, SETS, SchedulingResult
from estimators.planning.scheduler import EXACT_MAX

POLICY_STYLE = {
    "optimal": dict(color=PROPOSED, marker="o", lw=2.2),
    ARRIVALS: dict(color="#9467bd", marker="D", lw=1.8, ls=":"),
    "fifo": dict(color=BASELINE, marker="s", lw=1.5, ls="--"),
    "nearest": dict(color="#7f7f7f", marker="^", lw=1.5, ls="-."),
}


def scheduling_figure(result: SchedulingResult) -> Figure:
    """Mean total, weighted and worst waiting per number of people (rows), per scenario set (columns)."""
    fig = Figure(figsize=(11.0, 9.0))
    rows = (
        ("total_wait_s", "total waiting, mean (s)"),
        ("weighted_wait", "weighted waiting Σ(C_G+C_D)t_w, mean"),
        ("worst_wait_s", "worst waiting, mean (s)"),
    )
    axes = fig.subplots(len(rows), len(SETS), sharex=True)
    for col, s in enumerate(SETS):
        for row, (measure, label) in enumerate(rows):
            ax = axes[row, col]
            for policy in EVAL_POLICIES:
                ax.plot(PEOPLE, [result.mean(s, policy, measure, n) for n in PEOPLE], label=policy, **POLICY_STYLE[policy])
            ax.set_ylabel(label, fontsize=8.5)
            ax.grid(alpha=0.3)
            if row == 0:
                ratios = (
                    f"optimal/FIFO {result.ratio(s, 'fifo'):.3f}, optimal/nearest {result.ratio(s, 'nearest'):.3f}\n"
                    f"+arrivals/FIFO {result.ratio(s, 'fifo', policy=ARRIVALS):.3f}, +arrivals/nearest {result.ratio(s, 'nearest', policy=ARRIVALS):.3f}"
                )
                ax.set_title(f"{s} (SYNTHETIC)\n{ratios}", fontsize=9)
            elif row == len(rows) - 1:
                ax.set_xlabel("people in the scenario (arriving over time)")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    return fig


def write_scheduling(result: SchedulingResult, out: str | Path, seeds: int, seed: int) -> list[Path]:
    """The evaluation's files in `out`; returns their paths."""
    folder = check_out_dir(out)
    ms = result.decision_s * 1e3
    cpu = result.decision_cpu_s * 1e3
    notes = [
        f"SYNTHETIC scenarios: {seeds} per size, 2-8 people arriving over time (exponential gaps, mean 1.5 s), seed {seed}; "
        "travel between targets from the reach planner (IK + minimum-jerk joint path at 90% of the speed limits), dwell 1.2 s "
        "(robot takes) / 1.5 s (robot gives).",
        "Waiting: from a person's request to the end of their handover. Weighted waiting: sum (C_G + C_D) t_w, the term the "
        "scheduler minimises with t_total; in the 'equal weights' set it is twice the total waiting.",
        "'optimal' plans over the queue alone (rolling horizon: re-planned whenever the arm is free); 'optimal + arrivals' adds the "
        "expected weighted waiting of people still to come, lambda * mean weight * T^2 / 2 for a plan of makespan T, lambda the "
        "arrival rate observed so far in the scenario (no constant tuned). Intervals: 95% paired bootstrap over the scenarios.",
        f"Exact search (<= {EXACT_MAX} waiting) against brute force over all orders: {result.exact_checked} decisions, largest cost "
        f"difference {result.exact_max_diff:.2e}.",
        f"Decisions with more than {EXACT_MAX} waiting in the runs (the heuristic): {result.online_heuristic}. "
        f"Heuristic against brute force: {result.heuristic_checked} decisions (those, and 100 seeded instances with 7 or 8 people all waiting), mean gap "
        f"{100 * result.heuristic_gap_mean:.2f}%, worst {100 * result.heuristic_gap_max:.2f}%.",
        f"One decision for 8 people (instance from cached IK + search), {ms.size} repeats: wall clock median {np.median(ms):.3f} ms, "
        f"p99 {np.percentile(ms, 99):.3f} ms, max {ms.max():.3f} ms; thread CPU median {np.median(cpu):.3f} ms, p99 {np.percentile(cpu, 99):.3f} ms, "
        f"max {cpu.max():.3f} ms (1-minute load average {result.load_average[0]:.1f} before, {result.load_average[1]:.1f} after, 2 cores).",
    ]
    sections = [
        ("Means per set and policy", result.summary_table().to_markdown()),
        ("Ratios of means (below 1: the scheduler waits less)", result.ratios_table().to_markdown()),
        ("Ratios with 95% bootstrap intervals", result.intervals_table().to_markdown()),
    ]
    for s in SETS:
        sections.append((f"Total waiting (s) per number of people, {s}", result.per_n_table(s).to_markdown()))
    text = markdown_document("One robot, several people: scheduling (SYNTHETIC scenarios)", sections, notes)
    summary = Table(result.summary_table().columns, result.summary_table().rows)
    return [
        write_text(folder / "scheduling.csv", result.table().to_csv()),
        write_text(
            folder / "scheduling_summary.csv",
            summary.to_csv() + "\n" + result.ratios_table().to_csv() + "\n" + result.intervals_table().to_csv(),
        ),
        write_text(folder / "scheduling.md", text),
        save_png(scheduling_figure(result), folder / "scheduling.png"),
    ]


__all__ = ["scheduling_figure", "write_scheduling"]
