"""`--source ros-tf[:MASTER_URI]`: OpenNI / NI mate skeleton TF frames, looked up in Baxter's base.

OpenNI-family trackers (openni_tracker, NI mate's ROS output) publish one TF frame per joint
and user: `head_1`, `neck_1`, `torso_1`, `left_shoulder_1`, `left_elbow_1`, `left_hand_1`, …
(`<joint>_<user id>`, any case) as children of the sensor's frame. `RosTfSource` listens to
/tf for those frames' samples and, 30 times a second, looks each new sample up in the robot's
`base` frame at its own stamp (tf2 chains the sensor's frame to the robot's through whatever
TF tree is published, e.g. a calibrated `base -> openni_depth_frame`). One tracker sample of a
user is the joints stamped within `SAMPLE_WINDOW_S` of each other, each joint once
(openni_tracker stamps each joint separately); a joint the tracker did not publish in a sample is untracked in that frame.
So every tracker sample reaches the cleaning and the engine once, with the tracker's time,
however the lookups and the tracker's rate interleave. Joints not used (knees, feet) are ignored.
"""

from __future__ import annotations

import re
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from estimators.geometry.frames import BodiesFrame
from estimators.io.recordings import SKELETON_JOINTS
from robot.ros.node import ensure_node

TF_RATE_HZ = 30.0
SAMPLE_WINDOW_S = 0.005  # joints stamped this close together are one tracker sample
BASE_FRAME = "base"
JOINTS = SKELETON_JOINTS  # the OpenNI tracker publishes the joints a recording holds
FRAME_NAME = re.compile(r"^/?(?P<joint>[a-z_]+?)_(?P<user>\d+)$")
MAX_QUEUED = 300  # frames kept for a console loop that stalls (10 s)


@dataclass
class TfStats:
    """What the source has seen (for the operator).

    Attributes:
        lookups: lookup rounds made (30 a second).
        frames: robot-frame bodies frames delivered (one per tracker sample).
        users: user ids seen so far.
        lookup_failures: joint lookups that failed (no TF path to `base`, extrapolation).
        last_error: the newest lookup failure, or "".
    """

    lookups: int = 0
    frames: int = 0
    users: int = 0
    lookup_failures: int = 0
    last_error: str = ""


@dataclass
class _Sample:
    """One user's joints from one tracker sample: joint -> (rospy.Time stamp, TF frame)."""

    first: float
    newest: float
    user: int
    joints: dict[str, tuple[object, str]]


def _skeleton_key(name: str) -> tuple[int, str] | None:
    m = FRAME_NAME.match(name.lower())
    return (int(m.group("user")), m.group("joint")) if m and m.group("joint") in JOINTS else None


def skeleton_frames(names: list[str]) -> dict[tuple[int, str], str]:
    """(user id, joint) -> TF frame name, for the OpenNI-style joint frames among `names`."""
    out: dict[tuple[int, str], str] = {}
    for name in names:
        key = _skeleton_key(name)
        if key is not None:
            out[key] = name.lstrip("/")
    return out


