"""The engine: one frame in, one estimate out (stateful, one giver, headless).

    frame (sensor or robot frame) -> robot frame -> handing hand + giver frame
      -> static OTP (tree ensemble, giver frame; refreshed at most `STATIC_REFRESH_S` while idle,
         frozen when a handover starts) -> intent (start / end)
      -> dynamic OTP (phase estimate + ProMP conditioning on the samples since the start)
      -> integrated OTP (lambda(phase) homotopy), direct feedback once the hand has stopped.
Every position in an Estimate is in the robot base frame. Non-finite input never reaches the
models: a joint with NaN/inf is treated as untracked, and an estimate is only updated from
finite numbers.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from estimators.geometry.frames import Frame
from estimators.geometry.giver_frame import GiverFrame, giver_frame_from_rest_hand, giver_frame_from_shoulders, robot_frame
from estimators.io.model_folder import HandoverModel
from estimators.otp.dynamic_otp import DynamicPrediction, PathProgress
from estimators.otp.evidence_gate import (
    STOP_TIME_S,
    ArrivalMeter,
    GateReading,
    ModelFree,
    gate,
    gate_weights,
    held_out,
    plausibility,
)
from estimators.otp.integrated_otp import (
    NINETY_PERCENT_VARIANCE,
    blend_weight,
    integrate,
    reported_static_cov,
    static_prior_cov,
    trace_of_inverse,
)
from estimators.otp.intent import HandoverState, IntentDetector, facing_robot
from estimators.otp.matched_otp import MatchEstimate, MatchTracker
from estimators.promp import ProMP
from estimators.sensing.skeleton_labels import LabelConvention, SkeletonLabels, other_side
from robot.transforms import Pose

# The static ensemble costs ~20 ms a call (scikit-learn): while idle it is re-evaluated only
# when the giver has moved (STATIC_MOVE_M) or turned (STATIC_TURN_RAD), or STATIC_REFRESH_S passed.
STATIC_REFRESH_S = 2.0
STATIC_MOVE_M = 0.05
STATIC_TURN_RAD = np.radians(5.0)
# Once a handover ends the estimate is the hand where it came to rest, which still settles: from
# the first detected end to the reach's end the hand moves a median 0.04 m (0.016 m on the
# kinesthetic set, 0.052 and 0.035 m on the two ipromps sessions; tails to 0.13-0.24 m at the
# 90th percentile from ends detected at a mid-reach pause). As a Gaussian-consistent standard
# deviation per axis: 0.04 / 1.54.
SETTLE_STD = 0.026
HANDS = ("right", "left")


@dataclass(frozen=True)
class Estimate:
    """Everything the engine knows after one frame (robot base frame).

    Attributes:
        t: frame time (s).
        state: idle / active / ended.
        phase: estimated phase in [0, 1] (0 while idle).
        lam: blend weight lambda(phase).
        hand: handing hand ("right" / "left") or None when no giver is tracked.
        hand_position: shape (3,) or None.
        static_otp, dynamic_otp, integrated_otp: shape (3,) or None where not defined.
        static_cov, dynamic_cov, integrated_cov: shape (3, 3) or None.
        hand_path: predicted hand path from now to the end, shape (k, 3), or None.
        robot_path: robot joints predicted by the model over the reach, shape (k, 7), or None.
        giver_frame: the giver frame in use, or None.
        duration: estimated total reach duration of the giver (s), or None while idle.
        start_time: when the current (or last) handover started (s), or None.
        posterior: the dynamic model conditioned on this handover's observations, or None.
        direct_feedback: True once the hand has stopped and the integrated OTP is the hand itself.
        gate: what the evidence gate weighed for the integrated OTP (its hypotheses and their
            shares), while a handover is in progress under the default estimator; else None.
        started: a handover started on this frame.
        ended: a handover ended on this frame.
        timings_ms: stage -> milliseconds spent on this frame.
    """

    t: float
    state: HandoverState
    phase: float = 0.0
    lam: float = 0.0
    hand: str | None = None
    hand_position: np.ndarray | None = None
    static_otp: np.ndarray | None = None
    static_cov: np.ndarray | None = None
    dynamic_otp: np.ndarray | None = None
    dynamic_cov: np.ndarray | None = None
    integrated_otp: np.ndarray | None = None
    integrated_cov: np.ndarray | None = None
    hand_path: np.ndarray | None = None
    robot_path: np.ndarray | None = None
    giver_frame: GiverFrame | None = None
    duration: float | None = None
    start_time: float | None = None
    posterior: ProMP | None = None
    direct_feedback: bool = False
    gate: GateReading | None = None
    started: bool = False
    ended: bool = False
    timings_ms: dict[str, float] = field(default_factory=dict)

    @property
    def active(self) -> bool:
        return self.state is HandoverState.ACTIVE


def _finite(v: np.ndarray | None) -> np.ndarray | None:
    if v is None:
        return None
    a = np.asarray(v, dtype=float)
    if a.shape != (3,):
        return None
    x, y, z = a.tolist()  # plain floats: np.isfinite + np.all cost ~10x more on a 3-vector
    return a if math.isfinite(x) and math.isfinite(y) and math.isfinite(z) else None


class _Samples:
    """A handover's observed samples, appended in place (no per-frame list-to-array copies).

    Attributes:
        n: samples so far.
        elapsed: view, shape (n,), seconds since the start.
        hand: view, shape (n, 3), the hand in the giver frame.
        progress: view, shape (n,), the hand's path length so far (`dynamic_otp.path_length`).
    """

    def __init__(self, capacity: int = 128) -> None:
        self.n = 0
        self._elapsed = np.empty(capacity)
        self._hand = np.empty((capacity, 3))
        self._progress = np.empty(capacity)
        self._path = PathProgress()

    def append(self, elapsed: float, hand: np.ndarray) -> None:
        if self.n == self._elapsed.shape[0]:
            grow = 2 * self.n
            self._elapsed = np.resize(self._elapsed, grow)
            self._hand = np.resize(self._hand, (grow, 3))
            self._progress = np.resize(self._progress, grow)
        self._elapsed[self.n] = elapsed
        self._hand[self.n] = hand
        self._progress[self.n] = self._path.add(hand.tolist())
        self.n += 1

    @property
    def elapsed(self) -> np.ndarray:
        return self._elapsed[: self.n]

    @property
    def hand(self) -> np.ndarray:
        return self._hand[: self.n]

    @property
    def progress(self) -> np.ndarray:
        return self._progress[: self.n]


@dataclass
class _Handover:
    """The handover in progress: fixed giver frame, frozen static estimate, observations."""

    hand: str
    start_time: float
    frame: GiverFrame
    static_giver: np.ndarray
    static_cov_giver: np.ndarray
    samples: _Samples = field(default_factory=_Samples)
    last_dynamic: DynamicPrediction | None = None  # the newest dynamic estimate (giver frame), by name
    posterior: ProMP | None = None
    max_phase: float = 0.0
    path_total: float | None = None  # the last phase estimate's scale: warm start of the next
    match: MatchTracker | None = None  # the matched-demonstration mixture ("matched" estimator)
    arrival: ArrivalMeter = field(default_factory=ArrivalMeter)
    gate: GateReading | None = None  # the evidence gate's reading at the latest sample
    # (samples, dynamic estimate, lambda, integrated OTP, its covariance) as of the latest sample
    integrated: tuple[int, DynamicPrediction, float, np.ndarray, np.ndarray] | None = None
    # (the giver-frame arrays, their robot-frame images) of the latest Estimate (`_handover_estimate`)
    mapped: tuple[tuple[object, ...], tuple[np.ndarray | None, ...]] | None = None
    stale: bool = False  # observations arrived since the last dynamic estimate (see Engine.observe)
    # The frozen static estimate in the robot frame, as every frame reports it.
    static_robot: np.ndarray = field(init=False)
    static_cov_robot: np.ndarray = field(init=False)
    # The gate's model-free estimate for this static estimate (and the static prior's
    # information, trace(S^-1), that lambda weighs against).
    model_free: ModelFree = field(init=False)

    def __post_init__(self) -> None:
        self.static_robot = self.frame.to_robot(self.static_giver)
        self.static_cov_robot = self.frame.covariance_to_robot(reported_static_cov(self.static_cov_giver))
        self.model_free = ModelFree(self.static_giver, self.static_cov_giver)


class Engine:
    """Stateful OTP estimation for one giver.

    Args:
        model: the trained models (see `estimators.io.model_folder`).
        sensor_pose: sensor pose for sensor-frame input; default the model's.
        giver_hand: force the handing hand, named by its tracker label (as a sidecar's
            `giver_hand`); default decided from the motion.
        skeleton_labels: the tracker's left/right convention ("auto", "as_labelled",
            "mirrored"; see `estimators.sensing.skeleton_labels`); default the model's setting.
    """

    def __init__(
        self,
        model: HandoverModel,
        sensor_pose: Pose | None = None,
        giver_hand: str | None = None,
        skeleton_labels: SkeletonLabels | None = None,
    ) -> None:
        self.model = model
        self.sensor_pose = sensor_pose if sensor_pose is not None else model.sensor_pose
        self.giver_hand_label = giver_hand
        self.skeleton_labels: SkeletonLabels = skeleton_labels if skeleton_labels is not None else model.skeleton_labels
        self.reset()

    @property
    def giver_hand(self) -> str | None:
        """The forced handing hand as the person's side (None: decided from the motion)."""
        return self.labels.hand_side(self.giver_hand_label)

    def reset(self) -> None:
        """Forget the current giver and handover."""
        self._detectors = {h: IntentDetector(self.model.intent) for h in HANDS}
        self._handover: _Handover | None = None
        self._ended: _Handover | None = None
        self._static_cache: dict[str, tuple[float, GiverFrame, np.ndarray, np.ndarray]] = {}
        self._rest_frame_cache: dict[str, tuple[bytes, GiverFrame]] = {}
        self._last_t: float | None = None
        self.labels = LabelConvention(self.skeleton_labels)

    # ------------------------------------------------------------------ helpers
    def _hands_to_watch(self, joints: dict[str, np.ndarray]) -> list[str]:
        hands = [self.giver_hand] if self.giver_hand else list(HANDS)
        return [h for h in hands if _finite(joints.get(f"{h}_hand")) is not None]

    def _model_frame(self, person: GiverFrame) -> GiverFrame:
        """The frame the models work in: the giver's, or the robot's for a baseline model."""
        return robot_frame() if self.model.frame_mode == "robot" else person

    def _giver_frame(self, joints: dict[str, np.ndarray], hand: str, rest_hand: np.ndarray) -> GiverFrame:
        """Where the giver is: shoulders if tracked, else the approximation from the resting hand."""
        ls, rs = _finite(joints.get("left_shoulder")), _finite(joints.get("right_shoulder"))
        if ls is not None and rs is not None:
            return giver_frame_from_shoulders(ls, rs)
        # The rest position changes rarely while idle: reuse the frame built for it (a pure function).
        key = np.asarray(rest_hand, dtype=float).tobytes()
        cached = self._rest_frame_cache.get(hand)
        if cached is not None and cached[0] == key:
            return cached[1]
        frame = giver_frame_from_rest_hand(rest_hand, hand)
        self._rest_frame_cache[hand] = (key, frame)
        return frame

    def _static(self, t: float, joints: dict[str, np.ndarray], hand: str, frame: GiverFrame) -> tuple[np.ndarray, np.ndarray]:
        """Static OTP in the model frame (mean (3,), covariance (3, 3)), cached while the giver (`frame`) stays put."""
        cached = self._static_cache.get(hand)
        if cached is not None:
            t_c, frame_c, mean_c, cov_c = cached
            turned = abs((frame.yaw - frame_c.yaw + np.pi) % (2 * np.pi) - np.pi)
            moved = float(np.linalg.norm(frame.origin - frame_c.origin))
            if 0.0 <= t - t_c < STATIC_REFRESH_S and moved < STATIC_MOVE_M and turned < STATIC_TURN_RAD:
                return mean_c, cov_c
        mean, cov = self.model.static_otp(joints, hand)
        self._static_cache[hand] = (t, frame, mean, cov)
        return mean, cov

    # ------------------------------------------------------------------ step
    def step(self, frame: Frame) -> Estimate:
        """Advance with one frame and return the current estimate."""
        estimate = self._advance(frame, full=True)
        assert estimate is not None, "a full step always estimates"
        return estimate

    def observe(self, frame: Frame) -> Estimate | None:
        """Advance with one frame that a newer one already follows; None when no estimate was made.

        Frames that queue up within one console tick all update the observations and the intent
        detector, but the dynamic estimate and the integration (most of a step's cost) run only
        for the newest (`step`): the robot is driven from that one alone. A frame that starts or
        ends a handover, or arrives while none is in progress, is estimated in full (as `step`).
        """
        return self._advance(frame, full=False)

    def _advance(self, frame: Frame, full: bool) -> Estimate | None:
        timings: dict[str, float] = {}
        t0 = time.perf_counter()
        t = float(frame.t) if np.isfinite(frame.t) else (self._last_t or 0.0)
        if self._last_t is not None and t < self._last_t:
            t = self._last_t  # out-of-order timestamps: never let time run backwards
        self._last_t = t
        in_robot = frame.in_robot_frame(self.sensor_pose)
        if self._handover is not None:
            # A handover reads only the handing hand: checking every joint would cost a tenth of the step.
            name = f"{self._handover.hand}_hand"
            hand = _finite(in_robot.joints.get(other_side(name) if self.labels.mirrored else name))
            timings["frame"] = (time.perf_counter() - t0) * 1e3
            return self._active(t, {} if hand is None else {name: hand}, timings, fresh=False, full=full)
        joints = {k: v for k, v in self.labels.apply(in_robot.joints).items() if _finite(v) is not None}
        obj = _finite(in_robot.points.get("object"))
        timings["frame"] = (time.perf_counter() - t0) * 1e3
        return self._step_idle(t, joints, obj, timings)

    def _step_idle(self, t: float, joints: dict[str, np.ndarray], obj: np.ndarray | None, timings: dict[str, float]) -> Estimate:
        hands = self._hands_to_watch(joints)
        if not hands:
            return self._after_end(t, joints, timings) if self._ended else Estimate(t, HandoverState.IDLE, timings_ms=timings)
        best: tuple[str, GiverFrame, np.ndarray, np.ndarray] | None = None
        for hand in hands:
            t1 = time.perf_counter()
            det = self._detectors[hand]
            h = joints[f"{hand}_hand"]
            rest = det.anchor if det.anchor is not None else h
            person = self._giver_frame(joints, hand, rest)
            gframe = self._model_frame(person)
            facing = facing_robot(joints.get("left_shoulder"), joints.get("right_shoulder"), person.origin)
            static_g, static_cov_g = self._static(t, joints, hand, person)
            timings["static"] = timings.get("static", 0.0) + (time.perf_counter() - t1) * 1e3
            t2 = time.perf_counter()
            body = "left_shoulder" in joints and "right_shoulder" in joints
            update = det.update(t, h, person.origin, gframe.to_robot(static_g), facing=facing, object_position=obj, body=body)
            timings["intent"] = timings.get("intent", 0.0) + (time.perf_counter() - t2) * 1e3
            if update.started:
                self._handover = _Handover(hand, t, gframe, static_g, static_cov_g)
                if self.model.estimator == "matched" and self.model.dynamic.library is not None:
                    # The static OTP is the mixture's prior (matched_otp): its honest spread, not the trees'.
                    self._handover.match = MatchTracker(
                        self.model.dynamic.library, frame=gframe, prior=(static_g, static_prior_cov(static_cov_g))
                    )
                self._ended = None
                for other in self._detectors.values():
                    if other is not det:
                        other.reset()
                return self._step_active(t, joints, timings, fresh=True)
            if best is None or hand == (self._ended.hand if self._ended else "right"):
                best = (hand, gframe, static_g, static_cov_g)
        if self._ended is not None:
            return self._after_end(t, joints, timings)
        assert best is not None
        hand, gframe, static_g, static_cov_g = best
        static = gframe.to_robot(static_g)
        static_cov = gframe.covariance_to_robot(reported_static_cov(static_cov_g))  # the honest spread (not the trees')
        return Estimate(
            t,
            HandoverState.IDLE,
            hand=hand,
            hand_position=joints[f"{hand}_hand"],
            static_otp=static,
            static_cov=static_cov,
            integrated_otp=static.copy(),
            integrated_cov=static_cov.copy(),
            giver_frame=gframe,
            timings_ms=timings,
        )

    def _step_active(self, t: float, joints: dict[str, np.ndarray], timings: dict[str, float], fresh: bool = False) -> Estimate:
        estimate = self._active(t, joints, timings, fresh=fresh, full=True)
        assert estimate is not None, "a full step always estimates"
        return estimate

    def _active(
        self, t: float, joints: dict[str, np.ndarray], timings: dict[str, float], fresh: bool, full: bool
    ) -> Estimate | None:
        """One frame of the handover in progress; with `full` False (see `observe`) None unless it ends."""
        ho = self._handover
        assert ho is not None
        det = self._detectors[ho.hand]
        h = _finite(joints.get(f"{ho.hand}_hand"))
        gframe = ho.frame
        h_giver = gframe.to_giver(h) if h is not None else None
        obs = ho.samples
        is_new = h_giver is not None and (obs.n == 0 or fresh or h_giver.tolist() != obs.hand[-1].tolist())
        if h_giver is not None and is_new and (obs.n == 0 or t - ho.start_time > obs.elapsed[-1]):
            t_new = time.perf_counter()
            obs.append(t - ho.start_time, h_giver)
            ho.arrival.add(t, h_giver)
            if ho.match is not None:
                ho.match.add(h_giver)
            timings["mixture"] = (time.perf_counter() - t_new) * 1e3
        t1 = time.perf_counter()
        skip = not full and not fresh and ho.last_dynamic is not None
        if skip:
            ho.stale = ho.stale or is_new
        elif ho.last_dynamic is None or is_new or ho.stale:
            self._predict_dynamic(ho)
        last = ho.last_dynamic
        assert last is not None
        matched = ho.match.last if ho.match is not None else None
        # The phase never runs backwards within a handover: lambda (and the robot) do not flip-flop.
        phase = ho.max_phase = max(ho.max_phase, float(matched.phase if matched is not None else last.phase))
        timings["dynamic"] = (time.perf_counter() - t1) * 1e3
        ended = False
        if not fresh and h is not None:
            t_intent = time.perf_counter()
            update = det.update(t, h, gframe.origin, ho.static_robot, phase=phase)
            timings["intent"] = (time.perf_counter() - t_intent) * 1e3
            ended = update.ended
        elif h is None:
            # The hand is lost mid-handover: keep the last estimate; the detector's timeout still applies.
            ended = det.state is HandoverState.ACTIVE and t - ho.start_time > det.settings.timeout
            if ended:
                det.end()
        if skip:
            if not ended:
                return None  # a newer frame follows in this tick: that one is estimated
            if ho.stale:  # the handover ends on this frame: its estimate is made in full
                self._predict_dynamic(ho)
                last = ho.last_dynamic
                assert last is not None
        t2 = time.perf_counter()
        # Between new samples nothing the integration reads changes (the static estimate is frozen
        # for the handover; the mixture, the dynamic estimate, the arrival meter and the observed
        # hand move only with a sample): a repeated row reuses it. Trackers repeat rows between
        # samples: the shipped demonstrations repeat each over about 17 rows, and reused, a
        # repeated row costs 21 us instead of 95.
        cached = ho.integrated
        if cached is None or cached[0] != obs.n or cached[1] is not last:
            cached = ho.integrated = (obs.n, last, *self._integration(ho, last, matched, phase))
        lam, integ, integ_cov = cached[2:]
        timings["integration"] = (time.perf_counter() - t2) * 1e3
        state = HandoverState.ENDED if ended else HandoverState.ACTIVE
        estimate = self._handover_estimate(
            ho,
            t,
            state,
            1.0 if ended else phase,
            1.0 if ended else lam,
            h,
            integ,
            integ_cov,
            timings,
            started=fresh,
            ended=ended,
            gate=ho.gate,  # set only under the default estimator (`_integration`)
        )
        if ended:
            self._ended, self._handover = ho, None
            if h is not None:
                estimate = self._direct_feedback(estimate, h, ho.arrival.speed)
        return estimate

    def _integration(
        self, ho: _Handover, last: DynamicPrediction, matched: MatchEstimate | None, phase: float
    ) -> tuple[float, np.ndarray, np.ndarray]:
        """lambda and the integrated OTP with its covariance (giver frame) after the latest sample."""
        obs = ho.samples
        if matched is not None:
            # The static OTP entered as the mixture's prior: the posterior's mode is the estimate.
            # lambda (the dynamic estimate's share, which fades the collaboration shift) is the
            # posterior's information against the static prior's (traces of the inverses, as
            # `fuse` reports its share; MatchEstimate.spread).
            integ, integ_cov = matched.otp, matched.cov
            information = trace_of_inverse(matched.spread)
            lam = information / (ho.model_free.static_information + information)
        else:
            lam = blend_weight(phase)
            integ, integ_cov = integrate(ho.static_giver, ho.static_cov_giver, last.otp, last.otp_cov, lam)
        if matched is not None and obs.n:
            # The evidence gate: motion unlike the training reaches, or a hand arriving, wins.
            # Held out from the body: only a measured body says so (an approximate giver frame
            # is placed from the resting hand; the kinesthetic reaches end a median 0.36 m from it).
            held = 1.0 if ho.frame.approximate else held_out(obs.hand[-1])
            plausible = plausibility(obs.hand[-1], integ, integ_cov)
            weights = gate_weights(matched.novelty, ho.arrival.arrival, ho.arrival.speed, held, plausible)
            free, free_cov = ho.model_free(obs.hand[-1], held, start=obs.hand[0])
            ho.gate = GateReading(weights, ho.frame, integ, free, obs.hand[-1].copy())
            integ, integ_cov = gate(integ, integ_cov, free, free_cov, obs.hand[-1], weights)
        return lam, integ, integ_cov

    def _predict_dynamic(self, ho: _Handover) -> None:
        """The dynamic estimate from all of the handover's observations so far."""
        obs = ho.samples
        # With the mixture, the ProMP (the robot's joint trajectory) takes the mixture's phase:
        # one phase for the estimate, lambda, the end of the handover and the robot.
        matched = ho.match.last if ho.match is not None else None
        hint = matched.phase if matched is not None else None
        pred = self.model.dynamic.predict(obs.elapsed, obs.hand, near=ho.path_total, progress=obs.progress, phase=hint)
        ho.last_dynamic, ho.posterior, ho.path_total, ho.stale = pred, pred.posterior, pred.path_total, False

    def _handover_estimate(
        self,
        ho: _Handover,
        t: float,
        state: HandoverState,
        phase: float,
        lam: float,
        hand: np.ndarray | None,
        integ_g: np.ndarray,
        integ_cov_g: np.ndarray,
        timings: dict[str, float],
        *,
        started: bool = False,
        ended: bool = False,
        with_path: bool = True,
        gate: GateReading | None = None,
    ) -> Estimate:
        """The Estimate of a handover in progress (or just ended), giver-frame values mapped to the robot frame."""
        last = ho.last_dynamic
        assert last is not None, "a handover has a dynamic estimate from its first frame on"
        if ho.match is not None and ho.match.last is not None:
            dyn_g, dyn_cov_g = ho.match.last.path_otp, ho.match.last.path_cov
        else:
            dyn_g, dyn_cov_g = last.otp, last.otp_cov
        f = ho.frame
        # A repeated row maps the same giver-frame estimates as the row before: mapped once,
        # each Estimate gets its own copies.
        key = (last, dyn_g, dyn_cov_g, integ_g, integ_cov_g, with_path)
        if ho.mapped is None or any(a is not b for a, b in zip(ho.mapped[0], key)):
            path = f.to_robot(last.hand_path) if with_path else None
            mapped = (
                f.to_robot(dyn_g),
                f.covariance_to_robot(dyn_cov_g),
                f.to_robot(integ_g),
                f.covariance_to_robot(integ_cov_g),
            )
            ho.mapped = (key, (*mapped, path))
        dyn, dyn_cov, integ, integ_cov, hand_path = (None if a is None else a.copy() for a in ho.mapped[1])
        return Estimate(
            t,
            state,
            phase=phase,
            lam=lam,
            hand=ho.hand,
            hand_position=hand,
            static_otp=ho.static_robot.copy(),
            static_cov=ho.static_cov_robot.copy(),
            dynamic_otp=dyn,
            dynamic_cov=dyn_cov,
            integrated_otp=integ,
            integrated_cov=integ_cov,
            hand_path=hand_path,
            robot_path=last.robot_path,
            giver_frame=f,
            duration=last.duration,
            start_time=ho.start_time,
            posterior=ho.posterior,
            gate=gate,
            started=started,
            ended=ended,
            timings_ms=timings,
        )

    def _direct_feedback(self, estimate: Estimate, hand: np.ndarray, speed: float = 0.0) -> Estimate:
        # The hand where it came to rest; it still settles by a few cm (`SETTLE_STD`). A hand
        # that moves on has about speed * STOP_TIME_S to go, as in the gate's arriving hypothesis.
        seen = np.eye(3) * ((SETTLE_STD**2 + (speed * STOP_TIME_S) ** 2) * NINETY_PERCENT_VARIANCE)
        return Estimate(
            **{**estimate.__dict__, "integrated_otp": hand.copy(), "integrated_cov": seen, "direct_feedback": True, "gate": None}
        )

    def _after_end(self, t: float, joints: dict[str, np.ndarray], timings: dict[str, float]) -> Estimate:
        """After the hand stopped: the object's position is seen, the integrated OTP is the hand."""
        ho = self._ended
        assert ho is not None
        det = self._detectors[ho.hand]
        h = _finite(joints.get(f"{ho.hand}_hand"))
        if det.state is HandoverState.IDLE:
            self._ended = None  # the hand withdrew: ready for the next handover
            return self._step_idle(t, joints, None, timings)
        if det.state is HandoverState.ACTIVE:
            # The giver paused and carries on toward the robot: the same handover resumes.
            self._handover, self._ended = ho, None
            return self._step_active(t, joints, timings)
        last = ho.last_dynamic
        assert last is not None, "an ended handover had a dynamic estimate"
        est = self._handover_estimate(ho, t, HandoverState.ENDED, 1.0, 1.0, h, last.otp, last.otp_cov, timings, with_path=False)
        if h is None:
            return est
        ho.arrival.add(t, ho.frame.to_giver(h))  # the hand's speed after the end (in the frame it was measured in)
        return self._direct_feedback(est, h, ho.arrival.speed)


__all__ = ["Engine", "Estimate", "HANDS", "SETTLE_STD", "STATIC_MOVE_M", "STATIC_REFRESH_S", "STATIC_TURN_RAD"]
