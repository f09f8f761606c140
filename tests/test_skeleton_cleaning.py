"""Skeleton cleaning: the real Kinect stream's glitches, SYNTHETIC tracker faults, bad input.

Measured numbers (glitches per file, smoothing delay, per-frame cost, the engine's estimate
difference with and without tracker faults) are printed; run with ``-s`` to see them.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pytest
from conftest import KINECT_STUDY

from estimators.engine import Engine, Estimate
from estimators.evaluation.smoothing_delay import smoothing_delay_s
from estimators.geometry.frames import BodiesFrame, Frame, frames_of, validated_joints
from estimators.io.model_folder import DEFAULT_MODEL_DIR, load_model
from estimators.io.recordings import SKELETON_JOINTS, read_recording
from estimators.otp.intent import facing_robot
from estimators.sensing.skeleton_cleaning import (
    CleanedFrame,
    CleaningSettings,
    SkeletonCleaner,
    _facing,
    check_cleaning_settings,
)
from estimators.synthetic.synthetic_giver import synthesize_dataset
from estimators.synthetic.tracker_realism import (
    TrackerRealism,
    check_tracker_realism,
    giver_ids,
    realistic_bodies,
)

KINECT_FILES = ("subject01_collaborative.csv", "subject01_noncollaborative.csv")
# A glitch: a jump of more than GLITCH_JUMP_M from the previous frame, back within
# GLITCH_RETURN_M of it within GLITCH_WITHIN frames.
GLITCH_JUMP_M = 0.20
GLITCH_RETURN_M = 0.10
GLITCH_WITHIN = 3
# The cleaned value on a glitch frame stays this close to the trajectory across the glitch.
GLITCH_TOLERANCE_M = 0.08
NOT_A_JUMP_M = 0.10  # steps shorter than this ...
SETTLED_FRAMES = 3  # ... for this many frames: a settled trajectory before a glitch
GAP_S = 1.0  # between two synthetic givers, as the simulated source leaves
NAN3 = np.full(3, np.nan)


# --------------------------------------------------------------------------- helpers


def glitch_frames(x: np.ndarray) -> list[tuple[int, int, int]]:
    """Every glitch frame of one joint's trajectory, found offline (looking ahead).

    A glitch episode starts at frame i when x[i] is more than GLITCH_JUMP_M from x[i-1], the
    trajectory up to x[i-1] is settled (its last SETTLED_FRAMES steps are shorter than
    NOT_A_JUMP_M and no glitch frames; or x[i-1] is where a previous glitch came back), and
    some x[i+k], 1 <= k <= GLITCH_WITHIN, is back within GLITCH_RETURN_M of x[i-1]; frames
    i .. i+k-1 are its glitch frames. (Right after an unsettled stretch the stream itself
    does not say which positions were real, so no frame there is called a glitch.)

    Parameters
    ----------
    x : array, shape (n, 3)

    Returns
    -------
    list of (glitch frame, frame before the episode, frame it came back on)
    """
    out: list[tuple[int, int, int]] = []
    returns: set[int] = set()
    glitches: set[int] = set()
    n = len(x)
    i = SETTLED_FRAMES + 1
    while i < n:
        before = i - 1
        steady = before in returns or all(
            k not in glitches and np.linalg.norm(x[k] - x[k - 1]) < NOT_A_JUMP_M
            for k in range(before - SETTLED_FRAMES + 1, before + 1)
        )
        if steady and np.linalg.norm(x[i] - x[before]) > GLITCH_JUMP_M:
            back = [
                k for k in range(1, GLITCH_WITHIN + 1) if i + k < n and np.linalg.norm(x[i + k] - x[before]) < GLITCH_RETURN_M
            ]
            if back:
                end = i + back[0]
                out.extend((j, before, end) for j in range(i, end))
                glitches.update(range(i, end))
                returns.add(end)
                i = end
                continue
        i += 1
    return out


def clean_stream(frames: list[Frame], settings: CleaningSettings | None = None) -> list[CleanedFrame]:
    """One body (id 1) through a fresh cleaner, one output per frame."""
    cleaner = SkeletonCleaner(settings)
    return [cleaner.step(BodiesFrame(f.t, {1: f.joints}, "robot")) for f in frames]


def synthetic_stream(n_givers: int, seed: int) -> list[Frame]:
    """Noiseless SYNTHETIC givers one after another, GAP_S apart (what the simulated source plays)."""
    out: list[Frame] = []
    offset = 0.0
    for rec in synthesize_dataset(n_givers, seed, robot_demo=False):
        frames = list(frames_of(rec))
        start = frames[0].t
        out.extend(Frame(f.t - start + offset, f.joints, f.points, "robot") for f in frames)
        offset += frames[-1].t - start + GAP_S
    return out


def all_finite(out: CleanedFrame) -> bool:
    return math.isfinite(out.t) and all(
        np.all(np.isfinite(v)) and v.shape == (3,) for joints in out.bodies.values() for v in joints.values()
    )


def standing(position_xy: tuple[float, float], facing_yaw: float, hand_forward: float = 0.0) -> dict[str, np.ndarray]:
    """A minimal standing body (robot frame): shoulders, head and hands."""
    x, y = position_xy
    fwd = np.array([math.cos(facing_yaw), math.sin(facing_yaw), 0.0])
    left = np.array([-math.sin(facing_yaw), math.cos(facing_yaw), 0.0])
    base = np.array([x, y, 0.45])
    return {
        "head": base + np.array([0.0, 0.0, 0.3]),
        "left_shoulder": base + 0.18 * left,
        "right_shoulder": base - 0.18 * left,
        "left_hand": base + 0.2 * left - np.array([0.0, 0.0, 0.5]),
        "right_hand": base - 0.2 * left - np.array([0.0, 0.0, 0.5]) + hand_forward * fwd,
    }


def toward_robot(x: float, y: float) -> float:
    return math.atan2(-y, -x)


# --------------------------------------------------------------------------- the Kinect stream


@pytest.fixture(scope="module")
def kinect() -> dict[str, tuple[np.ndarray, list[Frame], list[CleanedFrame]]]:
    out = {}
    for name in KINECT_FILES:
        frames = list(frames_of(read_recording(KINECT_STUDY / name)))
        out[name] = (np.array([f.t for f in frames]), frames, clean_stream(frames))
    return out


@pytest.mark.parametrize("name", KINECT_FILES)
def test_every_kinect_glitch_is_rejected(kinect, name: str) -> None:
    times, frames, cleaned = kinect[name]
    found, episodes, jumps, worst = 0, 0, 0, 0.0
    for joint in frames[0].joints:
        raw = np.array([f.joints[joint] for f in frames])
        out = np.array([c.bodies.get(1, {}).get(joint, NAN3) for c in cleaned])
        jumps += int(np.count_nonzero(np.linalg.norm(np.diff(raw, axis=0), axis=1) > GLITCH_JUMP_M))
        glitches = glitch_frames(raw)
        episodes += len({back for _, _, back in glitches})
        for i, before, back in glitches:
            found += 1
            # The trajectory across the glitch: straight from the frame before to the return.
            w = (times[i] - times[before]) / (times[back] - times[before])
            across = raw[before] + w * (raw[back] - raw[before])
            error = float(np.linalg.norm(out[i] - across))
            worst = max(worst, error)
            assert error < GLITCH_TOLERANCE_M, f"{name} {joint} frame {i}: cleaned {error * 100:.1f} cm off the trajectory"
    print(
        f"\n{name}: {jumps} frame-to-frame steps > {GLITCH_JUMP_M * 100:.0f} cm; {found} glitch frames in {episodes} glitches "
        f"(back within {GLITCH_WITHIN} frames), all rejected (worst {worst * 100:.1f} cm off the trajectory); the cleaner held "
        f"back {sum(c.counts.rejected_jumps for c in cleaned)} samples, ended {sum(c.counts.glitches for c in cleaned)} "
        f"suspicions as glitches and accepted {sum(c.counts.accepted_jumps for c in cleaned)} jumps as real"
    )
    assert found > 0  # the stream is known to have them (data README)


@pytest.mark.parametrize("name", KINECT_FILES)
def test_smoothing_delay_on_the_kinect_stream_is_small(kinect, name: str) -> None:
    times, frames, cleaned = kinect[name]
    delays = {}
    for hand in ("right_hand", "left_hand"):
        raw = np.array([f.joints[hand] for f in frames])
        out = np.array([c.bodies.get(1, {}).get(hand, NAN3) for c in cleaned])
        delays[hand] = smoothing_delay_s(times, raw, out)
    print(f"\n{name}: smoothing delay during motion " + ", ".join(f"{k} {v * 1e3:.0f} ms" for k, v in delays.items()))
    assert all(math.isfinite(d) and d <= 0.040 for d in delays.values())


def test_reach_onset_is_delayed_by_at_most_a_frame() -> None:
    """Early prediction needs the onset: the cleaned hand leaves its rest position <= 1 frame after the raw one."""
    rng = np.random.default_rng(0)
    delays = []
    for rec in synthesize_dataset(12, seed=5, robot_demo=False):
        hand = f"{rec.meta.giver_hand}_hand"
        frames = list(frames_of(rec))
        noisy = [Frame(f.t, {**f.joints, hand: f.joints[hand] + rng.normal(0.0, 0.005, 3)}, {}, "robot") for f in frames]
        cleaned = clean_stream(noisy)
        times = np.array([f.t for f in frames])
        raw = np.array([f.joints[hand] for f in frames])
        out = np.array([c.bodies.get(1, {}).get(hand, NAN3) for c in cleaned])
        onset = int(rec.meta.extra["synthetic_handover"]["reach_onset_index"])
        for distance in (0.02, 0.05):
            crossed = [np.flatnonzero(np.linalg.norm(x[onset:] - raw[onset], axis=1) > distance)[0] for x in (raw, out)]
            delays.append(times[onset + crossed[1]] - times[onset + crossed[0]])
    print(
        f"\nreach onset (2 cm / 5 cm from rest), cleaned after raw: median {np.median(delays) * 1e3:.0f} ms, max {np.max(delays) * 1e3:.0f} ms"
    )
    assert np.median(delays) <= 1.01 / 30.0


def test_smoothing_delay_measures_a_known_lag() -> None:
    t = np.arange(300) / 30.0
    raw = np.column_stack([0.3 * np.sin(2 * np.pi * 0.7 * t), 0.2 * np.cos(2 * np.pi * 0.5 * t), 0.1 * t])
    late = np.column_stack([np.interp(t - 0.025, t, raw[:, k]) for k in range(3)])
    assert smoothing_delay_s(t, raw, late) == pytest.approx(0.025, abs=0.002)


def test_per_frame_cost_is_small() -> None:
    rng = np.random.default_rng(0)
    n_bodies, n_frames = 3, 600
    base = {b: {j: rng.normal(size=3) * 0.3 + np.array([1.2 + b, 0.0, 0.0]) for j in SKELETON_JOINTS} for b in range(n_bodies)}
    frames = [
        BodiesFrame(
            i / 30.0, {b: {j: v + rng.normal(0.0, 0.005, 3) for j, v in base[b].items()} for b in range(n_bodies)}, "robot"
        )
        for i in range(n_frames)
    ]
    cleaner = SkeletonCleaner()
    chunk = 50
    best = math.inf
    for start in range(0, n_frames, chunk):  # best chunk: the cost without other processes' noise
        t0 = time.perf_counter()
        for f in frames[start : start + chunk]:
            cleaner.step(f)
        best = min(best, (time.perf_counter() - t0) / chunk)
    per_body_ms = best / n_bodies * 1e3
    print(f"\nper-frame cost: {per_body_ms:.3f} ms per body ({n_bodies} bodies x {len(SKELETON_JOINTS)} joints)")
    assert per_body_ms < 0.3  # target 0.1 ms; loose here because the machine is shared


# --------------------------------------------------------------------------- synthetic tracker faults


def _engine_run(model, stream: Iterator[Frame | None], reset_on: Iterator[bool]) -> dict[float, Estimate]:
    engine = Engine(model)
    out: dict[float, Estimate] = {}
    for frame, reset in zip(stream, reset_on):
        if reset:
            engine.reset()
        if frame is not None:
            out[round(frame.t, 6)] = engine.step(frame)
    return out


def _tracked_giver(frame: BodiesFrame, cleaned: CleanedFrame) -> Frame | None:
    """The cleaner's giver as the source tracked it, validated (`LiveSession` with engine_input="tracked")."""
    if cleaned.giver_frame() is None or cleaned.giver_id not in frame.bodies:
        return None
    body = frame.body(cleaned.giver_id)
    return Frame(body.t, validated_joints(body.joints, CleaningSettings().max_coordinate_m), {}, body.frame)


