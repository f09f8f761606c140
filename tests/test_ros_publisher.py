"""The estimates on ROS: a subscriber gets PointStamped OTPs, the state and an RViz MarkerArray
whose frame, types and positions are checked against the session's Estimate.
"""

from __future__ import annotations

import sys
import threading
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from conftest import DEMOS  # noqa: E402
from ros_fixtures import requires_ros, wait_for  # noqa: E402

from console.scene import ellipsoid_of  # noqa: E402
from console.session import LiveSession  # noqa: E402
from console.sources.frame_sources import replay_source  # noqa: E402
from estimators.io.model_folder import load_model  # noqa: E402

pytestmark = requires_ros
MODEL = load_model()


def _ticks() -> list:
    """TickResults of a replayed demonstration (simulated arm, 30 Hz ticks on a simulated clock)."""
    source = replay_source(DEMOS / "demo_03.csv", MODEL.sensor_pose, loop=False)
    session = LiveSession(source, MODEL)
    return [session.tick(k / 30.0, 1.0 / 30.0) for k in range(int(30 * (source.length_s + 1.0)))]


class Inbox:
    """The newest message of each subscribed topic."""

    def __init__(self, topics: dict[str, type]) -> None:
        import rospy

        self.lock = threading.Lock()
        self.messages: dict[str, list] = {t: [] for t in topics}
        self.subs = [rospy.Subscriber(t, cls, self._got, callback_args=t, queue_size=10) for t, cls in topics.items()]

    def _got(self, msg, topic: str) -> None:  # noqa: ANN001
        with self.lock:
            self.messages[topic].append(msg)

    def count(self, topic: str) -> int:
        with self.lock:
            return len(self.messages[topic])

    def last(self, topic: str):  # noqa: ANN201
        with self.lock:
            return self.messages[topic][-1]

    def close(self) -> None:
        for s in self.subs:
            s.unregister()


def _by_key(markers) -> dict:  # noqa: ANN001
    return {(m.ns, m.id): m for m in markers.markers}


def _xyz(p) -> np.ndarray:  # noqa: ANN001
    return np.array([p.x, p.y, p.z])


def test_markers_and_points_match_the_estimate(roscore) -> None:  # noqa: ANN001
    from geometry_msgs.msg import PointStamped
    from std_msgs.msg import Float64MultiArray, String
    from visualization_msgs.msg import Marker, MarkerArray

    from console.ros_publisher import GATE_FIELDS, EstimatePublisher

    ticks = _ticks()
    idle = next(
        r for r in ticks if r.estimate is not None and r.estimate.state.value == "idle" and r.estimate.static_otp is not None
    )
    active = next(
        r
        for r in ticks
        if r.estimate is not None
        and r.estimate.active
        and r.estimate.hand_path is not None
        and r.planned_gripper_path is not None
        and r.estimate.dynamic_cov is not None
        and r.estimate.gate is not None
    )
    topics = {
        "/handover/markers": MarkerArray,
        "/handover/state": String,
        "/handover/static_otp": PointStamped,
        "/handover/dynamic_otp": PointStamped,
        "/handover/integrated_otp": PointStamped,
        "/handover/gate": Float64MultiArray,
    }
    inbox = Inbox(topics)
    pub = EstimatePublisher(roscore.uri)
    try:
        wait_for(
            lambda: all(
                p.get_num_connections() > 0 for p in (pub._marker_pub, pub._state_pub, pub._gate_pub, *pub._otp_pubs.values())
            ),
            10,
            "the subscriptions",
        )
        for r in (idle, active):
            before = {t: inbox.count(t) for t in topics}
            pub(r)
            pub(r)  # the same estimate again: not published twice
            e = r.estimate
            # Every topic this estimate publishes on: each arrives on its own connection, in any order.
            points = [
                f"/handover/{k}_otp"
                for k, v in (("static", e.static_otp), ("dynamic", e.dynamic_otp), ("integrated", e.integrated_otp))
                if v is not None
            ]
            gated = ["/handover/gate"] if e.gate is not None else []
            wait_for(
                lambda before=before, points=points, gated=gated: all(
                    inbox.count(t) > before[t] for t in ("/handover/markers", "/handover/state", *points, *gated)
                ),
                5,
                "the markers and points",
            )
            markers = _by_key(inbox.last("/handover/markers"))
            assert inbox.count("/handover/markers") == before["/handover/markers"] + 1
            assert {m.header.frame_id for m in markers.values()} == {"base"}
            assert inbox.last("/handover/state").data == e.state.value
            # The gate's shares and novelty while a handover runs; nothing of it while idle.
            assert (e.gate is None) == (r is idle)
            if e.gate is not None:
                gate = inbox.last("/handover/gate")
                assert gate.layout.dim[0].label == ",".join(GATE_FIELDS) and gate.layout.dim[0].size == 4
                np.testing.assert_allclose(gate.data, [*e.gate.weights.shares, e.gate.weights.novelty], atol=1e-15)
                assert sum(gate.data[:3]) == pytest.approx(1.0)
            else:
                assert inbox.count("/handover/gate") == before["/handover/gate"]
            otps = {
                "static": (e.static_otp, e.static_cov),
                "dynamic": (e.dynamic_otp, e.dynamic_cov),
                "integrated": (e.integrated_otp, e.integrated_cov),
            }
            for i, (kind, (otp, cov)) in enumerate(otps.items()):
                sphere, ellipsoid = markers[("otp", i)], markers[("uncertainty", i)]
                assert sphere.type == Marker.SPHERE and ellipsoid.type == Marker.SPHERE
                shown = r is active or kind == "static"
                assert sphere.action == (Marker.ADD if shown else Marker.DELETE), kind
                if shown:
                    np.testing.assert_allclose(_xyz(sphere.pose.position), otp, atol=1e-12)
                    point = inbox.last(f"/handover/{kind}_otp")
                    assert point.header.frame_id == "base"
                    np.testing.assert_allclose(_xyz(point.point), otp, atol=1e-12)
                    if cov is not None:
                        wxyz, semi = ellipsoid_of(cov)
                        np.testing.assert_allclose(_xyz(ellipsoid.scale), 2 * np.array(semi), atol=1e-12)
                        q = ellipsoid.pose.orientation
                        np.testing.assert_allclose([q.w, q.x, q.y, q.z], wxyz, atol=1e-12)
            hand, gripper, target = markers[("hand_path", 0)], markers[("gripper_path", 0)], markers[("gripper_target", 0)]
            assert hand.type == Marker.LINE_STRIP and gripper.type == Marker.LINE_STRIP and target.type == Marker.SPHERE
            if r is active:
                np.testing.assert_allclose([_xyz(p) for p in hand.points], e.hand_path, atol=1e-12)
                np.testing.assert_allclose([_xyz(p) for p in gripper.points], r.planned_gripper_path, atol=1e-12)
                np.testing.assert_allclose(_xyz(target.pose.position), r.planned_gripper_path[-1], atol=1e-12)
                assert hand.action == gripper.action == target.action == Marker.ADD
            else:
                assert hand.action == gripper.action == target.action == Marker.DELETE
    finally:
        pub.close()
        inbox.close()
