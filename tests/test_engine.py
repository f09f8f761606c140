"""The engine end to end on the real demonstrations: train, predict, leave-one-out accuracy."""

from __future__ import annotations

import csv
import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import DEMOS, KINECT_STUDY

from console.cli import main
from estimators.engine import Engine
from estimators.evaluation.scoring import FRACTIONS, LooResult, leave_one_out, leave_one_out_variants, rotated_about_robot
from estimators.geometry.frames import Frame, frames_of
from estimators.io.model_folder import DEFAULT_MODEL_DIR, ModelFolderError, load_model, save_model
from estimators.io.recordings import read_recording, read_recordings
from estimators.learning.training import train_model
from estimators.otp.integrated_otp import blend_weight
from estimators.predict import GATE_COLUMNS, OUTPUT_COLUMNS
from estimators.synthetic.synthetic_giver import synthesize_dataset


@pytest.fixture(scope="module")
def demos() -> list:
    return read_recordings(DEMOS)


@pytest.fixture(scope="module")
def model(demos: list):
    return train_model(demos, synthetic_static_rows=40)


@pytest.fixture(scope="module")
def loo(demos: list) -> LooResult:
    return leave_one_out(demos, synthetic_static_rows=40)


def test_blend_weight() -> None:
    assert blend_weight(0.0) == 0.0 and blend_weight(1.0) == 1.0
    assert blend_weight(0.5) == pytest.approx(0.875)
    assert blend_weight(-1.0) == 0.0 and blend_weight(2.0) == 1.0


def test_model_folder_round_trip(model, tmp_path: Path) -> None:
    folder = save_model(model, tmp_path / "m")
    assert sorted(p.name for p in folder.iterdir()) == [
        "dynamic.npz",
        "model.json",
        "static_settings.json",
        "static_training.csv",
        "static_trees.npz",
    ]
    back = load_model(folder)
    rec = read_recording(DEMOS / "demo_03.csv")
    engine_a, engine_b = Engine(model), Engine(back)
    a = [engine_a.step(f) for f in frames_of(rec)]
    b = [engine_b.step(f) for f in frames_of(rec)]
    for x, y in zip(a, b):
        assert x.state == y.state
        if x.integrated_otp is not None:
            np.testing.assert_allclose(x.integrated_otp, y.integrated_otp, atol=1e-9)


