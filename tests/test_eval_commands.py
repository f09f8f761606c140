"""`handover eval accuracy|generalization|response` and `handover bench` on small inputs (not the timings)."""

from __future__ import annotations

import csv
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import DEMOS, REPO

from console.cli import main
from estimators.experiments.accuracy import ESTIMATES, SHOWN, AccuracyResult
from estimators.experiments.bench import STAGES, bench_recordings, compare_with_movement_primitives
from estimators.experiments.bench_shipped import per_frame_minimum
from estimators.experiments.generalization import giver_start_position, moved_along_robot_line
from estimators.geometry.frames import recording_in_robot_frame
from estimators.io.recordings import read_recording
from estimators.learning.training import train_model

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "console.cli", *args], capture_output=True, text=True, cwd=REPO)


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def small_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Four shipped demonstrations (two goal locations)."""
    folder = tmp_path_factory.mktemp("recordings")
    for name in ("demo_01", "demo_02", "demo_06", "demo_07"):
        shutil.copy(DEMOS / f"{name}.csv", folder / f"{name}.csv")
    return folder


@pytest.mark.parametrize("args", [("eval", "accuracy"), ("eval", "generalization"), ("eval", "response"), ("bench",)])
def test_each_new_subcommand_has_help(args: tuple[str, ...]) -> None:
    out = _run(*args, "--help")
    assert out.returncode == 0 and "usage: handover " + " ".join(args) in out.stdout and "--out" in out.stdout


def test_eval_lists_its_experiments() -> None:
    out = _run("eval", "--help")
    assert out.returncode == 0
    for name in ("accuracy", "generalization", "response"):
        assert name in out.stdout


def test_eval_accuracy_writes_csv_markdown_png_deterministically(
    small_folder: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    outs = [tmp_path / "a", tmp_path / "b"]
    for out in outs:
        assert main(["eval", "accuracy", str(small_folder), "--out", str(out), "--synthetic-static", "10", "--seed", "3"]) == 0
    assert "integrated vs baseline at 10%" in capsys.readouterr().out
    names = ("accuracy.csv", "accuracy_per_recording.csv", "accuracy.md", "accuracy.png")
    for name in names:
        assert (outs[0] / name).read_bytes() == (outs[1] / name).read_bytes(), name
    rows = _rows(outs[0] / "accuracy.csv")
    assert list(rows[0]) == ["estimate", "fraction_observed", "median_m", "q25_m", "q75_m", "n"]
    assert [r["estimate"] for r in rows[::9]] == list(ESTIMATES) and len(rows) == 9 * len(ESTIMATES)
    for r in rows:
        assert float(r["q25_m"]) <= float(r["median_m"]) <= float(r["q75_m"]) and int(r["n"]) <= 4
    per_recording = _rows(outs[0] / "accuracy_per_recording.csv")
    assert len(per_recording) == 4 * 9 and {r["recording"] for r in per_recording} == {"demo_01", "demo_02", "demo_06", "demo_07"}
    md = (outs[0] / "accuracy.md").read_text()
    assert "| baseline (ProMP, robot frame) |" in md and "| mean OTP of the training set |" in md and "90%" in md
    assert (outs[0] / "accuracy.png").read_bytes()[:8] == PNG_MAGIC


def test_eval_accuracy_clean_runs_the_engine_as_the_console_does_and_says_so(small_folder: Path, tmp_path: Path) -> None:
    common = ["eval", "accuracy", str(small_folder), "--synthetic-static", "10", "--fractions", "0.3,0.6,0.9"]
    assert main([*common, "--out", str(tmp_path / "raw")]) == 0
    assert main([*common, "--out", str(tmp_path / "clean"), "--clean"]) == 0
    assert "through the console's skeleton cleaner (--clean)" in (tmp_path / "clean" / "accuracy.md").read_text()
    assert "skeleton cleaner" not in (tmp_path / "raw" / "accuracy.md").read_text()
    raw, clean = (_rows(tmp_path / d / "accuracy_per_recording.csv") for d in ("raw", "clean"))
    assert [r["hand_m"] for r in clean] == [r["hand_m"] for r in raw]  # the baselines read the recorded hand
    assert [r["matched_m"] for r in clean] != [r["matched_m"] for r in raw]  # the engine read smoothed rows


def test_an_estimate_a_protocol_does_not_define_reads_as_a_dash_not_nan() -> None:
    """The Kinect study's shipped model has no training-set mean OTP: its row shows "—", never "nan"."""
    errors = {e: np.full((3, 2), 0.1234) for e in ESTIMATES}
    errors["mean_otp"] = np.full((3, 2), np.nan)
    table = AccuracyResult(("a", "b", "c"), (0.1, 0.9), errors).headline_table()
    assert "nan" not in table
    assert "| mean OTP of the training set | — | — |" in table
    assert table.count("| 0.123 | 0.123 |") == len(SHOWN) - 1