@pytest.fixture(scope="module")
def model():
    return load_model(DEFAULT_MODEL_DIR)


def test_faults_through_the_cleaner_give_the_engine_the_noiseless_estimates(model) -> None:
    clean = synthetic_stream(12, seed=0)
    # Noiseless: a new giver (a pause of more than a second) resets the engine, as a new
    # person does in the console.
    starts = [i == 0 or clean[i].t - clean[i - 1].t > 0.5 for i in range(len(clean))]
    noiseless = _engine_run(model, iter(clean), iter(starts))

    realism = TrackerRealism()
    cleaner = SkeletonCleaner()
    outs = [cleaner.step(bf) for bf in realistic_bodies(clean, realism, seed=1)]
    faulty = _engine_run(model, (o.giver_frame() for o in outs), (o.giver_changed for o in outs))

    diffs = [
        float(np.linalg.norm(a.integrated_otp - b.integrated_otp))
        for t, a in noiseless.items()
        if (b := faulty.get(t)) is not None and a.active and b.active
    ]
    active = sum(a.active for a in noiseless.values())
    print(
        f"\nintegrated OTP, faults + cleaner vs noiseless: median {np.median(diffs) * 100:.2f} cm over {len(diffs)} frames "
        f"active in both ({active} active noiseless); handovers started {sum(e.started for e in noiseless.values())} vs "
        f"{sum(e.started for e in faulty.values())}; rejected jumps {sum(o.counts.rejected_jumps for o in outs)}, "
        f"held joints {sum(o.counts.held_joints for o in outs)}"
    )
    assert len(diffs) > 0.8 * active
    assert float(np.median(diffs)) < 0.02
    assert sum(e.started for e in faulty.values()) == sum(e.started for e in noiseless.values()) == 12
    # Why the console's engine reads the cleaned giver by default (`console.session.ENGINE_INPUTS`):
    # the joints as tracked (validated only) start 7 handovers more on the same faults.
    tracked = _engine_run(
        model,
        (_tracked_giver(bf, o) for bf, o in zip(realistic_bodies(clean, realism, seed=1), outs)),
        (o.giver_changed for o in outs),
    )
    assert sum(e.started for e in tracked.values()) == 19


