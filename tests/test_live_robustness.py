"""Live input never crashes the console or makes an estimate non-finite (issue: robustness).

A hypothesis fuzz drives the whole live pipeline (`LiveSession`: cleaning -> engine -> reach
-> simulated arm) with hostile frames, and a real UDP test sends NI mate packets mixed with
junk to the OSC source the console uses. The console's engine reads a replayed recording as
`handover predict` does (and, with cleaned input, as `handover predict --clean` does).
"""

from __future__ import annotations

import math
import socket
import time

import numpy as np
import pytest
from conftest import KINECT_STUDY
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from console.session import LiveSession
from console.sources.frame_sources import OscSource
from console.sources.ni_mate import NiMateSender, bodies_frames_of
from estimators.engine import Engine, Estimate
from estimators.geometry.frames import BodiesFrame, frames_of
from estimators.io.model_folder import load_model
from estimators.io.recordings import Recording, read_recording
from estimators.predict import run_engine
from estimators.sensing.skeleton_cleaning import CleaningSettings

MODEL = load_model()
JOINTS = ("head", "neck", "torso", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_hand", "right_hand")


class ScriptedSource:
    """Delivers a prepared list of frames, a batch per poll."""

    kind = "replay"
    label = "scripted (test)"

    def __init__(self, batches: list[list[BodiesFrame]], giver_hand: str | None = None) -> None:
        self.batches = list(batches)
        self.giver_hand = giver_hand

    def poll(self, now: float) -> list[BodiesFrame]:
        return self.batches.pop(0) if self.batches else []

    def close(self) -> None:
        pass


hostile_number = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e9, -1e9, 0.0, 1e-300]),
    st.floats(min_value=-2.0, max_value=2.0),
)
coordinate = st.tuples(hostile_number, hostile_number, hostile_number)
body = st.dictionaries(st.sampled_from(JOINTS), coordinate, max_size=len(JOINTS))
frame_time = st.one_of(st.floats(min_value=0.0, max_value=20.0), st.just(float("nan")), st.just(float("inf")), st.just(-5.0))
frame = st.builds(
    lambda t, bodies: BodiesFrame(
        t, {uid: {k: np.array(v, dtype=float) for k, v in j.items()} for uid, j in bodies.items()}, "robot"
    ),
    frame_time,
    st.dictionaries(st.integers(min_value=0, max_value=4), body, max_size=3),
)


def _finite_or_none(x: np.ndarray | None) -> bool:
    return x is None or bool(np.all(np.isfinite(x)))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(batches=st.lists(st.lists(frame, max_size=6), min_size=1, max_size=25))
def test_hostile_frames_never_crash_the_pipeline_or_leave_the_limits(batches: list[list[BodiesFrame]]) -> None:
    session = LiveSession(ScriptedSource(batches), MODEL)
    kin = session.kin
    previous = session.arm.state.q.copy()
    for k in range(len(batches) + 5):
        r = session.tick(1.0 + k / 30.0, 1.0 / 30.0)
        e = r.estimate
        if e is not None:
            for value in (
                e.hand_position,
                e.static_otp,
                e.dynamic_otp,
                e.integrated_otp,
                e.static_cov,
                e.dynamic_cov,
                e.integrated_cov,
            ):
                assert _finite_or_none(value)
            assert math.isfinite(e.phase) and math.isfinite(e.lam)
        for joints in r.bodies.values():
            assert all(np.all(np.isfinite(p)) for p in joints.values())
        q = session.arm.state.q
        assert np.all(np.isfinite(q)) and kin.within_limits(q)
        assert np.all(np.abs(q - previous) <= kin.velocity_limit / 30.0 + 1e-9)
        previous = q.copy()


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_osc_stream_with_junk_reaches_the_engine_and_stays_finite() -> None:
    """The Kinect study stream as NI mate sends it at 30 Hz, with junk datagrams in between."""
    port = _free_udp_port()
    source = OscSource("127.0.0.1", port)
    session = LiveSession(source, MODEL)
    frames = list(bodies_frames_of(read_recording(KINECT_STUDY / "subject01_collaborative.csv"), user=1))[:150]
    junk = [
        b"\x00" * 7,
        b"#bundle\x00garbage",
        b"/Right_Hand\x00\x00\x00\x00,fff\x00\x00\x00\x00",
        b"\xff" * 5000,
        b"/Right_Hand\x00\x00\x00\x00,s\x00\x00nan\x00",
    ]
    estimates = []
    try:
        with NiMateSender("127.0.0.1", port, naming="suffix") as sender, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
            t0 = time.monotonic()
            for k, f in enumerate(frames):
                sender.send(f)
                raw.sendto(junk[k % len(junk)], ("127.0.0.1", port))
                if k % 3 == 0:
                    r = session.tick(time.monotonic(), 0.1)
                    estimates.append(r.estimate)
                time.sleep(max(0.0, t0 + (k + 1) / 30.0 - time.monotonic()))
            time.sleep(0.2)
            r = session.tick(time.monotonic(), 0.1)
        stats = source.stats
    finally:
        source.close()
    assert stats.frames >= 0.95 * len(frames)
    assert stats.rejected_total >= len(frames) // 2  # the junk was seen and counted
    assert r.giver_id == 1 and r.bodies[1]["right_hand"].shape == (3,)
    for e in estimates:
        if e is not None:
            assert _finite_or_none(e.integrated_otp) and _finite_or_none(e.static_otp)