def test_a_model_folder_without_robot_frame_paths_loads_with_the_giver_frame_alone(model, tmp_path: Path) -> None:
    """Folders written before the robot-frame paths were kept: the mixture has one component per reach."""
    folder = save_model(model, tmp_path / "m")
    with np.load(folder / "dynamic.npz", allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    assert arrays["reach_paths_robot"].shape == arrays["reach_paths"].shape
    del arrays["reach_paths_robot"]
    np.savez(folder / "dynamic.npz", **arrays)
    old = load_model(folder)
    assert old.dynamic.library is not None and old.dynamic.library.robot_paths is None
    sizes = {}
    for name, m in (("old", old), ("new", model)):
        engine, shapes = Engine(m), set()
        for f in frames_of(read_recording(DEMOS / "demo_03.csv")):
            e = engine.step(f)
            if e is not None and e.state.name == "ACTIVE":
                assert np.all(np.isfinite(e.integrated_otp))
                shapes.add(engine._handover.match.last.weights.shape)
        sizes[name] = shapes
    n = old.dynamic.library.size
    assert sizes == {"old": {(n,)}, "new": {(2 * n,)}}


def test_a_model_json_whose_intent_is_not_an_object_is_refused_in_one_line(model, tmp_path: Path) -> None:
    folder = save_model(model, tmp_path / "m")
    meta = json.loads((folder / "model.json").read_text())
    meta["intent"] = [1.5, 0.3]
    (folder / "model.json").write_text(json.dumps(meta))
    with pytest.raises(ModelFolderError, match=r"model\.json: field 'intent': expected an object of intent settings, got list"):
        load_model(folder)


def test_model_folder_errors_name_the_file(model, tmp_path: Path) -> None:
    folder = save_model(model, tmp_path / "m")
    (folder / "dynamic.npz").write_bytes(b"not a zip")
    with pytest.raises(ModelFolderError, match=r"dynamic.npz: not a readable NPZ archive"):
        load_model(folder)
    folder = save_model(model, tmp_path / "m")
    (folder / "model.json").unlink()
    with pytest.raises(ModelFolderError, match=r"model.json: missing"):
        load_model(folder)


def test_engine_is_deterministic_and_finite(model) -> None:
    rec = read_recording(DEMOS / "demo_01.csv")
    runs = []
    for _ in range(2):
        engine = Engine(model)
        runs.append([engine.step(f) for f in frames_of(rec)])
    # The reach starts once (row 292); the hand then rests at the end and moves on 10 cm along
    # the reach, which is a reach of its own (`IntentDetector`: carrying on after a rest).
    starts = [[k for k, e in enumerate(run) if e.started] for run in runs]
    assert starts[0] == starts[1] and starts[0][0] == 292 and len(starts[0]) == 2
    for a, b in zip(*runs):
        for name in ("static_otp", "dynamic_otp", "integrated_otp"):
            va, vb = getattr(a, name), getattr(b, name)
            assert (va is None) == (vb is None)
            if va is not None:
                assert np.all(np.isfinite(va))
                np.testing.assert_array_equal(va, vb)


def test_engine_survives_glitches(model) -> None:
    """NaN, inf, 1e9 and vanished joints never make an estimate non-finite."""
    rec = read_recording(DEMOS / "demo_01.csv")
    engine = Engine(model)
    rng = np.random.default_rng(0)
    for i, f in enumerate(frames_of(rec)):
        joints = dict(f.joints)
        r = rng.random()
        if r < 0.05:
            joints["right_hand"] = np.array([np.nan, 0.0, 1.0])
        elif r < 0.08:
            joints["right_hand"] = np.array([1e9, np.inf, -1e9])
        elif r < 0.1:
            joints = {}
        e = engine.step(Frame(f.t if i % 50 else math.nan, joints, {}, "robot"))
        for v in (e.static_otp, e.dynamic_otp, e.integrated_otp):
            assert v is None or np.all(np.isfinite(v))


def test_a_joint_reported_at_the_trackers_origin_is_lost_not_a_position(model) -> None:
    """OpenNI reports a lost joint as exactly (0, 0, 0); ipromps has 482 such hand samples."""
    from estimators.geometry.frames import recording_in_robot_frame, tracked_or_nan
    from tests.shared_data import shared

    assert np.all(np.isnan(tracked_or_nan(np.zeros(3))))
    rows = tracked_or_nan(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.2], [0.5, 0.1, 0.3]]))
    assert np.all(np.isnan(rows[0])) and rows[1:].tolist() == [[0.0, 0.0, 0.2], [0.5, 0.1, 0.3]]
    # Sensor-frame frames: the placeholder is lost before the sensor pose moves it elsewhere.
    assert np.all(np.isnan(Frame(0.0, {"right_hand": np.zeros(3)}).in_robot_frame(model.sensor_pose).joints["right_hand"]))
    rec = read_recording(shared("ipromps") / "20171128_pincer_2017-11-28-10-17-37.csv")
    raw = rec.joints["left_hand"]
    zero = np.flatnonzero(~raw.any(axis=1))
    assert zero.size >= 3  # rows 131, 145, 149, ... of this recording
    hand = recording_in_robot_frame(rec)["left_hand"]
    assert np.all(np.isnan(hand[zero])) and np.all(np.isfinite(np.delete(hand, zero, axis=0)))
    engine = Engine(model)
    for f in frames_of(rec):
        e = engine.step(f)
        assert e.hand_position is None or np.linalg.norm(e.hand_position) > 0.3  # never the robot's base


def _median(loo: LooResult, kind: str, f: float) -> float:
    return float(loo.median(kind)[FRACTIONS.index(f)])


def test_dynamic_and_integrated_beat_the_current_hand_up_to_60_percent(loo: LooResult) -> None:
    for f in FRACTIONS[:6]:
        hand = _median(loo, "hand", f)
        assert _median(loo, "dynamic", f) < hand
        assert _median(loo, "integrated", f) < hand


