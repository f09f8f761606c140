"""The `handover` command: help texts, calibrate, check, one-line errors."""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import DEMOS, REPO

from console.cli import build_parser, main

SUBCOMMANDS = ["console", "check", "calibrate", "train", "predict", "eval", "bench", "grasp"]


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "console.cli", *args], capture_output=True, text=True, cwd=REPO)


def test_help_lists_subcommands() -> None:
    out = _run("--help")
    assert out.returncode == 0
    for name in SUBCOMMANDS:
        assert name in out.stdout


@pytest.mark.parametrize("name", SUBCOMMANDS)
def test_each_subcommand_has_help(name: str) -> None:
    out = _run(name, "--help")
    assert out.returncode == 0 and "usage: handover " + name in out.stdout


def test_no_help_text_shows_an_escaped_percent() -> None:
    # argparse expands %% to % only in arguments' help, not in a parser's description.
    todo, seen = [build_parser()], 0
    while todo:
        parser = todo.pop()
        text = parser.format_help()
        assert "%%" not in text, f"{parser.prog}: {text[text.index('%%') - 40 : text.index('%%') + 10]!r}"
        seen += 1
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                todo.extend(action.choices.values())
    assert seen > len(SUBCOMMANDS)  # the eval experiments and bench's parts too


def test_parser_knows_every_subcommand() -> None:
    choices = build_parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    assert sorted(choices) == sorted(SUBCOMMANDS)


def test_calibrate_prints_and_saves(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out_file = tmp_path / "pose.json"
    assert main(["calibrate", str(DEMOS), "--save", str(out_file)]) == 0
    text = capsys.readouterr().out
    assert "sensor pose from 25 demonstrations" in text and "residual: mean" in text
    data = json.loads(out_file.read_text())
    assert len(data["sensor_pose"]["xyz"]) == 3 and len(data["recordings"]) == 25


def test_bad_input_is_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("t,right_hand_x,right_hand_y,right_hand_z\n0,1,2,3\n0.1,x,2,3\n")
    out = _run("check", str(bad))
    assert out.returncode == 2
    assert out.stderr.count("\n") == 1 and "line 3, column 2 (right_hand_x): expected a number" in out.stderr
    out = _run("calibrate", str(tmp_path / "missing"))
    assert out.returncode == 2 and "not a folder of recordings" in out.stderr and "Traceback" not in out.stderr


def test_check_summarises(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", str(DEMOS / "demo_01.csv")]) == 0
    assert "967 rows" in capsys.readouterr().out


def test_grasp_prints_the_pair_and_draws_it(tmp_path: Path) -> None:
    samples = REPO / "static" / "grasp_samples"
    out_png = tmp_path / "box.png"
    out = _run(
        "grasp",
        str(samples / "box.png"),
        "--depth",
        str(samples / "box_depth_mm.png"),
        "--intrinsics",
        str(samples / "box_intrinsics.json"),
        "--out",
        str(out_png),
    )
    assert out.returncode == 0, out.stderr
    assert "grasp pair at" in out.stdout and "in the camera frame" in out.stdout and out_png.stat().st_size > 1000
    bad = _run("grasp", str(tmp_path / "missing.png"))
    assert bad.returncode == 2 and "missing.png" in bad.stderr and "Traceback" not in bad.stderr


def test_one_wording_for_a_missing_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.csv"
    for args in (
        ("check", str(missing)),
        ("predict", str(missing), "--out", str(tmp_path / "o.csv")),
        ("console", "--source", f"replay:{missing}", "--port", "1"),
    ):
        out = _run(*args)
        assert out.returncode == 2 and out.stderr == f"handover {args[0]}: error: {missing}: no such file\n", (args, out.stderr)


def test_a_bad_flag_prints_the_subcommands_usage() -> None:
    out = _run("check", "--frobnicate", str(DEMOS))
    assert (
        out.returncode == 2
        and out.stderr.startswith("usage: handover check")
        and "unrecognized arguments: --frobnicate" in out.stderr
    )
    out = _run("eval", "accuracy", "--out", "x", "--nope")
    assert out.returncode == 2 and out.stderr.startswith("usage: handover eval accuracy")


def test_readme_table_lists_every_subcommand() -> None:
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    table = readme[readme.index("| subcommand | what it does |") :].split("\n\n")[0]
    for name in SUBCOMMANDS:
        assert f"| `handover {name}" in table, name


def test_counts_read_naturally(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", str(DEMOS / "demo_01.csv"), str(REPO / "static" / "kinect_study" / "subject01_collaborative.csv")]) == 0
    text = capsys.readouterr().out
    assert "demo_01.csv: 967 rows (samples 0-966, no timestamps);" in text
    assert re.search(r"subject01_collaborative.csv: \d+ rows over \d+\.\d\d s;", text)
