"""The console's estimates on ROS topics, so RViz (or any node) sees what the console shows.

Published after every console tick that brought a new estimate (frame `base`):
- `/handover/static_otp`, `/handover/dynamic_otp`, `/handover/integrated_otp`
  (geometry_msgs/PointStamped), whenever the estimate defines them;
- `/handover/state` (std_msgs/String): `idle`, `active`, `ended` or `no giver`;
- `/handover/gate` (std_msgs/Float64MultiArray): what the evidence gate weighed for the
  integrated OTP, `GATE_FIELDS` (the shares of the learned, model-free and arriving-hand
  hypotheses, summing to 1, and the novelty in m; the layout's one dimension is labelled with
  them), whenever the estimate has a gate reading (`Estimate.gate`);
- `/handover/markers` (visualization_msgs/MarkerArray), the console scene's rules and colours:
  the three OTPs as spheres (ns `otp`, ids 0 static, 1 dynamic, 2 integrated; while idle only
  the static one), their 2-sigma ellipsoids (ns `uncertainty`, same ids), the predicted hand
  path and the robot's planned gripper path (LINE_STRIP, ns `hand_path` / `gripper_path`) and
  the gripper's target (ns `gripper_target`). A marker the console hides is sent as DELETE.
"""

from __future__ import annotations

import numpy as np

from console.scene import COLORS, OTP_KINDS, ellipsoid_of
from console.session import TickResult
from robot.ros.node import ensure_node

OTP_RADIUS = 0.03  # m, as the scene's markers
TARGET_RADIUS = 0.02
PATH_WIDTH = 0.01
UNCERTAINTY_ALPHA = 0.18
TOPIC_PREFIX = "/handover"
GATE_FIELDS = ("learned_share", "model_free_share", "hand_share", "novelty_m")