def test_integrated_is_never_worse_than_its_static_part_or_the_evidence(loo: LooResult) -> None:
    # Issue 13: never more than 0.01 m above its own static part, below the hand up to 60 %,
    # never more than 0.01 m above it later. (The matched dynamic part is the mixture's mode, a
    # bet on one goal: its median can be below the integrated OTP, which hedges between goals.)
    for f in FRACTIONS:
        assert _median(loo, "integrated", f) <= _median(loo, "static", f) + 0.01
        assert _median(loo, "integrated", f) <= _median(loo, "hand", f) + (0.0 if f <= 0.6 else 0.01)


def test_accuracy_on_the_shared_demonstrations_is_pinned(loo: LooResult) -> None:
    """Regression pins at the measured accuracy (see the closing note of issue 3 for the table)."""
    assert _median(loo, "integrated", 0.1) <= 0.22
    assert _median(loo, "integrated", 0.5) <= 0.19
    assert _median(loo, "integrated", 0.8) <= 0.17


ROTATIONS = (-60, -30, 30, 60)


def _rotations() -> dict[str, object]:
    out: dict[str, object] = {"0": None}
    out.update({str(d): (lambda r, d=d: rotated_about_robot(r, d)) for d in ROTATIONS})
    return out


def test_giver_frame_generalises_to_other_positions(demos: list) -> None:
    """Rotating the held-out giver about the robot by +-30/60 degrees barely changes the error.

    Experiment 2's measure: per reach the mean error over the reach, its median over reaches
    (at one share alone the 22 scored reaches' errors split into two groups, 0.05 m apart, and
    the median jumps between them). The same models learned in the robot frame (the thesis'
    baseline) lose much more.
    """
    shares = (0.1, 0.3, 0.45, 0.6, 0.9)
    giver = leave_one_out_variants(demos, _rotations(), fractions=shares, synthetic_static_rows=40)  # type: ignore[arg-type]
    robot = leave_one_out_variants(demos, _rotations(), fractions=shares, synthetic_static_rows=40, frame_mode="robot")  # type: ignore[arg-type]

    def over_the_reach(result: LooResult, kind: str) -> float:
        return float(np.nanmedian(np.nanmean(result.errors[kind], axis=1)))

    base = over_the_reach(giver["0"], "integrated")
    for deg in ROTATIONS:
        assert abs(over_the_reach(giver[str(deg)], "integrated") - base) <= 0.03
    for deg in (-60, 60):
        assert over_the_reach(robot[str(deg)], "dynamic") > over_the_reach(robot["0"], "dynamic") + 0.2


def test_static_helps_early_on_the_simulated_giver() -> None:
    """Synthetic givers (body features predict the OTP, as in the thesis' study): integrated beats dynamic at 10-30%."""
    recs = synthesize_dataset(25, seed=11)
    result = leave_one_out(recs, fractions=(0.1, 0.2, 0.3), synthetic_static_rows=150)
    assert np.all(result.median("integrated") < result.median("dynamic"))


def test_predict_command_writes_the_contract_columns(tmp_path: Path) -> None:
    out = tmp_path / "p.csv"
    assert main(["predict", str(DEMOS / "demo_02.csv"), "--out", str(out)]) == 0
    rows = list(csv.reader(out.open()))
    assert rows[0] == ["sample", *OUTPUT_COLUMNS]
    assert len(rows) - 1 == read_recording(DEMOS / "demo_02.csv").n_rows
    active = [r for r in rows[1:] if r[1] == "1"]
    assert active and all(r[7] != "" for r in active)  # dynamic defined while active
    idle = rows[1]
    assert idle[1] == "0" and idle[7] == "" and idle[4] != ""  # static defined, dynamic empty
    sensor = tmp_path / "s.csv"
    assert main(["predict", str(DEMOS / "demo_02.csv"), "--frame", "sensor", "--out", str(sensor)]) == 0
    s_rows = list(csv.reader(sensor.open()))
    assert s_rows[1][4] != rows[1][4]
    # --clean: the rows as the console reads a live tracker; until the cleaner confirms the body, nothing.
    clean = tmp_path / "c.csv"
    assert main(["predict", str(DEMOS / "demo_02.csv"), "--clean", "--out", str(clean)]) == 0
    c_rows = list(csv.reader(clean.open()))
    assert len(c_rows) == len(rows) and c_rows[1][4] == "" and c_rows[-1][4] != ""
    assert [r[10:13] for r in c_rows[1:]] != [r[10:13] for r in rows[1:]]


