"""Collaboration cues on the real Kinect study, the classifier, the Bayesian estimate, `eval collaboration`."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import KINECT_STUDY, REPO, STATIC

from estimators.collaboration.cues import (
    CUE_NAMES,
    BodyTrack,
    HandoverCues,
    SessionCues,
    cues_of_reach,
    distinct_annotations,
    study_sessions,
)
from estimators.collaboration.estimate import (
    BASELINE_PRIOR_N,
    PRIOR_EFFECT_D,
    CollaborationClassifier,
    GiverBaseline,
    GiverCollaboration,
    ThesisPriorClassifier,
    cues_table_csv,
    read_cues_table,
    running_estimates,
)
from estimators.experiments.collaboration import (
    PRIOR_CARRIED,
    PRIOR_FRESH,
    PRIOR_MODES,
    PRIOR_POPULATION,
    cohens_d,
    prior_leave_one_subject_out,
    run_collaboration,
)
from estimators.synthetic.synthetic_giver import minimum_jerk

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def sessions() -> list:
    return study_sessions(KINECT_STUDY)


def test_shipped_study_is_the_shared_one_unchanged() -> None:
    shared = Path("/work/shared/data/kinect_study")
    if not shared.is_dir():
        pytest.skip("the shared data folder is not on this machine")
    for path in sorted(shared.iterdir()):
        assert (KINECT_STUDY / path.name).read_bytes() == path.read_bytes(), path.name


def test_sessions_and_duplicate_annotations(sessions: list) -> None:
    by_name = {s.name: s for s in sessions}
    assert len(sessions) == 7 and sum(s.collaborative is False for s in sessions) == 3
    # 84 annotated rows; the hand-picked tables repeat some handovers.
    assert sum(len(s.cues) + s.duplicates for s in sessions) == 84
    assert (len(by_name["subject04_collaborative"].cues), by_name["subject04_collaborative"].duplicates) == (10, 2)
    assert (len(by_name["subject02_collaborative"].cues), by_name["subject02_collaborative"].duplicates) == (7, 5)
    assert len(by_name["subject03_noncollaborative"].cues) == 12


def test_real_cues_are_plausible(sessions: list) -> None:
    for s in sessions:
        h = np.array([c.height_shoulder_m for c in s.cues])
        share = np.array([c.reach_share for c in s.cues])
        dur = np.array([c.duration_s for c in s.cues])
        assert np.median(h) < 0.0, s.name  # objects are handed below the shoulders
        assert 0.3 < np.median(share) < 0.7, s.name  # about halfway to the receiver (thesis 3.1)
        assert np.all((dur > 0.0) & (dur <= 3.0 + 1e-9)), s.name
        assert all(math.isnan(c.interval_s) for c in s.cues[:1]) and all(c.interval_s > 0.9 for c in s.cues[1:])
        times = [c.t for c in s.cues]
        assert times == sorted(times)


def test_distinct_annotations_sorts_and_drops_repeats() -> None:
    t = np.array([5.0, 1.0, 5.4, 9.0, 1.0])
    p = np.arange(15, dtype=float).reshape(5, 3)
    times, points, dropped = distinct_annotations(t, p)
    assert times.tolist() == [1.0, 5.0, 9.0] and dropped == 2
    assert points[1].tolist() == p[0].tolist()


def test_cues_of_a_known_reach() -> None:
    """Hand rests 1.5 s, then a 1 s minimum-jerk reach of 0.5 m toward the receiver, annotated at its end."""
    times = np.arange(0.0, 3.0, 1 / 30)
    tau = np.clip((times - 1.5) / 1.0, 0.0, 1.0)
    start, end = np.array([1.3, 0.0, 0.0]), np.array([0.8, 0.0, 0.05])
    hand = start + minimum_jerk(tau)[:, None] * (end - start)
    shoulders = np.tile([1.5, 0.0, 0.3], (times.size, 1))
    head = np.tile([1.5, 0.0, 0.55], (times.size, 1))
    cues = cues_of_reach(BodyTrack(times, hand, shoulders, head), 2.5, end, np.zeros(2))
    assert cues.height_shoulder_m == pytest.approx(-0.25)
    assert cues.height_eye_m == pytest.approx(-0.50)
    assert cues.reach_m == pytest.approx(0.7)
    assert cues.reach_share == pytest.approx(0.7 / 1.5)
    # Onset: the last sample under 0.15 m/s. Minimum jerk over 0.5 m in 1 s has speed
    # 15 tau^2 (1 - tau)^2, 0.15 m/s at tau = 0.113; the 0.1 s backward difference lags 0.05 s.
    assert cues.duration_s == pytest.approx(1.0 - 0.113 - 0.05, abs=1 / 30 + 0.005)
    # Rested since the first speed sample (t = 0.1 s, one span after the track starts).
    assert cues.pause_s == pytest.approx(1.5 + (1.0 - cues.duration_s) - 0.1, abs=1e-9)
    peak = 1.875 * np.linalg.norm(end - start) / 1.0  # minimum jerk: 15/8 of the mean speed
    assert cues.peak_speed_mps == pytest.approx(peak, rel=0.05)


def test_beta_update_is_exact() -> None:
    g = GiverCollaboration()
    assert g.estimate.probability == 0.5 and g.estimate.sd == pytest.approx(math.sqrt(1 / 12))
    e = g.update(1.0)
    e = g.update(1.0)
    assert e.probability == pytest.approx(0.75) and e.sd == pytest.approx(math.sqrt(3 / (16 * 5)))
    assert g.update(math.nan).n_handovers == 2  # a non-finite probability is ignored
    sds = [e.sd for e in running_estimates([0.6] * 12)]
    assert all(b < a for a, b in zip(sds, sds[1:])) and sds[-1] < 0.13


def test_classifier_separates_separable_cues() -> None:
    rng = np.random.default_rng(0)
    clf = CollaborationClassifier(("a", "b"))
    x = np.vstack([rng.normal(1.0, 0.3, (30, 2)), rng.normal(-1.0, 0.3, (30, 2))])
    y = np.r_[np.ones(30), np.zeros(30)]
    x[0, 1] = np.nan  # imputed, not an error
    clf.fit(x, y)
    p = clf.probabilities(np.array([[1.0, 1.0], [-1.0, -1.0], [np.inf, np.nan]]))
    assert p[0] > 0.9 and p[1] < 0.1 and np.all(np.isfinite(p))
    with pytest.raises(ValueError, match="only one condition"):
        CollaborationClassifier(("a", "b")).fit(x[:30], y[:30])


def _cues(**values: float) -> HandoverCues:
    return HandoverCues(0.0, *(values.get(n, math.nan) for n in CUE_NAMES))


def _session(name: str, collaborative: bool, rows: list[dict[str, float]]) -> SessionCues:
    return SessionCues(name, name.split("_")[0], collaborative, tuple(_cues(**r) for r in rows), 0)


def test_thesis_prior_fits_centre_and_within_subject_scale_only() -> None:
    # Two subjects; subject b sits 1 m higher (a between-subject offset the within-subject scale must ignore).
    train = [
        _session("a_collaborative", True, [{"height_shoulder_m": 0.1}, {"height_shoulder_m": 0.3}]),
        _session("a_noncollaborative", False, [{"height_shoulder_m": -0.1}, {"height_shoulder_m": -0.3}]),
        _session("b_collaborative", True, [{"height_shoulder_m": 1.1}, {"height_shoulder_m": 1.3}]),
        _session("b_noncollaborative", False, [{"height_shoulder_m": 0.9}, {"height_shoulder_m": 0.7}]),
    ]
    clf = ThesisPriorClassifier().fit_sessions(train)
    j = clf.names.index("height_shoulder_m")
    assert clf.centre[j] == pytest.approx(0.5)  # midpoint of the condition means (0.7 and 0.3)
    residuals = np.array([0.1, 0.3, -0.1, -0.3, 0.1, 0.3, -0.1, -0.3])  # each subject's mean removed
    assert clf.scale[j] == pytest.approx(np.std(residuals, ddof=1))
    # One statement measurable: log-odds = +D * z (the OTP-height statement's sign is +1).
    z = (0.9 - 0.5) / clf.scale[j]
    assert clf.log_odds(_cues(height_shoulder_m=0.9)) == pytest.approx(PRIOR_EFFECT_D * z)
    assert clf.probability(_cues(height_shoulder_m=0.1)) < 0.5 < clf.probability(_cues(height_shoulder_m=0.9))
    assert clf.probability(_cues()) == 0.5  # nothing measurable: no evidence
    base = np.full(len(clf.names), np.nan)
    base[j] = 0.9
    assert clf.log_odds(_cues(height_shoulder_m=0.9), base) == 0.0  # at the giver's own baseline: no evidence
    assert clf.contributions()["interval_s"] == pytest.approx(-PRIOR_EFFECT_D / 3)  # "slower" has three cues
    assert math.isfinite(clf.log_odds(_cues(height_shoulder_m=1e9, interval_s=math.inf)))
    with pytest.raises(ValueError, match="only one condition"):
        ThesisPriorClassifier().fit_sessions(train[::2])


def test_giver_baseline_is_a_shrunk_running_mean() -> None:
    b = GiverBaseline(np.array([1.0, 0.0]))
    assert b.value.tolist() == [1.0, 0.0]
    b.add(np.array([5.0, np.nan]))
    assert b.value == pytest.approx([(BASELINE_PRIOR_N * 1.0 + 5.0) / (BASELINE_PRIOR_N + 1), 0.0])
    for _ in range(200):
        b.add(np.array([5.0, 2.0]))
    assert b.value == pytest.approx([5.0, 2.0], abs=0.1)  # the giver's own history takes over


def test_prior_loso_never_sees_the_held_out_subject(sessions: list) -> None:
    # Each held-out subject is scored by a classifier fitted on the other subjects alone, and
    # shifting the held-out subject's cues leaves that fold's centres and scales unchanged.
    rows = prior_leave_one_subject_out(sessions, PRIOR_POPULATION)
    for subject in ("subject01", "subject02", "subject03", "subject04"):
        others = [s for s in sessions if s.subject != subject]
        clf = ThesisPriorClassifier().fit_sessions(others)
        held = [s for s in sessions if s.subject == subject]
        assert [h.p_handover for h in rows if h.subject == subject] == pytest.approx(
            [clf.probability(c) for s in held for c in s.cues]
        )
        shifted = [replace_cues(s, 10.0) for s in held]
        mine = [h.p_handover for h in prior_leave_one_subject_out(others + shifted, PRIOR_POPULATION) if h.subject == subject]
        assert mine == pytest.approx([clf.probability(c) for s in shifted for c in s.cues])
    carried = prior_leave_one_subject_out(sessions, PRIOR_CARRIED)
    assert {h.subject for h in carried} == {"subject01", "subject03", "subject04"}  # subject02 has one session
    assert len(prior_leave_one_subject_out(sessions, PRIOR_FRESH)) == 76
    with pytest.raises(ValueError, match="prior mode"):
        prior_leave_one_subject_out(sessions, "tuned")


def replace_cues(s: SessionCues, offset: float) -> SessionCues:
    """The session with every cue shifted by `offset` (its times kept)."""
    from dataclasses import replace

    return replace(s, cues=tuple(HandoverCues(c.t, *(c.vector(CUE_NAMES) + offset)) for c in s.cues))


def test_cohens_d() -> None:
    assert cohens_d(np.array([1.0, 2.0, 3.0]), np.array([2.0, 3.0, 4.0])) == pytest.approx(-1.0)
    assert math.isnan(cohens_d(np.array([1.0]), np.array([2.0, 3.0])))


def test_shipped_cue_table_is_current(sessions: list, tmp_path: Path) -> None:
    """The console fits its classifier on static/collaboration_cues.csv: it must match the study."""
    assert (STATIC / "collaboration_cues.csv").read_text() == cues_table_csv(sessions)
    back = read_cues_table(STATIC / "collaboration_cues.csv")
    assert [len(s.cues) for s in back] == [len(s.cues) for s in sessions]
    assert [s.collaborative for s in back] == [s.collaborative for s in sessions]
    bad = tmp_path / "bad.csv"
    bad.write_text((STATIC / "collaboration_cues.csv").read_text().replace(",1,", ",yes,", 1))
    with pytest.raises(ValueError, match="line 2, column 3"):
        read_cues_table(bad)


def test_loso_evaluation(sessions: list) -> None:
    r = run_collaboration(sessions)
    assert len(r.handovers) == 76
    assert r.chance_accuracy == pytest.approx(4 / 7)
    assert len(r.null_aucs) == 8 and r.auc_per_handover() in r.null_aucs  # the true labels are one of the 8 sets
    for k in (3, 6, 12):
        assert 0.0 <= r.accuracy_after(k) <= 1.0 and (r.accuracy_after(k) * 7) == pytest.approx(round(r.accuracy_after(k) * 7))
    for mode in PRIOR_MODES:
        assert 0.0 <= r.auc_per_handover(mode) <= 1.0 and len(r.prior_null_aucs[mode]) == 8
    assert r.chance_accuracy_of(PRIOR_CARRIED) == pytest.approx(0.5)  # 3 collaborative, 3 non-collaborative sessions judged
    assert len(r.comparison_table().rows) == 4 * 6 and len(r.session_cues_table().rows) == 7
    # The thesis' strongest statement holds in the real data: non-collaborative givers hand over at longer intervals.
    interval = next(e for e in r.effects if e.cue == "interval_s")
    assert interval.d_pooled < -0.5 and all(d < 0 for d in interval.d_within.values())


def test_eval_collaboration_command(tmp_path: Path) -> None:
    out = tmp_path / "out"
    run = subprocess.run(
        [sys.executable, "-m", "console.cli", "eval", "collaboration", "--out", str(out), "--reach-givers", "0"],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert run.returncode == 0, run.stderr
    assert "session accuracy after 12 handovers" in run.stdout and "chance 0.571" in run.stdout
    assert "thesis prior, population centre: accuracy after" in run.stdout
    for name in (
        "collaboration.csv",
        "collaboration_handovers.csv",
        "collaboration_effects.csv",
        "collaboration_estimators.csv",
        "collaboration_session_cues.csv",
        "collaboration.md",
    ):
        assert (out / name).stat().st_size > 100
    for name in ("collaboration.png", "collaboration_cues.png"):
        assert (out / name).read_bytes()[:8] == PNG_MAGIC
    assert len((out / "collaboration_handovers.csv").read_text().splitlines()) == 77
    bad = subprocess.run(
        [sys.executable, "-m", "console.cli", "eval", "collaboration", str(tmp_path / "nope"), "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1 and "not a folder" in bad.stderr
    empty = tmp_path / "empty"
    empty.mkdir()
    bad = subprocess.run(
        [sys.executable, "-m", "console.cli", "eval", "collaboration", str(empty), "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert bad.returncode == 2 and "no annotated sessions" in bad.stderr


def test_reach_policy_target_and_pace() -> None:
    from estimators.planning.reach import (
        COLLABORATION_MAX_SHARE,
        collaboration_pace_scale,
        collaboration_share,
        collaboration_target,
    )

    otp = np.array([0.6, 0.0, 0.2])
    giver = np.array([1.2, 0.0])
    assert collaboration_share(None) == 0.0 and collaboration_share(0.7) == 0.0 and collaboration_share(0.5) == 0.0
    assert collaboration_share(0.0) == pytest.approx(COLLABORATION_MAX_SHARE)
    assert collaboration_share(0.2, 0.05) == pytest.approx(COLLABORATION_MAX_SHARE * 0.5)  # benefit of the doubt: p + 1 SD
    shifted = collaboration_target(otp, giver, 0.0, 0.0)
    assert shifted.target == pytest.approx(otp + [COLLABORATION_MAX_SHARE * 1.2, 0.0, 0.0]) and shifted.shift_m == pytest.approx(
        0.24
    )
    assert collaboration_target(otp, giver, 0.5, 0.0).shift_m == pytest.approx(0.12)  # fades as the dynamic OTP takes over
    assert collaboration_target(otp, giver, 1.0, 0.0).target == pytest.approx(otp)
    assert collaboration_target(otp, None, 0.0, 0.0).target == pytest.approx(otp)
    assert collaboration_target(otp, giver, 0.0, 0.9).target == pytest.approx(otp)
    assert collaboration_pace_scale(0.9) == 1.0 and collaboration_pace_scale(0.0) == pytest.approx(0.4)


def test_noncollaborative_synthetic_version() -> None:
    from estimators.experiments.collaboration_reach import LOWER_M, NEARER_SHARE, SLOWER, noncollaborative_version
    from estimators.synthetic.giver_population import sample_giver
    from estimators.synthetic.synthetic_giver import synthesize_handover

    rng = np.random.default_rng(3)
    rec = synthesize_handover(sample_giver(rng, "B"), rng, robot_demo=False, name="synthetic_test")
    non = noncollaborative_version(rec)
    g = np.asarray(rec.meta.extra["synthetic_giver"]["position_xy"])
    hand = rec.meta.giver_hand or "right"
    moved = non.joints[f"{hand}_hand"][-1] - rec.joints[f"{hand}_hand"][-1]
    assert moved == pytest.approx(np.r_[NEARER_SHARE * g, -LOWER_M])
    assert non.joints[f"{hand}_hand"][0] == pytest.approx(rec.joints[f"{hand}_hand"][0])  # the rest pose is unchanged
    assert non.times[-1] == pytest.approx(SLOWER * rec.times[-1]) and non.name.startswith("synthetic_")
    with pytest.raises(ValueError, match="not a synthetic handover"):
        noncollaborative_version(read_recording_stub())


def read_recording_stub():  # a real shipped recording: not synthetic
    from estimators.io.recordings import read_recording

    return read_recording(KINECT_STUDY / "subject01_collaborative.csv")


def test_reach_policy_shortens_the_wait_of_a_reluctant_giver() -> None:
    from estimators.experiments.collaboration_reach import run_policy_simulation
    from estimators.io.model_folder import load_model

    r = run_policy_simulation(load_model(), n_givers=6, seed=0)
    assert not r.undetected
    off, on = r.waits("non-collaborative", "policy off"), r.waits("non-collaborative", "policy on")
    assert np.all(np.isfinite(off)) and np.all(np.isfinite(on))
    # Measured (session 14) 0.847 0.163 0.457 0.793 1.703 2.493 s without, 0.880 0.163 0.423
    # 0.693 1.637 2.460 s with: 0.20 s less in all. The first giver waits one frame of the
    # recording (1/30 s) longer (0.913 -> 0.813 s before the model-free hand went on along its
    # heading, which serves that giver sooner without the policy).
    assert np.sum(on) < np.sum(off) - 0.1
    assert np.all(on <= off + 1 / 30 + 1e-9)
    # A giver judged collaborative is served exactly as without the policy.
    assert r.waits("collaborative", "policy on") == pytest.approx(r.waits("collaborative", "policy off"))