class EstimatePublisher:
    """Publishes each new estimate of the console's session.

    Args:
        master_uri: the ROS master.
        frame_id: the robot's base frame (Baxter: `base`).
    """

    def __init__(self, master_uri: str, frame_id: str = "base") -> None:
        ensure_node(master_uri)
        import rospy
        from geometry_msgs.msg import PointStamped
        from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String
        from visualization_msgs.msg import Marker, MarkerArray

        self._rospy = rospy
        self._PointStamped, self._String, self._Marker, self._MarkerArray = PointStamped, String, Marker, MarkerArray
        self._Float64MultiArray, self._MultiArrayDimension = Float64MultiArray, MultiArrayDimension
        self.frame_id = frame_id
        self._otp_pubs = {k: rospy.Publisher(f"{TOPIC_PREFIX}/{k}_otp", PointStamped, queue_size=5) for k in OTP_KINDS}
        self._state_pub = rospy.Publisher(f"{TOPIC_PREFIX}/state", String, queue_size=5)
        self._gate_pub = rospy.Publisher(f"{TOPIC_PREFIX}/gate", Float64MultiArray, queue_size=5)
        self._marker_pub = rospy.Publisher(f"{TOPIC_PREFIX}/markers", MarkerArray, queue_size=5)
        self._last = None
        self.published = 0

    def __call__(self, result: TickResult) -> None:
        """A console tick listener: publishes when the tick brought a new estimate."""
        if result.estimate is self._last:
            return
        self._last = result.estimate
        self.publish(result)

    def publish(self, r: TickResult) -> None:
        e = r.estimate
        stamp = self._rospy.Time.now()
        values: dict[str, tuple[np.ndarray | None, np.ndarray | None]] = {k: (None, None) for k in OTP_KINDS}
        if e is not None:
            values = {
                "static": (e.static_otp, e.static_cov),
                "dynamic": (e.dynamic_otp, e.dynamic_cov),
                "integrated": (e.integrated_otp, e.integrated_cov),
            }
        for kind, (otp, _) in values.items():
            if otp is not None and np.all(np.isfinite(otp)):
                msg = self._PointStamped()
                msg.header.stamp, msg.header.frame_id = stamp, self.frame_id
                msg.point.x, msg.point.y, msg.point.z = (float(v) for v in otp)
                self._otp_pubs[kind].publish(msg)
        self._state_pub.publish(self._String(data="no giver" if e is None else e.state.value))
        if e is not None and e.gate is not None:
            dim = self._MultiArrayDimension(label=",".join(GATE_FIELDS), size=len(GATE_FIELDS), stride=len(GATE_FIELDS))
            gate = self._Float64MultiArray(data=[*e.gate.weights.shares, e.gate.weights.novelty])
            gate.layout.dim = [dim]
            self._gate_pub.publish(gate)
        self._marker_pub.publish(self.markers(r, stamp))
        self.published += 1

    def markers(self, r: TickResult, stamp) -> object:  # noqa: ANN001 (rospy.Time) -> MarkerArray
        """The MarkerArray of one tick (what the console's scene draws)."""
        M = self._Marker
        e = r.estimate
        active = e is not None and e.state.value != "idle"
        out = self._MarkerArray()
        values: dict[str, tuple[np.ndarray | None, np.ndarray | None]] = {k: (None, None) for k in OTP_KINDS}
        if e is not None:
            values = {
                "static": (e.static_otp, e.static_cov),
                "dynamic": (e.dynamic_otp, e.dynamic_cov),
                "integrated": (e.integrated_otp, e.integrated_cov),
            }
        for i, (kind, (otp, cov)) in enumerate(values.items()):
            # While idle only the static OTP (where a handover would go) is meaningful.
            show = otp is not None and bool(np.all(np.isfinite(otp))) and (active or kind == "static")
            sphere = self._marker("otp", i, M.SPHERE, stamp, show, COLORS[kind], 1.0)
            ellipsoid = self._marker("uncertainty", i, M.SPHERE, stamp, show and cov is not None, COLORS[kind], UNCERTAINTY_ALPHA)
            if show:
                sphere.pose.position.x, sphere.pose.position.y, sphere.pose.position.z = (float(v) for v in otp)  # type: ignore[union-attr]  # show implies otp is not None
                sphere.scale.x = sphere.scale.y = sphere.scale.z = 2 * OTP_RADIUS
                if cov is not None:
                    wxyz, semi = ellipsoid_of(cov)
                    ellipsoid.pose.position = sphere.pose.position
                    q = ellipsoid.pose.orientation
                    q.w, q.x, q.y, q.z = (float(v) for v in wxyz)
                    ellipsoid.scale.x, ellipsoid.scale.y, ellipsoid.scale.z = (2 * s for s in semi)  # RViz scales are diameters
            out.markers += [sphere, ellipsoid]
        hand = e.hand_path if active and e is not None else None
        robot = r.planned_gripper_path if active else None
        out.markers.append(self._path("hand_path", hand, stamp, COLORS["hand_path"]))
        out.markers.append(self._path("gripper_path", robot, stamp, COLORS["robot_path"]))
        has_target = robot is not None and len(robot) > 1
        target = self._marker("gripper_target", 0, M.SPHERE, stamp, has_target, COLORS["clamped"], 1.0)
        if has_target:
            target.pose.position.x, target.pose.position.y, target.pose.position.z = (float(v) for v in robot[-1])  # type: ignore[index]  # has_target implies robot is not None
            target.scale.x = target.scale.y = target.scale.z = 2 * TARGET_RADIUS
        out.markers.append(target)
        return out

    def _marker(self, ns: str, mid: int, kind: int, stamp, show: bool, rgb: tuple[int, int, int], alpha: float):  # noqa: ANN001, ANN202
        m = self._Marker()
        m.header.stamp, m.header.frame_id = stamp, self.frame_id
        m.ns, m.id, m.type = ns, mid, kind
        m.action = m.ADD if show else m.DELETE
        m.pose.orientation.w = 1.0
        m.color.r, m.color.g, m.color.b = (c / 255.0 for c in rgb)
        m.color.a = alpha
        return m

    def _path(self, ns: str, path: np.ndarray | None, stamp, rgb: tuple[int, int, int]):  # noqa: ANN001, ANN202
        from geometry_msgs.msg import Point

        show = path is not None and len(path) > 1 and bool(np.all(np.isfinite(path)))
        m = self._marker(ns, 0, self._Marker.LINE_STRIP, stamp, show, rgb, 1.0)
        if show:
            m.scale.x = PATH_WIDTH
            m.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in path]  # type: ignore[union-attr]  # show implies path is not None
        return m

    def close(self) -> None:
        for pub in (*self._otp_pubs.values(), self._state_pub, self._marker_pub):
            pub.unregister()


__all__ = ["EstimatePublisher", "OTP_RADIUS", "PATH_WIDTH", "TARGET_RADIUS", "TOPIC_PREFIX", "UNCERTAINTY_ALPHA"]