def test_predict_writes_the_gates_columns_after_the_contract_ones_when_asked(tmp_path: Path) -> None:
    plain, gated = tmp_path / "p.csv", tmp_path / "g.csv"
    stream = str(KINECT_STUDY / "subject01_collaborative.csv")
    assert main(["predict", stream, "--out", str(plain)]) == 0
    assert main(["predict", stream, "--gate-columns", "--out", str(gated)]) == 0
    rows, g_rows = list(csv.reader(plain.open())), list(csv.reader(gated.open()))
    n = 1 + len(OUTPUT_COLUMNS)
    assert g_rows[0] == ["t", *OUTPUT_COLUMNS, *GATE_COLUMNS]
    assert [r[:n] for r in g_rows] == rows  # the contract's columns are the same, cell for cell
    weighed = [r for r in g_rows[1:] if r[n] != ""]
    assert len(weighed) > 500 and all(r[1] == "1" for r in weighed)
    assert all(all(c == "" for c in r[n:]) for r in g_rows[1:] if r[1] == "0")
    for r in weighed:
        shares, points = np.array(r[n : n + 3], dtype=float), np.array(r[n + 4 :], dtype=float).reshape(3, 3)
        assert shares.sum() == pytest.approx(1.0, abs=1e-12) and float(r[n + 3]) > 0.0
        # The three hypotheses at their shares are the integrated OTP written on the row.
        assert np.allclose(shares @ points, np.array(r[10:13], dtype=float), atol=1e-9)


def test_predict_is_faster_than_real_time_on_the_kinect_stream(tmp_path: Path) -> None:
    rec = read_recording(KINECT_STUDY / "subject01_collaborative.csv")
    model = load_model(DEFAULT_MODEL_DIR)
    engine = Engine(model)
    start = time.perf_counter()
    estimates = [engine.step(f) for f in frames_of(rec)]
    seconds = time.perf_counter() - start
    assert seconds < rec.times[-1] - rec.times[0]
    assert len(estimates) == rec.n_rows


def test_left_arm_and_left_hand_recordings_train_and_predict(tmp_path: Path) -> None:
    """Any recording in the format: left-arm joints train a left-arm model; a left-handed giver is followed."""
    from dataclasses import replace

    from estimators.io.recordings import write_recording

    folder = tmp_path / "left"
    for path in sorted(DEMOS.glob("demo_0*.csv")):
        rec = read_recording(path)
        joints = {"left_hand": rec.joints["right_hand"]}
        arm = {k.replace("right_", "left_"): v for k, v in rec.arm_joints.items()}
        write_recording(replace(rec, joints=joints, arm_joints=arm), folder / path.name)
    assert main(["train", str(folder), "--out", str(tmp_path / "m"), "--synthetic-static", "20"]) == 0
    model = load_model(tmp_path / "m")
    assert model.dynamic.arm == "left" and model.dynamic.channels[-1] == "left_w2"
    out = tmp_path / "p.csv"
    assert main(["predict", str(folder / "demo_01.csv"), "--models", str(tmp_path / "m"), "--out", str(out)]) == 0
    rows = list(csv.reader(out.open()))
    assert any(r[1] == "1" for r in rows[1:])
    engine = Engine(model)
    hands = {e.hand for e in (engine.step(f) for f in frames_of(read_recording(folder / "demo_01.csv"))) if e.active}
    assert hands == {"left"}


