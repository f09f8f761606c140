"""Recording format: every shared recording loads, round trips are exact, bad input is named."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import DEMOS, KINECT_STUDY, TIMED_REACHES

from estimators.io.recordings import (
    Recording,
    RecordingError,
    RecordingMeta,
    list_recordings,
    read_otp_table,
    read_recording,
    write_recording,
)
from robot.transforms import Pose


def _all_shared() -> list[Path]:
    return list_recordings(DEMOS) + list_recordings(TIMED_REACHES) + list_recordings(KINECT_STUDY)


def test_every_shared_recording_loads() -> None:
    demos, reaches, study = list_recordings(DEMOS), list_recordings(TIMED_REACHES), list_recordings(KINECT_STUDY)
    assert (len(demos), len(reaches), len(study)) == (25, 25, 7)  # kinect_study: 4 subjects, 7 sessions
    for path in demos:
        rec = read_recording(path)
        assert rec.time_column == "sample"
        assert rec.arm == "right"
        traj = rec.arm_trajectory()
        assert traj is not None and traj.shape == (rec.n_rows, 7)
        assert rec.joints["right_hand"].shape == (rec.n_rows, 3)
        # The polling loop repeated rows: they are kept as recorded, not collapsed.
        assert np.any(np.all(np.diff(rec.joints["right_hand"], axis=0) == 0, axis=1))
    for path in reaches:
        rec = read_recording(path)
        assert rec.time_column == "t" and rec.arm_trajectory() is None
    for path in study:
        rec = read_recording(path)
        assert set(rec.joints) == {"head", "left_shoulder", "right_shoulder", "left_hand", "right_hand"}
        assert set(rec.extra_columns) == {"head_qw", "head_qx", "head_qy", "head_qz"}
        assert rec.n_rows > 600  # 47-127 s at about 30 Hz
        assert rec.meta.sensor_pose is not None and rec.meta.giver_hand == "right"  # the sidecar places the receiver


def test_otp_tables_load() -> None:
    t, p = read_otp_table(KINECT_STUDY / "subject01_collaborative_otp.csv")
    assert t.shape == (12,) and p.shape == (12, 3)
    assert np.all(np.diff(t) > 0)


@pytest.mark.parametrize("path", _all_shared(), ids=lambda p: p.name)
def test_round_trip_is_exact(path: Path, tmp_path: Path) -> None:
    rec = read_recording(path)
    back = read_recording(write_recording(rec, tmp_path / path.name))
    assert back.time_column == rec.time_column
    np.testing.assert_array_equal(back.times, rec.times)
    for group in ("joints", "points", "arm_joints", "extra_columns"):
        a, b = getattr(rec, group), getattr(back, group)
        assert a.keys() == b.keys()
        for k in a:
            np.testing.assert_array_equal(a[k], b[k])


def test_round_trip_with_sidecar_and_nan(tmp_path: Path) -> None:
    n = 5
    hand = np.arange(15, dtype=float).reshape(n, 3) / 7.0
    hand[2] = np.nan
    pose = Pose((0.1, -0.2, 0.3), (0.5, 0.5, 0.5, 0.5))
    meta = RecordingMeta(sensor_pose=pose, arm="left", giver_hand="left", extra={"note": "x"})
    rec = Recording(
        "r", np.linspace(0, 0.4, n), "t", {"left_hand": hand}, {"object": hand + 0.01}, {"left_s0": np.full(n, 0.25)}, meta=meta
    )
    path = write_recording(rec, tmp_path / "r.csv")
    back = read_recording(path)
    np.testing.assert_array_equal(back.joints["left_hand"], hand)
    np.testing.assert_array_equal(back.points["object"], hand + 0.01)
    assert back.meta.sensor_pose == pose
    assert (back.meta.arm, back.meta.giver_hand, back.meta.extra) == ("left", "left", {"note": "x"})
    assert ",," in path.read_text()  # NaN is written as an empty cell


def _write(tmp_path: Path, text: str, sidecar: object | None = None) -> Path:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    if sidecar is not None:
        (tmp_path / "bad.json").write_text(json.dumps(sidecar) if not isinstance(sidecar, str) else sidecar)
    return path


@pytest.mark.parametrize(
    ("text", "sidecar", "message"),
    [
        ("0,1,2,3\n1,1,2,3\n", None, "bad.csv: line 1, column 1: missing header row"),
        (
            "t,right_hand_x,right_hand_y,right_hand_z\n0,1,2,3\n0.1,1,abc,3\n",
            None,
            "bad.csv: line 3, column 3 (right_hand_y): expected a number, got 'abc'",
        ),
        (
            "t,right_hand_x,right_hand_y,right_hand_z\n0.2,1,2,3\n0.1,1,2,3\n",
            None,
            "bad.csv: line 3, column 1 (t): time decreases from 0.2 to 0.1",
        ),
        (
            "t,right_hand_x,right_hand_y\n0,1,2\n",
            None,
            "bad.csv: line 1, column 2: joint 'right_hand' has right_hand_x, right_hand_y but no right_hand_z",
        ),
        (
            "t,right_hand_x,right_hand_y,right_hand_z\n0,1,2,3\n",
            {"arm": "middle"},
            "bad.json: field 'arm': expected one of 'right', 'left', got 'middle'",
        ),
        (
            "t,right_hand_x,right_hand_y,right_hand_z\n0,1,2,3\n",
            {"sensor_pose": {"xyz": [0, 0], "quat_wxyz": [1, 0, 0, 0]}},
            "bad.json: field sensor_pose.xyz: expected 3 finite numbers",
        ),
        ("t,right_hand_x,right_hand_y,right_hand_z\n0,1,2,3\n", '{"arm": ', "bad.json: line 1, column 9: invalid JSON"),
        ("right_hand_x,right_hand_y,right_hand_z\n1,2,3\n", None, "bad.csv: line 1: no 't' or 'sample' column"),
        (
            "t,right_hand_x,right_hand_y,right_hand_z\n0,1,2,3,4\n",
            None,
            "bad.csv: line 2, column 5: 5 cells but the header has 4 columns",
        ),
        ("", None, "bad.csv: line 1: empty file"),
    ],
    ids=[
        "no-header",
        "non-numeric",
        "decreasing-t",
        "joint-xy-only",
        "unknown-arm",
        "bad-pose",
        "bad-json",
        "no-time",
        "extra-cells",
        "empty",
    ],
)
def test_malformed_input_is_named(tmp_path: Path, text: str, sidecar: object | None, message: str) -> None:
    path = _write(tmp_path, text, sidecar)
    with pytest.raises(RecordingError) as info:
        read_recording(path)
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_non_utf8_is_named(tmp_path: Path) -> None:
    path = tmp_path / "bin.csv"
    path.write_bytes(b"t,right_hand_x,right_hand_y,right_hand_z\n0,1,2,3\n\xff\xfe,1,2,3\n")
    with pytest.raises(RecordingError, match=r"bin.csv: line 3: not UTF-8 text \(byte 0xff\)"):
        read_recording(path)


def test_unknown_columns_and_order_are_accepted(tmp_path: Path) -> None:
    path = _write(tmp_path, "right_hand_z,foo,t,right_hand_x,right_hand_y,label\n3,9,0,1,2,a\n6,9,0.5,4,5,b\n")
    rec = read_recording(path)
    np.testing.assert_array_equal(rec.joints["right_hand"], [[1, 2, 3], [4, 5, 6]])
    np.testing.assert_array_equal(rec.times, [0, 0.5])


def test_write_is_atomic_when_killed(tmp_path: Path) -> None:
    """SIGKILL in the middle of a large write leaves the old file intact and no partial file."""
    old = read_recording(DEMOS / "demo_01.csv")
    target = tmp_path / "demo.csv"
    write_recording(old, target)
    before = target.read_bytes()
    script = (
        "import numpy as np, os, signal, estimators.io.recordings as r\n"
        "real = r.os.replace\n"
        "def kill(*a): os.kill(os.getpid(), signal.SIGKILL)\n"
        "r.os.replace = kill\n"
        "n = 200000\n"
        f"rec = r.Recording('demo', np.arange(n, dtype=float), 't', {{'right_hand': np.ones((n, 3))}})\n"
        f"r.write_recording(rec, {str(target)!r})\n"
    )
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parent.parent))
    proc = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True)
    assert proc.returncode == -9
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir() if not p.name.startswith(".")] == ["demo.csv"]
    assert list_recordings(tmp_path) == [target]