def _replayed_live(rec: Recording, rows: int, engine_input: str) -> list[Estimate | None]:
    """The console's loop fed the first `rows` rows of `rec`, a frame per tick."""
    frames = list(frames_of(rec, rec.meta.sensor_pose or MODEL.sensor_pose))[:rows]
    source = ScriptedSource([[BodiesFrame(f.t, {1: f.joints}, f.frame)] for f in frames], giver_hand=rec.meta.giver_hand)
    session = LiveSession(source, MODEL, engine_input=engine_input)
    return [session.tick(1.0 + k / 30.0, 1.0 / 30.0).estimate for k in range(len(frames))]


def _shown(e: Estimate | None) -> tuple[bool, list[float] | None]:
    return (False, None) if e is None else (e.active, None if e.integrated_otp is None else e.integrated_otp.tolist())


CONFIRM = CleaningSettings().confirm_frames - 1  # rows before the cleaner confirms a body: the console shows nothing


def test_the_console_estimates_what_predict_estimates_row_for_row() -> None:
    """30 s of the Kinect study through the console's loop and through `handover predict`'s
    (an Engine stepped on the rows as tracked, from the row the cleaner confirmed the body)."""
    rec = read_recording(KINECT_STUDY / "subject01_collaborative.csv")
    live = _replayed_live(rec, 900, "tracked")
    pose = rec.meta.sensor_pose or MODEL.sensor_pose
    engine = Engine(MODEL, pose, giver_hand=rec.meta.giver_hand, skeleton_labels=rec.meta.skeleton_labels)
    offline = [engine.step(f) for f in list(frames_of(rec, pose))[CONFIRM:900]]
    assert all(e is None for e in live[:CONFIRM])
    assert [_shown(e) for e in live[CONFIRM:]] == [_shown(e) for e in offline]
    assert sum(e.started for e in offline) == 15


def test_with_cleaned_input_the_console_estimates_what_predict_clean_estimates() -> None:
    """`run_engine(clean=True)` (`handover predict --clean`, `handover eval accuracy --clean`)
    against the console's loop with `engine_input="cleaned"` on the same 30 s."""
    rec = read_recording(KINECT_STUDY / "subject01_collaborative.csv")
    live = _replayed_live(rec, 900, "cleaned")
    cleaned = run_engine(rec, MODEL, clean=True, stop_after=899)
    raw = run_engine(rec, MODEL, stop_after=899)
    assert all(e is None for e in live[:CONFIRM]) and all(_shown(e) == (False, None) for e in cleaned[:CONFIRM])
    assert [_shown(e) for e in cleaned[CONFIRM:]] == [_shown(e) for e in live[CONFIRM:]]
    # Not the raw run: the cleaner smooths every position, and here it starts 9 handovers, not 15.
    assert sum(e.started for e in cleaned) == 9 and sum(e.started for e in raw) == 15
    assert all(_shown(a) != _shown(b) for a, b in zip(cleaned[CONFIRM:], raw[CONFIRM:]) if b.integrated_otp is not None)


def test_an_unknown_engine_input_is_refused() -> None:
    with pytest.raises(ValueError, match="engine input: expected one of cleaned, tracked, got 'smoothed'"):
        LiveSession(ScriptedSource([]), MODEL, engine_input="smoothed")
    session = LiveSession(ScriptedSource([]), MODEL)
    with pytest.raises(ValueError, match="engine input: expected one of cleaned, tracked, got 'raw'"):
        session.set_engine_input("raw")
    assert session.engine_input == "cleaned"


def test_switching_to_the_tracked_joints_mid_stream_starts_the_engine_afresh_on_them() -> None:
    """The Set-up tab's engine input: from the switch on, the console estimates what an engine
    started at that row on the rows as tracked estimates (`handover predict` from there)."""
    rec = read_recording(KINECT_STUDY / "subject01_collaborative.csv")
    pose = rec.meta.sensor_pose or MODEL.sensor_pose
    frames = list(frames_of(rec, pose))[:600]
    source = ScriptedSource([[BodiesFrame(f.t, {1: f.joints}, f.frame)] for f in frames], giver_hand=rec.meta.giver_hand)
    session = LiveSession(source, MODEL)
    switch = 300
    live = []
    for k in range(len(frames)):
        if k == switch:
            session.set_engine_input("tracked")
        live.append(session.tick(1.0 + k / 30.0, 1.0 / 30.0).estimate)
    engine = Engine(MODEL, pose, giver_hand=rec.meta.giver_hand, skeleton_labels=rec.meta.skeleton_labels)
    offline = [engine.step(f) for f in frames[switch:]]
    assert [_shown(e) for e in live[switch:]] == [_shown(e) for e in offline]
    assert sum(e.started for e in offline) >= 3  # handovers happen after the switch
    # Before it, the cleaned input: not what the engine on the rows as tracked gives.
    raw = Engine(MODEL, pose, giver_hand=rec.meta.giver_hand, skeleton_labels=rec.meta.skeleton_labels)
    before = [raw.step(f) for f in frames[:switch]]
    assert [_shown(e) for e in live[CONFIRM:switch]] != [_shown(e) for e in before[CONFIRM:]]
