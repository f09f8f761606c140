"""The console's panel logic without a browser: set-up pose fields, replay scrubbing, timeline,
per-source reset, the recording list, the model list's labels, the Live read-outs without a
giver, where the OTP labels go, and the access token's request check."""

from __future__ import annotations

import dataclasses
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import viser
from conftest import DEMOS, KINECT_STUDY
from websockets.datastructures import Headers
from websockets.http11 import Request

from console.access import COOKIE, access_urls, check_token, is_loopback, token_gate
from console.command_queue import CommandQueue
from console.label_layout import QUADRANTS, label_quadrants
from console.panels.live_panel import SOURCE_CHOICES, LivePanel, estimate_basis
from console.panels.replay_panel import timeline_svg
from console.panels.setup_panel import pose_from_xyz_rpy, rpy_deg_of
from console.scene import SceneView
from console.session import LiveSession
from console.sources.frame_sources import SEEK_WARMUP_S, ReplaySource, SimulatedSource, annotated_otp_times, replay_source
from estimators.geometry.sensor_pose import default_sensor_pose
from estimators.io.model_folder import load_model
from estimators.io.recordings import read_otp_table
from estimators.otp.intent import HandoverState
from robot.kinematics import ArmKinematics

STUDY = KINECT_STUDY / "subject01_collaborative.csv"


