"""`handover console --robot sim|ros[:MASTER_URI] [--arm left|right]` and `--source ros-tf`: the ROS glue.

Kept apart from `console.cli` so the console without ROS never imports any of it. With
`--robot ros` or `--source ros-tf` the console is one ROS node; it then also publishes its
estimates (`console.ros_publisher`) for RViz.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

from console.session import ArmFactory
from estimators.io.model_folder import HandoverModel


@dataclass(frozen=True)
class RobotChoice:
    """What `--robot` / `--arm` / `--source` ask for.

    Attributes:
        arm_factory: builds the arm (None: the simulated arm).
        arm_side: the limb to drive, or None for the model's arm.
        ros_master: the ROS master the console talks to, or None without ROS.
    """

    arm_factory: ArmFactory | None
    arm_side: str | None
    ros_master: str | None


def robot_choice(robot: str, arm: str | None, source: str, model: HandoverModel) -> RobotChoice:
    """Parse the options (ValueError with one line on bad input or a missing ROS)."""
    from robot.ros.environment import RosUnavailable, master_uri_from_spec

    model_arm = model.dynamic.arm or "right"
    if arm is not None and arm != model_arm:
        print(
            f"warning: --arm {arm}: model {model.name!r} was taught on the {model_arm} arm; the {arm} arm's reach is planned by IK alone",
            file=sys.stderr,
        )
    masters = []
    factory = None
    if robot != "sim":
        if robot != "ros" and not robot.startswith("ros:"):
            raise ValueError(f"--robot: expected sim, ros or ros:http://HOST:PORT, got {robot!r}")
        uri = master_uri_from_spec(robot, "ros")
        try:
            from robot.ros.baxter_arm import ros_arm_factory
        except RosUnavailable as err:
            raise ValueError(f"--robot {robot}: {err}") from None
        factory = ros_arm_factory(uri)
        masters.append(uri)
    if source == "ros-tf" or source.startswith("ros-tf:"):
        masters.append(master_uri_from_spec(source, "ros-tf"))
    import os
    from urllib.parse import urlparse

    from robot.ros.environment import LOOPBACK

    for uri in set(masters):
        if urlparse(uri).hostname not in LOOPBACK and not (os.environ.get("ROS_IP") or os.environ.get("ROS_HOSTNAME")):
            print(
                f"warning: ROS master {uri} is on the network and neither ROS_IP nor ROS_HOSTNAME is set: the robot must resolve this computer's host name (set ROS_IP to this computer's address on the robot's network)",
                file=sys.stderr,
            )
    if len(set(masters)) > 1:
        raise ValueError(
            f"--robot and --source name different ROS masters ({masters[0]} and {masters[1]}); one console is one ROS node"
        )
    return RobotChoice(factory, arm, masters[0] if masters else None)


def attach_estimate_publisher(app, master_uri: str) -> None:  # noqa: ANN001 (console.app.ConsoleApp)
    """Publish every new estimate of `app` on /handover/* (PointStamped, state, MarkerArray)."""
    from console.ros_publisher import EstimatePublisher

    app.tick_listeners.append(EstimatePublisher(master_uri))


__all__ = ["RobotChoice", "attach_estimate_publisher", "robot_choice"]
