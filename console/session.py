"""The console's live pipeline, headless: source -> cleaning -> engine -> reach -> arm.

The skeleton cleaner chooses the giver and cleans every body the scene shows. What the
engine reads of the giver is `engine_input` (`ENGINE_INPUTS`):

- "cleaned" (the default): the cleaner's output, jumps held back and smoothed, as
  `handover predict --clean` runs it. Against the simulated source's tracker faults
  (one- and two-frame jumps of 20-40 cm, freezes, dropouts; three seeds of 12 givers) it
  starts 12-13 handovers where the noiseless givers start 12, and the joints as tracked 16-19.
- "tracked": the giver's joints as the source gave them, validated (finite, within range),
  as `handover predict` reads a recording and as the models were trained (the recorder saves
  the rows as tracked): the console's estimates are then the accuracy tables' row for row. On
  the shared data it measured better on three of the four sets, and its 2-sigma ellipsoid
  holds 87.6% of the Kinect study's errors against 83.2% (README, "The live pipeline on the
  shared data").

`LiveSession.tick(now, dt)` is called by the console's tick at its rate; the console's GUI
callbacks are queued and call the control methods on the same thread, between ticks
(`console.app`). Every method still takes `_lock`, so a caller on another thread (a script, a
test) and a tick never interleave. A tick never raises on bad live data: the cleaner drops non-finite
and impossible values (the engine's input is validated the same way), the engine only sees
finite joints, and the arm only receives plans within its limits.

Safety rules the session applies (the operator sees each in `TickResult.notice`):
- the operator's stop holds the arm until resumed;
- if the giver is lost mid-reach for more than `GIVER_LOST_HOLD_S`, the arm holds where it is
  and resumes when the giver is seen again (the engine times the handover out on its own);
- after a handover the arm returns to its home pose once the giver withdraws;
- an arm fault (a robot's e-stop, a lost ROS master, stale joint states; `robot.arm.ArmStatus`)
  holds the arm and is shown until the operator resumes; the reach is then re-planned from
  where the arm holds.

The arm is any `robot.arm.Arm`: the simulated arm by default, or one made by `arm_factory`
(e.g. `robot.ros.baxter_arm.RosBaxterArm` for a real Baxter).
"""

from __future__ import annotations

import dataclasses
import inspect
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from console.sources.frame_sources import FrameSource
from estimators.engine import Engine, Estimate
from estimators.geometry.frames import BodiesFrame, Frame, validated_joints
from estimators.geometry.sensor_pose import default_hand_offset_gripper
from estimators.io.model_folder import HandoverModel
from estimators.otp.intent import HandoverState
from estimators.planning.reach import ReachDriver, ReachPlan, ReachPlanner, smooth_ramp
from estimators.sensing.skeleton_cleaning import CleanedFrame, CleaningCounts, SkeletonCleaner
from robot.arm import Arm, JointTrajectory
from robot.kinematics import ArmKinematics
from robot.simulated_arm import SimulatedArm
from robot.transforms import Pose
from robot.workspace import reachable_workspace

GIVER_LOST_HOLD_S = 0.5
SETTLE_RADIUS = 0.05  # the gripper has arrived (as in estimators.evaluation.response_time)
RETURN_HOME_MIN_S = 1.5
HISTORY_HANDOVERS = 5  # handovers kept for the error-against-phase plot
MAX_FRAMES_PER_TICK = 90  # a source that floods (or a stalled loop) cannot starve the GUI
EVENTS_KEPT = 500  # handover starts / ends kept for the replay timeline
MAX_INTENT_DISTANCE_M = 5.0
# What the engine reads of the giver: "cleaned" (the cleaner's output, as the scene shows it;
# `handover predict --clean`; the default) or "tracked" (validated joints as the source gave
# them; `handover predict`). See the module docstring for what each measured.
ENGINE_INPUTS = ("cleaned", "tracked")

