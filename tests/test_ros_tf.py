"""`--source ros-tf`: an ipromps recording replayed as OpenNI TF frames gives what `replay:` gives.

A node (`console.sources.ros_tf_replay`, a subprocess) publishes the recording's rows as `head_1`,
`left_hand_1`, … in `base` on /tf at their own times; `RosTfSource` looks them up at 30 Hz
and the console session runs on them. The same file through `replay:` (the ReplaySource) is
the reference. Compared: the skeletons the source delivers (exactly the recording's rows) and
the integrated OTP at every frame both runs estimated from (within 1 cm).

The ipromps files have mirrored OpenNI labels (handled by the engine's skeleton-label setting);
a shipped demonstration (sensor frame, through the default sensor pose) is compared too. Each
comparison includes integrated OTPs mid-handover (the test prints how many).
"""

from __future__ import annotations

import re
import sys
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from conftest import DEMOS  # noqa: E402
from ros_fixtures import Node, requires_ros, wait_for  # noqa: E402

from console.session import LiveSession  # noqa: E402
from console.sources.frame_sources import replay_source  # noqa: E402
from console.sources.ros_sources import RosTfSource, skeleton_frames  # noqa: E402
from estimators.geometry.frames import frames_of  # noqa: E402
from estimators.geometry.sensor_pose import sensor_pose_of  # noqa: E402
from estimators.io.model_folder import load_model  # noqa: E402
from estimators.io.recordings import read_recording  # noqa: E402

MODEL = load_model()
IPROMPS = Path("/work/shared/data/ipromps")
# Two ipromps files (one per session), and a shipped demonstration on which handovers start.
RECORDINGS = [
    IPROMPS / "20171128_pincer_2017-11-28-10-17-07.csv",
    IPROMPS / "20171228_knife_2017-12-28-21-15-23.csv",
    DEMOS / "demo_03.csv",
]


def test_skeleton_frame_names() -> None:
    names = ["base", "openni_depth_frame", "head_1", "/left_hand_1", "Right_Elbow_2", "left_knee_1", "torso_12", "left_hand"]
    assert skeleton_frames(names) == {
        (1, "head"): "head_1",
        (1, "left_hand"): "left_hand_1",
        (2, "right_elbow"): "Right_Elbow_2",
        (12, "torso"): "torso_12",
    }


class EngineTap:
    """Records what the session's engine is given and returns (frame time, joints, estimate).

    Every frame is estimated (`observe` goes through `step` too): the two runs batch frames into
    ticks differently, and the comparison is of the sources, not of the batching.
    """

    def __init__(self, session: LiveSession) -> None:
        self.rows: list[tuple[float, dict[str, np.ndarray], object]] = []
        step = session.engine.step

        def tapped(frame):  # noqa: ANN001, ANN202
            e = step(frame)
            self.rows.append((frame.t, frame.joints, e))
            return e

        session.engine.step = tapped  # type: ignore[method-assign]
        session.engine.observe = tapped  # type: ignore[method-assign]


def _raw_frames_of(source) -> list:  # noqa: ANN001
    """A list that fills with every frame `source.poll` returns from now on."""
    raw: list = []
    inner = source.poll

    def poll(now: float):  # noqa: ANN202
        frames = inner(now)
        raw.extend(frames)
        return frames

    source.poll = poll
    return raw


def _replay_reference(path: Path) -> tuple[list, list]:
    """(raw source frames, engine rows) of `replay:` of the file, on a simulated 30 Hz clock."""
    source = replay_source(path, MODEL.sensor_pose, loop=False)
    # TF carries no sidecar: the ros-tf run decides the handing hand from the motion, so the
    # reference must too (a replay would otherwise take the sidecar's `giver_hand`).
    source.giver_hand = None
    session = LiveSession(source, MODEL)
    tap = EngineTap(session)
    raw = _raw_frames_of(source)
    for k in range(int(30 * (source.length_s + 1.0))):
        session.tick(k / 30.0, 1.0 / 30.0)
    return raw, tap.rows


