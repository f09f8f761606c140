"""Frame sources: replay controls on the recording's own clock, the simulated givers, OSC specs."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import DEMOS, KINECT_STUDY

from console.sources.frame_sources import (
    ReplaySource,
    SimulatedSource,
    parse_osc_spec,
    replay_source,
    source_from_spec,
)
from estimators.geometry.frames import RECORDED_BODY_ID, frames_of
from estimators.io.model_folder import load_model
from estimators.io.recordings import read_recording

POSE = load_model().sensor_pose
STREAM = KINECT_STUDY / "subject01_collaborative.csv"


def _times(frames: list) -> list[float]:
    return [f.t for f in frames]


def test_replay_delivers_the_recordings_frames_in_real_time() -> None:
    rec = read_recording(STREAM)
    expected = list(frames_of(rec, rec.meta.sensor_pose or POSE))  # a replay honours its sidecar
    src = replay_source(STREAM, POSE, loop=False)
    got = src.poll(100.0)  # the clock starts at the first poll (with the first frame)
    got += src.poll(102.0)  # two seconds later
    t0 = expected[0].t
    want = [f for f in expected if f.t - t0 <= 2.0]
    assert len(got) == len(want)
    for g, w in zip(got, want):
        assert g.t == pytest.approx(w.t - t0)
        np.testing.assert_array_equal(g.bodies[RECORDED_BODY_ID]["right_hand"], w.joints["right_hand"])


def test_replay_speed_pause_step_and_restart() -> None:
    src = replay_source(STREAM, POSE, loop=False)
    src.poll(0.0)
    src.set_speed(2.0)
    fast = src.poll(1.0)
    assert fast[-1].t == pytest.approx(2.0, abs=0.1)  # 1 s of wall time at 2x
    src.pause()
    assert src.poll(5.0) == []
    src.step()
    one = src.poll(6.0)
    assert len(one) == 1 and one[0].t > fast[-1].t
    last_t = one[0].t
    src.restart()  # plays from the start, though it was paused
    assert src.state.playing and src.state.position_s == 0.0
    again = src.poll(6.5)
    assert again and again[0].t > last_t  # the output clock never goes backwards
    src.poll(6.5 + src.length_s)
    assert src.state.finished and not src.state.playing
    src.restart()  # and once finished
    assert src.state.playing and not src.state.finished and src.poll(7.0 + src.length_s)
    with pytest.raises(ValueError, match="speed"):
        src.set_speed(10.0)


def test_replay_loops_with_an_increasing_clock_and_finishes_without_loop() -> None:
    rec = read_recording(DEMOS / "demo_02.csv")
    looping = ReplaySource([rec], POSE, "demo", gap_s=0.5, loop=True)
    looping.poll(0.0)
    times = _times(looping.poll(3.0 * looping.length_s / 1.0))
    assert np.all(np.diff(times) >= 0.0) and times[-1] > 2.0 * looping.length_s - 1.0
    once = ReplaySource([rec], POSE, "demo", loop=False)
    n = len(once.poll(0.0))
    n += len(once.poll(once.length_s + 5.0))
    assert once.state.finished and not once.state.playing and once.poll(100.0) == []
    assert n == rec.n_rows


def test_simulated_source_is_paced_synthetic_and_has_a_bystander() -> None:
    src = SimulatedSource(seed=3)
    assert "synthetic" in src.label
    src.poll(10.0)  # the first poll starts the clock
    frames = src.poll(13.0)
    assert frames and all(f.frame == "robot" for f in frames)
    assert 60 <= len(frames) <= 95  # ~30 Hz minus the dropped frames
    ids = {uid for f in frames for uid in f.bodies}
    assert len(ids) >= 2  # the giver and at least one bystander


def test_source_specs() -> None:
    assert parse_osc_spec("osc") == ("127.0.0.1", 7000)
    assert parse_osc_spec("osc:9000") == ("127.0.0.1", 9000)
    assert parse_osc_spec("osc:0.0.0.0:9000") == ("0.0.0.0", 9000)
    for bad in ("osc:x", "osc:1:2:3", "osc:70000", "osc::9"):
        with pytest.raises(ValueError, match="--source"):
            parse_osc_spec(bad)
    with pytest.raises(ValueError, match="expected sim"):
        source_from_spec("kinect", POSE)
    with pytest.raises(FileNotFoundError):
        source_from_spec("replay:/no/such.csv", POSE)