# Builds the arm the session drives from the arm's kinematics and its home joints (7,).
ArmFactory = Callable[[ArmKinematics, np.ndarray], Arm]


@dataclass(frozen=True)
class HandoverRecord:
    """One finished handover, for the live panel.

    Attributes:
        start_time: engine time of the start (s).
        phases: shape (n,), phase at each estimate.
        errors: shape (n,), integrated OTP distance to the final OTP (m) at each estimate.
        final_otp: shape (3,), the hand where the handover ended (robot frame).
        response_time: start until the gripper settled within SETTLE_RADIUS of its target for
            the final OTP (s), or None if it never did.
        reach_duration: the giver's reach, start to end (s).
        clamped: the final OTP was out of the arm's reach.
    """

    start_time: float
    phases: np.ndarray
    errors: np.ndarray
    final_otp: np.ndarray
    response_time: float | None
    reach_duration: float
    clamped: bool


@dataclass(frozen=True)
class TickResult:
    """Everything the scene and panels draw after one tick (robot base frame).

    Attributes:
        t: the engine's newest frame time (s), or None before the first frame.
        bodies: user id -> cleaned joints (name -> (3,)).
        giver_id: the chosen giver, or None.
        raw_giver: the giver's frames as the source delivered them this tick (for recording).
        estimate: the engine's newest estimate, or None without a giver.
        arm_q: shape (7,), the arm's joints (measured, for a robot).
        planned_gripper_path: shape (k, 3), the reach being executed, or None.
        clamped: the current target is outside the arm's reach (clamped to it).
        arm_stopped: the operator's stop or an arm fault holds the arm.
        notice: a one-line message for the operator (safety holds, source trouble), or "".
        frames_in: frames taken from the source this tick.
        frames_dropped: frames beyond MAX_FRAMES_PER_TICK skipped this tick.
        engine_ms: engine time spent this tick (ms).
        entered_at: perf_counter time when the newest frame entered the pipeline, or None.
    """

    t: float | None
    bodies: dict[int, dict[str, np.ndarray]] = field(default_factory=dict)
    giver_id: int | None = None
    raw_giver: list[Frame] = field(default_factory=list)
    estimate: Estimate | None = None
    arm_q: np.ndarray = field(default_factory=lambda: np.zeros(7))
    planned_gripper_path: np.ndarray | None = None
    clamped: bool = False
    arm_stopped: bool = False
    notice: str = ""
    frames_in: int = 0
    frames_dropped: int = 0
    engine_ms: float = 0.0
    entered_at: float | None = None


class _HandoverLog:
    """Collects one handover's estimates and the gripper's distance to its final target."""

    def __init__(self, start_time: float) -> None:
        self.start_time = start_time
        self.phases: list[float] = []
        self.otps: list[np.ndarray] = []
        self.gripper: list[tuple[float, np.ndarray]] = []
        self.end_time: float | None = None
        self.final_otp: np.ndarray | None = None


