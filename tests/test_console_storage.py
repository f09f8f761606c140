"""Console storage: recordings made in the console, the model store, training jobs, safe names.

Real files in temporary folders throughout; the shipped demonstrations stand in for recorded
reaches (replayed through the recorder as the console would feed it).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO
from numpy.testing import assert_allclose, assert_array_equal

from console.cli import main as cli_main
from console.storage.model_store import ModelStore
from console.storage.recorder import RECORDED_NOTE, DemonstrationRecorder
from console.storage.training_job import EVAL_FRACTIONS, TrainingJob
from console.storage.user_folders import default_models_dir, default_recordings_dir, path_inside, safe_name, user_data_dir
from estimators.geometry.frames import Frame, frames_of
from estimators.geometry.sensor_pose import default_sensor_pose
from estimators.io.model_folder import DEFAULT_MODEL_DIR, load_model
from estimators.io.recordings import SKELETON_JOINTS, list_recordings, read_recording
from robot.baxter import arm_joint_names
from robot.transforms import Pose

BAD_NAMES = [
    "../x",
    "/etc/passwd",
    "a/b",
    "..",
    ".hidden",
    "a\0b",
    "a\\b",
    "",
    "   ",
    "con",
    "x" * 65,
    "a..b",
    "tab\tname",
    "ü",
    "end.",
]
SENSOR_POSE = Pose((0.1, -0.2, 0.8), (0.5, 0.5, 0.5, 0.5))


def _tree(folder: Path) -> dict[str, bytes]:
    """Every file under `folder` (symlinks not followed) -> its bytes."""
    out = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file() and not p.is_symlink():
            out[str(p.relative_to(folder))] = p.read_bytes()
    return out


def _replay_into(recorder: DemonstrationRecorder, demo_csv: Path, name: str) -> None:
    """Feed a shipped demonstration to the recorder as the console would: robot-frame frames + arm joints."""
    rec = read_recording(demo_csv)
    arm = rec.arm_trajectory()
    assert arm is not None
    recorder.start(name, source=f"replay of {demo_csv.name}")
    for frame, q in zip(frames_of(rec, recorder.sensor_pose), arm):
        assert recorder.add(frame, q)
    recorder.stop()


# --------------------------------------------------------------------------- user folders


def test_default_folders_are_in_the_user_data_folder(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    assert default_recordings_dir() == tmp_path / "xdg" / "handover-console" / "recordings"
    assert default_models_dir() == tmp_path / "xdg" / "handover-console" / "models"
    for relative in ("", "relative/path"):  # the XDG spec ignores empty and relative values
        monkeypatch.setenv("XDG_DATA_HOME", relative)
        monkeypatch.setenv("HOME", str(tmp_path / "home"))
        assert user_data_dir() == tmp_path / "home" / ".local" / "share" / "handover-console"
    monkeypatch.setenv("XDG_DATA_HOME", str(REPO / "static"))
    with pytest.raises(ValueError, match="inside the installed package"):
        user_data_dir()


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("demo 1", "demo_1"),
        ("  reach-A.v2  ", "reach-A.v2"),
        ("x" * 64, "x" * 64),
        ("demo_20261213_101500", "demo_20261213_101500"),
    ],
)
def test_safe_name_accepts_and_cleans(text: str, expected: str) -> None:
    assert safe_name(text) == expected


@pytest.mark.parametrize("text", BAD_NAMES)
def test_safe_name_rejects_with_one_line_saying_what_is_allowed(text: str) -> None:
    with pytest.raises(ValueError) as info:
        safe_name(text)
    message = str(info.value)
    assert "\n" not in message and "letters" in message and "digits" in message


def test_path_traversal_and_symlinks_are_refused_and_nothing_is_written_outside(tmp_path: Path) -> None:
    folder, outside = tmp_path / "recordings", tmp_path / "outside"
    folder.mkdir()
    outside.mkdir()
    (outside / "victim.csv").write_text("t\n0\n")
    (folder / "evil.csv").symlink_to(outside / "victim.csv")
    (folder / "dangling.csv").symlink_to(outside / "new.csv")
    (folder / "linkdir").symlink_to(outside, target_is_directory=True)
    before = _tree(tmp_path)

    for name in BAD_NAMES:
        with pytest.raises(ValueError):
            path_inside(folder, name, ".csv")
    for name in ("evil", "dangling"):
        with pytest.raises(ValueError, match="outside"):
            path_inside(folder, name, ".csv")
    with pytest.raises(ValueError, match="outside"):
        path_inside(folder, "linkdir")

    recorder = DemonstrationRecorder(folder, SENSOR_POSE)
    store = ModelStore(tmp_path / "models")
    for name in [*BAD_NAMES, "evil", "dangling"]:
        with pytest.raises(ValueError):
            recorder.start(name)
        assert not recorder.recording
    for name in BAD_NAMES:
        with pytest.raises(ValueError):
            store.save(load_model(), name)
        with pytest.raises(ValueError):
            TrainingJob([], name, store, None)
    assert _tree(tmp_path) == before
    assert not (tmp_path / "models").exists()
    assert sorted(p.name for p in outside.iterdir()) == ["victim.csv"]


# --------------------------------------------------------------------------- recorder


def test_recorder_round_trips_values_and_sidecar(tmp_path: Path) -> None:
    rng = np.random.default_rng(7)
    n = 40
    joints = {j: rng.normal(size=(n, 3)) for j in SKELETON_JOINTS}
    joints["head"][10:15] = np.nan  # untracked for a while
    obj = rng.normal(size=(n, 3))
    q = rng.normal(size=(n, 7))
    recorder = DemonstrationRecorder(tmp_path, SENSOR_POSE, arm="left")
    assert recorder.start("round trip", source="simulated giver (synthetic)", giver_hand="left") == "round_trip"
    for i in range(n):
        present = {k: v[i] for k, v in joints.items() if not (k == "left_elbow" and i < 5)}  # joint appears later
        assert recorder.add(Frame(100.0 + i / 30.0, present, {"object": obj[i]}), q[i])
    assert recorder.recording and recorder.n_rows == n
    assert recorder.elapsed == pytest.approx((n - 1) / 30.0)
    summary = recorder.stop()
    assert not recorder.recording

    rec = read_recording(tmp_path / "round_trip.csv")
    assert rec.time_column == "t"
    assert_allclose(rec.times, (100.0 + np.arange(n) / 30.0) - 100.0, atol=1e-12)
    for k, v in joints.items():
        expected = v.copy()
        if k == "left_elbow":
            expected[:5] = np.nan
        assert_array_equal(rec.joints[k], expected)
    assert_array_equal(rec.points["object"], obj)
    assert_array_equal(rec.arm_trajectory(), q)
    assert sorted(rec.arm_joints) == sorted(arm_joint_names("left"))
    assert rec.meta.sensor_pose == SENSOR_POSE
    assert (rec.meta.arm, rec.meta.giver_hand) == ("left", "left")
    assert rec.meta.extra == {"source": "simulated giver (synthetic)", "note": RECORDED_NOTE}

    assert (summary.name, summary.n_rows, summary.has_robot_joints, summary.error) == ("round_trip", n, True, None)
    assert summary.duration_s == pytest.approx((n - 1) / 30.0)
    assert summary.preview.shape == (n, 3)
    assert_array_equal(summary.preview, joints["left_hand"])
    [listed] = recorder.list()
    assert listed.name == "round_trip" and listed.error is None
    assert_array_equal(listed.preview, summary.preview)


def test_recorded_demonstrations_load_and_train_with_the_cli(tmp_path: Path, demo_paths: list[Path]) -> None:
    folder = tmp_path / "recordings"
    pose = default_sensor_pose()
    recorder = DemonstrationRecorder(folder, pose)
    for path in demo_paths[:4]:
        _replay_into(recorder, path, f"console_{path.stem}")
    for path in demo_paths[:4]:
        original, recorded = read_recording(path), read_recording(folder / f"console_{path.stem}.csv")
        # Frames came in the robot frame; the recorder mapped them back into the sensor frame.
        assert_allclose(recorded.joints["right_hand"], original.joints["right_hand"], atol=1e-9)
        assert_array_equal(recorded.arm_trajectory(), original.arm_trajectory())
        assert recorded.meta.sensor_pose == pose and recorded.meta.giver_hand == "right"
        assert recorded.times[0] == 0.0 and np.all(np.diff(recorded.times) > 0)
    summaries = recorder.list()
    assert [s.name for s in summaries] == [f"console_{p.stem}" for p in demo_paths[:4]]
    assert all(s.error is None and s.has_robot_joints and 0 < len(s.preview) <= 50 and s.preview.shape[1] == 3 for s in summaries)

    out = tmp_path / "model"
    assert cli_main(["train", str(folder), "--out", str(out)]) == 0
    model = load_model(out)
    assert model.dynamic.arm == "right" and len(model.info["recordings"]) >= 2  # type: ignore[arg-type]


def test_recorder_numbers_taken_names_and_never_overwrites(tmp_path: Path) -> None:
    recorder = DemonstrationRecorder(tmp_path, SENSOR_POSE)
    assert recorder.start() == "take"
    recorder.add(Frame(0.0, {"right_hand": np.zeros(3)}), np.zeros(7))
    recorder.stop()
    saved = _tree(tmp_path)
    assert recorder.start("take") == "take-2"
    recorder.discard()
    (tmp_path / "sidecar_only.json").write_text("{}")
    assert recorder.start("sidecar_only") == "sidecar_only-2"
    recorder.discard()
    assert _tree(tmp_path) == {**saved, "sidecar_only.json": b"{}"}

    # A file copied in under the same name while recording: saved beside it, not over it.
    recorder.start("race")
    recorder.add(Frame(0.0, {"right_hand": np.ones(3)}), None)
    (tmp_path / "race.csv").write_bytes(saved["take.csv"])
    summary = recorder.stop()
    assert summary.name == "race-2" and summary.path == tmp_path / "race-2.csv"
    assert (tmp_path / "race.csv").read_bytes() == saved["take.csv"]
    assert (tmp_path / "take.csv").read_bytes() == saved["take.csv"]
    assert not read_recording(summary.path).arm_joints  # no arm joints given: no columns

    recorder.start("empty")
    with pytest.raises(ValueError, match="no frames"):
        recorder.stop()
    assert not (tmp_path / "empty.csv").exists() and not recorder.recording
    recorder.start("dropped")
    recorder.add(Frame(0.0, {"right_hand": np.ones(3)}), None)
    recorder.discard()
    assert not (tmp_path / "dropped.csv").exists()
    with pytest.raises(ValueError, match="shape"):
        recorder.start("bad_q")
        recorder.add(Frame(0.0, {}), np.zeros(6))


def test_recorder_default_name_and_automatic_stop_at_max_length(tmp_path: Path) -> None:
    recorder = DemonstrationRecorder(tmp_path, SENSOR_POSE, max_duration_s=1.0)
    name = recorder.start()
    assert name == "take"
    accepted = [recorder.add(Frame(5.0 + i / 30.0, {"right_hand": np.full(3, i)}), np.full(7, 0.1 * i)) for i in range(60)]
    assert sum(accepted) == 31  # t = 0 .. 1.0 s
    assert recorder.wait_saved(10.0)
    assert not recorder.recording
    saved = recorder.last_saved
    assert saved is not None and saved.name == name and saved.n_rows == 31 and recorder.last_error is None
    assert read_recording(tmp_path / f"{name}.csv").n_rows == 31
    assert not recorder.add(Frame(9.0, {"right_hand": np.zeros(3)}), None)  # not recording any more


def test_list_shows_unreadable_recordings_with_a_one_line_error(tmp_path: Path, demo_paths: list[Path]) -> None:
    shutil.copy(demo_paths[0], tmp_path / "good.csv")
    (tmp_path / "broken.csv").write_text("t,right_hand_x,right_hand_y,right_hand_z\n0,1,2,3\n0.1,1,oops,3\n")
    (tmp_path / "binary.csv").write_bytes(b"\xff\xfe\x00garbage")
    (tmp_path / "bad_sidecar.csv").write_text("t,right_hand_x,right_hand_y,right_hand_z\n0,1,2,3\n")
    (tmp_path / "bad_sidecar.json").write_text('{"arm": "middle"}')
    (tmp_path / ".good.csv.abc123.tmp").write_text("t\n0\n")  # an interrupted save: hidden
    entries = {s.name: s for s in DemonstrationRecorder(tmp_path, SENSOR_POSE).list()}
    assert sorted(entries) == ["bad_sidecar", "binary", "broken", "good"]
    assert entries["good"].error is None and entries["good"].n_rows > 0 and entries["good"].duration_s > 0
    assert entries["good"].preview.shape == (50, 3)
    for name in ("broken", "binary", "bad_sidecar"):
        error = entries[name].error
        assert error is not None and "\n" not in error and entries[name].n_rows == 0
    assert "line 3" in entries["broken"].error  # type: ignore[operator]


_KILL_SCRIPT = textwrap.dedent(
    """
    import os, sys, time
    sys.path.insert(0, sys.argv[1])
    import numpy as np
    from pathlib import Path
    from console.storage.recorder import DemonstrationRecorder
    from estimators.geometry.frames import Frame
    from estimators.io.recordings import SKELETON_JOINTS
    from robot.transforms import Pose

    folder, stall_in = Path(sys.argv[2]), sys.argv[3]
    real_fsync = os.fsync

    def stalling_fsync(fd):
        real_fsync(fd)
        if stall_in in os.readlink(f"/proc/self/fd/{fd}"):  # the temporary file of that part
            print("STALLED", flush=True)
            time.sleep(60)

    os.fsync = stalling_fsync
    rng = np.random.default_rng(0)
    recorder = DemonstrationRecorder(folder, Pose.identity())
    recorder.start("big")
    for i in range(18000):  # 10 minutes at 30 Hz
        recorder.add(Frame(i / 30.0, {j: rng.normal(size=3) for j in SKELETON_JOINTS}), rng.normal(size=7))
    recorder.stop()
    print("SAVED", flush=True)
    """
)


@pytest.mark.parametrize("stall_in", [".big.json.", ".big.csv."])
def test_sigkill_while_saving_keeps_saved_recordings_and_hides_partial_files(
    tmp_path: Path, demo_paths: list[Path], stall_in: str
) -> None:
    folder = tmp_path / "recordings"
    recorder = DemonstrationRecorder(folder, default_sensor_pose())
    _replay_into(recorder, demo_paths[0], "earlier")
    shutil.copy(demo_paths[1], folder / "copied.csv")
    before = _tree(folder)
    script = tmp_path / "record_big.py"
    script.write_text(_KILL_SCRIPT)
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.Popen(
        [sys.executable, str(script), str(REPO), str(folder), stall_in], stdout=subprocess.PIPE, text=True, env=env
    )
    try:
        line = proc.stdout.readline().strip()  # type: ignore[union-attr]
        assert line == "STALLED", line
        proc.send_signal(signal.SIGKILL)  # mid-save: the temporary file is written, not yet renamed
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL

    leftovers = [p.name for p in folder.iterdir() if p.name.startswith(".")]
    assert any(stall_in.strip(".") in name for name in leftovers)  # the kill did land mid-save
    after = _tree(folder)
    assert {k: v for k, v in after.items() if k in before} == before  # earlier recordings intact
    assert "big.csv" not in after
    listed = DemonstrationRecorder(folder, default_sensor_pose()).list()
    assert [(s.name, s.error) for s in listed] == [("copied", None), ("earlier", None)]
    assert read_recording(folder / "earlier.csv").n_rows == read_recording(demo_paths[0]).n_rows


# --------------------------------------------------------------------------- model store


def test_model_store_lists_default_first_and_tampered_folders_as_errors(tmp_path: Path) -> None:
    store = ModelStore(tmp_path / "models")
    [default] = store.entries()
    assert default.is_default and default.error is None and default.path == DEFAULT_MODEL_DIR and default.n_recordings > 0

    model = store.load(default)
    first = store.save(model, "my model")
    second = store.save(model, "my model")
    assert first.path != second.path and first.path.parent == second.path.parent == tmp_path / "models"
    assert first.path.name.startswith("my_model-") and first.name == "my_model" and not first.is_default
    assert model.name == load_model(DEFAULT_MODEL_DIR).name  # the caller's model is not renamed
    assert store.load(first).name == "my_model"

    models = tmp_path / "models"
    for name in ("missing_npz", "corrupt_npz", "corrupt_json", "missing_static"):
        shutil.copytree(DEFAULT_MODEL_DIR, models / name)
    (models / "missing_npz" / "dynamic.npz").unlink()
    (models / "corrupt_npz" / "dynamic.npz").write_bytes(b"PK\x03\x04 not really a zip archive")
    (models / "corrupt_json" / "model.json").write_text('{"format": "handover-console/model", ')
    (models / "missing_static" / "static_training.csv").unlink()
    (models / ".my_model-20990101-000000.tmp123").mkdir()  # a save in progress: hidden

    entries = store.entries()
    assert entries[0].is_default and sum(e.is_default for e in entries) == 1
    by_folder = {e.path.name: e for e in entries[1:]}
    assert set(by_folder) == {first.path.name, second.path.name, "missing_npz", "corrupt_npz", "corrupt_json", "missing_static"}
    assert by_folder[first.path.name].error is None and by_folder[second.path.name].error is None
    for name, needle in (
        ("missing_npz", "dynamic.npz: missing"),
        ("corrupt_npz", "dynamic.npz"),
        ("corrupt_json", "model.json"),
        ("missing_static", "static"),
    ):
        error = by_folder[name].error
        assert error is not None and needle in error and "\n" not in error, error

    with pytest.raises(ValueError, match="default"):
        store.delete(entries[0])
    store.delete(by_folder["corrupt_npz"])
    assert "corrupt_npz" not in {e.path.name for e in store.entries()}
    assert DEFAULT_MODEL_DIR.is_dir() and load_model(DEFAULT_MODEL_DIR).name == default.name
    with pytest.raises(ValueError, match="default"):
        ModelStore(tmp_path).delete(default)


# --------------------------------------------------------------------------- training job


def test_training_job_trains_evaluates_and_saves(tmp_path: Path, demo_paths: list[Path]) -> None:
    store = ModelStore(tmp_path / "models")
    current = load_model(DEFAULT_MODEL_DIR)
    job = TrainingJob(demo_paths[:6], "six demos", store, current, current_sources=[demo_paths[0].parent])
    assert job.progress == 0.0 and not job.done
    seen: list[float] = []
    job.start()
    while not job.wait(0.05):
        seen.append(job.progress)
        assert isinstance(job.stage, str)
    assert job.error is None, job.error
    assert job.progress == 1.0 and job.stage == "done"
    assert seen == sorted(seen)  # never moves back
    result = job.result
    assert result is not None and result.n_recordings == 6 and result.fractions == EVAL_FRACTIONS
    assert result.current_in_sample == 6  # the shipped model was trained on these: retrained without each
    assert [r.estimate for r in result.new_rows] == ["integrated", "dynamic", "static"]
    for row in (*result.new_rows, *result.current_rows):
        assert len(row.median_error_m) == 3 and all(np.isfinite(row.median_error_m)) and row.n_recordings > 0, row
        assert all(0.0 <= v < 1.0 for v in row.median_error_m)  # metres: a handover is within reach
    assert result.new_rows[0].model == "new: six_demos" and result.current_rows[0].model == f"current: {current.name}"
    assert result.new_errors.errors["integrated"].shape == (6, 3) and result.n_scored == 6 and not result.not_scored
    table = result.table()
    assert "| new: six_demos | integrated |" in table and f"| current: {current.name} | integrated |" in table
    assert "Both models scored the same way: leave-one-out over the same 6 recordings" in table
    # Scored on recordings it was not trained on, the current model is no longer three times better.
    new, cur = result.new_rows[0].median_error_m[0], result.current_rows[0].median_error_m[0]
    assert 0.33 < cur / new < 3.0, (new, cur)

    entries = store.entries()
    assert [e.path for e in entries[1:]] == [result.entry.path]
    saved = store.load(result.entry)
    assert saved.name == "six_demos" and saved.info["trained_in"] == "console"
    assert saved.info["evaluation"]["median_error_m"]["integrated"] == pytest.approx(result.new_rows[0].median_error_m, abs=1e-5)  # type: ignore[index]


def test_training_job_over_a_broken_csv_fails_with_one_line_naming_the_file(tmp_path: Path, demo_paths: list[Path]) -> None:
    folder = tmp_path / "recordings"
    folder.mkdir()
    for p in demo_paths[:3]:
        shutil.copy(p, folder / p.name)
    (folder / "zz_broken.csv").write_text("t,right_hand_x,right_hand_y,right_hand_z\n0,1,2,3\n1,1,2,\n2,x,2,3\n")
    store = ModelStore(tmp_path / "models")
    job = TrainingJob(list_recordings(folder), "broken", store, None).start()
    assert job.wait(60)
    assert job.result is None and job.progress < 1.0
    assert job.error is not None and "zz_broken.csv" in job.error and "line 4" in job.error and "\n" not in job.error
    assert job.stage.startswith("failed")
    assert len(store.entries()) == 1 and not (tmp_path / "models").exists()


def test_training_job_cancel_and_too_few_reaches(tmp_path: Path, demo_paths: list[Path]) -> None:
    store = ModelStore(tmp_path / "models")
    job = TrainingJob(demo_paths[:6], "cancelled", store, None)
    job.cancel()
    job.start()
    assert job.wait(30) and job.error == "cancelled" and job.result is None
    job = TrainingJob(demo_paths[:1], "one", store, None).start()
    assert job.wait(30) and job.error is not None and "at least 2" in job.error
    job = TrainingJob([tmp_path / "nope.csv"], "missing", store, None).start()
    assert job.wait(30) and job.error is not None and "nope.csv" in job.error
    assert len(store.entries()) == 1
    started = time.perf_counter()
    assert TrainingJob([], "none", store, None).start().wait(5)
    assert time.perf_counter() - started < 5


def test_recorder_writes_in_the_background_and_numbers_takes(tmp_path: Path) -> None:
    """Stopping hands the write to a writer thread; the next take never collides with it."""
    recorder = DemonstrationRecorder(tmp_path, SENSOR_POSE)
    saved: list[tuple[str | None, str | None]] = []
    names = []
    for k in range(3):
        names.append(recorder.start())
        for i in range(20):
            recorder.add(Frame(0.03 * i, {"right_hand": np.array([0.01 * i, 0.0, 1.0 + k])}), np.zeros(7))
        assert recorder.stop_in_background(lambda s, err: saved.append((s.name if s else None, err))) == names[-1]
    assert names == ["take", "take-2", "take-3"]
    assert recorder.wait_saved(10)
    assert sorted(saved) == [("take", None), ("take-2", None), ("take-3", None)]
    for k, name in enumerate(names):
        rec = read_recording(tmp_path / f"{name}.csv")
        assert rec.n_rows == 20 and np.allclose(rec.joints["right_hand"][:, 2], 1.0 + k)
    recorder.start()
    with pytest.raises(ValueError, match="no frames"):
        recorder.stop_in_background()