def test_the_giver_is_chosen_not_the_bystander() -> None:
    clean = synthetic_stream(6, seed=3)
    realism = replace(TrackerRealism(), n_bystanders=2)
    stream = list(realistic_bodies(clean, realism, seed=2))
    givers = giver_ids(stream, realism)
    assert len(givers) == 6 and all(u > realism.n_bystanders for u in givers)
    cleaner = SkeletonCleaner()
    chosen_frames = 0
    for bf in stream:
        out = cleaner.step(bf)
        present = [u for u in out.bodies if u in givers]
        if out.giver_id is not None:
            assert out.giver_id in givers, f"t={bf.t:.2f}: bystander {out.giver_id} chosen"
        if present:
            assert out.giver_id == present[0]
            chosen_frames += 1
    assert chosen_frames > 0.5 * len(stream)


def test_giver_score_prefers_near_and_facing_with_hysteresis() -> None:
    settings = CleaningSettings()
    cleaner = SkeletonCleaner(settings)
    t = 0.0

    def step(bodies: dict[int, dict[str, np.ndarray]]) -> CleanedFrame:
        nonlocal t
        t += 1.0 / 30.0
        return cleaner.step(BodiesFrame(t, bodies, "robot"))

    near_away = standing((1.0, 0.1), toward_robot(1.0, 0.1) + math.pi)  # nearer, back to the robot
    far_facing = standing((1.3, -0.2), toward_robot(1.3, -0.2))
    for _ in range(10):
        out = step({1: near_away, 2: far_facing})
    assert out.giver_id == 2
    # A facing challenger a little nearer (less than the switch margin): no change.
    d_current = math.hypot(1.3, -0.2)

    def challenger(d: float) -> dict[str, np.ndarray]:
        return standing((d, 0.0), math.pi)

    for _ in range(30):
        out = step({2: far_facing, 3: challenger(d_current - 0.5 * settings.switch_margin_m)})
    assert out.giver_id == 2
    # Swaying: clearly nearer for ~5 frames of every 16 (less than switch_hold_s): no flicker.
    for k in range(64):
        out = step({2: far_facing, 3: challenger(1.1 + 0.1 * math.cos(2 * math.pi * k / 16))})
        assert out.giver_id == 2
    # Steps in and stays: it becomes the giver after switch_hold_s, and giver_changed says so once.
    changes = 0
    for k in range(40):
        out = step({2: far_facing, 3: challenger(max(0.8, 1.2 - 0.02 * k))})
        changes += out.giver_changed
    assert out.giver_id == 3 and changes == 1
    # Out of range (beyond giver_max_distance_m): nobody.
    cleaner.reset()
    for _ in range(10):
        out = step({4: standing((2.5, 0.0), toward_robot(2.5, 0.0))})
    assert out.giver_id is None and out.giver_frame() is None and 4 in out.bodies


