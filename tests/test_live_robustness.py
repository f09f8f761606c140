"""Live input never crashes the console or makes an estimate non-finite (issue: robustness).

A hypothesis fuzz drives the whole live pipeline (`LiveSession`: cleaning -> engine -> reach
-> simulated arm) with hostile frames, and a real UDP test sends NI mate packets mixed with
junk to the OSC source the console uses. `handover predict --clean` reads a recording as the
console reads it live.
"""

from __future__ import annotations

import math
import socket
import time

import numpy as np
from conftest import KINECT_STUDY
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from console.session import LiveSession
from console.sources.frame_sources import OscSource
from console.sources.ni_mate import NiMateSender, bodies_frames_of
from estimators.engine import Estimate
from estimators.geometry.frames import BodiesFrame, frames_of
from estimators.io.model_folder import load_model
from estimators.io.recordings import read_recording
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


def test_a_cleaned_offline_run_gives_the_live_sessions_estimates_row_for_row() -> None:
    """`run_engine(clean=True)` (`handover predict --clean`, `handover eval accuracy --clean`)
    against the console's own loop fed the same 30 s of the Kinect study, a frame per tick."""
    rec = read_recording(KINECT_STUDY / "subject01_collaborative.csv")
    frames = list(frames_of(rec, rec.meta.sensor_pose or MODEL.sensor_pose))[:900]
    source = ScriptedSource([[BodiesFrame(f.t, {1: f.joints}, f.frame)] for f in frames], giver_hand=rec.meta.giver_hand)
    session = LiveSession(source, MODEL)
    live = [session.tick(1.0 + k / 30.0, 1.0 / 30.0).estimate for k in range(len(frames))]
    cleaned = run_engine(rec, MODEL, clean=True, stop_after=len(frames) - 1)
    raw = run_engine(rec, MODEL, stop_after=len(frames) - 1)

    def shown(e: Estimate | None) -> tuple[bool, list[float] | None]:
        return (False, None) if e is None else (e.active, None if e.integrated_otp is None else e.integrated_otp.tolist())

    confirm = CleaningSettings().confirm_frames - 1  # rows before the body is confirmed: nothing shown live, idle offline
    assert all(e is None for e in live[:confirm]) and all(shown(e) == (False, None) for e in cleaned[:confirm])
    assert [shown(e) for e in cleaned[confirm:]] == [shown(e) for e in live[confirm:]]
    # Not the raw run: the cleaner smooths every position, and here it starts 9 handovers, not 15.
    assert sum(e.started for e in cleaned) == 9 and sum(e.started for e in raw) == 15
    assert all(shown(a) != shown(b) for a, b in zip(cleaned[confirm:], raw[confirm:]) if b.integrated_otp is not None)
