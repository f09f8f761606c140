"""`handover eval accuracy`: the two plain baselines, the hold-out and annotated-stream protocols."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from console.cli import main
from estimators.geometry.sensor_pose import STATIC_DIR
from tests.shared_data import shared


def _copy(paths: list[Path], folder: Path) -> Path:
    folder.mkdir()
    for p in paths:
        for f in (p, p.with_suffix(".json"), p.with_name(f"{p.stem}_otp.csv")):
            if f.exists():
                shutil.copy(f, folder / f.name)
    return folder


def test_holdout_trains_on_one_session_and_reports_both_baselines(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ipromps = shared("ipromps")
    frozen = ipromps / "20171228_knife_2017-12-28-21-21-36.csv"  # the skeleton never moves: no reach to score
    paths = sorted(ipromps.glob("20171128_*.csv"))[::15] + sorted(ipromps.glob("20171228_*.csv"))[::25] + [frozen]
    folder = _copy(paths, tmp_path / "ip")
    code = main(
        [
            "eval",
            "accuracy",
            str(folder),
            "--holdout",
            "20171228_*",
            "--out",
            str(tmp_path / "out"),
            "--fractions",
            "0.2,0.45,0.8",
            "--synthetic-static",
            "20",
        ]
    )
    out = capsys.readouterr().out
    assert code == 0
    assert "trained on the recordings not matching '20171228_*'" in out
    assert "the hand now" in out and "nearest demonstration" in out and "2-sigma ellipsoid" in out
    md = (tmp_path / "out" / "accuracy.md").read_text()
    assert "| nearest demonstration |" in md and "| the hand now |" in md
    assert "| nearest demonstration (robot frame) |" in md
    rows = (tmp_path / "out" / "accuracy_per_recording.csv").read_text().splitlines()
    # New columns are appended (the robot-frame rule, then the default estimator's own static
    # OTP): tools reading the columns by position still work.
    assert rows[0].endswith(",nearest_m,mean_otp_m,nearest_robot_m,matched_static_m")
    assert all(r.split(",")[-2] not in ("", "nan") and r.split(",")[-1] not in ("", "nan") for r in rows[1:])
    assert "| static OTP (default estimator's run) |" in md and "| static OTP (thesis' estimator's run) |" in md
    # One row per tested recording and fraction: only the 20171228 ones with a reach were tested.
    assert len(rows) == 1 + 3 * (sum(p.name.startswith("20171228") for p in paths) - 1)
    assert all(r.startswith("20171228") for r in rows[1:])
    assert not any(r.startswith(frozen.stem) for r in rows)
    assert f"not scored, no observed reach (tracking dropout or frozen skeleton): {frozen.stem}" in out
    assert "Not scored: 1 recording(s) whose reach was not observed" in md and frozen.stem in md


def test_reaches_that_were_never_observed_are_not_scored() -> None:
    """Training's rule: 3 or more new hand samples in the reach. Three kinesthetic reaches happened
    inside a tracking dropout (1-2 new samples); four ipromps skeletons froze for the whole recording."""
    from estimators.evaluation.scoring import has_observed_reach, scored_recordings
    from estimators.io.recordings import read_recordings

    demos = read_recordings(STATIC_DIR / "demonstrations")
    tested, skipped = scored_recordings(demos)
    assert skipped == ("demo_13", "demo_21", "demo_22")
    assert [demos[i].name for i in tested] == [d.name for d in demos if d.name not in skipped]
    ipromps = read_recordings(shared("ipromps"))
    tested, skipped = scored_recordings(ipromps, [r.name.startswith("20171228") for r in ipromps])
    assert skipped == tuple(f"20171228_knife_2017-12-28-21-{t}" for t in ("21-36", "21-51", "22-09", "22-23"))
    assert len(tested) == 71 and all(ipromps[i].name.startswith("20171228") for i in tested)
    assert all(has_observed_reach(r) for r in ipromps if r.name.startswith("20171128"))


def test_holdout_that_matches_nothing_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["eval", "accuracy", "--holdout", "nothing_*", "--out", str(tmp_path / "out")])
    assert code == 2
    assert "--holdout 'nothing_*': matches 0 of 25 recordings" in capsys.readouterr().err


def test_annotated_streams_are_scored_against_their_otps_with_detection(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = _copy([STATIC_DIR / "kinect_study" / "subject01_collaborative.csv"], tmp_path / "kinect")
    code = main(
        [
            "eval",
            "accuracy",
            str(folder),
            "--out",
            str(tmp_path / "out"),
            "--fractions",
            "0.1,0.45,0.9",
            "--synthetic-static",
            "20",
        ]
    )
    out = capsys.readouterr().out
    assert code == 0
    assert "annotated streams, models trained on 25 recordings" in out
    assert "handovers detected within the first 30% of their reach:" in out and "idle frames marked active:" in out
    md = (tmp_path / "out" / "accuracy.md").read_text()
    assert "annotated reaches" in md and "its annotated OTP" in md


def test_the_robot_frame_nearest_demonstration_is_the_rule_on_the_taught_paths() -> None:
    """`nearest_demonstration_robot`: a hand on a taught path predicts that path's end; off it, shifted by the offset."""
    import numpy as np

    from estimators.evaluation.scoring import nearest_demonstration_robot
    from estimators.io.model_folder import load_model
    from estimators.otp.matched_otp import ReachLibrary

    model = load_model()
    robot = model.dynamic.library.robot_paths
    assert robot is not None
    for j in (0, 7, 19):
        on_path = robot[j, 20]
        np.testing.assert_allclose(nearest_demonstration_robot(model, on_path), robot[j, -1], atol=1e-12)
        # Off the paths: the end of the path passing closest (brute force over densely sampled
        # segments), shifted by the hand's offset from that path's nearest point.
        hand = on_path + np.array([0.03, -0.02, 0.04])
        u = np.linspace(0.0, 1.0, 2001)[None, :, None]
        dense = (robot[:, :-1, None, :] + u * np.diff(robot, axis=1)[:, :, None, :]).reshape(len(robot), -1, 3)
        d = np.linalg.norm(dense - hand, axis=2)
        k = int(np.argmin(d.min(axis=1)))
        q = dense[k, int(np.argmin(d[k]))]
        np.testing.assert_allclose(nearest_demonstration_robot(model, hand), robot[k, -1] + hand - q, atol=1e-4)
    assert nearest_demonstration_robot(model, np.array([np.nan, 0.0, 0.0])) is None
    # A library without robot-frame paths (a robot-frame model, an old folder): no robot-frame rule.
    giver_only = ReachLibrary(model.dynamic.library.paths)
    assert giver_only.robot_frame_library() is None