def test_sensor_pose_fields_round_trip() -> None:
    pose = default_sensor_pose()
    again = pose_from_xyz_rpy(pose.xyz, rpy_deg_of(pose))
    assert np.allclose(again.as_matrix(), pose.as_matrix(), atol=1e-9)
    turned = pose_from_xyz_rpy((0.1, 0.2, 0.3), (0.0, 0.0, 90.0))
    assert np.allclose(turned.rotation @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]) and np.allclose(turned.translation, [0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="finite"):
        pose_from_xyz_rpy((0.0, math.nan, 0.0), (0.0, 0.0, 0.0))


def test_scrubbing_delivers_the_moment_and_keeps_the_clock_increasing() -> None:
    source = replay_source(STUDY, default_sensor_pose())
    source.pause()
    source.poll(0.0)
    delivered = source.poll(0.1)
    source.seek(30.0)
    assert source.jumps == 1 and source.state.position_s == pytest.approx(30.0, abs=0.05)
    after = source.poll(0.2)
    assert len(after) >= 5, "the frames just before the moment come too (the cleaner confirms a body over a few)"
    assert source.playlist_time(after[-1].t) == pytest.approx(30.0, abs=0.05)
    assert source.playlist_time(after[-1].t) - source.playlist_time(after[0].t) <= SEEK_WARMUP_S + 1e-9
    source.seek(5.0)  # backwards: the output clock still increases
    back = source.poll(0.3)
    assert back and back[0].t > after[-1].t and not delivered
    assert source.poll(0.4) == []  # paused: nothing more


def test_annotated_otp_times_come_from_the_sibling_table(tmp_path) -> None:  # type: ignore[no-untyped-def]
    times = annotated_otp_times(STUDY)
    expected, _ = read_otp_table(STUDY.with_name(f"{STUDY.stem}_otp.csv"))
    assert len(times) == len(expected) == 12 and np.allclose(times, expected)
    assert len(annotated_otp_times(DEMOS / "demo_01.csv")) == 0


def test_timeline_draws_every_event() -> None:
    svg = timeline_svg(60.0, 12.0, np.array([5.0, 20.0, 40.0]), [("start", 4.0), ("end", 6.0), ("start", 18.0)])
    assert svg.count('class="otp"') == 3 and svg.count('class="start"') == 2 and svg.count('class="end"') == 1
    assert "detected start (2)" in svg and 'class="playhead"' in svg


def test_a_new_source_starts_with_nothing_of_the_old_one() -> None:
    session = LiveSession(SimulatedSource(seed=0), load_model())
    t = 0.0
    while session.handovers_total < 1 and t < 40.0:
        session.tick(t, 1 / 30)
        t += 1 / 30
    assert session.handovers_total >= 1 and session.history and session.events
    replay = replay_source(STUDY, default_sensor_pose())
    session.set_source(replay)
    assert session.handovers_total == 0 and not session.history and not session.events
    assert session.cleaning_totals.glitches == 0 and session.frames_dropped_total == 0
    assert session.sensor_pose == replay.sensor_pose


def test_the_recording_list_shows_the_recording_being_replayed(tmp_path: Path) -> None:
    # "Use this source" replays the listed recording: it must be the one playing, also for a file
    # from outside the listed folders (`handover console --source replay:FILE`).
    elsewhere = tmp_path / "session7" / "take_3.csv"
    elsewhere.parent.mkdir()
    shutil.copy(DEMOS / "demo_01.csv", elsewhere)
    folders = [("shipped demonstrations", DEMOS), ("Kinect study", KINECT_STUDY)]
    commands = CommandQueue(lambda client, err: None)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        session = LiveSession(replay_source(STUDY, default_sensor_pose()), load_model())
        with server.gui.add_folder("study"):
            panel = LivePanel(server.gui, session, folders, commands.guarded)
        assert panel._replay_file.value == "subject01_collaborative (Kinect study)"
        session = LiveSession(replay_source(elsewhere, default_sensor_pose()), load_model())
        with server.gui.add_folder("elsewhere"):
            panel = LivePanel(server.gui, session, folders, commands.guarded)
        assert panel._replay_file.value == "take_3 (session7)"
        assert "demo_01 (shipped demonstrations)" in panel._replay_file.options
        panel._switch_source()  # what "Use this source" runs
        replay = session.source
        assert isinstance(replay, ReplaySource) and replay.path == elsewhere
        panel._source_kind.value = SOURCE_CHOICES[0]
        panel._switch_source()
        assert isinstance(session.source, SimulatedSource)
        assert "take_3 (session7)" not in panel._replay_file.options  # no longer playing
        panel._source_kind.value = SOURCE_CHOICES[2]  # replay a recording
        panel._replay_file.value = "demo_02 (shipped demonstrations)"
        panel._switch_source()
        replay = session.source
        assert isinstance(replay, ReplaySource) and replay.path == DEMOS / "demo_02.csv"
        assert panel._replay_file.value == "demo_02 (shipped demonstrations)"
        assert "take_3 (session7)" not in panel._replay_file.options
    finally:
        server.stop()


def test_the_live_read_outs_say_what_the_estimate_rests_on_and_when_the_giver_is_out_of_view() -> None:
    # Without a giver the engine is not stepped and the tick carries its last estimate: the
    # read-out must not show it as the handover's state now (the scene hides its markers).
    commands = CommandQueue(lambda client, err: None)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        session = LiveSession(replay_source(STUDY, default_sensor_pose()), load_model())
        panel = LivePanel(server.gui, session, [("Kinect study", KINECT_STUDY)], commands.guarded)
        t, r = 0.0, session.last
        while not (r.estimate is not None and r.estimate.active) and t < 60.0:
            r = session.tick(t, 1 / 30)
            t += 1 / 30
        assert r.estimate is not None and r.estimate.active and r.giver_id is not None
        panel.update(r, 30.0)
        assert panel._state.value == "active"
        assert panel._phase.value == f"{r.estimate.phase:.2f} / {r.estimate.lam:.2f}"
        # What the estimate rests on: the gate's shares, as the engine weighed them.
        gate = r.estimate.gate
        assert gate is not None
        learned, free, hand = gate.weights.shares
        assert panel._basis.content == (
            f"Integrated OTP from: taught reaches {learned:.0%} · model-free {free:.0%} · arriving hand {hand:.0%}"
            f" · novelty {gate.weights.novelty:.2f} m"
        )
        gone = dataclasses.replace(r, bodies={}, giver_id=None)
        panel.update(gone, 30.0)  # at once, not at the slow read-outs' next refresh
        assert panel._state.value == "no giver in view (last: active)"
        assert panel._phase.value == "-"
        assert panel._basis.content == "Integrated OTP from: -"
        # Idle, the static OTP; once the hand stopped, the hand itself.
        while not (r.estimate is not None and r.estimate.direct_feedback) and t < 120.0:
            r = session.tick(t, 1 / 30)
            t += 1 / 30
        assert r.estimate is not None and r.estimate.direct_feedback
        assert estimate_basis(r.estimate) == "the hand, where it stopped (direct feedback)"
        while r.estimate is None or r.estimate.state is not HandoverState.IDLE or r.estimate.static_otp is None:
            r = session.tick(t, 1 / 30)
            t += 1 / 30
        assert estimate_basis(r.estimate) == "the static OTP (no handover in progress)"
    finally:
        server.stop()


def test_otp_labels_point_away_from_the_markers_near_them() -> None:
    start = {"static": (-1, 1), "dynamic": (1, -1), "integrated": (1, 1)}
    # Side by side: each label on its outer side, whatever it had.
    got = label_quadrants({"static": (0.0, 0.0), "integrated": (0.05, 0.0)}, {"static": (1, 1), "integrated": (-1, 1)})
    assert got == {"static": (-1, 1), "integrated": (1, 1)}
    # The overlap seen in the console: the static marker a little above and left of the
    # integrated one, the dynamic one far to the left. Static's label goes up-left, the
    # integrated one's down-right, the dynamic one's to the left.
    got = label_quadrants({"dynamic": (-0.3, 0.02), "static": (0.0, 0.02), "integrated": (0.03, 0.0)}, start)
    assert got["static"] == (-1, 1) and got["integrated"] == (1, -1) and got["dynamic"][0] == -1
    assert len(set(got.values())) == 3
    # Stacked: up and down; the horizontal sides are kept.
    got = label_quadrants({"static": (0.0, 0.05), "dynamic": (0.0, 0.0)}, {"static": (1, -1), "dynamic": (1, 1)})
    assert got == {"static": (1, 1), "dynamic": (1, -1)}
    # Coinciding markers say nothing about a side: the labels keep theirs, all distinct.
    same = {k: (0.2, 0.1) for k in start}
    assert label_quadrants(same, start) == start
    # Jitter within the dead band does not move a label (no flicker).
    before = label_quadrants({"static": (0.0, 0.0), "integrated": (0.05, 0.0)}, start)
    after = label_quadrants({"static": (0.0, 0.001), "integrated": (0.05, -0.001)}, before)
    assert after == before
    # Two markers that want one quadrant: the weaker claim moves, up or down first.
    got = label_quadrants({"a": (0.0, 0.0), "b": (0.1, 0.0), "c": (0.1, 0.001)}, {"a": (-1, 1), "b": (1, 1), "c": (1, 1)})
    assert len(set(got.values())) == 3 and all(q in QUADRANTS for q in got.values())
    assert got["a"] == (-1, 1) and {got["b"][0], got["c"][0]} == {1}


def test_the_scene_gives_the_labels_of_near_markers_opposite_sides() -> None:
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        scene = SceneView(server, ArmKinematics("right"), default_sensor_pose(), light=True)
        right, up = scene.view_right, scene.view_up
        assert abs(float(right @ up)) < 1e-9 and up[2] > 0.85  # the default camera looks 26° down
        centre = np.array([0.8, -0.2, 0.2])
        # Integrated 3 cm right of and 2 cm below the static OTP, the dynamic one 0.3 m to the left.
        at = {"static": centre, "integrated": centre + 0.03 * right - 0.02 * up, "dynamic": centre - 0.3 * right}
        scene._place_labels({k: (p, None) for k, p in at.items()})
        assert scene.labels["static"].anchor == "bottom-right"  # above, to the left
        assert scene.labels["integrated"].anchor == "top-left"  # below, to the right
        assert scene.labels["integrated"].position[2] < 0 < scene.labels["static"].position[2]
        assert scene.labels["dynamic"].anchor in ("bottom-right", "top-right")  # to the left
        assert len({scene.label_slot[k] for k in at}) == 3
        # A client's camera (OpenCV axes: x right, y down, z forward) sets both view axes; seen
        # upside down, the same markers get their labels the other way up.
        forward = np.cross(up, right)
        scene.set_view(viser.transforms.SO3.from_matrix(np.column_stack([-right, up, forward])).wxyz)
        assert np.allclose(scene.view_right, -right) and np.allclose(scene.view_up, -up)
        scene._place_labels({k: (p, None) for k, p in at.items()})
        assert scene.label_quadrant["static"] == (1, -1) and scene.label_quadrant["integrated"] == (-1, 1)
    finally:
        server.stop()


def _request(path: str, cookie: str | None = None) -> Request:
    headers = Headers()
    if cookie is not None:
        headers["Cookie"] = cookie
    return Request(path, headers)


def test_the_token_gate() -> None:
    inner_calls: list[str] = []

    def inner(_: object, request: Request):  # type: ignore[no-untyped-def]
        inner_calls.append(request.path)
        from websockets.http11 import Response

        return Response(200, "OK", Headers(), b"page")

    gate = token_gate("s3cret-token", inner)
    for path, cookie in (("/", None), ("/?token=wrong", None), ("/", f"{COOKIE}=wrong"), ("/?token=", None)):
        response = gate(None, _request(path, cookie))
        assert (
            response is not None
            and response.status_code == 403
            and b"access token" in response.body
            and b"s3cret" not in response.body
        )
    assert not inner_calls
    ok = gate(None, _request("/?token=s3cret-token"))
    assert (
        ok is not None
        and ok.status_code == 200
        and f"{COOKIE}=s3cret-token" in ok.headers["Set-Cookie"]
        and "HttpOnly" in ok.headers["Set-Cookie"]
    )
    assert gate(None, _request("/assets/x.js", f"a=b; {COOKIE}=s3cret-token")).status_code == 200  # type: ignore[union-attr]
    assert is_loopback("127.0.0.1") and is_loopback("localhost") and not is_loopback("0.0.0.0")
    assert access_urls("0.0.0.0", 8080, "abc12345")[1] == "http://127.0.0.1:8080/?token=abc12345"
    with pytest.raises(ValueError, match="at least 8"):
        check_token("short")


def test_the_live_tab_shows_every_stage_the_engine_times() -> None:
    """Each stage in an estimate's timings (but the negligible frame mapping) is on the Live tab."""
    from console.panels.live_panel import TIMING_STAGES
    from estimators.engine import Engine
    from estimators.geometry.frames import frames_of
    from estimators.io.recordings import read_recording

    engine = Engine(load_model())
    stages: set[str] = set()
    for f in frames_of(read_recording(DEMOS / "demo_01.csv")):
        stages |= set(engine.step(f).timings_ms)
    assert "dynamic" in stages
    assert stages - {"frame"} <= set(TIMING_STAGES), sorted(stages - {"frame"} - set(TIMING_STAGES))
    from console.panels.live_panel import STAGE_ROWS, stage_rows

    # Every stage in fixed rows, "–" where it did not run: the read-out keeps its height.
    assert tuple(k for row in STAGE_ROWS for k in row) == TIMING_STAGES
    rows = stage_rows({"static": 0.1, "intent": 0.02, "dynamic": 0.31, "integration": 0.01, "frame": 0.01})
    assert rows == ("static 0.10 · intent 0.02 · mixture –", "dynamic 0.31 · integration 0.01")
    assert stage_rows({}) == ("static – · intent – · mixture –", "dynamic – · integration –")
    assert max(len(r) for r in stage_rows(dict.fromkeys(TIMING_STAGES, 12.345))) <= 48  # one line at the panel's width


def test_the_model_list_names_each_model_once_with_its_date(tmp_path: Path) -> None:
    from console.panels.train_panel import TrainPanel
    from console.storage.model_store import ModelEntry

    shipped = ModelEntry("shipped (25 kinesthetic demonstrations)", tmp_path, "2026-12-17T23:50:56+00:00", 25, is_default=True)
    assert TrainPanel._label(shipped) == "shipped (25 kinesthetic demonstrations) 2026-12-17 23:50"
    # A default model whose name does not say so is tagged; a trained one is not.
    renamed = ModelEntry("lab default", tmp_path, "2026-12-18T08:05:00+00:00", 25, is_default=True)
    assert TrainPanel._label(renamed) == "lab default (shipped) 2026-12-18 08:05"
    trained = ModelEntry("session7", tmp_path, "2026-12-18T09:15:30+00:00", 12)
    assert TrainPanel._label(trained) == "session7 2026-12-18 09:15"
    broken = ModelEntry("old", tmp_path / "old", error="model.json: invalid JSON")
    assert TrainPanel._label(broken) == "old (unreadable: model.json: invalid JSON)"
