"""The one-to-many queue and live collaboration estimates, headless, fed by the sim-multi source."""

from __future__ import annotations

import numpy as np
import pytest

from console.people.collaboration_live import CollaborationTracker
from console.people.queue_state import HOLD_S, QueueManager
from console.sources.frame_sources import source_from_spec
from console.sources.multi_source import REACH_S, REST_S, MultiPersonSource
from estimators.geometry.sensor_pose import default_hand_offset_gripper
from estimators.io.model_folder import load_model
from estimators.planning.reach import ReachPlanner
from estimators.sensing.skeleton_cleaning import SkeletonCleaner
from estimators.synthetic.scheduling_sim import DWELL_S
from robot.kinematics import ArmKinematics
from robot.transforms import Pose


@pytest.fixture(scope="module")
def planner() -> ReachPlanner:
    model = load_model()
    return ReachPlanner(model.dynamic, ArmKinematics("right"), default_hand_offset_gripper())


class _Run:
    """The source -> cleaner -> queue loop at 30 Hz on a simulated clock."""

    def __init__(self, planner: ReachPlanner, seed: int = 0) -> None:
        self.source = MultiPersonSource(seed=seed, max_people=3, first_people=3, mean_gap_s=1e9)
        self.cleaner = SkeletonCleaner()
        self.handovers: list[tuple[int, str]] = []
        self.queue = QueueManager(
            planner,
            hint=self.source.request_hint,
            on_served=self.source.served,
            on_handover=lambda uid, kind, t, otp: self.handovers.append((uid, kind)),
        )
        self.queue.drives_arm = True
        self.t = 0.0
        self.bodies: dict = {}

    def run(self, seconds: float) -> None:
        for _ in range(int(round(seconds * 30))):
            self.t += 1 / 30
            for bf in self.source.poll(self.t):
                self.bodies = self.cleaner.step(bf).bodies
            self.view = self.queue.update(self.t, self.bodies)


def test_sim_multi_spec() -> None:
    assert isinstance(source_from_spec("sim-multi", Pose.identity()), MultiPersonSource)
    with pytest.raises(ValueError, match="sim-multi"):
        source_from_spec("simmulti", Pose.identity())


def test_requests_are_served_in_the_schedulers_order(planner: ReachPlanner) -> None:
    run = _Run(planner)
    run.queue.set_paused(True)
    run.run(REST_S + REACH_S + HOLD_S + 1.5)  # every person holds a hand out
    waiting = [p for p in run.view.people if p.status == "waiting"]
    assert len(waiting) == 3 and run.view.serving is None
    assert {p.kind for p in waiting} <= {"give", "take"} and all(p.kind == run.source.request_hint(p.uid) for p in waiting)
    assert sorted(run.view.order) == [1, 2, 3]
    planned = run.view.order
    run.queue.set_paused(False)
    run.run(0.1)
    assert run.view.serving == planned[0]
    served_order = [planned[0]]
    for _ in range(3):
        run.run(4.0)
        served_order += [u for u, _, _ in run.view.served if u not in served_order]
    assert served_order == list(planned)
    waits = {u: w for u, _, w in run.view.served}
    assert waits[planned[0]] < waits[planned[1]] < waits[planned[2]]
    assert sorted(u for u, _ in run.handovers) == [1, 2, 3]


def test_operator_reorder_skip_and_done(planner: ReachPlanner) -> None:
    run = _Run(planner, seed=1)
    run.queue.set_paused(True)
    run.run(REST_S + REACH_S + HOLD_S + 1.5)
    last = run.view.order[-1]
    run.queue.move_first(last)
    run.run(0.1)
    assert run.view.order[0] == last and run.view.pinned == (last,)
    run.queue.set_paused(False)
    run.run(0.1)
    assert run.view.serving == last  # the operator's choice is served next
    run.queue.done()
    run.run(0.1)
    assert run.view.served[-1][0] == last
    nxt = run.view.serving
    other = next(u for u in run.view.order if u != nxt) if len(run.view.order) > 1 else None
    run.queue.skip(nxt)
    run.run(0.1)
    assert next(p for p in run.view.people if p.uid == nxt).status == "skipped"
    if other is not None:
        assert run.view.serving == other
    with pytest.raises(ValueError, match="not waiting"):
        run.queue.move_first(999)


def test_served_person_lowers_the_hand_and_leaves(planner: ReachPlanner) -> None:
    run = _Run(planner, seed=2)
    run.run(REST_S + REACH_S + HOLD_S + 0.2)
    first = run.view.serving
    assert first is not None
    p = next(p for p in run.view.people if p.uid == first)
    travel = float(run.queue.service.travel_matrix(run.queue.service.home, [p.q])[0, 1])
    run.run(travel + DWELL_S[p.kind] + 0.1)
    assert run.view.served and run.view.served[0][0] == first
    run.run(4.0)
    assert first not in run.bodies  # gone: the simulated person left after being served