# ---------------------------------------------------------------------- issue 14 regressions
def test_a_hand_lost_past_the_timeout_ends_the_handover_and_the_engine_recovers() -> None:
    """Lost for > 6 s mid-reach: ended through the detector, and a hand seen again withdraws it."""
    from estimators.otp.intent import HandoverState

    model = load_model()
    frames = list(frames_of(read_recording(DEMOS / "demo_01.csv")))
    engine = Engine(model)
    start = next(i for i, f in enumerate(frames) if engine.step(f).started)
    rest = frames[0]  # the hand where it rested before the reach
    k = start + 1
    while np.linalg.norm(frames[k].joints["right_hand"] - rest.joints["right_hand"]) < 0.2:  # well into the reach
        assert engine.step(frames[k]).state is HandoverState.ACTIVE
        k += 1
    e = engine.step(frames[k])
    assert e.state is HandoverState.ACTIVE and e.phase < 0.7, (e.state, e.phase)
    t = frames[k].t
    timeout = model.intent.timeout
    lost = []
    while t < frames[start].t + timeout + 1.0:  # the hand is not tracked for over the timeout
        t += 1 / 30
        lost.append(engine.step(Frame(t, {}, {}, "robot")))
    assert lost[-1].state is HandoverState.ENDED and sum(e.ended for e in lost) == 1
    assert np.linalg.norm(rest.joints["right_hand"] - frames[k].joints["right_hand"]) > model.intent.withdraw_distance
    back = [engine.step(Frame(t + 1 / 30 * (k + 1), rest.joints, rest.points, "robot")) for k in range(60)]
    assert back[-1].state is HandoverState.IDLE and not back[-1].direct_feedback, (back[-1].state, back[-1].direct_feedback)
    # ... and the next reach is detected as a new handover.
    offset = back[-1].t - frames[0].t + 1.0
    again = [engine.step(Frame(f.t + offset, f.joints, f.points, "robot")) for f in frames]
    assert next(k for k, e in enumerate(again) if e.started) == start


def test_static_settings_name_the_frame_of_their_targets(model, tmp_path: Path) -> None:
    """The giver-frame model says its targets are in the giver frame (the shipped one too)."""
    import dataclasses
    import json

    shipped = json.loads((DEFAULT_MODEL_DIR / "static_settings.json").read_text())
    assert load_model().frame_mode == "giver"
    assert shipped["frame"].startswith("targets (otp_x/y/z): giver frame"), shipped["frame"]
    giver = json.loads((save_model(model, tmp_path / "g") / "static_settings.json").read_text())
    assert giver["frame"] == shipped["frame"]
    robot = json.loads(
        (save_model(dataclasses.replace(model, frame_mode="robot"), tmp_path / "r") / "static_settings.json").read_text()
    )
    assert robot["frame"].startswith("targets (otp_x/y/z) and features: robot base"), robot["frame"]


_CRASH_AT_RENAME = """
import os, sys
from estimators.io import model_folder
from estimators.io.model_folder import load_model, save_model
n, folder, fallback = int(sys.argv[1]), sys.argv[2], sys.argv[3] == "1"
model = load_model()
model.name = "new"
if fallback:
    model_folder._exchange = lambda a, b: False  # a file system that cannot exchange two paths
calls = [0]
def crashing(real):
    def call(*args, **kwargs):
        calls[0] += 1
        if calls[0] == n:
            os._exit(9)  # the process dies here, as at a power cut: no clean-up runs
        return real(*args, **kwargs)
    return call
os.rename, os.replace = crashing(os.rename), crashing(os.replace)
save_model(model, folder)
print("finished")
"""


@pytest.mark.parametrize("fallback", [False, True], ids=["exchange", "two-renames"])
def test_a_crash_at_any_rename_of_save_model_leaves_a_complete_model(tmp_path: Path, fallback: bool) -> None:
    """Killed at each rename in turn, the folder still loads: the old model or the new one."""
    import subprocess
    import sys

    from conftest import REPO

    script = tmp_path / "crash.py"
    script.write_text(_CRASH_AT_RENAME)
    folder = tmp_path / "m"
    finished = False
    for n in range(1, 20):
        old = load_model()
        old.name = "old"
        save_model(old, folder)
        run = subprocess.run(
            [sys.executable, str(script), str(n), str(folder), "1" if fallback else "0"],
            capture_output=True,
            text=True,
            cwd=REPO,
            timeout=120,
        )
        assert run.returncode in (0, 9), run.stderr
        assert load_model(folder).name in ("old", "new"), f"crash at rename {n}"
        if run.returncode == 0:
            assert load_model(folder).name == "new" and "finished" in run.stdout
            finished = True
            break
    assert finished and n > 1