class RosTfSource:
    """Skeletons from TF (robot base frame; times on the tracker's clock).

    Args:
        master_uri: the ROS master.
        base_frame: the robot's base frame (Baxter: `base`).
        rate_hz: lookups per second.
    """

    kind = "ros-tf"

    def __init__(self, master_uri: str, base_frame: str = BASE_FRAME, rate_hz: float = TF_RATE_HZ) -> None:
        ensure_node(master_uri)
        import rospy
        import tf2_ros

        self._rospy = rospy
        self._tf2 = tf2_ros
        self.base_frame = base_frame
        self.label = f"ROS TF skeleton frames (OpenNI names) in {base_frame!r} via {master_uri}"
        self.stats = TfStats()
        self.buffer = tf2_ros.Buffer(cache_time=rospy.Duration(10.0))
        self.listener = tf2_ros.TransformListener(self.buffer)
        from tf2_msgs.msg import TFMessage

        self._tf_sub = rospy.Subscriber(
            "/tf", TFMessage, self._on_tf, queue_size=1000
        )  # ~20 s of a tracker: no sample dropped by a busy process
        self._period = 1.0 / rate_hz
        self._lock = threading.Lock()
        self._queue: deque[BodiesFrame] = deque(maxlen=MAX_QUEUED)
        self._names: dict[str, tuple[int, str] | None] = {}  # TF frame -> (user, joint), None if not a joint
        self._pending: list[tuple] = []  # (stamp s, user, joint, TF frame, rospy.Time stamp) arrived
        self._last_stamp: dict[int, float] = {}
        self._newest_t = -np.inf
        self._running = True
        self._thread = threading.Thread(target=self._run, name="ros-tf-source", daemon=True)
        self._thread.start()

    def _on_tf(self, msg) -> None:  # noqa: ANN001 (tf2_msgs/TFMessage)
        arrivals = []
        for ts in msg.transforms:
            name = ts.child_frame_id
            if name not in self._names:
                self._names[name] = _skeleton_key(name)
            key = self._names[name]
            if key is not None:
                # The stamp itself is kept: epoch seconds as a float lose the nanoseconds.
                arrivals.append((ts.header.stamp.to_sec(), key[0], key[1], name.lstrip("/"), ts.header.stamp))
        if arrivals:
            with self._lock:
                self._pending += arrivals

    def sample(self) -> list[BodiesFrame]:
        """The tracker samples that arrived since the last call, looked up in `base`, oldest first."""
        self.stats.lookups += 1
        with self._lock:
            pending, self._pending = self._pending, []
        groups: list[_Sample] = []
        filling: dict[int, _Sample] = {}  # user -> the sample being gathered
        for stamp, user, joint, frame, stamp_ros in sorted(pending, key=lambda a: a[0]):
            g = filling.get(user)
            # A joint seen again is the next sample, however close in time.
            if g is None or stamp - g.first > SAMPLE_WINDOW_S or joint in g.joints:
                g = filling[user] = _Sample(stamp, stamp, user, {})
                groups.append(g)
            g.newest = stamp
            g.joints[joint] = (stamp_ros, frame)
        frames: list[BodiesFrame] = []
        for g in sorted(groups, key=lambda g: g.newest):
            t, user, joints = g.newest, g.user, g.joints
            if t <= self._last_stamp.get(user, -np.inf):
                continue  # not newer than what was delivered (a replayed or re-sent sample)
            body: dict[str, np.ndarray] = {}
            for joint, (stamp_ros, frame) in joints.items():
                try:
                    tf = self.buffer.lookup_transform(self.base_frame, frame, stamp_ros)
                except (self._tf2.LookupException, self._tf2.ConnectivityException, self._tf2.ExtrapolationException) as err:
                    self.stats.lookup_failures += 1
                    self.stats.last_error = f"{frame} -> {self.base_frame}: {err}"
                    continue
                v = tf.transform.translation
                p = np.array([v.x, v.y, v.z], dtype=float)
                if np.all(np.isfinite(p)):
                    body[joint] = p
            if not body:
                continue
            self._last_stamp[user] = t
            # Users sampled at the same instant share a frame, as the other sources deliver them.
            if frames and t - frames[-1].t < SAMPLE_WINDOW_S and user not in frames[-1].bodies:
                frames[-1].bodies[user] = body
            else:
                frames.append(BodiesFrame(float(max(t, self._newest_t + 1e-6)), {user: body}, "robot"))
                self._newest_t = frames[-1].t
        self.stats.users = len(self._last_stamp)
        return frames

    def _run(self) -> None:
        next_t = time.perf_counter()
        while self._running and not self._rospy.is_shutdown():
            next_t += self._period
            try:
                frames = self.sample()
            except Exception as err:  # live input never stops the source
                self.stats.last_error = f"{type(err).__name__}: {err}"
                frames = []
            if frames:
                with self._lock:
                    self._queue.extend(frames)
                    self.stats.frames += len(frames)
            time.sleep(max(0.0, next_t - time.perf_counter()))

    def poll(self, now: float) -> list[BodiesFrame]:
        with self._lock:
            out = list(self._queue)
            self._queue.clear()
        return out

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=1.0)
        self._tf_sub.unregister()
        try:
            self.listener.unregister()
        except AttributeError:
            self.listener.tf_sub.unregister()
            self.listener.tf_static_sub.unregister()


def ros_tf_source(spec: str) -> RosTfSource:
    """The source of `--source ros-tf[:MASTER_URI]` (ValueError naming the spec on bad input)."""
    from robot.ros.environment import RosUnavailable, master_uri_from_spec

    uri = master_uri_from_spec(spec, "ros-tf")
    try:
        return RosTfSource(uri)
    except RosUnavailable as err:
        raise ValueError(f"--source {spec}: {err}") from None


__all__ = [
    "BASE_FRAME",
    "FRAME_NAME",
    "JOINTS",
    "MAX_QUEUED",
    "RosTfSource",
    "SAMPLE_WINDOW_S",
    "TF_RATE_HZ",
    "TfStats",
    "ros_tf_source",
    "skeleton_frames",
]