def test_facing_matches_intent_facing_robot() -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        body = {"left_shoulder": rng.normal(size=3), "right_shoulder": rng.normal(size=3)}
        position = rng.normal(size=3)
        assert _facing(body, position) == facing_robot(body["left_shoulder"], body["right_shoulder"], position)


def test_tracker_realism_is_seeded_and_has_every_fault() -> None:
    clean = synthetic_stream(3, seed=4)
    realism = TrackerRealism()
    a = list(realistic_bodies(clean, realism, seed=7))
    b = list(realistic_bodies(clean, realism, seed=7))
    assert len(a) == len(b) and all(x.t == y.t and x.bodies.keys() == y.bodies.keys() for x, y in zip(a, b))
    for x, y in zip(a, b):
        for uid in x.bodies:
            for j in x.bodies[uid]:
                np.testing.assert_array_equal(x.bodies[uid][j], y.bodies[uid][j])
    times = [f.t for f in a]
    assert all(t1 > t0 for t0, t1 in itertools.pairwise(times))
    assert all(f.frame == "robot" for f in a)
    assert giver_ids(a, realism) == [realism.first_giver_id + k for k in range(3)]
    clean_times = {round(f.t, 6) for f in clean}
    delivered = {
        round(f.t, 6)
        for f in a
        if realism.first_giver_id in f.bodies or realism.first_giver_id + 1 in f.bodies or realism.first_giver_id + 2 in f.bodies
    }
    assert 0 < len(clean_times - delivered) < 0.1 * len(clean_times)  # dropped frames
    assert any(not any(u >= realism.first_giver_id for u in f.bodies) for f in a)  # the pause: bystander only
    by_time = {round(f.t, 6): f for f in clean}
    jumps = nans = 0
    for f in a:
        truth = by_time.get(round(f.t, 6))
        for uid, joints in f.bodies.items():
            if uid < realism.first_giver_id or truth is None:
                continue
            for j, v in joints.items():
                if not np.all(np.isfinite(v)):
                    nans += 1
                elif np.linalg.norm(v - truth.joints[j]) > 0.15:
                    jumps += 1
    assert jumps > 0 and nans > 0
    # The bystander stands farther away and does not face the robot.
    for f in a[::10]:
        by = f.bodies[1]
        mid = 0.5 * (by["left_shoulder"] + by["right_shoulder"])
        assert np.hypot(mid[0], mid[1]) > 2.0
        assert not facing_robot(by["left_shoulder"], by["right_shoulder"], mid)
    with pytest.raises(ValueError, match="frames"):
        list(realistic_bodies([Frame(0.0, {}, {}, "sensor")]))
    with pytest.raises(ValueError, match="jump_probability"):
        check_tracker_realism(replace(realism, jump_probability=2.0))