class LiveSession:
    """The live pipeline for one source and one model.

    Args:
        source: where frames come from.
        model: the models in use (switchable with `use_model`).
        sensor_pose: the sensor's pose in the robot base frame (sensor-frame sources).
        arm_factory: builds the arm to drive (default: the simulated arm).
        arm_side: the limb to drive ("right" / "left"); default the model's arm. A model of
            the other arm then plans by IK alone (its taught joint style is for the other limb).
        engine_input: what the engine reads of the giver (`ENGINE_INPUTS`; default "cleaned").

    Raises:
        ValueError: an `engine_input` not in `ENGINE_INPUTS`.
    """

    def __init__(
        self,
        source: FrameSource,
        model: HandoverModel,
        sensor_pose: Pose | None = None,
        arm_factory: ArmFactory | None = None,
        arm_side: str | None = None,
        engine_input: str = "cleaned",
    ) -> None:
        if engine_input not in ENGINE_INPUTS:
            raise ValueError(f"engine input: expected one of {', '.join(ENGINE_INPUTS)}, got {engine_input!r}")
        self.engine_input = engine_input
        self._lock = threading.RLock()
        self.source = source
        # Set-up (the Set-up panel edits these): the operator's sensor pose, used unless the
        # source brings its own (a replay's sidecar); the giver's hand (None: the engine decides).
        self.operator_pose = sensor_pose if sensor_pose is not None else model.sensor_pose
        self.sensor_pose = _source_pose(source) or self.operator_pose
        self.giver_hand: str | None = getattr(source, "giver_hand", None)
        self.skeleton_labels: str | None = getattr(source, "skeleton_labels", None)  # None: the model's
        self.arm_side = arm_side
        self.cleaner = SkeletonCleaner(sensor_pose=self.sensor_pose)
        self._install_model(model)
        # The clamping workspace sample (~80 ms) is built now, not in the first re-plan toward
        # an unreachable OTP in the middle of a reach.
        reachable_workspace(self.kin.arm)
        self.arm: Arm = (arm_factory or SimulatedArm)(self.kin, self.home)
        self.driver = ReachDriver(self.planner, self.arm)
        self._stop_requested = False
        self._held_for_fault = False
        self.teaching = False  # kinesthetic teaching: the operator moves the arm, the engine does not
        self._giver_lost_since: float | None = None
        self._held_for_giver = False
        self._going_home = False
        self._path_of: tuple[ReachPlan, np.ndarray] | None = None  # (plan, its gripper path): forward kinematics once per plan
        self._log: _HandoverLog | None = None
        self._finishing: list[_HandoverLog] = []
        self.history: deque[HandoverRecord] = deque(maxlen=HISTORY_HANDOVERS)
        self.last = TickResult(None, arm_q=self.arm.state.q.copy())
        self.frames_dropped_total = 0
        self.cleaning_totals = CleaningCounts()  # summed since the start
        self.handovers_total = 0  # finished handovers (history keeps the last few)
        self.events: deque[tuple[str, float]] = deque(maxlen=EVENTS_KEPT)  # ("start" | "end", source time)
        self._jumps = getattr(source, "jumps", 0)
        self.starts_total = 0  # handover starts / ends seen (never reset: listeners count from them)
        self.ends_total = 0
        # Hooks of the one-to-many queue and the collaboration policy (console.people.multi_person);
        # None keeps the single-giver behaviour.
        self.serve_target: Callable[[], np.ndarray | None] | None = None
        self.reach_policy: Callable[[int | None, Estimate], tuple[np.ndarray, float, object]] | None = None
        self.policy_shift: object = None

    # ------------------------------------------------------------------ model
    def _install_model(self, model: HandoverModel) -> None:
        self.model = model
        self.engine = self._make_engine()
        self.kin = ArmKinematics(self.arm_side or model.dynamic.arm or "right")
        self.planner = ReachPlanner(model.dynamic, self.kin, default_hand_offset_gripper())
        self.home = self.planner.model_start_joints()

    def use_model(self, model: HandoverModel) -> None:
        """Switch the engine to another model without a restart (the arm goes home first)."""
        with self._lock:
            arm = model.dynamic.arm or "right"
            if arm != self.kin.arm and self.arm_side is None:
                raise ValueError(f"model {model.name!r}: drives the {arm} arm; the console simulates the {self.kin.arm} arm")
            self._install_model(model)
            self.driver = ReachDriver(self.planner, self.arm)
            self._log = None
            self._send_home()

    def _make_engine(self) -> Engine:
        labels = {"skeleton_labels": self.skeleton_labels} if self.skeleton_labels is not None else {}
        return Engine(self.model, self.sensor_pose, giver_hand=self.giver_hand, **labels)  # type: ignore[arg-type]  # the Engine's LabelConvention checks it against the Literal's values

    def set_skeleton_labels(self, convention: str | None) -> None:
        """The tracker's left/right convention ("auto", "as_labelled", "mirrored"), None for the model's."""
        if not supports_skeleton_labels():
            raise ValueError("skeleton left/right convention: this engine has no such setting")
        with self._lock:
            self.skeleton_labels = convention
            self.engine = self._make_engine()
            self._log = None

    # ------------------------------------------------------------------ set-up
    def set_sensor_pose(self, pose: Pose) -> None:
        """Use `pose` (the sensor in the robot base frame) from now on, for this source too."""
        with self._lock:
            self.sensor_pose = pose
            if _source_pose(self.source) is None:
                self.operator_pose = pose
            else:
                self.source.set_sensor_pose(pose)  # type: ignore[attr-defined]  # only sources with a pose of their own have it; _source_pose checked that
            self.cleaner = SkeletonCleaner(sensor_pose=pose)
            self.engine = self._make_engine()
            self._log = None

    def set_giver_hand(self, hand: str | None) -> None:
        """Force the giver's handing hand ("right" / "left"), or None to let the engine decide."""
        if hand not in (None, "right", "left"):
            raise ValueError(f"giver hand: expected auto, right or left, got {hand!r}")
        with self._lock:
            self.giver_hand = hand
            self.engine = self._make_engine()
            self._log = None

    def set_engine_input(self, engine_input: str) -> None:
        """What the engine reads of the giver from now on (`ENGINE_INPUTS`); the engine starts afresh
        (a handover under way ends: its path so far was read from the other input)."""
        if engine_input not in ENGINE_INPUTS:
            raise ValueError(f"engine input: expected one of {', '.join(ENGINE_INPUTS)}, got {engine_input!r}")
        with self._lock:
            self.engine_input = engine_input
            self.engine = self._make_engine()
            self._log = None

    def set_intent_distance(self, metres: float) -> None:
        """The largest giver-robot distance at which a handover may start."""
        if not 0.0 < float(metres) <= MAX_INTENT_DISTANCE_M:
            raise ValueError(f"intent start distance: expected metres above 0 and up to {MAX_INTENT_DISTANCE_M:g}, got {metres}")
        with self._lock:
            self.model.intent = dataclasses.replace(self.model.intent, max_distance=float(metres))
            self.engine = self._make_engine()
            self._log = None

    # ------------------------------------------------------------------ controls
    def stop_arm(self) -> None:
        with self._lock:
            self._stop_requested = True
            self.arm.stop()

    def resume_arm(self) -> None:
        with self._lock:
            self.arm.resume()  # a robot that cannot go on yet raises, and stays stopped
            self._stop_requested = False
            self.driver.last_target = None  # the reach goes on from where the arm holds

    def reset_arm(self) -> None:
        """Back to the home pose (the simulated arm jumps there, a robot moves there)."""
        with self._lock:
            self.arm.reset(self.home)
            self.driver = ReachDriver(self.planner, self.arm)

    def set_teaching(self, on: bool) -> None:
        """Teaching mode: the engine still estimates, but only `teach_to` moves the arm."""
        with self._lock:
            self.teaching = bool(on)
            self.arm.hold()
            self.driver = ReachDriver(self.planner, self.arm)
            self._going_home = False

    def teach_to(self, q: np.ndarray) -> None:
        """Move the arm to joints `q` (7,) (clipped to the limits) as fast as its limits allow."""
        with self._lock:
            if not self.teaching:
                raise ValueError("teach: turn on teaching mode first")
            q_goal = self.kin.clip(np.asarray(q, dtype=float))
            q_now = self.arm.state.q
            n = 10
            q_traj = q_now + smooth_ramp(n)[:, None] * (q_goal - q_now)
            duration = max(0.1, self.planner.minimum_duration(q_traj))
            t = self.arm.state.t
            self.arm.command(JointTrajectory(t + np.linspace(0.0, duration, n), q_traj))

    def set_source(self, source: FrameSource) -> None:
        """Switch sources; what was counted or learnt about the old one is forgotten."""
        with self._lock:
            old, self.source = self.source, source
            self.sensor_pose = _source_pose(source) or self.operator_pose
            self.giver_hand = getattr(source, "giver_hand", None)
            self.skeleton_labels = getattr(source, "skeleton_labels", None)
            self.cleaner = SkeletonCleaner(sensor_pose=self.sensor_pose)
            self.engine = self._make_engine()
            self._log = None
            self._finishing = []
            self.history.clear()
            self.events.clear()
            self.cleaning_totals = CleaningCounts()
            self.handovers_total = 0
            self.frames_dropped_total = 0
            self._jumps = getattr(source, "jumps", 0)
            self.last = TickResult(None, arm_q=self.arm.state.q.copy())
        old.close()

    # ------------------------------------------------------------------ the tick
    def _gripper_path(self, plan: ReachPlan) -> np.ndarray:
        """The gripper's positions along `plan`, shape (k, 3); computed once per plan (30 forward kinematics)."""
        if self._path_of is None or self._path_of[0] is not plan:
            path = self.kin.positions(plan.q)
            path.setflags(write=False)  # shared by every tick's result while the plan runs
            self._path_of = (plan, path)
        return self._path_of[1]

    def tick(self, now: float, dt: float) -> TickResult:
        """Take the source's new frames, estimate, drive the arm by `dt` seconds."""
        with self._lock:
            jumps = getattr(self.source, "jumps", 0)
            if jumps != self._jumps:  # a replay jumped (scrub, restart): the handover in progress is void
                self._jumps = jumps
                self.cleaner.reset()
                self.engine.reset()
                self._log = None
            frames = self.source.poll(now)
            dropped = max(0, len(frames) - MAX_FRAMES_PER_TICK)
            frames = frames[-MAX_FRAMES_PER_TICK:] if dropped else frames
            self.frames_dropped_total += dropped
            entered = time.perf_counter() if frames else None
            cleaned: CleanedFrame | None = None
            estimate = self.last.estimate
            raw_giver: list[Frame] = []
            engine_ms = 0.0
            steps: list[tuple[bool, Frame | None]] = []  # (giver changed, giver frame) per frame
            for bf in frames:
                cleaned = self.cleaner.step(bf)
                self.cleaning_totals = self.cleaning_totals.plus(cleaned.counts)
                giver = cleaned.giver_frame()
                raw = _raw_body(bf, cleaned.giver_id) if giver is not None else None
                if raw is not None:
                    raw_giver.append(raw)
                steps.append((cleaned.giver_changed, self._engine_frame(giver, raw)))
            newest = max((k for k, (_, g) in enumerate(steps) if g is not None), default=-1)
            for k, (giver_changed, giver) in enumerate(steps):
                if giver_changed:
                    self.engine.reset()
                    self._log = None
                if giver is None:
                    continue
                t0 = time.perf_counter()
                # Frames queued behind a newer one update the engine without estimating (the arm
                # is driven from the newest): a backlog does not delay the robot's command.
                stepped = self.engine.step(giver) if k == newest else self.engine.observe(giver)
                engine_ms += (time.perf_counter() - t0) * 1e3
                if stepped is None:
                    continue
                estimate = stepped
                self._log_estimate(estimate)
                self._log_event(estimate)
            notice = self._drive(now, estimate, cleaned)
            self.arm.step(dt)
            self._log_gripper()
            plan = self.driver.plan
            result = TickResult(
                t=cleaned.t if cleaned is not None else self.last.t,
                bodies=cleaned.bodies if cleaned is not None else self.last.bodies,
                giver_id=cleaned.giver_id if cleaned is not None else self.last.giver_id,
                raw_giver=raw_giver,
                estimate=estimate,
                arm_q=self.arm.state.q.copy(),
                planned_gripper_path=self._gripper_path(plan) if plan is not None and not self._going_home else None,
                clamped=bool(plan.clamped) if plan is not None and not self._going_home else False,
                arm_stopped=self._stop_requested or self._held_for_fault,
                notice=notice,
                frames_in=len(frames),
                frames_dropped=dropped,
                engine_ms=engine_ms,
                entered_at=entered,
            )
            self.last = result
            return result

    def _engine_frame(self, cleaned: Frame | None, raw: Frame | None) -> Frame | None:
        """What the engine reads of this frame's giver (`engine_input`), or None: no giver.

        The giver is the cleaner's choice either way; a frame where the source sent nothing of
        that body is not stepped (the engine times a lost hand out on its own).
        """
        if self.engine_input == "cleaned":
            return cleaned
        if cleaned is None or raw is None:
            return None
        return Frame(raw.t, validated_joints(raw.joints, self.cleaner.settings.max_coordinate_m), {}, raw.frame)

    def _drive(self, now: float, e: Estimate | None, cleaned: CleanedFrame | None) -> str:
        """Command the arm from the newest estimate; returns the operator notice."""
        if self._stop_requested:
            return "arm stopped by the operator: press Resume to continue"
        status = self.arm.status()
        if status.fault:
            self._held_for_fault = True
            return status.message or f"arm holding: {status.fault}"
        if self._held_for_fault:
            self._held_for_fault = False
            self.driver.last_target = None  # re-plan from where the arm holds
        if self.teaching:
            return "teaching: drag the gripper; the arm follows the handle"
        giver_seen = cleaned is not None and cleaned.giver_id is not None and bool(cleaned.bodies.get(cleaned.giver_id))
        active = e is not None and e.state is HandoverState.ACTIVE
        if active and not giver_seen:
            self._giver_lost_since = self._giver_lost_since if self._giver_lost_since is not None else now
            if now - self._giver_lost_since > GIVER_LOST_HOLD_S and not self._held_for_giver:
                self.arm.hold()
                self._held_for_giver = True
        elif giver_seen:
            self._giver_lost_since = None
            if self._held_for_giver:
                self._held_for_giver = False
                self.driver.last_target = None  # re-plan from where the arm holds
        if self._held_for_giver:
            return "giver lost mid-handover: arm holding"
        serve = self.serve_target() if self.serve_target is not None else None
        if serve is not None and not active:
            self._going_home = False
            self.driver.pace_scale = 1.0
            self.driver.aim(serve, now, now, 1.0, None, arrived=True)
            return "serving the queue: the arm goes to the person being served"
        if e is None or e.integrated_otp is None:
            return ""
        if e.state is HandoverState.IDLE:
            if self.driver.plan is not None and not self._going_home:
                self._send_home()
            return ""
        self._going_home = False
        target, self.driver.pace_scale, self.policy_shift = (
            self.reach_policy(cleaned.giver_id if cleaned is not None else None, e)
            if self.reach_policy is not None
            else (e.integrated_otp, 1.0, None)
        )
        if (
            self.driver.aim(target, e.t, e.start_time, e.duration, e.posterior, arrived=e.direct_feedback)
            or self.driver.plan is not None
        ):
            if self.driver.plan is not None and self.driver.plan.clamped:
                return "OTP out of reach: the arm goes to the nearest reachable point"
        return ""

    def _send_home(self) -> None:
        q_now = self.arm.state.q
        n = 30
        q_traj = q_now + smooth_ramp(n)[:, None] * (self.home - q_now)
        duration = max(RETURN_HOME_MIN_S, self.planner.minimum_duration(q_traj))
        t = self.arm.state.t
        self.arm.command(JointTrajectory(t + np.linspace(0.0, duration, n), q_traj))
        self.driver = ReachDriver(self.planner, self.arm)
        self._going_home = True

    # ------------------------------------------------------------------ handover history
    def _log_event(self, e: Estimate) -> None:
        """Handover starts and ends, in the source's own time (a replay's playlist time)."""
        if not (e.started or e.ended):
            return
        to_source = getattr(self.source, "playlist_time", None)
        if e.started:
            t = e.start_time if e.start_time is not None else e.t
            self.events.append(("start", to_source(t) if to_source else t))
            self.starts_total += 1
        if e.ended and self.events and self.events[-1][0] == "start":  # one end per start (the engine may repeat it)
            self.events.append(("end", to_source(e.t) if to_source else e.t))
            self.ends_total += 1

    def _log_estimate(self, e: Estimate) -> None:
        if e.started:
            self._log = _HandoverLog(e.t)
            self.arm.set_gripper(False)  # open for the new object
        log = self._log
        if log is None or e.integrated_otp is None:
            return
        if log.end_time is None:
            log.phases.append(e.phase)
            log.otps.append(e.integrated_otp.copy())
        if e.ended and e.hand_position is not None:
            log.end_time, log.final_otp = e.t, e.hand_position.copy()
            self._finishing.append(log)
            self._log = None

    def _log_gripper(self) -> None:
        """Gripper positions after each handover's end, until it settles (or 5 s pass)."""
        t, pos = self.arm.state.t, self.arm.gripper_position()
        if self._log is not None:
            self._log.gripper.append((t, pos))
        for log in list(self._finishing):
            log.gripper.append((t, pos))
            target = self.planner.gripper_target_for(log.final_otp)  # type: ignore[arg-type]  # logs reach _finishing only with a final OTP
            settled = np.linalg.norm(pos - target) <= SETTLE_RADIUS
            if settled and not self.teaching:
                self.arm.set_gripper(True)  # the gripper is at the OTP: take the object
            if settled or len(log.gripper) > 30 * 8:
                self._finishing.remove(log)
                self.history.append(self._record(log, target))
                self.handovers_total += 1

    def _record(self, log: _HandoverLog, target: np.ndarray) -> HandoverRecord:
        assert log.final_otp is not None and log.end_time is not None
        gripper_t0 = log.gripper[0][0] if log.gripper else 0.0
        outside = [t for t, p in log.gripper if np.linalg.norm(p - target) > SETTLE_RADIUS]
        settled_now = bool(log.gripper) and np.linalg.norm(log.gripper[-1][1] - target) <= SETTLE_RADIUS
        if settled_now:
            last_out = outside[-1] if outside else gripper_t0
            response: float | None = last_out - gripper_t0
        else:
            response = None
        errors = np.linalg.norm(np.array(log.otps) - log.final_otp, axis=1) if log.otps else np.zeros(0)
        _, _, clamped = self.planner.end_configuration(log.final_otp, self.planner.model_end_joints(self.model.dynamic.promp))
        return HandoverRecord(
            log.start_time, np.array(log.phases), errors, log.final_otp, response, log.end_time - log.start_time, clamped
        )


def supports_skeleton_labels() -> bool:
    """The engine takes a left/right convention (`estimators.sensing.skeleton_labels`)."""
    return "skeleton_labels" in inspect.signature(Engine.__init__).parameters


def _source_pose(source: FrameSource) -> Pose | None:
    """The sensor pose a source brings with it (a replay's sidecar or its default), else None."""
    pose = getattr(source, "sensor_pose", None)
    return pose if isinstance(pose, Pose) else None


def _raw_body(frame: BodiesFrame, uid: int | None) -> Frame | None:
    """One body of the source's frame as it arrived (its own frame), for recording."""
    if uid is None or uid not in frame.bodies:
        return None
    return frame.body(uid)


__all__ = [
    "ArmFactory",
    "ENGINE_INPUTS",
    "EVENTS_KEPT",
    "GIVER_LOST_HOLD_S",
    "HISTORY_HANDOVERS",
    "HandoverRecord",
    "LiveSession",
    "MAX_FRAMES_PER_TICK",
    "MAX_INTENT_DISTANCE_M",
    "RETURN_HOME_MIN_S",
    "SETTLE_RADIUS",
    "TickResult",
    "supports_skeleton_labels",
]
