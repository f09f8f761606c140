"""Dynamic OTP: an Interaction ProMP over the giver-frame hand (+ grasp points + robot joints).

Learned from demonstrations' reaches (onset to arrival); at run time the observed hand
samples since the handover started give the phase, the weights are conditioned on them, and
the predicted hand position at phase 1 is the dynamic OTP. The conditioned robot channels
are the joint trajectory that goes with it.

Phase is *path progress*, not clock time: the phase of a sample is the hand's path length
from onset (`path_length`, with a 1 cm dead band so tracker jitter does not add length)
over the reach's total path length. Maeda's phase estimation then works unchanged with
path length in place of time: candidate total path lengths play the role of candidate
durations, each scored by the likelihood of the observed samples (`estimators.promp.phase`).
Why: the shared kinesthetic recordings have tracking dropouts of 0.8-2 s in the middle of
reaches, so one uniform time scaling cannot align them, while the path a hand has covered
is unaffected by when it was seen. On a clean tracker both phases agree up to the velocity
profile. With the matched mixture (the default estimator) the engine passes the mixture's
phase instead (`predict(phase=...)`): the robot's trajectory then follows the phase that the
estimate, lambda and the end of the handover use, and the search (over a quarter of a step's cost)
runs only in the first `HINT_MIN_PHASE` of the reach.

Training reaches are resampled at `RESAMPLE_POINTS` evenly spaced phases (linear
interpolation between measured samples) so sparse and dense demonstrations weigh the same.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from estimators.learning.demonstrations import Demonstration
from estimators.otp.matched_otp import ReachLibrary, calibrated_scale, resampled_path
from estimators.promp import ProMP, spread_indices
from estimators.promp.phase import DEFAULT_MAX_POINTS, PhaseEstimate, duration_grid, estimate_phase_unchecked

HAND_CHANNELS = ("hand_x", "hand_y", "hand_z")
_HAND_DIMS = (0, 1, 2)
_HAND_DIMS_ARRAY = np.array(_HAND_DIMS)
_HAND_DIMS_ARRAY.flags.writeable = False
GRASP_CHANNELS = tuple(f"grasp{i}_{a}" for i in (1, 2) for a in "xyz")
# Conditioning uses at most this many observed samples (evenly spread, always the newest):
# the likelihood and the posterior barely change past it and the cost stays bounded at 30 Hz.
MAX_OBSERVATIONS = 20
RESAMPLE_POINTS = 50
PATH_DEAD_BAND = 0.01
# A phase given by the caller (`DynamicModel.predict`'s `phase`) is used from this share of the
# reach on; before it, the hand has moved a few centimetres and progress / phase is mostly noise.
HINT_MIN_PHASE = 0.05
# Conditioning noise: the Kinect's joint jitter (~1 cm) dominates the ProMP's fit residual.
OBSERVATION_NOISE_VAR = 0.01**2


def path_length(points: np.ndarray, dead_band: float = PATH_DEAD_BAND) -> np.ndarray:
    """Cumulative path length of a point sequence, counting a step only once it exceeds `dead_band`.

    Args:
        points: shape (m, 3).

    Returns:
        shape (m,), starting at 0, never decreasing.
    """
    pts = np.asarray(points, dtype=float)
    progress = PathProgress(dead_band)
    return np.array([progress.add(p) for p in pts.tolist()], dtype=float)


class PathProgress:
    """`path_length` one point at a time (the engine extends it with every new sample).

    Plain floats: numpy's per-call overhead on 3-vectors is ~20x the arithmetic.

    Args:
        dead_band: a step counts only once it exceeds this distance from the last counted point.
    """

    def __init__(self, dead_band: float = PATH_DEAD_BAND) -> None:
        self.dead_band = dead_band
        self.total = 0.0
        self._anchor: list[float] | None = None

    def add(self, point: list[float]) -> float:
        """Count one more point (a list of floats); returns the path length so far."""
        if self._anchor is None:
            self._anchor = point
            return 0.0
        step = math.dist(point, self._anchor)
        if step > self.dead_band:
            self.total += step
            self._anchor = point
        return self.total


def resample_by_progress(progress: np.ndarray, values: np.ndarray, n: int = RESAMPLE_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """Values (m, d) at progress (m,) in [0, 1] -> n evenly spaced phases and values (n, d)."""
    # Repeated progress values (the hand inside the dead band) keep their last value.
    order = np.flatnonzero(np.r_[np.diff(progress) > 0, True])
    z = np.linspace(0.0, 1.0, n)
    return z, np.column_stack([np.interp(z, progress[order], values[order, i]) for i in range(values.shape[1])])


@dataclass(frozen=True)
class DynamicPrediction:
    """Output of the dynamic estimator (giver frame unless noted).

    Attributes:
        phase: estimated phase of the newest observation, in [0, 1].
        duration: estimated total reach duration (s).
        otp: predicted hand position at phase 1, shape (3,).
        otp_cov: its covariance, shape (3, 3) (a property, computed on first use from `otp_cov_of`).
        hand_path: predicted hand path from now to phase 1, shape (k, 3).
        robot_path: predicted robot joints over the whole reach, shape (k_all, 7), or None.
        robot_phase: phases of `robot_path`, shape (k_all,).
        posterior: the conditioned ProMP (for planning the robot's reach).
        path_total: estimated total path length of the reach (m): the phase scale; pass it
            back as `near` on the next frame to warm-start the phase search.
        otp_cov_of: computes `otp_cov`.
    """

    phase: float
    duration: float
    otp: np.ndarray
    hand_path: np.ndarray
    robot_path: np.ndarray | None
    robot_phase: np.ndarray
    posterior: ProMP | None = None
    path_total: float | None = None
    otp_cov_of: Callable[[], np.ndarray] | None = field(default=None, repr=False, compare=False)

    @functools.cached_property
    def otp_cov(self) -> np.ndarray:
        """Covariance (3, 3) of `otp`, computed on first use: the matched estimator reports its own, so most frames never need it."""
        if self.otp_cov_of is None:
            raise ValueError("this prediction carries no OTP covariance")
        return self.otp_cov_of()


def _scaled_end_cov(posterior: ProMP, end_basis: np.ndarray, scale: float) -> np.ndarray:
    """The posterior's hand covariance (3, 3) at phase 1 (basis row `end_basis` (1, K)), times `scale`."""
    return scale * posterior.trajectory_cov_at(end_basis, _HAND_DIMS_ARRAY)[0]


@dataclass(frozen=True)
class _Prepared:
    """What `DynamicModel.fit` learns from, per demonstration (the calibration's leave-one-out
    fits reuse it instead of resampling every reach once per fold).

    Attributes:
        channels: the learned channels (hand, then grasp points, then arm joints).
        arm: the arm of the joint channels, or None.
        data: per demonstration (progress (RESAMPLE_POINTS,), values (RESAMPLE_POINTS, d)).
        lengths: shape (M,), hand path lengths (m).
    """

    channels: tuple[str, ...]
    arm: str | None
    data: list[tuple[np.ndarray, np.ndarray]]
    lengths: np.ndarray

    @staticmethod
    def of(demos: list[Demonstration], use_robot: bool, use_grasp: bool) -> _Prepared:
        # Robot channels only when every demonstration has joints of the same arm.
        arm_names = {d.arm_name for d in demos}
        with_arm = use_robot and all(d.arm is not None for d in demos) and len(arm_names) == 1
        with_grasp = use_grasp and all(d.grasp_giver is not None for d in demos)
        channels: list[str] = list(HAND_CHANNELS)
        if with_grasp:
            channels += GRASP_CHANNELS
        arm = None
        if with_arm:
            arm = str(arm_names.pop())
            channels += [f"{arm}_{s}" for s in ("s0", "s1", "e0", "e1", "w0", "w1", "w2")]
        data, lengths = [], []
        for d in demos:
            parts = [d.hand_giver]
            if with_grasp:
                parts.append(d.grasp_giver)  # type: ignore[arg-type]  # with_grasp: no demo's grasp_giver is None
            if with_arm:
                parts.append(d.arm)  # type: ignore[arg-type]  # with_arm: no demo's arm is None
            s = path_length(d.hand_giver)
            total = max(float(s[-1]), PATH_DEAD_BAND)
            lengths.append(total)
            data.append(resample_by_progress(s / total, np.hstack(parts)))
        return _Prepared(tuple(channels), arm, data, np.array(lengths))


@dataclass
class DynamicModel:
    """The trained interaction model.

    Attributes:
        promp: ProMP over `channels`.
        channels: channel names, hand first (3), then grasp points (6) if learned, then arm joints (7) if learned.
        durations: training reach durations (s), shape (M,).
        arm: robot arm of the joint channels, or None for a human-only model.
        path_lengths: training reach path lengths (m), shape (M,): the phase scale.
        cov_scale: factor on the predicted OTP covariance that makes it honest (see `calibrated_cov_scale`).
        library: the training reaches' hand paths for the matched-demonstration mixture
            (`estimators.otp.matched_otp`), or None for a model saved before it existed.
    """

    promp: ProMP
    channels: tuple[str, ...]
    durations: np.ndarray
    arm: str | None = None
    path_lengths: np.ndarray | None = None
    cov_scale: float = 1.0
    library: ReachLibrary | None = None

    def __post_init__(self) -> None:
        lengths = self.path_lengths if self.path_lengths is not None else np.full(len(self.durations), 0.5)
        self.path_lengths = np.asarray(lengths, dtype=float)
        self._grid, self._log_prior = duration_grid(self.path_lengths)
        self._median_duration = float(np.median(self.durations))
        # Called as timing_hook(stage, milliseconds) for "phase" and "conditioning" on every
        # `predict` when set (benchmarks); None otherwise.
        self.timing_hook: Callable[[str, float], None] | None = None
        self._noise_var = np.full(len(self.channels), OBSERVATION_NOISE_VAR)
        self._noise_var.flags.writeable = False
        self._robot_basis_cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._end_basis = self.promp.basis(np.ones(1))  # (1, K): the OTP is the hand at phase 1
        self.robot_dims = [i for i, c in enumerate(self.channels) if c.startswith(("right_", "left_"))]
        self._grasp_dims = [i for i, c in enumerate(self.channels) if c.startswith("grasp")]

    @staticmethod
    def fit(
        demos: list[Demonstration], n_basis: int = 12, use_robot: bool = True, use_grasp: bool = True, calibrate: bool = True
    ) -> DynamicModel:
        """Learn from demonstrations (all must have the same optional channels to use them).

        With `calibrate`, the OTP covariance is scaled so that it matches the model's own
        leave-one-out errors on the training demonstrations (`calibrated_cov_scale`).
        """
        if len(demos) < 2:
            raise ValueError(f"the dynamic model needs at least 2 usable demonstrations, got {len(demos)}")
        prepared = _Prepared.of(demos, use_robot, use_grasp)
        promp = _promp_of(prepared.data, n_basis)
        # The same reaches where they were taught too (matched_otp's two frames), unless the
        # giver frame is the robot frame (the thesis' baseline).
        in_robot_frame = not all(np.array_equal(d.hand_giver, d.hand_robot) for d in demos)
        library = ReachLibrary(
            np.stack([resampled_path(d.hand_giver) for d in demos]),
            robot_paths=np.stack([resampled_path(d.hand_robot) for d in demos]) if in_robot_frame else None,
        )
        if calibrate:
            library.cov_scale = calibrated_scale(library, [d.hand_giver for d in demos], [d.giver_frame for d in demos])
        model = DynamicModel(
            promp, prepared.channels, np.array([d.duration for d in demos]), prepared.arm, prepared.lengths, library=library
        )
        if calibrate and len(demos) >= 4:
            model.cov_scale = calibrated_cov_scale(demos, n_basis, use_robot, use_grasp, prepared)
        return model

    @property
    def n_dims(self) -> int:
        return len(self.channels)

    def prior_otp(self) -> tuple[np.ndarray, np.ndarray]:
        """Hand end point of the unconditioned model: mean (3,), covariance (3, 3)."""
        mean, cov = self.promp.trajectory(np.array([1.0]))
        return mean[0, :3], cov[0, :3, :3]

    def predict(
        self,
        elapsed: np.ndarray,
        hand_giver: np.ndarray,
        grasp_giver: np.ndarray | None = None,
        n_path: int = 20,
        near: float | None = None,
        progress: np.ndarray | None = None,
        phase: float | None = None,
    ) -> DynamicPrediction:
        """Phase estimate + conditioning on the observed samples.

        Args:
            elapsed: shape (m,), seconds since the handover started, increasing.
            hand_giver: shape (m, 3), observed hand in the giver frame.
            grasp_giver: shape (m, 6) or None, observed grasp points.
            n_path: points of the predicted paths.
            near: warm start of the phase search, the previous prediction's `path_total`
                (see `estimators.promp.phase.estimate_phase`); None searches every candidate.
            progress: shape (m,), `path_length(hand_giver)` if the caller keeps it up to date
                (`PathProgress`); computed here when None.
            phase: the newest sample's phase as another estimator read it (the matched
                mixture's progress along the taught paths, `MatchEstimate.phase`). From
                `HINT_MIN_PHASE` on it sets the reach's total path length (progress now /
                phase, kept within the trained range) instead of the likelihood search, so the
                robot's trajectory follows the same phase as the estimate; None (or NaN) searches.
        """
        t0 = time.perf_counter()
        elapsed = np.asarray(elapsed, dtype=float)
        m = elapsed.shape[0]
        idx = _spread_indices(m, MAX_OBSERVATIONS)
        # Only the observed channels are passed (hand, and grasp points when given), with their indices.
        dims: tuple[int, ...] = _HAND_DIMS
        values = np.asarray(hand_giver, dtype=float)[idx]
        if grasp_giver is not None and self._grasp_dims:
            dims = _HAND_DIMS + tuple(self._grasp_dims)
            values = np.hstack([values, np.asarray(grasp_giver, dtype=float)[idx]])
        progress = (path_length(hand_giver) if progress is None else progress)[idx]
        # The arrays are built here and the grid by `duration_grid`: the checked entry point
        # (`estimate_phase`) would validate them again every frame.
        now = float(progress[-1])
        if phase is not None and phase >= HINT_MIN_PHASE and now > PATH_DEAD_BAND:
            total = min(max(now / phase, float(self._grid[0])), float(self._grid[-1]))
            est = PhaseEstimate(min(now / total, 1.0), total, 1.0 / total, math.nan)
        else:
            est = estimate_phase_unchecked(
                self.promp, progress, values, self._grid, self._log_prior, DEFAULT_MAX_POINTS, near, dims
            )
        t1 = time.perf_counter()
        total = est.duration  # a path length here: see the module docstring
        # `_condition`: the arrays are finite and shaped by construction (see `estimate_phase` above).
        phases = np.minimum(np.maximum(progress / total, 0.0), 1.0)
        posterior = self.promp.condition_unchecked(phases, values, self._noise_var, dims)
        robot_phase, robot_basis = self._robot_basis(n_path)
        weights = posterior.mean_weights.reshape(self.n_dims, -1)
        # The hand path ahead needs only the mean; the covariance only at its end (the OTP).
        hand_path = self.promp.basis(est.phase + (1.0 - est.phase) * robot_phase) @ weights[:3].T
        robot_path = robot_basis @ weights[self.robot_dims].T if self.robot_dims else None
        duration = self._duration_estimate(float(elapsed[-1]), est.phase)
        if self.timing_hook is not None:
            self.timing_hook("phase", (t1 - t0) * 1e3)
            self.timing_hook("conditioning", (time.perf_counter() - t1) * 1e3)
        return DynamicPrediction(
            est.phase,
            duration,
            hand_path[-1].copy(),
            hand_path,
            robot_path,
            robot_phase,
            posterior,
            total,
            functools.partial(_scaled_end_cov, posterior, self._end_basis, self.cov_scale),
        )

    def _robot_basis(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Phases linspace(0, 1, n) of the robot path and their basis activations (n, K); cached."""
        cached = self._robot_basis_cache.get(n)
        if cached is None:
            phase = np.linspace(0.0, 1.0, n)
            cached = (phase, self.promp.basis(phase))
            self._robot_basis_cache[n] = cached
        return cached[0].copy(), cached[1]

    def _duration_estimate(self, elapsed: float, phase: float) -> float:
        """Total reach time (s): extrapolated from progress once it is reliable, else the demos' median."""
        prior = self._median_duration
        if phase < 0.2 or elapsed <= 0:
            return prior
        return min(max(elapsed / phase, 0.5 * prior), 3.0 * prior)

    def to_arrays(self) -> dict[str, np.ndarray]:
        arrays = {f"promp_{k}": v for k, v in self.promp.to_arrays().items()}
        arrays["durations"] = np.asarray(self.durations, dtype=float)
        arrays["path_lengths"] = np.asarray(self.path_lengths, dtype=float)
        arrays["cov_scale"] = np.array(self.cov_scale, dtype=float)
        if self.library is not None:
            arrays.update(self.library.to_arrays())
        return arrays

    @staticmethod
    def from_arrays(arrays: dict[str, np.ndarray], channels: tuple[str, ...], arm: str | None) -> DynamicModel:
        promp = ProMP.from_arrays({k[len("promp_") :]: v for k, v in arrays.items() if k.startswith("promp_")})
        if promp.n_dims != len(channels):
            raise ValueError(f"the ProMP has {promp.n_dims} channels but the model lists {len(channels)}")
        scale = float(arrays["cov_scale"]) if "cov_scale" in arrays else 1.0
        if not 0.0 < scale < 1e6:
            raise ValueError(f"cov_scale: expected a positive factor, got {scale}")
        library = None
        if "reach_paths" in arrays:
            match_scale = float(arrays["match_cov_scale"]) if "match_cov_scale" in arrays else 1.0
            if not 0.0 < match_scale < 1e6:
                raise ValueError(f"match_cov_scale: expected a positive factor, got {match_scale}")
            # A folder written before the robot-frame paths were kept has the giver frame's alone.
            library = ReachLibrary(arrays["reach_paths"], match_scale, arrays.get("reach_paths_robot"))
        return DynamicModel(
            promp,
            channels,
            np.asarray(arrays["durations"], dtype=float),
            arm,
            np.asarray(arrays["path_lengths"], dtype=float),
            scale,
            library,
        )


CALIBRATION_FRACTIONS = (0.25, 0.5, 0.75)


def _promp_of(data: list[tuple[np.ndarray, np.ndarray]], n_basis: int) -> ProMP:
    """The ProMP of `DynamicModel.fit` (and of its calibration folds, which must match it)."""
    return ProMP.fit(data, n_basis=n_basis, ridge=1e-3)


def calibrated_cov_scale(
    demos: list[Demonstration], n_basis: int, use_robot: bool, use_grasp: bool, prepared: _Prepared | None = None
) -> float:
    """Variance inflation that makes the predicted OTP covariance match held-out errors.

    Leave-one-out over the training demonstrations (models fit without calibration), at
    25/50/75% of each reach's samples: scale = mean squared error / mean predicted variance
    (trace / 3). A Gaussian posterior from a few irregular demonstrations is overconfident;
    a live system that acts on its own uncertainty (the baseline's trust rule, the console's
    ellipsoids) needs it honest.
    """
    prepared = prepared or _Prepared.of(demos, use_robot, use_grasp)
    durations = np.array([d.duration for d in demos])
    sq_err, var = [], []
    for i, held in enumerate(demos):
        # The fold's model as `DynamicModel.fit(others, calibrate=False)` builds it (its reach
        # library is not needed: `predict` conditions the ProMP).
        others = [j for j in range(len(demos)) if j != i]
        promp = _promp_of([prepared.data[j] for j in others], n_basis)
        model = DynamicModel(promp, prepared.channels, durations[others], prepared.arm, prepared.lengths[others])
        elapsed = held.phase * held.duration
        for f in CALIBRATION_FRACTIONS:
            k = max(int(np.searchsorted(held.phase, f, side="right")), 2)
            pred = model.predict(elapsed[:k], held.hand_giver[:k])
            sq_err.append(float(np.sum((pred.otp - held.hand_giver[-1]) ** 2)))
            var.append(float(np.trace(pred.otp_cov)))
    return float(np.clip(np.mean(sq_err) / max(float(np.mean(var)), 1e-12), 1.0, 1e4))


@functools.lru_cache(maxsize=1024)
def _spread_indices(m: int, k: int) -> np.ndarray:
    """`promp.spread_indices`, read-only and cached: the engine asks for the same sizes every handover."""
    idx = spread_indices(m, k)
    idx.flags.writeable = False
    return idx


__all__ = [
    "CALIBRATION_FRACTIONS",
    "DynamicModel",
    "DynamicPrediction",
    "GRASP_CHANNELS",
    "HAND_CHANNELS",
    "HINT_MIN_PHASE",
    "MAX_OBSERVATIONS",
    "OBSERVATION_NOISE_VAR",
    "PATH_DEAD_BAND",
    "PathProgress",
    "RESAMPLE_POINTS",
    "calibrated_cov_scale",
    "path_length",
    "resample_by_progress",
]
