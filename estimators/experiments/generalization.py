"""Experiment 2 of the thesis (6.3, Fig. 6.3): the OTP error with the giver standing elsewhere.

The models are taught with the giver where the recordings were made (position B); the
held-out recording is then moved rigidly, as if the same giver had made the same reach
standing elsewhere around the robot, and run through the engine as if live:

- **positions A, B, C** of the thesis' study (METHOD.md, 3.1): B where the giver was
  recorded, A and C turned about the robot's vertical axis by -40 and +30 degrees (the
  study's orientation labels, `estimators.synthetic.synthetic_giver.STUDY_POSITIONS`; A is farther
  from B than C, as in the thesis);
- a **sweep of angles** about the robot (`estimators.evaluation.scoring.rotated_about_robot`);
- a **sweep of distances**: the giver moved toward or away from the robot along the
  horizontal line from the robot through the giver's starting hand position.

Two model sets are trained per fold (leave-one-recording-out, `leave_one_out_variants`):
the proposed giver-frame models and the same models learned in the robot frame (the thesis'
baseline). The error of a recording is its mean over the moments 10 %, ..., 90 % of its reach
(the thesis reports one "average estimation error" per position); medians and quartiles are
over recordings.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from estimators.evaluation.scoring import FRACTIONS, LooResult, leave_one_out_variants, rotated_about_robot
from estimators.evaluation.tables import Summary, Table, summarize
from estimators.geometry.frames import recording_in_robot_frame, shoulder_midpoint
from estimators.io.recordings import Recording
from estimators.synthetic.giver_population import STUDY_POSITIONS
from robot.transforms import Pose

POSITION_ANGLES_DEG: dict[str, float] = {name: round(math.degrees(angle), 6) for name, (_, angle) in STUDY_POSITIONS.items()}
DEFAULT_ANGLES_DEG = (-60.0, -40.0, -20.0, 0.0, 20.0, 30.0, 40.0, 60.0)
DEFAULT_DISTANCE_OFFSETS_M = (-0.3, -0.15, 0.0, 0.15, 0.3)
MODELS = ("giver", "robot")
ESTIMATES = ("integrated", "dynamic", "static")
# Thesis 6.3, average estimation errors (m) at positions A and C.
THESIS_ERRORS_M = {("robot", "dynamic"): {"A": 0.8322, "C": 0.4075}, ("giver", "integrated"): {"A": 0.174, "C": 0.167}}
Progress = Callable[[str], None]


@dataclass(frozen=True)
class Placement:
    """Where the held-out giver is put, relative to where it was recorded.

    Attributes:
        angle_deg: rotation about the robot's vertical axis (positive: counter-clockwise seen from above).
        offset_m: move along the robot-giver line (positive: away from the robot).
    """

    angle_deg: float = 0.0
    offset_m: float = 0.0

    @property
    def name(self) -> str:
        return f"angle{self.angle_deg:+g}_offset{self.offset_m:+g}"


def giver_start_position(rec: Recording) -> np.ndarray:
    """Where the giver starts, robot frame (3,): the shoulder midpoint, else the first tracked hand.

    Raises:
        ValueError: when neither shoulders nor a hand are ever tracked.
    """
    positions = recording_in_robot_frame(rec)
    shoulders = shoulder_midpoint(positions)
    candidates = [] if shoulders is None else [shoulders]
    candidates += [positions[k] for k in ("right_hand", "left_hand") if k in positions]
    for points in candidates:
        finite = np.flatnonzero(np.all(np.isfinite(points), axis=1))
        if finite.size:
            return points[finite[0]]
    raise ValueError(f"{rec.name}: no tracked shoulders or hand to place the giver by")


def moved_along_robot_line(rec: Recording, offset_m: float) -> Recording:
    """The recording with the giver moved `offset_m` away from the robot (toward it if negative).

    The move is a horizontal translation along the line from the robot's vertical axis
    through the giver's start position (`giver_start_position`); the result is in the robot
    frame (identity sensor pose), like `rotated_about_robot`.
    """
    start = giver_start_position(rec)
    direction = np.array([start[0], start[1], 0.0])
    norm = float(np.linalg.norm(direction))
    if norm < 1e-9:
        raise ValueError(f"{rec.name}: the giver starts on the robot's vertical axis; no direction to move along")
    shift = offset_m * direction / norm
    positions = recording_in_robot_frame(rec)
    joints = {k: positions[k] + shift for k in rec.joints}
    points = {k: positions[k] + shift for k in rec.points}
    meta = replace(rec.meta, sensor_pose=Pose.identity())
    return replace(rec, name=f"{rec.name}_move{offset_m:+g}", joints=joints, points=points, meta=meta)


def placed(rec: Recording, placement: Placement) -> Recording:
    """The recording moved by `placement`: first along the robot-giver line, then turned about the robot."""
    out = rec if placement.offset_m == 0.0 else moved_along_robot_line(rec, placement.offset_m)
    return out if placement.angle_deg == 0.0 else rotated_about_robot(out, placement.angle_deg)


def check_placements(angles_deg: Sequence[float], offsets_m: Sequence[float]) -> None:
    """Raises ValueError on an angle outside [-180, 180] degrees or an offset outside [-0.8, 0.8] m."""
    for a in angles_deg:
        if not (math.isfinite(a) and -180.0 <= a <= 180.0):
            raise ValueError(f"angles: expected degrees in [-180, 180], got {a!r}")
    for d in offsets_m:
        if not (math.isfinite(d) and -0.8 <= d <= 0.8):
            raise ValueError(f"distances: expected offsets in metres within [-0.8, 0.8], got {d!r}")


@dataclass(frozen=True)
class GeneralizationResult:
    """Errors per placement and model set.

    Attributes:
        names: recording names.
        fractions: shares of the reach at which errors were measured.
        placements: placement name -> Placement.
        results: (model set "giver" | "robot", placement name) -> LooResult.
        giver_distance_m: placement name -> median horizontal robot-giver distance (m) there.
        angles_deg, offsets_m: the sweeps asked for.
    """

    names: tuple[str, ...]
    fractions: tuple[float, ...]
    placements: dict[str, Placement]
    results: dict[tuple[str, str], LooResult]
    giver_distance_m: dict[str, float]
    angles_deg: tuple[float, ...]
    offsets_m: tuple[float, ...]

    @property
    def skipped(self) -> tuple[str, ...]:
        """The recordings left unscored, without an observed reach (the same in every result)."""
        return next(iter(self.results.values())).skipped

    def mean_errors(self, model: str, placement: str, estimate: str) -> np.ndarray:
        """Per recording, the error averaged over the fractions where it is defined, shape (n,)."""
        e = self.results[(model, placement)].errors[estimate]
        out = np.full(e.shape[0], np.nan)
        finite = np.isfinite(e)
        rows = finite.any(axis=1)
        out[rows] = np.nanmean(np.where(finite, e, np.nan)[rows], axis=1)
        return out

    def summary(self, model: str, placement: str, estimate: str) -> Summary:
        return summarize(self.mean_errors(model, placement, estimate))

    def position(self, name: str) -> str:
        """Placement name of study position A, B or C."""
        return Placement(POSITION_ANGLES_DEG[name], 0.0).name

    def table(self) -> Table:
        """Long format: one row per placement, model set, estimate and fraction ("mean" = over all)."""
        rows = []
        for pname, p in self.placements.items():
            label = next((k for k in POSITION_ANGLES_DEG if self.position(k) == pname), "")
            for model in MODELS:
                for est in ESTIMATES:
                    s = self.summary(model, pname, est)
                    rows.append(
                        (
                            pname,
                            label,
                            p.angle_deg,
                            p.offset_m,
                            self.giver_distance_m[pname],
                            model,
                            est,
                            "mean",
                            s.median,
                            s.q25,
                            s.q75,
                            s.n,
                        )
                    )
                    loo = self.results[(model, pname)]
                    for j, f in enumerate(self.fractions):
                        sf = summarize(loo.errors[est][:, j])
                        rows.append(
                            (
                                pname,
                                label,
                                p.angle_deg,
                                p.offset_m,
                                self.giver_distance_m[pname],
                                model,
                                est,
                                f"{f:.2f}",
                                sf.median,
                                sf.q25,
                                sf.q75,
                                sf.n,
                            )
                        )
        columns = (
            "placement",
            "position",
            "angle_deg",
            "offset_m",
            "giver_distance_m",
            "model_frame",
            "estimate",
            "fraction_observed",
            "median_m",
            "q25_m",
            "q75_m",
            "n",
        )
        return Table(columns, tuple(rows))

    def positions_markdown(self) -> str:
        """A / B / C: proposed vs baseline, mean error over the reach, median [quartiles]."""
        head = (
            "| position | giver–robot (m) | proposed: integrated, giver frame | integrated, robot-frame models | "
            "baseline: dynamic, robot frame | proposed − B |"
        )
        rows = [head, "|---|---|---|---|---|---|"]
        b = self.summary("giver", self.position("B"), "integrated").median
        for name in ("A", "B", "C"):
            pname = self.position(name)
            cells = []
            for model, est in (("giver", "integrated"), ("robot", "integrated"), ("robot", "dynamic")):
                s = self.summary(model, pname, est)
                cells.append(f"{s.median:.3f} [{s.q25:.3f}–{s.q75:.3f}]")
            delta = self.summary("giver", pname, "integrated").median - b
            rows.append(
                f"| {name} ({POSITION_ANGLES_DEG[name]:+g}°) | {self.giver_distance_m[pname]:.2f} | "
                + " | ".join(cells)
                + f" | {delta:+.3f} |"
            )
        return "\n".join(rows)

    def sweep_markdown(self, kind: str) -> str:
        """The angle (kind "angle") or distance (kind "offset") sweep: median mean error (m)."""
        values = self.angles_deg if kind == "angle" else self.offsets_m
        col = "angle (°)" if kind == "angle" else "offset (m)"
        rows = [
            f"| {col} | giver–robot (m) | proposed: integrated, giver frame | baseline: dynamic, robot frame | integrated, robot-frame models |",
            "|---|---|---|---|---|",
        ]
        for v in values:
            p = Placement(v, 0.0) if kind == "angle" else Placement(0.0, v)
            cells = [
                f"{self.summary(m, p.name, e).median:.3f}"
                for m, e in (("giver", "integrated"), ("robot", "dynamic"), ("robot", "integrated"))
            ]
            rows.append(f"| {v:+g} | {self.giver_distance_m[p.name]:.2f} | " + " | ".join(cells) + " |")
        return "\n".join(rows)


def run_generalization(
    recordings: Sequence[Recording],
    *,
    angles_deg: Sequence[float] = DEFAULT_ANGLES_DEG,
    offsets_m: Sequence[float] = DEFAULT_DISTANCE_OFFSETS_M,
    fractions: Sequence[float] = FRACTIONS,
    synthetic_static_rows: int = 150,
    seed: int = 0,
    progress: Progress | None = None,
) -> GeneralizationResult:
    """Experiment 2 on `recordings` (at least 3). Positions A, B, C are always included.

    Raises:
        ValueError: on fewer than 3 recordings or a placement out of range.
    """
    if len(recordings) < 3:
        raise ValueError(f"{len(recordings)} recordings: leave-one-out needs at least 3")
    check_placements(angles_deg, offsets_m)
    report = progress or (lambda line: None)
    wanted = [Placement(a, 0.0) for a in angles_deg] + [Placement(0.0, d) for d in offsets_m]
    wanted += [Placement(POSITION_ANGLES_DEG[k], 0.0) for k in ("A", "B", "C")]
    placements: dict[str, Placement] = {}
    for p in wanted:
        placements.setdefault(p.name, p)
    placements = dict(sorted(placements.items(), key=lambda kv: (kv[1].offset_m, kv[1].angle_deg)))
    variants: dict[str, Callable[[Recording], Recording] | None] = {
        name: (None if p == Placement() else functools.partial(placed, placement=p)) for name, p in placements.items()
    }
    distances = {}
    for name, p in placements.items():
        starts = [giver_start_position(placed(r, p)) for r in recordings]
        distances[name] = float(np.median([np.hypot(s[0], s[1]) for s in starts]))
    results: dict[tuple[str, str], LooResult] = {}
    for model in MODELS:
        report(f"leave-one-out over {len(recordings)} recordings x {len(placements)} placements, {model}-frame models")
        out = leave_one_out_variants(
            recordings, variants, fractions=fractions, synthetic_static_rows=synthetic_static_rows, seed=seed, frame_mode=model
        )
        for name, loo in out.items():
            results[(model, name)] = loo
    names = results[(MODELS[0], next(iter(placements)))].names
    return GeneralizationResult(
        names, tuple(float(f) for f in fractions), placements, results, distances, tuple(angles_deg), tuple(offsets_m)
    )


__all__ = [
    "DEFAULT_ANGLES_DEG",
    "DEFAULT_DISTANCE_OFFSETS_M",
    "POSITION_ANGLES_DEG",
    "THESIS_ERRORS_M",
    "GeneralizationResult",
    "Placement",
    "check_placements",
    "giver_start_position",
    "moved_along_robot_line",
    "placed",
    "run_generalization",
]