def test_frames_queued_in_a_tick_are_observed_then_the_newest_estimated() -> None:
    """The console's backlog path (`Engine.observe`) keeps every handover event and ends near a full step's estimate."""
    shipped = load_model()
    for name in ("demo_01.csv", "demo_14.csv"):
        frames = list(frames_of(read_recording(DEMOS / name), shipped.sensor_pose))
        engine_full, engine_batched = Engine(shipped), Engine(shipped)
        full = [engine_full.step(f) for f in frames]
        batched: list = []
        skipped = 0
        for k, f in enumerate(frames):  # ticks of 4 frames, as 100 Hz input on the 30 Hz console loop
            e = engine_batched.step(f) if k % 4 == 3 or k == len(frames) - 1 else engine_batched.observe(f)
            skipped += e is None
            batched.append(e)
        assert skipped > 0, "mid-handover frames that a newer one follows are not estimated"
        assert [k for k, e in enumerate(full) if e.started] == [k for k, e in enumerate(batched) if e is not None and e.started]
        assert any(e.started for e in full)
        assert sum(e.ended for e in full) == sum(e is not None and e.ended for e in batched)
        # Where both estimated, the handover's integrated OTP agrees to a few centimetres.
        gaps = [
            float(np.linalg.norm(a.integrated_otp - b.integrated_otp))
            for a, b in zip(full, batched)
            if b is not None and a.integrated_otp is not None and b.integrated_otp is not None
        ]
        assert gaps and max(gaps) < 0.05, f"{name}: batched estimates {max(gaps):.3f} m from the full ones"
        assert np.all(np.isfinite(batched[-1].integrated_otp))


def test_a_repeated_row_reuses_the_integration_and_gets_arrays_of_its_own() -> None:
    """Between new tracker samples (demo_01 repeats each over about 17 rows) the engine reuses the
    integrated estimate and its robot-frame images; each row's estimate is what the engine would
    compute afresh, in arrays of its own (changing one changes no later estimate)."""
    import copy

    shipped = load_model()
    frames = list(frames_of(read_recording(DEMOS / "demo_01.csv"), shipped.sensor_pose))
    engine = Engine(shipped)
    reused = compared = 0
    previous = None
    for f in frames:
        ho = engine._handover
        twin, before = None, None if ho is None else ho.integrated
        if ho is not None and before is not None:
            # The same engine with nothing cached: it recomputes the integration and its mapping.
            twin = copy.deepcopy(engine, memo={id(shipped): shipped})
            twin._handover.integrated = twin._handover.mapped = None
        e = engine.step(f)
        if twin is not None:
            t = twin.step(f)
            assert (e.lam, e.phase, e.direct_feedback) == (t.lam, t.phase, t.direct_feedback)
            for name in ("dynamic_otp", "dynamic_cov", "integrated_otp", "integrated_cov", "hand_path"):
                np.testing.assert_array_equal(getattr(e, name), getattr(t, name), err_msg=name)
            compared += 1
            reused += engine._handover is ho and ho.integrated is before
        if previous is not None and previous.integrated_otp is not None and e.integrated_otp is not None:
            assert e.integrated_otp is not previous.integrated_otp and e.integrated_cov is not previous.integrated_cov
            previous.integrated_otp[:] = np.nan  # a consumer scribbling on an old estimate
            previous.integrated_cov[:] = np.nan
        previous = e
    assert compared > 300 and reused > 0.8 * compared, (compared, reused)
    assert np.all(np.isfinite(previous.integrated_otp))


def test_once_the_hand_has_stopped_the_estimate_is_the_hand_with_its_settling_spread() -> None:
    """After the end the estimate is the hand. At rest its covariance is the settling spread as a
    90% ellipsoid (1.5628 * 0.026^2 per axis); a hand still moving at v has about v * STOP_TIME_S
    to go, and the spread says so."""
    from estimators.engine import SETTLE_STD
    from estimators.otp.evidence_gate import STOP_TIME_S

    engine = Engine(load_model())
    frames = list(frames_of(read_recording(DEMOS / "demo_01.csv")))
    fed = [(f, engine.step(f)) for f in frames]
    assert any(e.direct_feedback for _, e in fed), "demo_01's handover ends and its hand is then seen"
    # The hand then held still (sub-millimetre tracker jitter) for a second, then moved sideways at 0.4 m/s.
    last = frames[-1]
    hand0 = last.in_robot_frame(engine.sensor_pose).joints["right_hand"]
    rng = np.random.default_rng(0)
    still, moving = [], []
    for k in range(1, 31):
        p = hand0 + rng.normal(0.0, 0.0003, 3)
        still.append((p, engine.step(Frame(last.t + k / 30, {"right_hand": p}, {}, "robot"))))
    for k in range(1, 7):
        p = hand0 + np.array([0.0, 0.4 * k / 30, 0.0])
        moving.append((p, engine.step(Frame(last.t + 1 + k / 30, {"right_hand": p}, {}, "robot"))))
    for p, e in still[10:] + moving:
        assert e.direct_feedback
        np.testing.assert_allclose(e.integrated_otp, p, atol=1e-12)
    settled = still[-1][1].integrated_cov
    np.testing.assert_allclose(settled, np.eye(3) * 0.00105645, atol=2e-5)
    assert SETTLE_STD == 0.026
    moved = moving[-1][1].integrated_cov
    np.testing.assert_allclose(moved, np.eye(3) * 1.5628 * (SETTLE_STD**2 + (0.4 * STOP_TIME_S) ** 2), rtol=1e-3)