def test_eval_generalization_moves_the_giver_and_reports_a_b_c(small_folder: Path, tmp_path: Path) -> None:
    out = tmp_path / "g"
    args = [
        "eval",
        "generalization",
        str(small_folder),
        "--out",
        str(out),
        "--synthetic-static",
        "10",
        "--angles=-40,0,30",
        "--distances=0,0.2",
    ]
    assert main(args) == 0
    rows = _rows(out / "generalization.csv")
    mean_rows = {
        (r["position"], r["model_frame"], r["estimate"]): float(r["median_m"])
        for r in rows
        if r["fraction_observed"] == "mean" and r["position"]
    }
    assert {k[0] for k in mean_rows} == {"A", "B", "C"}
    # The giver frame travels with the giver; the robot-frame baseline does not.
    for pos in ("A", "C"):
        assert abs(mean_rows[(pos, "giver", "integrated")] - mean_rows[("B", "giver", "integrated")]) <= 0.03
        assert mean_rows[(pos, "robot", "dynamic")] > mean_rows[("B", "robot", "dynamic")] + 0.1
    offsets = {float(r["offset_m"]) for r in rows}
    assert offsets == {0.0, 0.2}
    md = (out / "generalization.md").read_text()
    assert "| A (-40°)" in md and "| C (+30°)" in md and "Distance sweep" in md
    assert (out / "generalization.png").read_bytes()[:8] == PNG_MAGIC


def test_moved_along_robot_line_is_a_rigid_radial_shift() -> None:
    rec = read_recording(DEMOS / "demo_03.csv")
    moved = moved_along_robot_line(rec, 0.25)
    before, after = recording_in_robot_frame(rec)["right_hand"], recording_in_robot_frame(moved)["right_hand"]
    shift = after - before
    ok = np.all(np.isfinite(shift), axis=1)
    np.testing.assert_allclose(shift[ok], np.broadcast_to(shift[ok][0], shift[ok].shape), atol=1e-12)
    assert shift[ok][0][2] == pytest.approx(0.0, abs=1e-12)
    start, start_moved = giver_start_position(rec), giver_start_position(moved)
    assert np.hypot(*start_moved[:2]) - np.hypot(*start[:2]) == pytest.approx(0.25, abs=1e-9)


def test_eval_response_writes_one_row_per_recording_and_strategy(small_folder: Path, tmp_path: Path) -> None:
    three = tmp_path / "three"
    three.mkdir()
    for path in sorted(small_folder.glob("*.csv"))[:3]:
        shutil.copy(path, three / path.name)
    out = tmp_path / "r"
    assert main(["eval", "response", str(three), "--out", str(out), "--synthetic-static", "10"]) == 0
    rows = _rows(out / "response.csv")
    assert len(rows) == 3 * 3 and {r["strategy"] for r in rows} == {"integrated", "baseline", "oracle"}
    for r in rows:
        assert float(r["response_s"]) > 0.0 and float(r["giver_reach_s"]) > 0.0
    oracle = [float(r["response_s"]) for r in rows if r["strategy"] == "oracle"]
    integrated = [float(r["response_s"]) for r in rows if r["strategy"] == "integrated"]
    assert np.median(oracle) <= np.median(integrated)
    md = (out / "response.md").read_text()
    assert "human receiver" in md and "1.212" in md and "giver's own reach" in md
    assert (out / "response.png").read_bytes()[:8] == PNG_MAGIC