# --------------------------------------------------------------------------- behaviour, bad input


def _one_joint(t: float, p: np.ndarray | list[float] | float) -> BodiesFrame:
    return BodiesFrame(t, {1: {"right_hand": np.asarray(p, dtype=float)}}, "robot")


def test_a_real_jump_is_accepted_after_the_hold_and_a_glitch_is_not() -> None:
    settings = CleaningSettings(confirm_frames=1)
    cleaner = SkeletonCleaner(settings)
    rng = np.random.default_rng(0)
    p0, p1 = np.array([1.0, 0.0, 0.2]), np.array([1.0, 0.3, 0.2])
    t = 0.0

    def sample(p: np.ndarray) -> BodiesFrame:
        nonlocal t
        t += 1 / 30
        return _one_joint(t, p + rng.normal(0.0, 0.001, 3))  # a little jitter: identical values would be frozen

    for _ in range(30):
        cleaner.step(sample(p0))
    # A glitch: one frame away, then back.
    out = cleaner.step(sample(p1))
    assert out.counts.rejected_jumps == 1 and np.linalg.norm(out.bodies[1]["right_hand"] - p0) < 0.005
    out = cleaner.step(sample(p0))
    assert out.counts.glitches == 1 and np.linalg.norm(out.bodies[1]["right_hand"] - p0) < 0.005
    # A real jump: it stays; held for hold_frames frames, then followed.
    seen = []
    for _ in range(settings.hold_frames + 1):
        out = cleaner.step(sample(p1))
        seen.append(float(np.linalg.norm(out.bodies[1]["right_hand"] - p0)))
    assert max(seen[: settings.hold_frames]) < 0.005
    assert out.counts.accepted_jumps == 1 and np.linalg.norm(out.bodies[1]["right_hand"] - p1) < 0.005


