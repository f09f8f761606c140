"""`handover bench`: engine latency per stage, training time and memory, and the conditioning
step side by side with movement_primitives (DFKI), the peer library.

What is measured (all on one core: run with ``OPENBLAS_NUM_THREADS=1``, as the console does):

- a **16-channel** interaction model (hand 3 + grasp points 6 + robot arm 7), trained on
  SYNTHETIC handovers (`estimators.synthetic.synthetic_giver`, giver at B) with synthetic grasp points
  (two contacts 3 cm either side of the hand, 3 mm jitter): the shipped demonstrations have
  no grasp points. Training time and the model's size;
- the **engine** stepping through synthetic 30 Hz handovers at positions A, B and C (a new
  hand sample every frame: the costly case), per stage: skeleton cleaning (its own pass over
  the same frames), intent, static OTP (the tree ensemble, timed per evaluation: the engine
  re-evaluates it at most every 2 s while idle and freezes it during a handover), phase
  estimation and conditioning (`DynamicModel.timing_hook`), integration, the whole step, and
  reach planning (`ReachPlanner.plan` toward each new integrated OTP, as `ReachDriver` does
  when the target moves);
- **conditioning vs movement_primitives**: the engine's conditioning task (the 16-channel
  prior, 20 observed samples of the hand channels only, predicted OTP mean / covariance and
  the robot joint path) done by our `ProMP.condition` and by movement_primitives'
  `ProMP.condition_position`, one call per sample (what its `via_points` does), with the same
  basis (its centres and width), weights, covariance and noise. It has no partial
  observation: the unobserved channels get a variance of `UNOBSERVED_VAR`, which makes their
  influence vanish (below 1e-9 here). Predictions must agree within `AGREEMENT_TOL`.
"""

from __future__ import annotations

import math
import os
import resource
import time
import tracemalloc
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Protocol

import numpy as np

from estimators.engine import Engine
from estimators.evaluation.tables import Table, check_out_dir, markdown_document, write_text
from estimators.geometry.frames import BodiesFrame, Frame, frames_of
from estimators.io.model_folder import HandoverModel
from estimators.io.recordings import Recording
from estimators.learning.training import train_model
from estimators.promp import GaussianBasis, ProMP
from estimators.sensing.skeleton_cleaning import SkeletonCleaner
from estimators.synthetic.synthetic_giver import synthesize_dataset

GRASP_HALF_WIDTH_M = 0.03
GRASP_JITTER_M = 0.003
UNOBSERVED_VAR = 1e12
AGREEMENT_TOL = 1e-6
N_OBSERVED = 20  # samples the engine conditions on (MAX_OBSERVATIONS)
N_PATH = 20
MIXTURE_STAGE = "mixture (matched demonstrations)"
STAGES = (
    "cleaning",
    "intent",
    "static OTP (ensemble evaluation)",
    MIXTURE_STAGE,
    "phase estimation",
    "conditioning",
    "integration",
    "engine step, handover active",
    "engine step, every frame",
    "engine step, handover active (CPU time)",
    "engine step, every frame (CPU time)",
    "reach planning (per re-plan)",
)
TARGETS_MS = {"engine step, handover active": (0.5, 2.0)}  # (p50, p99) targets of issue 7


# --------------------------------------------------------------------------- data


def with_synthetic_grasp_points(rec: Recording, rng: np.random.Generator) -> Recording:
    """The recording with SYNTHETIC grasp points: two contacts either side of the handing hand."""
    hand_name = f"{rec.meta.giver_hand or 'right'}_hand"
    hand = rec.joints[hand_name]
    offset = np.array([0.0, GRASP_HALF_WIDTH_M, 0.0])
    points = dict(rec.points)
    points["grasp1"] = hand + offset + rng.normal(0.0, GRASP_JITTER_M, hand.shape)
    points["grasp2"] = hand - offset + rng.normal(0.0, GRASP_JITTER_M, hand.shape)
    return replace(rec, points=points)


