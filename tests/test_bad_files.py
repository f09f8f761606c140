"""Bad files reach the operator as one line naming the file, never as a traceback."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import DEMOS, REPO

from estimators.io.model_folder import DEFAULT_MODEL_DIR
from estimators.io.recordings import MAX_RECORDING_BYTES


def _console(*args: str, env_home: Path) -> subprocess.CompletedProcess[str]:
    env = {"PATH": "/usr/bin:/bin", "HOME": str(env_home), "OPENBLAS_NUM_THREADS": "1"}
    return subprocess.run(
        [sys.executable, "-m", "console.cli", "console", "--port", "0", *args],
        capture_output=True,
        text=True,
        cwd=REPO,
        env=env,
        timeout=120,
    )


def _assert_one_line(out: subprocess.CompletedProcess[str], *needles: str) -> None:
    assert out.returncode == 2, out.stderr
    assert "Traceback" not in out.stderr and out.stderr.count("\n") == 1, out.stderr
    for needle in needles:
        assert needle in out.stderr, out.stderr


def _bad_recordings(folder: Path) -> dict[str, Path]:
    text = (DEMOS / "demo_01.csv").read_text()
    files = {
        "truncated": text[: len(text) // 2 - 3],  # cut in the middle of a row
        "wrong_columns": "time,hand\n0,1\n",
        "empty": "",
    }
    paths = {}
    for name, content in files.items():
        paths[name] = folder / f"{name}.csv"
        paths[name].write_text(content)
    paths["non_utf8"] = folder / "non_utf8.csv"
    paths["non_utf8"].write_bytes(b"sample,right_hand_x,right_hand_y,right_hand_z\n0,1,2,\xff\n")
    paths["enormous"] = folder / "enormous.csv"
    with paths["enormous"].open("wb") as f:  # sparse: no disk is used
        f.truncate(MAX_RECORDING_BYTES + 1)
    return paths


@pytest.mark.parametrize("kind", ["truncated", "wrong_columns", "empty", "non_utf8", "enormous"])
def test_console_refuses_a_bad_replay_in_one_line(tmp_path: Path, kind: str) -> None:
    path = _bad_recordings(tmp_path)[kind]
    _assert_one_line(_console("--source", f"replay:{path}", env_home=tmp_path), str(path))


@pytest.mark.parametrize(
    "damage",
    ["missing_model_json", "missing_npz", "tampered_json", "tampered_npz", "pickle_in_npz", "tampered_static_trees"],
)
def test_console_refuses_a_damaged_model_folder_in_one_line(tmp_path: Path, damage: str) -> None:
    folder = tmp_path / "model"
    shutil.copytree(DEFAULT_MODEL_DIR, folder)
    npz = folder / "dynamic.npz"
    if damage == "missing_model_json":
        (folder / "model.json").unlink()
    elif damage == "missing_npz":
        npz.unlink()
    elif damage == "tampered_json":
        (folder / "model.json").write_text('{"name": "x", "dynamic": 3')
    elif damage == "tampered_npz":
        npz.write_bytes(npz.read_bytes()[:200])
    elif damage == "tampered_static_trees":
        trees = folder / "static_trees.npz"
        trees.write_bytes(trees.read_bytes()[:200])
    else:
        import numpy as np

        np.savez(npz, promp_weights=np.array([object()], dtype=object))  # an object array needs pickle
    out = _console("--models", str(folder), env_home=tmp_path)
    _assert_one_line(out, str(folder))


def test_predict_refuses_a_recording_with_a_header_and_no_rows(tmp_path: Path) -> None:
    path = tmp_path / "header_only.csv"
    path.write_text((DEMOS / "demo_01.csv").read_text().splitlines()[0] + "\n\n")
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path), "OPENBLAS_NUM_THREADS": "1"}
    out = subprocess.run(
        [sys.executable, "-m", "console.cli", "predict", str(path), "--out", str(tmp_path / "o.csv")],
        capture_output=True,
        text=True,
        cwd=REPO,
        env=env,
        timeout=120,
    )
    _assert_one_line(out, str(path), "no data rows after the header")
    assert not (tmp_path / "o.csv").exists()