def test_lost_joint_is_held_then_missing_and_a_lost_body_is_dropped() -> None:
    settings = CleaningSettings(confirm_frames=1)
    cleaner = SkeletonCleaner(settings)
    t = 0.0
    for _ in range(20):
        t += 1 / 30
        cleaner.step(_one_joint(t, [1.0, 0.0, 0.1]))
    held = missing = lost = 0
    reported = []
    for _ in range(30):  # 1 s with the joint untracked (NaN): held, then missing, then the body is lost
        t += 1 / 30
        out = cleaner.step(_one_joint(t, [math.nan] * 3))
        held += out.counts.held_joints
        missing += out.counts.missing_joints
        lost += out.counts.lost_bodies
        reported.append("right_hand" in out.bodies.get(1, {}))
    assert abs(held - settings.hold_s * 30) <= 1 and missing == 1 and lost == 1
    assert all(reported[:held]) and not any(reported[held + 1 :])
    # A body that sends nothing at all is lost after body_timeout_s too.
    for _ in range(5):
        t += 1 / 30
        cleaner.step(_one_joint(t, [1.0, 0.0, 0.1]))
    lost = 0
    for k in range(30):
        t += 1 / 30
        out = cleaner.step(BodiesFrame(t, {}, "robot"))
        lost += out.counts.lost_bodies
        if out.counts.lost_bodies:
            assert abs(k + 1 - settings.body_timeout_s * 30) <= 1
    assert lost == 1 and not out.bodies