@requires_ros
@pytest.mark.parametrize("recording", RECORDINGS, ids=lambda p: p.stem)
def test_ros_tf_source_matches_replay(roscore, recording: Path) -> None:  # noqa: ANN001
    if not recording.exists():
        pytest.skip(f"{recording} (shared ipromps data) not found")
    RECORDING = recording  # noqa: N806
    rec = read_recording(RECORDING)
    rows = list(frames_of(rec, sensor_pose_of(rec)))
    duration = rows[-1].t - rows[0].t
    ref_raw, ref_rows = _replay_reference(RECORDING)

    source = RosTfSource(roscore.uri)
    session = LiveSession(source, MODEL)
    tap = EngineTap(session)
    raw = _raw_frames_of(source)
    node = Node(
        roscore, "console.sources.ros_tf_replay", str(RECORDING), "--master", roscore.uri, "--wait-subscribers", "1"
    )  # one connection: rospy shares it between the listener and the source
    try:
        wait_for(lambda: "start_stamp=" in node.log(), 20, "the TF replay to start")
        start = float(re.search(r"start_stamp=([0-9.]+)", node.log()).group(1))  # type: ignore[union-attr]
        period = 1.0 / 30.0
        next_t = started = time.perf_counter()
        source.stats.lookups = 0
        end = next_t + duration + 1.5
        while time.perf_counter() < end:
            session.tick(time.perf_counter(), period)
            next_t += period
            time.sleep(max(0.0, next_t - time.perf_counter()))
        wait_for(lambda: "ros_tf_replay: done" in node.log(), 5, "the TF replay to finish")
        lookup_hz = source.stats.lookups / (time.perf_counter() - started)
    finally:
        node.stop()
        source.close()

    # 1. The skeletons: every delivered frame is one of the recording's rows, exactly. (Stamps are
    # epoch seconds: float64 resolves them to ~0.2 us; rows can be 9 us apart.)
    t0 = rows[0].t
    row_t = np.array([f.t - t0 for f in rows])

    def nearest(times: np.ndarray, t: float) -> int | None:
        i = int(np.clip(np.searchsorted(times, t), 1, len(times) - 1))
        i = i if abs(times[i] - t) < abs(times[i - 1] - t) else i - 1
        return i if abs(times[i] - t) < 2e-6 else None

    # Every tracker sample (a row's TF message) arrives once, exactly as recorded.
    assert len(raw) == len(rows), f"{len(raw)} frames of {len(rows)} rows"
    worst = 0.0
    for bf in raw:
        i = nearest(row_t, bf.t - start)
        assert i is not None, f"frame at {bf.t - start:.6f} s is no row of the recording"
        body = bf.bodies[1]
        tracked = {j for j, p in rows[i].joints.items() if np.all(np.isfinite(p))}
        assert tracked == set(body), f"row {i}: joints {sorted(body)}, recording has {sorted(tracked)}"
        worst = max([worst] + [float(np.max(np.abs(body[j] - rows[i].joints[j]))) for j in tracked])
    print(
        f"\nros-tf: {len(raw)} frames over {duration:.2f} s ({len(raw) / duration:.1f} Hz) of {len(rows)} rows, lookups at {lookup_hz:.1f} Hz; skeleton max |diff| {worst:.2e} m"
    )
    assert worst < 1e-9

    # 2. The estimates: at every frame both runs estimated from, the same integrated OTP.
    ref_t = np.array([t - ref_raw[0].t for t, _, _ in ref_rows])
    diffs = []
    for t, _, e in tap.rows:
        i = nearest(ref_t, t - start)
        r = ref_rows[i][2] if i is not None else None
        if r is None or e.integrated_otp is None or r.integrated_otp is None:  # type: ignore[attr-defined]
            continue
        diffs.append(float(np.linalg.norm(e.integrated_otp - r.integrated_otp)))  # type: ignore[attr-defined]
    d = np.array(diffs)
    active = sum(bool(e.active) for _, _, e in tap.rows)  # type: ignore[attr-defined]
    print(
        f"integrated OTP at {d.size} common frames ({active} with a handover active): median {np.median(d) * 100:.3f} cm, p90 {np.percentile(d, 90) * 100:.3f} cm, max {d.max() * 100:.3f} cm"
    )
    assert d.size > 20 * duration
    assert active > 0, "the comparison should include a handover"
    assert d.max() < 0.01
