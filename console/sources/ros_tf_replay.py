"""Replay a recording as an OpenNI tracker's TF frames (`head_1`, `left_hand_1`, …).

    python -m console.sources.ros_tf_replay RECORDING.csv [--master URI] [--parent base] [--user 1] [--wait-subscribers N]

Each row is published at its own time as one TFMessage on /tf: every tracked joint as frame
`<joint>_<user>`, child of `--parent` (default `base`: the recording's robot-frame positions,
through its sidecar's sensor pose). Untracked (NaN) joints are left out, as a tracker does.
Stamps are the start time plus the row's `t`, as a tracker stamps its samples. For tests, for
RViz, and to try `handover console --source ros-tf` without a tracker.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time

import numpy as np

from estimators.geometry.frames import frames_of
from estimators.geometry.sensor_pose import sensor_pose_of
from estimators.io.recordings import read_recording
from robot.ros.node import ensure_node


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m console.sources.ros_tf_replay", description="Publish a recording's skeleton as OpenNI-style TF frames."
    )
    p.add_argument("recording", help="a recording (CSV, with its optional JSON sidecar)")
    p.add_argument(
        "--master",
        default=os.environ.get("ROS_MASTER_URI", "http://127.0.0.1:11311"),
        help="ROS master URI (default $ROS_MASTER_URI)",
    )
    p.add_argument("--parent", default="base", help="parent frame of the joint frames (default: base)")
    p.add_argument("--user", type=int, default=1, help="tracker user id in the frame names (default: 1)")
    p.add_argument(
        "--wait-subscribers",
        type=int,
        default=0,
        metavar="N",
        help="start only once N subscriptions to /tf are connected (default 0)",
    )
    args = p.parse_args(argv)
    try:
        rec = read_recording(args.recording)
        ensure_node(args.master, "tf_replay")
    except ValueError as err:
        print(f"ros_tf_replay: {err}", file=sys.stderr)
        return 2
    import rospy
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage

    frames = list(frames_of(rec, sensor_pose_of(rec)))
    pub = rospy.Publisher("/tf", TFMessage, queue_size=100)
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    signal.signal(signal.SIGINT, lambda *_: done.set())
    if args.wait_subscribers:
        while pub.get_num_connections() < args.wait_subscribers and not done.is_set():
            time.sleep(0.05)
        time.sleep(0.5)  # the subscriber's TF buffer is ready
    t_first = frames[0].t
    start_wall = time.perf_counter()
    start_stamp = rospy.Time.now().to_sec()
    print(f"ros_tf_replay: start_stamp={start_stamp:.9f} rows={len(frames)}", flush=True)
    for f in frames:
        dt = f.t - t_first
        delay = start_wall + dt - time.perf_counter()
        if delay > 0 and done.wait(delay):
            break
        stamp = rospy.Time.from_sec(start_stamp + dt)
        msg = TFMessage()
        for joint, pos in f.joints.items():
            if not np.all(np.isfinite(pos)):
                continue
            ts = TransformStamped()
            ts.header.stamp = stamp
            ts.header.frame_id = args.parent
            ts.child_frame_id = f"{joint}_{args.user}"
            ts.transform.translation.x, ts.transform.translation.y, ts.transform.translation.z = (float(v) for v in pos)
            ts.transform.rotation.w = 1.0
            msg.transforms.append(ts)
        if msg.transforms:
            pub.publish(msg)
    print("ros_tf_replay: done", flush=True)
    done.wait(1.0)  # let the last messages go out
    rospy.signal_shutdown("replay finished")
    return 0


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["main"]