def test_a_given_phase_sets_the_reach_length_instead_of_the_search(model) -> None:
    """`DynamicModel.predict(phase=...)`: total path = progress now / phase, clamped to the trained range."""
    from estimators.learning.demonstrations import demonstration_from_recording
    from estimators.otp.dynamic_otp import HINT_MIN_PHASE, path_length

    demo = demonstration_from_recording(read_recording(DEMOS / "demo_03.csv"), model.sensor_pose)
    assert demo is not None
    half = len(demo.phase) // 2  # the first half of the reach, in the giver frame
    hand, elapsed = demo.hand_giver[:half], demo.phase[:half] * demo.duration
    progress = path_length(hand)
    dyn = model.dynamic
    grid = dyn._grid
    searched = dyn.predict(elapsed, hand, progress=progress)
    hinted = dyn.predict(elapsed, hand, progress=progress, phase=0.4)
    assert progress[-1] > 0.05
    assert hinted.path_total == pytest.approx(progress[-1] / 0.4, rel=1e-12) and grid[0] < hinted.path_total < grid[-1]
    assert hinted.phase == pytest.approx(0.4, rel=1e-12)
    # The conditioning follows the given phase: the predicted path starts at the posterior's mean at phase 0.4.
    np.testing.assert_allclose(hinted.hand_path[0], hinted.posterior.mean_trajectory(np.array([0.4]))[0, :3], atol=1e-12)
    assert not np.allclose(hinted.hand_path, searched.hand_path)
    # Below HINT_MIN_PHASE the hint is ignored (progress / phase is noise there); past the
    # trained range the length is clamped to it.
    low = dyn.predict(elapsed, hand, progress=progress, phase=0.5 * HINT_MIN_PHASE)
    assert low.path_total == searched.path_total and low.phase == searched.phase
    long = dyn.predict(elapsed, hand, progress=progress, phase=1e-3 + HINT_MIN_PHASE)
    assert long.path_total == pytest.approx(min(progress[-1] / (1e-3 + HINT_MIN_PHASE), grid[-1]))
    short = dyn.predict(elapsed, hand, progress=progress, phase=1.0)
    assert short.path_total == max(progress[-1], grid[0]) and 0.0 < short.phase <= 1.0
    # A phase that is not a number (no estimator could read one) searches, as without a hint.
    nan = dyn.predict(elapsed, hand, progress=progress, phase=float("nan"))
    assert nan.path_total == searched.path_total and np.all(np.isfinite(nan.hand_path))


def test_with_the_mixture_the_robot_trajectory_takes_the_mixtures_phase() -> None:
    """The shipped (matched) model: in every active frame past HINT_MIN_PHASE the ProMP's phase is the mixture's."""
    from estimators.otp.dynamic_otp import HINT_MIN_PHASE

    shipped = load_model()
    checked = 0
    for name in ("demo_01.csv", "demo_14.csv"):
        engine = Engine(shipped)
        for f in frames_of(read_recording(DEMOS / name), shipped.sensor_pose):
            e = engine.step(f)
            ho = engine._handover
            if e.active and ho is not None and ho.match is not None and ho.match.last is not None:
                mixture = ho.match.last.phase
                if mixture >= HINT_MIN_PHASE and ho.samples.progress[-1] > 0.01:
                    assert ho.last_dynamic.phase == pytest.approx(min(mixture, 1.0), abs=1e-9) or ho.last_dynamic.path_total in (
                        pytest.approx(shipped.dynamic._grid[0]),
                        pytest.approx(shipped.dynamic._grid[-1]),
                    )
                    checked += 1
    assert checked > 20
