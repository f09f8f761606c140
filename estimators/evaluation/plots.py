"""PNG figures of the experiments, drawn like the thesis' Fig. 6.1-6.3 (matplotlib, Agg, no pyplot).

Baseline in red, proposed in blue, as in the thesis. Figures are built on a bare
`matplotlib.figure.Figure` with an Agg canvas (no pyplot, no global backend switch, safe off
the main thread) and rendered to PNG bytes; `save_png` writes them atomically.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from estimators.evaluation.response_time import STRATEGIES
from estimators.evaluation.tables import write_bytes
from estimators.experiments.accuracy import LABELS, AccuracyResult
from estimators.experiments.generalization import POSITION_ANGLES_DEG, GeneralizationResult, Placement
from estimators.experiments.response import HUMAN_RESPONSE_S, ResponseExperiment

BASELINE = "#c0392b"
PROPOSED = "#1f5fa8"
STYLES = {
    "baseline": dict(color=BASELINE, lw=2.2, marker="o"),
    "integrated": dict(color=PROPOSED, lw=2.2, marker="o"),
    "static": dict(color="#2e8b57", lw=1.4, ls="--", marker="s", ms=4),
    "dynamic": dict(color="#7d3c98", lw=1.4, ls="-.", marker="^", ms=4),
    "hand": dict(color="#7f7f7f", lw=1.2, ls=":", marker="."),
    "mean_otp": dict(color="#222222", lw=1.0, ls=(0, (6, 3))),
    "nearest": dict(color="#b8860b", lw=1.4, ls="--", marker="d", ms=4),
    "nearest_robot": dict(color="#b8860b", lw=1.0, ls=":", marker="d", ms=3),
    "matched": dict(color="#17becf", lw=1.8, marker="v", ms=5),
}


def png_bytes(fig: Figure, dpi: int = 110) -> bytes:
    """The figure rendered to PNG by Agg."""
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    return buf.getvalue()


def save_png(fig: Figure, path: Path) -> Path:
    """Render and write atomically; returns the path."""
    return write_bytes(path, png_bytes(fig))


def _band(ax: Axes, x: np.ndarray, lo: np.ndarray, hi: np.ndarray, color: str) -> None:
    ok = np.isfinite(lo) & np.isfinite(hi)
    if ok.any():
        ax.fill_between(x[ok], lo[ok], hi[ok], color=color, alpha=0.15, lw=0)


def accuracy_figure(result: AccuracyResult) -> Figure:
    """Fig. 6.1: median OTP error against the share of the reach observed, quartile bands for baseline and proposed."""
    fig = Figure(figsize=(7.5, 4.6))
    ax = fig.subplots()
    x = 100.0 * np.array(result.fractions)
    for est in ("mean_otp", "hand", "nearest", "nearest_robot", "static", "dynamic", "baseline", "matched", "integrated"):
        summary = result.summary(est)
        med = np.array([s.median for s in summary])
        if not np.any(np.isfinite(med)):
            continue
        if est in ("baseline", "integrated"):
            _band(ax, x, np.array([s.q25 for s in summary]), np.array([s.q75 for s in summary]), STYLES[est]["color"])  # type: ignore[arg-type]  # STYLES mixes str and float values; "color" is a str
        ax.plot(x, med, label=LABELS[est], **STYLES[est])  # type: ignore[arg-type]  # matplotlib types each plot() keyword; STYLES mixes str and float
    ax.set_xlabel("share of the giver's reach observed (%)")
    unit = "annotated reaches" if result.detection is not None else "recordings"
    ax.set_ylabel(f"OTP error, median over {unit} (m)")
    ax.set_title(f"OTP estimation error ({len(result.names)} {unit})")
    ax.set_xticks(x)
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    return fig


def generalization_figure(result: GeneralizationResult) -> Figure:
    """Fig. 6.3: positions A/B/C as bars, then the angle and distance sweeps (baseline vs proposed)."""
    fig = Figure(figsize=(13.0, 4.4))
    ax_bar, ax_angle, ax_dist = fig.subplots(1, 3, gridspec_kw={"width_ratios": [1.0, 1.4, 1.2]})
    series = (
        ("robot", "dynamic", "baseline: ProMP, robot frame", BASELINE),
        ("giver", "integrated", "proposed: integrated, giver frame", PROPOSED),
    )
    names = ("A", "B", "C")
    for k, (model, est, label, color) in enumerate(series):
        s = [result.summary(model, result.position(n), est) for n in names]
        med = np.array([v.median for v in s])
        err = np.array([[v.median - v.q25 for v in s], [v.q75 - v.median for v in s]])
        ax_bar.bar(np.arange(3) + (k - 0.5) * 0.38, med, 0.38, yerr=err, color=color, alpha=0.85, capsize=3, label=label)
    ax_bar.set_xticks(np.arange(3), [f"{n} ({POSITION_ANGLES_DEG[n]:+g}°)" for n in names])
    ax_bar.set_ylabel("OTP error, mean over 10–90 % of the reach (m)")
    ax_bar.set_title("giver at the study positions")
    ax_bar.legend(fontsize=7, loc="upper left")
    extra = ("robot", "integrated", "integrated, robot-frame models", "#e67e22")
    for ax, kind in ((ax_angle, "angle"), (ax_dist, "offset")):
        values = result.angles_deg if kind == "angle" else result.offsets_m
        places = [Placement(v, 0.0) if kind == "angle" else Placement(0.0, v) for v in values]
        x = np.array(values, dtype=float) if kind == "angle" else np.array([result.giver_distance_m[p.name] for p in places])
        order = np.argsort(x)
        for model, est, label, color in (*series, extra):
            s = [result.summary(model, p.name, est) for p in places]
            med, lo, hi = (np.array([getattr(v, a) for v in s])[order] for a in ("median", "q25", "q75"))
            _band(ax, x[order], lo, hi, color)
            ax.plot(
                x[order],
                med,
                color=color,
                marker="o",
                lw=2.0 if model == "giver" or est == "dynamic" else 1.2,
                ls="-" if est == "dynamic" or model == "giver" else "--",
                label=label,
            )
        ax.set_ylim(bottom=0.0)
        ax.grid(alpha=0.3)
    top = ax_angle.get_ylim()[1]
    for n, a in POSITION_ANGLES_DEG.items():
        ax_angle.axvline(a, color="#999999", lw=0.8, ls=":")
        ax_angle.text(a + 1.0, 0.02 * top, n, ha="left", va="bottom", fontsize=9, color="#555555")
    ax_angle.set_xlabel("giver turned about the robot from where it was recorded (°)")
    ax_angle.set_title("angle sweep (A, B, C marked)")
    ax_angle.legend(fontsize=7, loc="upper center")
    ax_dist.set_xlabel("giver's start distance from the robot (m)")
    ax_dist.set_title("distance sweep")
    fig.tight_layout()
    return fig


def response_figure(result: ResponseExperiment) -> Figure:
    """Fig. 6.2: response times per strategy (box plots), with the human receiver's and the giver's reach time."""
    fig = Figure(figsize=(6.8, 4.6))
    ax = fig.subplots()
    data = [result.values(s) for s in STRATEGIES]
    finite = [d[np.isfinite(d)] for d in data]
    colors = {"integrated": PROPOSED, "baseline": BASELINE, "oracle": "#7f7f7f"}
    box = ax.boxplot(finite, patch_artist=True, widths=0.55, showfliers=True)
    ax.set_xticks(np.arange(1, len(STRATEGIES) + 1), [f"{s}\n(n={d.size})" for s, d in zip(STRATEGIES, finite)])
    for patch, s in zip(box["boxes"], STRATEGIES):
        patch.set_facecolor(colors[s])
        patch.set_alpha(0.55)
    for k, (_, d) in enumerate(zip(STRATEGIES, finite)):
        if d.size:
            ax.plot(k + 1, float(np.mean(d)), marker="D", color="black", ms=5, label="mean" if k == 0 else None)
    reach = result.reach_summary().median
    ax.axhline(
        HUMAN_RESPONSE_S, color="#2e8b57", ls="--", lw=1.3, label=f"human receiver, thesis' study ({HUMAN_RESPONSE_S:.3f} s)"
    )
    if np.isfinite(reach):
        ax.axhline(reach, color="#555555", ls=":", lw=1.3, label=f"giver's own reach, median ({reach:.2f} s)")
    ax.set_ylabel("response time: handover start → gripper at the OTP (s)")
    ax.set_title("Response time on the simulated Baxter arm (leave-one-out)")
    ax.set_ylim(bottom=0.0)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8, loc="center right")
    fig.tight_layout()
    return fig


def bench_figure(stages: Sequence[str], p50_ms: Sequence[float], p99_ms: Sequence[float], title: str) -> Figure:
    """Latency per stage: p50 and p99 (ms, log scale); stages without numbers are left empty."""
    fig = Figure(figsize=(7.5, 0.45 * len(stages) + 1.4))
    ax = fig.subplots()
    y = np.arange(len(stages))
    p50 = np.array(p50_ms, dtype=float)
    p99 = np.array(p99_ms, dtype=float)
    ok = np.isfinite(p50) & (p50 > 0)
    ax.barh(y[ok] + 0.18, p99[ok], 0.36, color=BASELINE, alpha=0.7, label="p99")
    ax.barh(y[ok] - 0.18, p50[ok], 0.36, color=PROPOSED, alpha=0.85, label="p50")
    for yi in y[~ok]:
        ax.text(1e-3, yi, "not available", va="center", fontsize=8, color="#777777")
    ax.set_yticks(y, list(stages))
    ax.invert_yaxis()
    ax.set_xscale("log")
    right = float(np.nanmax(p99[ok])) * 30.0 if ok.any() else 10.0  # room for the legend
    ax.set_xlim(1e-3, right)
    ax.set_xlabel("milliseconds per call (log scale)")
    ax.set_title(title)
    ax.grid(axis="x", alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    return fig


__all__ = ["accuracy_figure", "bench_figure", "generalization_figure", "png_bytes", "response_figure", "save_png"]