def test_live_collaboration_estimate_from_a_real_session() -> None:
    """Replaying a real Kinect session's annotated handovers through the live tracker gives the offline cues."""
    from conftest import KINECT_STUDY

    from estimators.collaboration.cues import cleaned_track, distinct_annotations, session_cues
    from estimators.geometry.sensor_pose import sensor_pose_of
    from estimators.io.recordings import read_otp_table, read_recording

    path = KINECT_STUDY / "subject03_noncollaborative.csv"
    rec = read_recording(path)
    track = cleaned_track(rec)
    times, points, _ = distinct_annotations(*read_otp_table(path.with_name(path.stem + "_otp.csv")))
    points = sensor_pose_of(rec).apply(points)
    tracker = CollaborationTracker()
    i = 0
    for t_end, otp in zip(times, points):
        while i < len(track.times) and track.times[i] <= t_end:
            j = {
                "right_hand": track.hand[i],
                "left_hand": track.hand[i],
                "left_shoulder": track.shoulders[i],
                "right_shoulder": track.shoulders[i],
                "head": track.head[i],
            }
            tracker.observe(float(track.times[i]), {7: {k: v for k, v in j.items() if np.all(np.isfinite(v))}}, None, None)
            i += 1
        tracker.handover_ended(7, float(t_end), otp)
    offline = session_cues(path).cues
    est = tracker.estimate_of(7)
    assert est is not None and est.n_handovers == len(offline) == 12
    live = [h.cues for h in tracker.history]
    for a, b in zip(live, offline[-len(live) :]):
        assert a.height_shoulder_m == pytest.approx(b.height_shoulder_m, abs=1e-6)
        assert a.reach_share == pytest.approx(b.reach_share, abs=1e-6)
        assert a.interval_s == pytest.approx(b.interval_s, abs=1e-6)
    assert 0.0 < est.probability < 1.0 and est.sd < 0.15


def test_queue_only_advises_unless_told_to_drive(planner: ReachPlanner) -> None:
    run = _Run(planner)
    run.run(REST_S + REACH_S + HOLD_S + 0.2)
    assert run.view.serving is not None and run.queue.serve_target() is not None
    run.queue.drives_arm = False
    assert run.queue.serve_target() is None


def test_one_handover_reported_twice_counts_once() -> None:
    tracker = CollaborationTracker()
    t = np.arange(0.0, 3.0, 1 / 30)
    for ti in t:
        hand = np.array([1.0 - 0.3 * min(max(ti - 1.0, 0.0), 1.0), -0.2, 0.1])
        tracker.observe(
            float(ti),
            {
                5: {
                    "right_hand": hand,
                    "left_shoulder": np.array([1.3, 0.0, 0.4]),
                    "right_shoulder": np.array([1.3, -0.38, 0.4]),
                    "head": np.array([1.3, -0.19, 0.65]),
                }
            },
            None,
            None,
        )
    assert tracker.handover_ended(5, 2.0, np.array([0.7, -0.2, 0.1])) is not None
    assert tracker.handover_ended(5, 2.9, np.array([0.7, -0.2, 0.1])) is None  # the queue's report of the same one
    assert tracker.handover_ended(5, 2.0, np.array([np.nan, 0.0, 0.0])) is None
    est = tracker.estimate_of(5)
    assert est is not None and est.n_handovers == 1 and np.isfinite(est.probability)


def test_the_plan_counts_new_requests_at_the_rate_seen(planner: ReachPlanner) -> None:
    from estimators.planning.scheduler import plan

    run = _Run(planner)
    run.queue.set_paused(True)
    run.run(REST_S + REACH_S + HOLD_S + 1.5)
    since = sorted(p.since for p in run.view.people if p.status == "waiting" and p.since is not None)
    assert len(since) == 3 and since[-1] > since[0]
    assert run.view.arrival_rate_hz == pytest.approx(2 / (since[-1] - since[0]))
    # The order shown is the scheduler's for an instance carrying that rate.
    waiting = sorted((p for p in run.view.people if p.status == "waiting"), key=lambda p: p.uid)
    inst = run.queue.service.instance(
        run.view.now, run.queue.service.home, [p.request() for p in waiting], [p.q for p in waiting], run.view.arrival_rate_hz
    )
    assert inst.arrival_weight > 0
    assert run.view.order == tuple(waiting[k].uid for k in plan(inst).order)


@pytest.mark.parametrize("patience_s", [5.0, 20.0])
def test_an_unserved_person_leaves_after_their_patience(patience_s: float) -> None:
    source = MultiPersonSource(seed=0, max_people=1, first_people=1, mean_gap_s=1e9, patience_s=patience_s)
    frames = [bf for t in np.arange(0.0, patience_s + 5.0, 0.1) for bf in source.poll(float(t))]
    last_seen = max(bf.t for bf in frames if bf.bodies)
    # They hold out until the patience runs out, lower the hand and leave (LOWER_S + LEAVE_S = 1.8 s).
    assert last_seen == pytest.approx(patience_s + 1.8, abs=1.5 / 30.0)
    with pytest.raises(ValueError, match="patience"):
        MultiPersonSource(patience_s=0.0)