def test_bad_input_never_crashes_or_leaks_non_finite_values() -> None:
    rng = np.random.default_rng(3)
    cleaner = SkeletonCleaner()
    good = standing((1.2, 0.0), toward_robot(1.2, 0.0))
    bad_values: list[object] = [
        [math.nan, 0.0, 0.0],
        [math.inf, 0.0, 0.0],
        [-math.inf, 1.0, 1.0],
        [1e9, 1e9, 1e9],
        [1e308, -1e308, 0.0],
        [1.0, 2.0],
        "garbage",
        None,
        np.zeros((3, 3)),
    ]
    times = []
    t = 0.0
    for k in range(600):
        step = rng.choice([1 / 30, 1 / 30, 1 / 30, 0.0, -0.05, 1e-9, 2 / 30])
        t = t + float(step)
        stamp: float = t if k % 97 else math.nan
        bodies: dict[int, dict[str, object]] = {}
        if not (200 <= k < 240):  # the body vanishes for 40 frames (past the body timeout), then reappears
            joints: dict[str, object] = {j: v + rng.normal(0.0, 0.005, 3) for j, v in good.items()}
            if rng.random() < 0.1:
                joints["right_hand"] = good["right_hand"] + 0.35  # a glitch
            if rng.random() < 0.3:
                joints[str(rng.choice(list(good)))] = bad_values[int(rng.integers(len(bad_values)))]
            bodies[1] = joints
        if k % 50 == 0:
            bodies[2] = {"head": [math.nan, math.nan, math.nan]}  # a body with nothing tracked
        out = cleaner.step(BodiesFrame(stamp, bodies, "robot"))  # type: ignore[arg-type]
        assert all_finite(out)
        times.append(out.t)
        frame = out.giver_frame()
        if frame is not None:
            assert all(np.all(np.isfinite(v)) for v in frame.joints.values())
    assert all(b >= a for a, b in itertools.pairwise(times))
    assert cleaner.giver_id == 1
    # A clock that restarts (a replay looping) starts over instead of ignoring every frame.
    out = cleaner.step(BodiesFrame(0.0, {1: good}, "robot"))
    assert not out.counts.stale
    # Sensor-frame input needs a sensor pose.
    with pytest.raises(ValueError, match="sensor_pose"):
        SkeletonCleaner().step(BodiesFrame(0.0, {1: good}, "sensor"))


def test_stale_frames_repeat_the_previous_output() -> None:
    cleaner = SkeletonCleaner(CleaningSettings(confirm_frames=1))
    first = cleaner.step(_one_joint(1.0, [1.0, 0.0, 0.0]))
    for t in (1.0, 0.99, math.nan):
        out = cleaner.step(_one_joint(t, [1.5, 0.0, 0.0]))
        assert out.counts.stale and out.t == first.t
        np.testing.assert_array_equal(out.bodies[1]["right_hand"], first.bodies[1]["right_hand"])


def test_sensor_frame_input_is_mapped_with_the_pose(model) -> None:
    rec = read_recording(KINECT_STUDY / KINECT_FILES[0])
    robot = SkeletonCleaner(CleaningSettings(confirm_frames=1))
    sensor = SkeletonCleaner(CleaningSettings(confirm_frames=1), sensor_pose=model.sensor_pose)
    for i in range(5):
        joints = {k: v[i] for k, v in rec.joints.items()}
        a = robot.step(BodiesFrame(float(rec.times[i]), {1: {k: model.sensor_pose.apply(v) for k, v in joints.items()}}, "robot"))
        b = sensor.step(BodiesFrame(float(rec.times[i]), {1: joints}, "sensor"))
        for k in joints:
            np.testing.assert_allclose(a.bodies[1][k], b.bodies[1][k], atol=1e-9)


def test_settings_are_checked() -> None:
    check_cleaning_settings(CleaningSettings())
    with pytest.raises(ValueError, match="hold_frames"):
        check_cleaning_settings(CleaningSettings(hold_frames=0))
    with pytest.raises(ValueError, match="jump_m"):
        check_cleaning_settings(CleaningSettings(jump_m=math.nan))
    with pytest.raises(ValueError, match="extrapolate_s"):
        check_cleaning_settings(CleaningSettings(extrapolate_s=1.0, hold_s=0.3))


def test_validated_joints_keep_three_finite_numbers_within_range_only() -> None:
    joints = {
        "right_hand": [0.5, -0.2, 1.0],
        "left_hand": [float("nan"), 0.0, 1.0],
        "head": [0.0, 1e9, 0.0],  # the tracker's lost-joint placeholder
        "neck": [0.0, 0.0],
        "torso": "x",
        "left_elbow": [19.9, 0.0, 0.0],
        "right_elbow": [20.0, 0.0, 0.0],
    }
    out = validated_joints(joints, CleaningSettings().max_coordinate_m)  # 20 m
    assert sorted(out) == ["left_elbow", "right_hand"]
    assert out["right_hand"].tolist() == [0.5, -0.2, 1.0] and out["right_hand"].dtype == float
    assert sorted(validated_joints(joints, max_coordinate_m=10.0)) == ["right_hand"]
