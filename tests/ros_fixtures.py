"""A real roscore on a free loopback port for the ROS tests, and helpers to start nodes.

Everything stays on 127.0.0.1: `ROS_MASTER_URI=http://127.0.0.1:<free port>` and
`ROS_IP=127.0.0.1` for roscore, for this process's rospy node and for every node started as a
subprocess. The tests skip (with the reason) only when ROS 1 is not installed; `.ci/run`
installs it.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from robot.ros.environment import INSTALL_HINT, ros_installed
from robot.ros.local_master import Node, Roscore, loopback_env, read_report  # noqa: F401 (the tests' names for them)
from robot.ros.local_master import free_loopback_port as free_port

ROS_MISSING = not ros_installed() or shutil.which("roscore") is None
if ROS_MISSING and os.environ.get("HANDOVER_REQUIRE_ROS"):
    raise RuntimeError(f"HANDOVER_REQUIRE_ROS is set (.ci/run) but ROS 1 is not installed: {INSTALL_HINT}")
requires_ros = pytest.mark.skipif(ROS_MISSING, reason=f"ROS 1 not installed ({INSTALL_HINT})")


@pytest.fixture(scope="session")
def session_roscore() -> Iterator[Roscore]:
    """One roscore for the whole test session (rospy allows one master per process)."""
    if ROS_MISSING:
        pytest.skip(f"ROS 1 not installed ({INSTALL_HINT})")
    home = Path(tempfile.mkdtemp(prefix="handover-ros-"))
    core = Roscore(free_port(), home)
    core.start()
    os.environ["ROS_MASTER_URI"] = core.uri
    os.environ["ROS_IP"] = "127.0.0.1"
    os.environ["ROS_HOME"] = str(home)
    from robot.ros.node import ensure_node

    ensure_node(core.uri, "handover_tests")
    yield core
    core.kill()
    shutil.rmtree(home, ignore_errors=True)


@pytest.fixture
def roscore(session_roscore: Roscore) -> Roscore:
    """The session's roscore, started again on its port if an earlier test left it dead (a test
    that kills the master and failed before its restart): rospy blocks without one."""
    if not session_roscore.is_up():
        session_roscore.kill()
        session_roscore.start()
    return session_roscore


def wait_for(predicate, timeout: float, what: str, period: float = 0.02) -> None:  # noqa: ANN001
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(period)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")