def bench_recordings(n: int, seed: int, positions: Sequence[str]) -> list[Recording]:
    """`n` synthetic handovers with synthetic grasp points (deterministic for `seed`)."""
    rng = np.random.default_rng(seed)
    return [with_synthetic_grasp_points(r, rng) for r in synthesize_dataset(n, seed, positions=tuple(positions))]


# --------------------------------------------------------------------------- stage timings


@dataclass(frozen=True)
class StageTiming:
    """Latencies of one stage (ms), or why there are none.

    Attributes:
        stage: stage name.
        samples_ms: one value per call, shape (n,); empty when not measured.
        note: how it was measured, or why it is not available.
    """

    stage: str
    samples_ms: np.ndarray
    note: str = ""

    @property
    def available(self) -> bool:
        return self.samples_ms.size > 0

    def percentile(self, q: float) -> float:
        return float(np.percentile(self.samples_ms, q)) if self.available else math.nan

    @property
    def max(self) -> float:
        return float(self.samples_ms.max()) if self.available else math.nan

    def meets(self, target_ms: tuple[float, float]) -> bool:
        """Whether p50 and p99 are within a (p50, p99) target, in ms (not when unmeasured)."""
        return self.percentile(50) <= target_ms[0] and self.percentile(99) <= target_ms[1]


@dataclass
class _Collector:
    samples: dict[str, list[float]] = field(default_factory=dict)

    def add(self, stage: str, ms: float) -> None:
        self.samples.setdefault(stage, []).append(ms)

    def array(self, stage: str) -> np.ndarray:
        return np.array(self.samples.get(stage, []), dtype=float)


def frame_streams(recordings: Sequence[Recording], model: HandoverModel) -> list[tuple[Recording, list[Frame]]]:
    """Each recording with its robot-frame frames (its sidecar's sensor pose, else the model's)."""
    return [(r, list(frames_of(r, r.meta.sensor_pose or model.sensor_pose))) for r in recordings]


def recording_engine(model: HandoverModel, rec: Recording) -> Engine:
    """An engine for one recording: its sidecar's sensor pose (else the model's), giving hand and labels."""
    pose = rec.meta.sensor_pose or model.sensor_pose
    return Engine(model, pose, giver_hand=rec.meta.giver_hand, skeleton_labels=rec.meta.skeleton_labels)


def time_engine(
    model: HandoverModel, streams: list[tuple[Recording, list[Frame]]], repeats: int, plan: bool = True
) -> dict[str, np.ndarray]:
    """Step the engine through every stream `repeats` times (after one warm-up pass).

    Returns:
        stage -> per-call milliseconds.
    """
    from estimators.geometry.sensor_pose import default_hand_offset_gripper
    from estimators.planning.reach import REPLAN_DISTANCE, ReachPlanner
    from robot.baxter import check_arm
    from robot.kinematics import ArmKinematics

    c = _Collector()
    planner = None
    if plan:
        planner = ReachPlanner(
            model.dynamic, ArmKinematics(check_arm(model.dynamic.arm or "right")), default_hand_offset_gripper()
        )
    home = planner.model_start_joints() if planner else None
    for rep in range(repeats + 1):
        record = rep > 0
        model.dynamic.timing_hook = c.add if record else None
        for rec, frames in streams:
            engine = recording_engine(model, rec)
            last_otp: np.ndarray | None = None
            for frame in frames:
                c0 = time.thread_time()
                t0 = time.perf_counter()
                e = engine.step(frame)
                ms = (time.perf_counter() - t0) * 1e3
                cpu_ms = (time.thread_time() - c0) * 1e3
                if not record:
                    continue
                c.add("engine step, every frame", ms)
                c.add("engine step, every frame (CPU time)", cpu_ms)
                if e.active and not e.started:
                    c.add("engine step, handover active", ms)
                    c.add("engine step, handover active (CPU time)", cpu_ms)
                for key, stage in (("intent", "intent"), ("mixture", MIXTURE_STAGE), ("integration", "integration")):
                    if key in e.timings_ms:
                        c.add(stage, e.timings_ms[key])
                if planner and home is not None and e.active and e.integrated_otp is not None and e.posterior is not None:
                    if (
                        last_otp is None or float(np.linalg.norm(e.integrated_otp - last_otp)) > REPLAN_DISTANCE
                    ):  # ReachDriver's rule
                        t1 = time.perf_counter()
                        planner.plan(e.t, home, e.integrated_otp, 1.0, e.posterior, 0.0)
                        c.add("reach planning (per re-plan)", (time.perf_counter() - t1) * 1e3)
                        last_otp = e.integrated_otp
    model.dynamic.timing_hook = None
    out = {stage: c.array(stage) for stage in c.samples}
    out["phase estimation"] = c.array("phase")
    out["conditioning"] = c.array("conditioning")
    return out


