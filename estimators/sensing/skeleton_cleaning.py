"""Online cleaning of live skeleton tracking: glitch rejection, short holds, smoothing, the giver.

Real tracker output (Kinect v2 + NI mate; see ``static/kinect_study``) has one- or two-frame
jumps of 20-40 cm, frozen joints (the same value repeated), gaps, and people in view who are
not handing anything. `SkeletonCleaner` takes one `BodiesFrame` at a time and returns a
`CleanedFrame`: finite positions only, the chosen giver, and what was done this frame.

Per body and joint, in this order:

1. **Validation.** A coordinate that is not finite or beyond `max_coordinate_m` (a 1e9
   placeholder, a wrong shape) counts as untracked.
2. **Jump rejection.** A sample is *suspected* when it is farther than `step_m` (20 cm, or
   `max_speed_mps` * dt when frames were missed, whichever is larger) from the last
   accepted sample -- 20 cm in one 33 ms frame is 6 m/s, faster than a human hand (about
   5 m/s at most) -- or farther than `jump_m` (15 cm, plus 0.5 * `max_accel_mps2` * dt^2)
   from the constant-velocity prediction of the accepted trajectory: a real hand strays
   from that prediction by a few centimetres in a frame, and the second test also catches
   a glitch that lands along the direction of motion. A suspected sample is held back (the
   output continues the old trajectory) for up to `hold_frames` (3) frames. When a later
   sample comes back within `return_m` of the old trajectory (its last accepted sample or
   the prediction), the held samples were a glitch and are dropped; when the
   (`hold_frames` + 1)-th sample is still away, the jump was real motion and the joint
   restarts from it. So a glitch costs nothing, and a real jump of that size costs
   `hold_frames` frames (~100 ms at 30 Hz) of latency, only while it is suspected; ordinary
   motion never trips the tests and is never delayed by them.
3. **Frozen joints.** A sample exactly equal to the joint's previous raw sample is not a new
   measurement (trackers repeat the last value of a joint they lost): the previous output is
   repeated unchanged, so downstream code still sees a repeat, and the filter is not fed.
4. **Short losses.** A joint missing or invalid is extrapolated along its velocity for up to
   `extrapolate_s` and then held, until `hold_s` after its last valid sample; after that it
   is reported missing (left out of the output) and restarts from its next sample.
5. **Smoothing.** A One Euro filter (Casiez, Roussel & Vogel, CHI 2012) per joint: a
   first-order low-pass whose cut-off rises with speed (``min_cutoff_hz + beta * speed``),
   so the jitter of a joint at rest is smoothed hard and a moving hand is followed with
   little lag. Its first samples are averaged (weight ``max(alpha, 1 / n)``) instead of
   trusting the first raw one. Measured (tests/test_skeleton_cleaning.py): on the shared
   Kinect stream the cleaned hands trail the raw ones by 5-6 ms (right hand) and ~10 ms
   (left) during motion (`estimators.evaluation.smoothing_delay.smoothing_delay_s`, speeds > 0.3 m/s); on synthetic reaches the
   cleaned hand crosses 2 cm and 5 cm from its rest position one frame (33 ms) after the
   raw one.

Per body: a new body is reported once it has had data in `confirm_frames` frames (ghosts
flicker in for a frame or two; the averaged start needs a few samples). A body without any
valid joint for `body_timeout_s` is lost and dropped (a tracker id that comes back later
starts a new track).

The giver: among bodies with a position within `giver_max_distance_m` of the robot, the one
with the lowest score ``d + not_facing_penalty_m * (not facing)``, where d is the horizontal
distance from the robot's origin to the shoulder midpoint (else neck, torso, head, or the mean
of the tracked joints), and facing is the test of `estimators.otp.intent.facing_robot` on the
shoulders (assumed without shoulders). With the defaults a body that turns its back counts
as 1 m farther away: a giver facing the robot at 1.2 m wins over a bystander at 0.8 m
looking elsewhere. Hysteresis: the current giver stays chosen while it is tracked
and within range, unless another body scores `switch_margin_m` better for `switch_hold_s`
without a break.

Timestamps: a frame whose time is not finite, repeats the previous time, or runs backwards
(by less than `clock_reset_s`) is stale: the previous output is returned unchanged with
``counts.stale``. A clock that runs back by more than `clock_reset_s` (a replay restarting)
resets the cleaner.

Every position is in the robot base frame (metres); sensor-frame input needs `sensor_pose`.
Cost: a few dozen small numpy operations per body and frame, dense over the joints
(~0.05 ms per 11-joint body on the development machine).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields

import numpy as np

from estimators.geometry.frames import BodiesFrame, Frame
from estimators.io.recordings import SKELETON_JOINTS
from robot.transforms import Pose

_POSITION_JOINTS = ("neck", "torso", "head")  # body position without both shoulders, in order
_NAN3 = (math.nan, math.nan, math.nan)


@dataclass(frozen=True)
class CleaningSettings:
    """Thresholds of the skeleton cleaner (metres, seconds, Hz).

    Attributes:
        joints: joint names cleaned (others are ignored).
        max_coordinate_m: coordinates beyond this magnitude are invalid (a Kinect sees < 8 m).
        jump_m: deviation from the constant-velocity prediction that makes a sample suspected.
        step_m: displacement from the last accepted sample that makes it suspected (20 cm in
            one 30 Hz frame is 6 m/s: faster than a human hand, ~5 m/s at most).
        max_speed_mps: speed a joint may really have; also the clamp on velocity estimates.
        max_accel_mps2: acceleration allowance on the prediction (grows with dt^2).
        hold_frames: suspected samples held back before a jump is accepted as real motion.
        return_m: a sample this close to the old trajectory ends a suspicion as a glitch.
        extrapolate_s: a lost joint moves on along its velocity for this long, then stays.
        extrapolate_min_speed_mps: ... if it moved faster than this; slower ones just stay
            (at rest the velocity estimate is mostly jitter).
        hold_s: a lost joint is reported (held / extrapolated) for this long, then missing.
        body_timeout_s: a body without any valid joint for this long is dropped.
        confirm_frames: a new body is reported once it has had data in this many frames
            (ghost bodies flicker in for a frame or two; and its first positions are then
            the mean of several samples, not one raw sample).
        min_cutoff_hz: One Euro cut-off at rest (jitter suppression).
        beta: One Euro cut-off increase per m/s of speed (lag suppression while moving).
        d_cutoff_hz: One Euro cut-off of the velocity estimate.
        giver_max_distance_m: bodies farther (horizontally) from the robot are not givers.
        not_facing_penalty_m: added to a body's distance when it does not face the robot.
        switch_margin_m: a challenger must score this much better than the current giver ...
        switch_hold_s: ... for this long without a break, before the giver changes.
        clock_reset_s: a clock running back more than this resets the cleaner.
    """

    joints: tuple[str, ...] = SKELETON_JOINTS
    max_coordinate_m: float = 20.0
    jump_m: float = 0.15
    step_m: float = 0.20
    max_speed_mps: float = 5.0
    max_accel_mps2: float = 30.0
    hold_frames: int = 3
    return_m: float = 0.10
    extrapolate_s: float = 0.10
    extrapolate_min_speed_mps: float = 0.5
    hold_s: float = 0.30
    body_timeout_s: float = 0.50
    confirm_frames: int = 8
    min_cutoff_hz: float = 1.0
    beta: float = 12.0
    d_cutoff_hz: float = 4.0
    giver_max_distance_m: float = 2.0
    not_facing_penalty_m: float = 1.0
    switch_margin_m: float = 0.25
    switch_hold_s: float = 0.30
    clock_reset_s: float = 1.0


def check_cleaning_settings(settings: CleaningSettings) -> CleaningSettings:
    """Raise ValueError unless every threshold is usable (positive, finite, consistent)."""
    if not settings.joints or len(set(settings.joints)) != len(settings.joints):
        raise ValueError(f"joints: expected distinct joint names, got {settings.joints!r}")
    for name, value in settings.__dict__.items():
        if name in ("joints", "hold_frames", "confirm_frames"):
            continue
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
            raise ValueError(f"{name}: expected a finite non-negative number, got {value!r}")
    for name in ("hold_frames", "confirm_frames"):
        value = getattr(settings, name)
        if not (isinstance(value, int) and value >= 1):
            raise ValueError(f"{name}: expected an integer >= 1, got {value!r}")
    for name in ("max_coordinate_m", "max_speed_mps", "min_cutoff_hz", "d_cutoff_hz", "return_m"):
        if getattr(settings, name) <= 0.0:
            raise ValueError(f"{name}: expected a positive number, got {getattr(settings, name)!r}")
    if settings.extrapolate_s > settings.hold_s:
        raise ValueError(f"extrapolate_s: expected at most hold_s ({settings.hold_s}), got {settings.extrapolate_s}")
    return settings


@dataclass(frozen=True)
class CleaningCounts:
    """What the cleaner did on one frame (summed over bodies and joints).

    Attributes:
        rejected_jumps: joint samples held back this frame as suspected jumps.
        glitches: suspicions ended this frame by the joint coming back (a glitch, dropped).
        accepted_jumps: suspicions ended this frame by the joint staying away (real motion).
        held_joints: joints untracked this frame, reported from a hold / extrapolation.
        frozen_joints: joints repeating their previous raw value exactly (not a new sample).
        missing_joints: joints whose hold ran out this frame (now reported missing).
        invalid_values: joint values that were not finite, out of range, or malformed.
        lost_bodies: bodies dropped this frame after `body_timeout_s` without data.
        stale: the whole frame was ignored (time repeated, backwards or not finite).
    """

    rejected_jumps: int = 0
    glitches: int = 0
    accepted_jumps: int = 0
    held_joints: int = 0
    frozen_joints: int = 0
    missing_joints: int = 0
    invalid_values: int = 0
    lost_bodies: int = 0
    stale: bool = False

    def plus(self, other: CleaningCounts) -> CleaningCounts:
        """Field-wise sum (`stale` if either was), for running totals."""
        summed = {f.name: getattr(self, f.name) + getattr(other, f.name) for f in fields(self) if f.name != "stale"}
        return CleaningCounts(**summed, stale=self.stale or other.stale)


@dataclass(frozen=True)
class CleanedFrame:
    """The cleaner's output for one frame (robot base frame).

    Attributes:
        t: frame time (s); never runs backwards.
        bodies: tracker user id -> (joint name -> position, shape (3,)), finite values only;
            bodies with no joint to report this frame are left out.
        giver_id: the chosen giver's user id, or None.
        giver_changed: the giver id differs from the previous frame's (a new person: an
            engine following one giver should be reset).
        counts: what was done this frame.
    """

    t: float
    bodies: dict[int, dict[str, np.ndarray]] = field(default_factory=dict)
    giver_id: int | None = None
    giver_changed: bool = False
    counts: CleaningCounts = field(default_factory=CleaningCounts)

    def giver_frame(self) -> Frame | None:
        """The giver as a robot-frame `Frame` (what `Engine.step` takes), or None.

        None when no giver is chosen or the giver has no joint to report this frame.
        """
        if self.giver_id is None:
            return None
        joints = self.bodies.get(self.giver_id)
        if not joints:
            return None
        return Frame(self.t, dict(joints), {}, "robot")


def _facing(joints: Mapping[str, np.ndarray], position: np.ndarray) -> bool:
    """`estimators.otp.intent.facing_robot` on the shoulders, in plain floats (it runs per body per frame).

    The giver's forward axis is (left - right shoulder) x up; facing means it points toward
    the robot's origin (positive dot product with -position, horizontally); True without
    both shoulders.
    """
    ls, rs = joints.get("left_shoulder"), joints.get("right_shoulder")
    if ls is None or rs is None:
        return True
    ax, ay = float(ls[0] - rs[0]), float(ls[1] - rs[1])
    # (ax, ay, az) x (0, 0, 1) = (ay, -ax, 0)
    return ay * -float(position[0]) + -ax * -float(position[1]) > 0.0


def _clip_norm(v: np.ndarray, limit: float) -> np.ndarray:
    """Rows of v (J, 3) scaled down to at most `limit` in norm."""
    n = np.sqrt((v * v).sum(axis=1))
    scale = np.minimum(1.0, limit / np.maximum(n, 1e-12))
    return v * scale[:, None]


class _BodyTrack:
    """State of one tracked body: one row per joint in `CleaningSettings.joints`.

    Arrays: x, dx (J, 3) the One Euro position and velocity; raw (J, 3) the last accepted
    sample; last_in (J, 3) the last valid raw input (frozen detection); out (J, 3) the last
    output; sus_x (J, 3) the latest suspected sample; t_meas, t_valid, sus_t (J,) times of
    the last accepted / valid / suspected sample; n_meas (J,) accepted samples since the
    joint started (warm-up); alive (J,) bool; suspect (J,) int (frames held in the current
    suspicion, 0 = none). frames_seen counts frames with data (confirmation);
    challenge_since is when this body started out-scoring the giver (hysteresis).
    """

    def __init__(self, n_joints: int, t: float) -> None:
        self.x = np.zeros((n_joints, 3))
        self.dx = np.zeros((n_joints, 3))
        self.raw = np.zeros((n_joints, 3))
        self.last_in = np.full((n_joints, 3), np.nan)
        self.out = np.zeros((n_joints, 3))
        self.sus_x = np.zeros((n_joints, 3))
        self.t_meas = np.zeros(n_joints)
        self.n_meas = np.zeros(n_joints)  # accepted samples since the joint (re)started
        self.t_valid = np.zeros(n_joints)
        self.sus_t = np.zeros(n_joints)
        self.alive = np.zeros(n_joints, dtype=bool)
        self.suspect = np.zeros(n_joints, dtype=np.int64)
        self.t_seen = t
        self.frames_seen = 0  # frames with at least one valid joint (confirmation)
        self.challenge_since: float | None = None


@dataclass
class _Tally:
    rejected_jumps: int = 0
    glitches: int = 0
    accepted_jumps: int = 0
    held_joints: int = 0
    frozen_joints: int = 0
    missing_joints: int = 0
    invalid_values: int = 0
    lost_bodies: int = 0


class SkeletonCleaner:
    """Online cleaner of multi-body skeleton frames (see the module docstring).

    Args:
        settings: thresholds; checked by `check_cleaning_settings`.
        sensor_pose: maps sensor-frame input into the robot base frame; without it,
            sensor-frame input raises ValueError.
    """

    def __init__(self, settings: CleaningSettings | None = None, sensor_pose: Pose | None = None) -> None:
        self.settings = check_cleaning_settings(settings if settings is not None else CleaningSettings())
        self.sensor_pose = sensor_pose
        self.reset()

    def reset(self) -> None:
        """Forget every body, the giver and the clock."""
        self._tracks: dict[int, _BodyTrack] = {}
        self._giver: int | None = None
        self._last_t: float | None = None
        self._last: CleanedFrame | None = None

    @property
    def giver_id(self) -> int | None:
        """The currently chosen giver's user id, or None."""
        return self._giver

    # ------------------------------------------------------------------ input
    def _samples(
        self, joints: Mapping[str, object], rotation: np.ndarray | None, translation: np.ndarray | None, tally: _Tally
    ) -> tuple[np.ndarray, np.ndarray]:
        """One body's joints as X (J, 3) in the robot frame (NaN where untracked) and valid (J,) bool."""
        s = self.settings
        try:
            # One conversion for the whole body; anything malformed takes the slow path.
            x = np.array([joints.get(name, _NAN3) for name in s.joints], dtype=float)
            if x.shape != (len(s.joints), 3):
                raise ValueError("malformed joint")
        except (TypeError, ValueError):
            x = np.full((len(s.joints), 3), np.nan)
            for i, name in enumerate(s.joints):
                try:
                    v = np.asarray(joints.get(name, _NAN3), dtype=float)
                except (TypeError, ValueError):
                    v = None
                if v is None or v.shape != (3,):
                    tally.invalid_values += 1
                    continue
                x[i] = v
        if rotation is not None and translation is not None:
            with np.errstate(invalid="ignore", over="ignore"):
                x = x @ rotation.T + translation
        with np.errstate(invalid="ignore"):
            valid = (np.abs(x) < s.max_coordinate_m).all(axis=1)  # False for NaN / inf too
        if not valid.all():
            present = ~np.isnan(x).all(axis=1)
            tally.invalid_values += int(np.count_nonzero(present & ~valid))
        return x, valid

    # ------------------------------------------------------------------ one body
    def _step_body(self, tr: _BodyTrack, t: float, x: np.ndarray, valid: np.ndarray, tally: _Tally) -> None:
        """Advance one body with samples x (J, 3) (NaN where not `valid`, shape (J,)).

        Dense over all J joints (a few dozen small numpy operations per body whatever
        happens; per-joint Python would cost more), then each joint's new state is picked
        by mask. The common frame (every sample ordinary) skips the masks.
        """
        s = self.settings
        alive = tr.alive
        if not valid.any():
            if alive.any():
                self._coast_or_drop(tr, t, alive, tally)
            return
        tr.t_seen = t
        tr.frames_seen += 1
        all_valid = bool(valid.all())
        xz = x if all_valid else np.where(valid[:, None], x, 0.0)
        new = valid & ~alive
        cont = valid & alive
        frozen = cont & (xz == tr.last_in).all(axis=1)
        meas = cont & ~frozen

        dt = np.maximum(t - tr.t_meas, 1e-3)
        e_raw = xz - tr.raw
        e_pred = e_raw - tr.dx * dt[:, None]  # x - (raw + v dt): off the constant-velocity prediction
        step2 = (e_raw * e_raw).sum(axis=1)
        dev2 = (e_pred * e_pred).sum(axis=1)
        jump_dev = s.jump_m + 0.5 * s.max_accel_mps2 * dt * dt
        jump_step = np.maximum(s.step_m, s.max_speed_mps * dt)
        jump = meas & ((dev2 > jump_dev * jump_dev) | (step2 > jump_step * jump_step))
        suspect = tr.suspect
        in_suspicion = meas & (suspect > 0)

        # One Euro: the velocity low-passed at d_cutoff, the position low-passed at a cut-off
        # rising with speed (computed for every row, kept where the sample is accepted). The
        # velocity is (sample - filtered) / dt as in the original: on a ramp it overstates the
        # speed by 1 / alpha, which raises the cut-off sooner once a reach starts.
        dt3 = dt[:, None]
        d_raw = (xz - tr.x) / dt3
        dx = tr.dx + (d_raw - tr.dx) / (1.0 + 1.0 / (2.0 * math.pi * s.d_cutoff_hz * dt3))
        speed = np.sqrt((dx * dx).sum(axis=1))
        if speed.max() > s.max_speed_mps:
            dx = dx * np.minimum(1.0, s.max_speed_mps / np.maximum(speed, 1e-12))[:, None]
            speed = np.minimum(speed, s.max_speed_mps)
        alpha = 1.0 / (1.0 + 1.0 / (2.0 * math.pi * (s.min_cutoff_hz + s.beta * speed) * dt))
        # Warm-up: the mean of the first samples (1 / (n + 1)) until the One Euro weight is
        # larger; plain One Euro would keep most of the first, unfiltered sample for a while.
        alpha = np.maximum(alpha, 1.0 / (tr.n_meas + 1.0))
        xf = tr.x + (xz - tr.x) * alpha[:, None]

        if not (frozen | jump | in_suspicion | (alive ^ valid)).any():
            # The common frame: the same joints tracked as before, every sample ordinary
            # (rows of untracked joints hold finite leftovers, overwritten when they start).
            tr.x, tr.dx, tr.raw, tr.out, tr.last_in = xf, dx, xz, xf, xz
            tr.n_meas += 1.0
            tr.t_meas.fill(t)
            tr.t_valid.fill(t)
            return

        tally.frozen_joints += int(np.count_nonzero(frozen))
        back = np.minimum(dev2, step2) < s.return_m * s.return_m
        away = in_suspicion & ~back
        real = away & (suspect >= s.hold_frames)
        hold = (away & ~real) | (jump & ~in_suspicion)
        accept = meas & ~hold & ~real  # ordinary samples, and returns that end a glitch
        tally.glitches += int(np.count_nonzero(in_suspicion & back))
        tally.accepted_jumps += int(np.count_nonzero(real))
        tally.rejected_jumps += int(np.count_nonzero(hold))
        # A new joint starts at its sample; a real jump restarts there, velocity from the held samples.
        restart = new | real
        if restart.any():
            span = np.maximum(t - tr.sus_t, 1e-3)
            v_jump = _clip_norm((xz - tr.sus_x) / span[:, None], s.max_speed_mps)
            xf = np.where(restart[:, None], xz, xf)
            dx = np.where(new[:, None], 0.0, np.where(real[:, None], v_jump, dx))
        take = accept | restart
        take3 = take[:, None]
        tr.x = np.where(take3, xf, tr.x)
        tr.dx = np.where(take3, dx, tr.dx)
        tr.raw = np.where(take3, xz, tr.raw)
        tr.t_meas = np.where(take, t, tr.t_meas)
        tr.n_meas = np.where(restart, 1.0, tr.n_meas + accept)
        tr.suspect = np.where(take, 0, suspect + hold)
        tr.last_in = np.where(valid[:, None], xz, tr.last_in)
        tr.t_valid = np.where(valid, t, tr.t_valid)
        alive |= new
        # Output: the filter where a sample was taken, the coasting state where one is held
        # back, unchanged where frozen; lost joints coast or drop below.
        out = np.where(take3, tr.x, tr.out)
        if hold.any():
            tr.sus_x = np.where(hold[:, None], xz, tr.sus_x)
            tr.sus_t = np.where(hold, t, tr.sus_t)
            out = np.where(hold[:, None], self._coast(tr, t), out)
        tr.out = out
        lost = alive & ~valid
        if lost.any():
            self._coast_or_drop(tr, t, lost, tally)

    def _coast(self, tr: _BodyTrack, t: float) -> np.ndarray:
        """Output of joints without a usable sample, shape (J, 3): the filter state moved on
        along its velocity for at most `extrapolate_s` since the last accepted sample."""
        s = self.settings
        span = np.clip(t - tr.t_meas, 0.0, s.extrapolate_s)
        # Only a joint that really moves is extrapolated: at rest the velocity estimate is
        # jitter, and coasting on it would invent motion (a false reach onset downstream).
        moving = (tr.dx * tr.dx).sum(axis=1) > s.extrapolate_min_speed_mps**2
        return tr.x + tr.dx * (span * moving)[:, None]

    def _coast_or_drop(self, tr: _BodyTrack, t: float, lost: np.ndarray, tally: _Tally) -> None:
        """Joints `lost` (J,) bool without a valid sample: held while within `hold_s`, else dropped."""
        expired = lost & (t - tr.t_valid > self.settings.hold_s)
        held = lost & ~expired
        if expired.any():
            tr.alive &= ~expired
            tr.suspect = np.where(expired, 0, tr.suspect)
            tally.missing_joints += int(np.count_nonzero(expired))
        if held.any():
            tally.held_joints += int(np.count_nonzero(held))
            tr.out = np.where(held[:, None], self._coast(tr, t), tr.out)

    # ------------------------------------------------------------------ giver
    def _body_position(self, joints: dict[str, np.ndarray]) -> np.ndarray:
        ls, rs = joints.get("left_shoulder"), joints.get("right_shoulder")
        if ls is not None and rs is not None:
            return 0.5 * (ls + rs)
        for name in _POSITION_JOINTS:
            if name in joints:
                return joints[name]
        return np.mean(np.stack(list(joints.values())), axis=0)

    def _score(self, joints: dict[str, np.ndarray]) -> float:
        """Giver score (m, lower is better): horizontal distance + penalty when not facing."""
        p = self._body_position(joints)
        d = math.hypot(float(p[0]), float(p[1]))
        if d > self.settings.giver_max_distance_m:
            return math.inf
        return d + (0.0 if _facing(joints, p) else self.settings.not_facing_penalty_m)

    def _choose_giver(self, t: float, bodies: dict[int, dict[str, np.ndarray]]) -> int | None:
        s = self.settings
        scores = {uid: self._score(j) for uid, j in bodies.items()}
        eligible = {uid: sc for uid, sc in scores.items() if math.isfinite(sc)}
        current = self._giver
        if current is not None and current not in self._tracks:
            current = None
        if current is not None and current in bodies and current not in eligible:
            current = None  # walked out of range
        if current is None:
            for tr in self._tracks.values():
                tr.challenge_since = None
            return min(eligible, key=lambda u: (eligible[u], u)) if eligible else None
        own = eligible.get(current)
        if own is None:  # the giver is briefly without joints: keep it (its track is alive)
            return current
        best = min(eligible, key=lambda u: (eligible[u], u))
        for uid, tr in self._tracks.items():
            if uid != best:
                tr.challenge_since = None
        if best == current or eligible[best] > own - s.switch_margin_m:
            if best in self._tracks:
                self._tracks[best].challenge_since = None
            return current
        tr = self._tracks[best]
        if tr.challenge_since is None:
            tr.challenge_since = t
        if t - tr.challenge_since >= s.switch_hold_s:
            tr.challenge_since = None
            return best
        return current

    # ------------------------------------------------------------------ step
    def step(self, frame: BodiesFrame) -> CleanedFrame:
        """Advance with one frame of every tracked body and return the cleaned result.

        Args:
            frame: a `BodiesFrame`; sensor-frame input is mapped with `sensor_pose`.

        Returns:
            A `CleanedFrame`; finite positions only, whatever the input held.

        Raises:
            ValueError: sensor-frame input without a sensor pose.
        """
        s = self.settings
        rotation = translation = None
        if frame.frame != "robot":
            if self.sensor_pose is None:
                raise ValueError(f"frame.frame: expected 'robot' (or a SkeletonCleaner with a sensor_pose), got {frame.frame!r}")
            rotation, translation = self.sensor_pose.rotation, self.sensor_pose.translation
        try:
            t = float(frame.t)
        except (TypeError, ValueError):
            t = math.nan
        if self._last_t is not None and math.isfinite(t) and t < self._last_t - s.clock_reset_s:
            self.reset()  # the clock restarted (a replay looping): start over
        if not math.isfinite(t) or (self._last_t is not None and t <= self._last_t):
            last = self._last if self._last is not None else CleanedFrame(self._last_t if self._last_t is not None else 0.0)
            return CleanedFrame(last.t, last.bodies, last.giver_id, False, CleaningCounts(stale=True))
        self._last_t = t

        tally = _Tally()
        bodies_in = frame.bodies if isinstance(frame.bodies, Mapping) else {}
        for uid, joints in bodies_in.items():
            if not isinstance(joints, Mapping):
                continue
            x, valid = self._samples(joints, rotation, translation, tally)
            tr = self._tracks.get(uid)
            if tr is None:
                if not valid.any():
                    continue
                tr = self._tracks[uid] = _BodyTrack(len(s.joints), t)
            self._step_body(tr, t, x, valid, tally)
        for uid in [u for u in self._tracks if u not in bodies_in]:
            self._step_body(self._tracks[uid], t, np.full((len(s.joints), 3), np.nan), np.zeros(len(s.joints), dtype=bool), tally)
        for uid in [u for u, tr in self._tracks.items() if t - tr.t_seen > s.body_timeout_s]:
            del self._tracks[uid]
            tally.lost_bodies += 1

        names = s.joints
        bodies: dict[int, dict[str, np.ndarray]] = {}
        for uid, tr in self._tracks.items():
            if tr.frames_seen < s.confirm_frames:
                continue  # not confirmed yet: a ghost, or a person just coming into view
            idx = np.flatnonzero(tr.alive)
            if idx.size:
                out = tr.out.copy()  # the output must not change when the state does
                bodies[uid] = {names[i]: out[i] for i in idx}
        previous = self._giver
        self._giver = self._choose_giver(t, bodies)
        result = CleanedFrame(
            t,
            bodies,
            self._giver,
            self._giver != previous,
            CleaningCounts(**tally.__dict__),
        )
        self._last = result
        return result


__all__ = [
    "CleanedFrame",
    "CleaningCounts",
    "CleaningSettings",
    "SkeletonCleaner",
    "check_cleaning_settings",
]