def test_bench_writes_every_stage(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "bench"
    status = main(["bench", "--out", str(out), "--handovers", "2", "--repeats", "1"])
    text = capsys.readouterr().out
    assert status == 0, text
    rows = _rows(out / "bench.csv")
    assert [r["stage"] for r in rows] == list(STAGES)
    step = next(r for r in rows if r["stage"] == "engine step, handover active")
    assert float(step["p50_ms"]) <= float(step["p90_ms"]) <= float(step["p99_ms"]) <= float(step["max_ms"])
    assert "training, 16-channel synthetic" in text and "memory:" in text
    md = (out / "bench.md").read_text()
    assert "Engine latency per stage" in md and "training time" in md
    assert (out / "bench.png").read_bytes()[:8] == PNG_MAGIC
    # The shipped model on the shipped recordings: every active call of the pass, and as many fastest-per-frame values.
    shipped = (out / "bench_shipped.md").read_text()
    for name, n in (("shipped demonstrations (`demonstrations`, 25 recordings)", 25), ("shipped Kinect study streams", 7)):
        assert name in shipped and f"shipped model on the {name.split(' (')[0]} ({n} recordings):" in text
    counts = [int(c) for c in re.findall(r"ms \((\d+) calls\)", shipped)]
    assert len(counts) == 4 and counts[0] == counts[1] > 100 and counts[2] == counts[3] > 1000
    verdicts = re.findall(
        r"\| target p50 <= 0.5 ms, p99 <= 2 ms \| every pass (met|NOT met); fastest per frame (met|NOT met) \|", shipped
    )
    assert len(verdicts) == 2


def test_per_frame_minimum_takes_each_frames_fastest_pass() -> None:
    # passes in order: pass 1 (3, 1, 2), pass 2 (1, 5, 0.5)
    assert per_frame_minimum(np.array([3.0, 1.0, 2.0, 1.0, 5.0, 0.5]), 2).tolist() == [1.0, 1.0, 0.5]
    with pytest.raises(ValueError, match="samples_ms: expected 2 passes of equal length, got 5 samples"):
        per_frame_minimum(np.arange(5.0), 2)


def test_bench_trains_on_a_folder_of_real_recordings(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "bench"
    status = main(["bench", "--out", str(out), "--handovers", "1", "--repeats", "1", "--train-on", str(DEMOS)])
    text = capsys.readouterr().out
    assert status == 0, text
    assert f"model trained on {DEMOS} (25 recordings):" in text
    md = (out / "bench_trained_on.md").read_text()
    assert "| recordings read | 25 in " in md and "(`train_model`, 22 reaches)" in md
    active = re.search(
        r"engine step, handover active, p50 / p90 / p99 / max \| ([\d.]+) / ([\d.]+) / ([\d.]+) / ([\d.]+) ms \((\d+) frames", md
    )
    assert active is not None and int(active.group(5)) > 100
    p50, p90, p99, worst = (float(active.group(k)) for k in range(1, 5))
    assert 0 < p50 <= p90 <= p99 <= worst
    assert ("active step target: p50 <= 1 ms, p99 <= 3 ms | met" in md) == (p50 <= 1.0 and p99 <= 3.0)
    assert main(["bench", "--out", str(out), "--train-on", str(tmp_path / "nothing")]) == 2
    assert f"{tmp_path / 'nothing'}: no such folder (--train-on)" in capsys.readouterr().err


def test_conditioning_agrees_with_movement_primitives() -> None:
    """Same prior (16 channels), same partial observation: the predictions agree within 1e-6."""
    pytest.importorskip("movement_primitives.promp")
    model = train_model(bench_recordings(8, seed=5, positions=("B",)), synthetic_static_rows=0)
    dynamic = model.dynamic
    assert dynamic.n_dims == 16
    hand = [i for i, c in enumerate(dynamic.channels) if c.startswith("hand_")]
    result = compare_with_movement_primitives(dynamic.promp, hand, dynamic.robot_dims, seed=2, repeats=2)
    assert set(result.max_abs_diff) == {"otp_mean", "otp_cov", "robot_path", "weight_mean"}
    for name, diff in result.max_abs_diff.items():
        assert diff <= 1e-6, name
    assert result.agree


def test_phase_warm_start_agrees_with_the_full_search_along_a_reach() -> None:
    """The engine's warm start (`near`) changes the cost of the phase search, not its answer (single-peaked case)."""
    from estimators.learning.demonstrations import demonstration_from_recording
    from estimators.otp.dynamic_otp import path_length
    from estimators.promp.phase import estimate_phase
    from estimators.synthetic.synthetic_giver import synthesize_dataset

    model = train_model(synthesize_dataset(10, seed=4, positions=("B",)), synthetic_static_rows=0).dynamic
    demo = demonstration_from_recording(synthesize_dataset(1, seed=8)[0])
    assert demo is not None
    progress = path_length(demo.hand_giver)
    near = None
    for m in range(3, progress.size + 1):
        values = np.full((m, model.n_dims), np.nan)
        values[:, :3] = demo.hand_giver[:m]
        full = estimate_phase(model.promp, progress[:m], values, model._grid, model._log_prior)
        warm = estimate_phase(model.promp, progress[:m], values, model._grid, model._log_prior, near=near)
        assert warm == full
        near = warm.duration


def test_bad_input_is_one_line(small_folder: Path, tmp_path: Path) -> None:
    out = _run("eval", "accuracy", str(tmp_path / "missing"), "--out", str(tmp_path / "o"))
    assert out.returncode == 2 and "not a folder of recordings" in out.stderr and out.stderr.count("\n") == 1
    two = tmp_path / "two"
    two.mkdir()
    for path in sorted(small_folder.glob("*.csv"))[:2]:
        shutil.copy(path, two / path.name)
    out = _run("eval", "response", str(two), "--out", str(tmp_path / "o"))
    assert out.returncode == 2 and "leave-one-out needs at least 3" in out.stderr and out.stderr.count("\n") == 1
    out = _run("eval", "generalization", str(small_folder), "--out", str(tmp_path / "o"), "--angles=500")
    assert out.returncode == 2 and "angles: expected degrees" in out.stderr and out.stderr.count("\n") == 1
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    out = _run("eval", "accuracy", str(small_folder), "--out", str(a_file))
    assert out.returncode == 2 and "is not a folder" in out.stderr and out.stderr.count("\n") == 1
    out = _run("bench", "--out", str(tmp_path / "b"), "--repeats", "0")
    assert out.returncode == 2 and "--repeats" in out.stderr and out.stderr.count("\n") == 1