def time_static(model: HandoverModel, streams: list[tuple[Recording, list[Frame]]], n_calls: int) -> np.ndarray:
    """Milliseconds per evaluation of the static OTP ensemble, on frames spread over the streams."""
    frames = [(rec, f) for rec, fs in streams for f in fs[:: max(1, len(fs) // 5)]]
    out = []
    for k in range(n_calls):
        rec, f = frames[k % len(frames)]
        joints = {j: v for j, v in f.joints.items() if np.all(np.isfinite(v))}
        hand = rec.meta.giver_hand or "right"
        t0 = time.perf_counter()
        model.static_otp(joints, hand)
        out.append((time.perf_counter() - t0) * 1e3)
    return np.array(out[1:] if len(out) > 1 else out)


def time_cleaning(streams: list[tuple[Recording, list[Frame]]], repeats: int) -> StageTiming:
    """Milliseconds per frame of `estimators.sensing.skeleton_cleaning.SkeletonCleaner` (one body in view)."""
    stage = "cleaning"
    out = []
    try:
        for rep in range(repeats + 1):
            for _, frames in streams:
                cleaner = SkeletonCleaner()
                for f in frames:
                    bodies = BodiesFrame(f.t, {1: dict(f.joints)}, "robot")
                    t0 = time.perf_counter()
                    cleaner.step(bodies)
                    if rep:
                        out.append((time.perf_counter() - t0) * 1e3)
    except Exception as err:  # the cleaner is young: a failure is reported, not fatal
        return StageTiming(stage, np.zeros(0), f"not available (SkeletonCleaner failed: {type(err).__name__}: {err})")
    return StageTiming(stage, np.array(out), "SkeletonCleaner.step, one body per frame")


# --------------------------------------------------------------------------- movement_primitives


@dataclass(frozen=True)
class ConditioningComparison:
    """Our conditioning against movement_primitives' on the same task.

    Attributes:
        n_dims, n_basis, n_samples: the task's size (channels, basis functions, observed samples).
        max_abs_diff: prediction -> largest absolute difference (m or rad; covariance in m^2).
        ours_ms, theirs_ms: median milliseconds per conditioning + prediction.
    """

    n_dims: int
    n_basis: int
    n_samples: int
    max_abs_diff: dict[str, float]
    ours_ms: float
    theirs_ms: float

    @property
    def agree(self) -> bool:
        return all(v <= AGREEMENT_TOL for v in self.max_abs_diff.values())

    @property
    def speedup(self) -> float:
        return self.theirs_ms / self.ours_ms if self.ours_ms > 0 else math.nan


def movement_primitives_width(n_basis: int) -> float:
    """movement_primitives' basis width: sqrt(h), h = -1 / (8 K^2 ln 0.7) (its `overlap` 0.7)."""
    return math.sqrt(-1.0 / (8.0 * n_basis**2 * math.log(0.7)))


def conditioning_task(
    prior: ProMP, hand_dims: Sequence[int], rng: np.random.Generator, n_samples: int = N_OBSERVED
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A partial observation like the engine's: `n_samples` phases in [0, 0.6], the hand channels.

    Returns:
        (phases (m,), values (m, d) with NaN for unobserved channels, noise variances (d,)).
    """
    phases = np.sort(rng.uniform(0.0, 0.6, n_samples))
    truth = prior.mean_trajectory(phases)
    values = np.full_like(truth, np.nan)
    dims = list(hand_dims)
    values[:, dims] = truth[:, dims] + rng.normal(0.0, 0.02, (n_samples, len(dims)))
    noise = np.full(prior.n_dims, 0.01**2)
    return phases, values, noise


def _ours(
    prior: ProMP, phases: np.ndarray, values: np.ndarray, noise: np.ndarray, hand: np.ndarray, robot: np.ndarray, path: np.ndarray
) -> dict[str, np.ndarray]:
    post = prior.condition(phases, values, noise_var=noise)
    mean, cov = post.trajectory(np.array([1.0]), dims=hand)
    robot_path = post.mean_trajectory(path)[:, robot]
    return {"otp_mean": mean[0], "otp_cov": cov[0], "robot_path": robot_path, "weight_mean": post.mean_weights}


class _MpPromp(Protocol):
    """The part of movement_primitives' ProMP the comparison uses (the library ships no type hints)."""

    weight_mean: np.ndarray

    def condition_position(
        self, y_mean: np.ndarray, y_cov: np.ndarray | None = None, t: float = 0, t_max: float = 1.0
    ) -> _MpPromp: ...
    def mean_trajectory(self, T: np.ndarray) -> np.ndarray: ...
    def cov_trajectory(self, T: np.ndarray) -> np.ndarray: ...


def _theirs(
    mp_prior: _MpPromp,
    phases: np.ndarray,
    values: np.ndarray,
    noise: np.ndarray,
    hand: np.ndarray,
    robot: np.ndarray,
    path: np.ndarray,
) -> dict[str, np.ndarray]:
    post = mp_prior
    observed = ~np.isnan(values)
    for t, y, seen in zip(phases, values, observed):
        y_cov = np.diag(np.where(seen, noise, UNOBSERVED_VAR))
        post = post.condition_position(np.where(seen, y, 0.0), y_cov=y_cov, t=float(t))
    d = len(noise)
    mean_end = post.mean_trajectory(np.array([1.0]))[0]
    cov_end = post.cov_trajectory(np.array([1.0])).reshape(d, d)
    robot_path = post.mean_trajectory(path.copy())[:, robot]  # a copy: it normalises T in place
    return {
        "otp_mean": mean_end[hand],
        "otp_cov": cov_end[np.ix_(hand, hand)],
        "robot_path": robot_path,
        "weight_mean": post.weight_mean,
    }


def compare_with_movement_primitives(
    model_promp: ProMP, hand_dims: Sequence[int], robot_dims: Sequence[int], seed: int, repeats: int = 200
) -> ConditioningComparison:
    """Condition the same prior on the same partial observation with both libraries.

    The prior is `model_promp`'s weights and covariance on movement_primitives' basis (same
    centres, its width), so both evaluate the same functions.

    Raises:
        ImportError: when movement_primitives is not installed (a test dependency).
    """
    from movement_primitives.promp import ProMP as MpProMP

    k = model_promp.n_basis
    prior = ProMP(
        GaussianBasis(k, movement_primitives_width(k)), model_promp.mean_weights, model_promp.cov_weights, model_promp.noise_var
    )
    theirs = MpProMP(n_dims=prior.n_dims, n_weights_per_dim=k).from_weight_distribution(
        np.array(prior.mean_weights), np.array(prior.cov_weights)
    )
    phases, values, noise = conditioning_task(prior, hand_dims, np.random.default_rng(seed))
    hand, robot = np.asarray(hand_dims), np.asarray(robot_dims)
    path = np.linspace(0.0, 1.0, N_PATH)
    a = _ours(prior, phases, values, noise, hand, robot, path)
    b = _theirs(theirs, phases, values, noise, hand, robot, path)
    diff = {key: float(np.max(np.abs(a[key] - b[key]))) for key in a}
    ours_ms = _median_ms(lambda: _ours(prior, phases, values, noise, hand, robot, path), repeats)
    theirs_ms = _median_ms(lambda: _theirs(theirs, phases, values, noise, hand, robot, path), max(10, repeats // 5))
    return ConditioningComparison(prior.n_dims, k, phases.size, diff, ours_ms, theirs_ms)


def _median_ms(fn: Callable[[], object], repeats: int) -> float:
    fn()
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return float(np.median(samples) * 1e3)


# --------------------------------------------------------------------------- the benchmark


@dataclass(frozen=True)
class BenchResult:
    """Everything `handover bench` reports.

    Attributes:
        stages: per-stage latencies, in `STAGES` order.
        train_s: stage -> seconds of `train_model` ("16-channel synthetic", "shipped demonstrations").
        model_mb: size of the 16-channel model's arrays (ProMP mean + covariance, static table), MB.
        peak_rss_mb: the process' peak resident memory, MB.
        engine_traced_mb: peak Python/numpy heap while stepping one handover (tracemalloc), MB.
        comparison: the movement_primitives comparison, or None when it is not installed.
        comparison_note: why the comparison is missing, if it is.
        channels: the model's channel names.
        n_frames: engine frames timed.
        load_average: the machine's 1-minute load average before and after the run.
    """

    stages: tuple[StageTiming, ...]
    train_s: dict[str, float]
    model_mb: float
    peak_rss_mb: float
    engine_traced_mb: float
    comparison: ConditioningComparison | None
    comparison_note: str
    channels: tuple[str, ...]
    n_frames: int
    load_average: tuple[float, float] = (math.nan, math.nan)

    def stage(self, name: str) -> StageTiming:
        return next(s for s in self.stages if s.stage == name)

    def table(self) -> Table:
        rows = []
        for s in self.stages:
            rows.append((s.stage, s.percentile(50), s.percentile(90), s.percentile(99), s.max, int(s.samples_ms.size), s.note))
        return Table(("stage", "p50_ms", "p90_ms", "p99_ms", "max_ms", "n", "note"), tuple(rows))

    def markdown(self) -> str:
        lat = ["| stage | p50 (ms) | p90 (ms) | p99 (ms) | max (ms) | calls |", "|---|---|---|---|---|---|"]
        for s in self.stages:
            if s.available:
                lat.append(
                    f"| {s.stage} | {s.percentile(50):.3f} | {s.percentile(90):.3f} | {s.percentile(99):.3f} | {s.max:.3f} | {s.samples_ms.size} |"
                )
            else:
                lat.append(f"| {s.stage}: {s.note} | — | — | — | — | 0 |")
        step = self.stage("engine step, handover active")
        cpu = self.stage("engine step, handover active (CPU time)")
        p50_t, p99_t = TARGETS_MS["engine step, handover active"]
        other = [
            "| measure | value |",
            "|---|---|",
            *(f"| training time, {k} | {v:.2f} s |" for k, v in self.train_s.items()),
            f"| model arrays (ProMP mean + covariance, static table) | {self.model_mb:.2f} MB |",
            f"| peak heap while stepping one handover (tracemalloc) | {self.engine_traced_mb:.2f} MB |",
            f"| process peak resident memory | {self.peak_rss_mb:.0f} MB |",
            f"| engine step target (active): p50 <= {p50_t} ms, p99 <= {p99_t} ms | wall-clock "
            f"{'met' if step.meets((p50_t, p99_t)) else 'NOT met'} "
            f"(p50 {step.percentile(50):.3f} ms, p99 {step.percentile(99):.3f} ms); CPU time "
            f"{'met' if cpu.meets((p50_t, p99_t)) else 'NOT met'} "
            f"(p50 {cpu.percentile(50):.3f} ms, p99 {cpu.percentile(99):.3f} ms) |",
        ]
        sections = [("Engine latency per stage", "\n".join(lat)), ("Training and memory", "\n".join(other))]
        c = self.comparison
        if c is not None:
            cmp_rows = [
                "| | ours (`ProMP.condition`) | movement_primitives (`condition_position` per sample) |",
                "|---|---|---|",
                f"| median time per conditioning + prediction | {c.ours_ms:.3f} ms | {c.theirs_ms:.3f} ms |",
                f"| ratio (theirs / ours) | {c.speedup:.1f}x | |",
                *(f"| max abs difference, {k} | {v:.2e} | |" for k, v in c.max_abs_diff.items()),
                f"| agreement within {AGREEMENT_TOL:g} | {'yes' if c.agree else 'NO'} | |",
            ]
            sections.append(
                (
                    f"Conditioning vs movement_primitives ({c.n_dims} channels x {c.n_basis} basis, {c.n_samples} samples of the hand)",
                    "\n".join(cmp_rows),
                )
            )
        else:
            sections.append(("Conditioning vs movement_primitives", self.comparison_note))
        notes = [
            f"16-channel model: {', '.join(self.channels)}. SYNTHETIC data (simulated givers, synthetic grasp points).",
            f"{self.n_frames} engine frames timed (synthetic givers at A, B, C, 30 Hz, a new hand sample every frame); one core "
            f"(OPENBLAS_NUM_THREADS=1); wall-clock unless marked CPU time. Load average (1 min) {self.load_average[0]:.2f} before, "
            f"{self.load_average[1]:.2f} after, on {os.cpu_count()} cores: other processes inflate wall-clock tails.",
            "Reach planning runs only when the integrated OTP moved by more than 1 cm (ReachDriver), not every frame.",
        ]
        return markdown_document(
            "Benchmark: engine latency, training, memory, conditioning vs movement_primitives", sections, notes
        )


def _model_megabytes(model: HandoverModel) -> float:
    arrays = model.dynamic.to_arrays()
    total = sum(a.nbytes for a in arrays.values())
    table = getattr(model.static, "features", None)
    if isinstance(table, np.ndarray):
        total += table.nbytes
    return total / 1e6


def run_bench(
    seed: int = 0,
    n_train: int = 24,
    n_stream: int = 15,
    repeats: int = 3,
    static_calls: int = 60,
    progress: Callable[[str], None] | None = None,
) -> BenchResult:
    """Run the whole benchmark (about a minute on the 2-core target with the defaults)."""
    report = progress or (lambda line: None)
    load_before = os.getloadavg()[0]
    report(f"training the 16-channel model on {n_train} synthetic handovers")
    train = bench_recordings(n_train, seed, ("B",))
    import sklearn.ensemble  # noqa: F401  # loaded by the first fit only (the engine never needs it): time training, not the import

    t0 = time.perf_counter()
    model = train_model(train, synthetic_static_rows=150, seed=seed)
    train_s = {"16-channel synthetic": time.perf_counter() - t0}
    report("training on the shipped demonstrations")
    from estimators.geometry.sensor_pose import STATIC_DIR
    from estimators.io.recordings import read_recordings

    demos = read_recordings(STATIC_DIR / "demonstrations")
    t0 = time.perf_counter()
    train_model(demos, synthetic_static_rows=150, seed=seed)
    train_s[f"shipped demonstrations ({len(demos)}, 10 channels)"] = time.perf_counter() - t0

    streams = frame_streams(bench_recordings(n_stream, seed + 1, ("A", "B", "C")), model)
    report(f"stepping the engine through {n_stream} handovers x {repeats}")
    engine = time_engine(model, streams, repeats)
    report("static ensemble, cleaning")
    static = time_static(model, streams, static_calls)
    cleaning = time_cleaning(streams, 1)
    notes = {
        "intent": "IntentDetector.update (engine timings)",
        "static OTP (ensemble evaluation)": "HandoverModel.static_otp per call; cached while the giver stays put, frozen in a handover",
        MIXTURE_STAGE: "the handover's new sample: the reach search over the taught paths, the weights and modes (MatchTracker.add; engine timings)",
        "phase estimation": "DynamicModel.predict up to the phase estimate (observation set-up included); with the matched mixture the likelihood search runs only before its phase reaches HINT_MIN_PHASE (0.05), the mixture's phase after",
        "conditioning": "ProMP.condition + predicted hand path, OTP covariance and robot path",
        "integration": "the posterior's lambda, the evidence gate and the model-free estimate (engine timings)",
        "engine step, handover active": "Engine.step while a handover is active, after its first frame",
        "engine step, every frame": "Engine.step, idle frames included",
        "engine step, handover active (CPU time)": "the same steps, this thread's CPU time (time on other processes left out)",
        "engine step, every frame (CPU time)": "the same steps, this thread's CPU time",
        "reach planning (per re-plan)": "ReachPlanner.plan: IK + model-shaped joint trajectory",
    }
    stages = []
    for name in STAGES:
        if name == "cleaning":
            stages.append(cleaning)
        elif name == "static OTP (ensemble evaluation)":
            stages.append(StageTiming(name, static, notes[name]))
        else:
            stages.append(StageTiming(name, engine.get(name, np.zeros(0)), notes.get(name, "")))

    report("memory")
    rec, frames = streams[0]
    tracemalloc.start()
    eng = recording_engine(model, rec)
    for f in frames:
        eng.step(f)
    _, traced_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()

    report("conditioning vs movement_primitives")
    comparison, note = None, ""
    hand = [i for i, c in enumerate(model.dynamic.channels) if c.startswith("hand_")]
    try:
        comparison = compare_with_movement_primitives(model.dynamic.promp, hand, model.dynamic.robot_dims, seed)
    except ImportError:
        note = "movement_primitives is not installed (`pip install -e .[test]`): comparison skipped"
    peak_rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    n_frames = int(engine.get("engine step, every frame", np.zeros(0)).size)
    return BenchResult(
        tuple(stages),
        train_s,
        _model_megabytes(model),
        peak_rss_mb,
        traced_peak / 1e6,
        comparison,
        note,
        model.dynamic.channels,
        n_frames,
        (load_before, os.getloadavg()[0]),
    )


def write_bench(result: BenchResult, out: str | Path) -> list[Path]:
    """`bench.csv`, `bench.md`, `bench.png` in `out`; returns their paths."""
    from estimators.evaluation.plots import bench_figure, save_png

    folder = check_out_dir(out)
    p50s, p99s = [s.percentile(50) for s in result.stages], [s.percentile(99) for s in result.stages]
    fig = bench_figure([s.stage for s in result.stages], p50s, p99s, "Engine latency per stage (16-channel model)")
    return [
        write_text(folder / "bench.csv", result.table().to_csv(digits=4)),
        write_text(folder / "bench.md", result.markdown()),
        save_png(fig, folder / "bench.png"),
    ]


__all__ = [
    "AGREEMENT_TOL",
    "STAGES",
    "BenchResult",
    "ConditioningComparison",
    "StageTiming",
    "bench_recordings",
    "compare_with_movement_primitives",
    "frame_streams",
    "movement_primitives_width",
    "recording_engine",
    "run_bench",
    "time_engine",
    "with_synthetic_grasp_points",
    "write_bench",
]
