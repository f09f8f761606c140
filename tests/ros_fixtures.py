"""A real roscore on a free loopback port for the ROS tests, and helpers to start nodes.

Everything stays on 127.0.0.1: `ROS_MASTER_URI=http://127.0.0.1:<free port>` and
`ROS_IP=127.0.0.1` for roscore, for this process's rospy node and for every node started as a
subprocess. The tests skip (with the reason) only when ROS 1 is not installed; `.ci/run`
installs it.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from robot.ros.environment import INSTALL_HINT, ros_installed

REPO = Path(__file__).resolve().parent.parent
ROS_MISSING = not ros_installed() or shutil.which("roscore") is None
if ROS_MISSING and os.environ.get("HANDOVER_REQUIRE_ROS"):
    raise RuntimeError(f"HANDOVER_REQUIRE_ROS is set (.ci/run) but ROS 1 is not installed: {INSTALL_HINT}")
requires_ros = pytest.mark.skipif(ROS_MISSING, reason=f"ROS 1 not installed ({INSTALL_HINT})")


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def loopback_env(master_uri: str, ros_home: Path) -> dict[str, str]:
    env = dict(os.environ)
    env.update({"ROS_MASTER_URI": master_uri, "ROS_IP": "127.0.0.1", "ROS_HOME": str(ros_home), "PYTHONUNBUFFERED": "1"})
    env.pop("ROS_HOSTNAME", None)
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


class Roscore:
    """roscore on `port` (its own process group, so kill() ends rosmaster and rosout too)."""

    def __init__(self, port: int, ros_home: Path) -> None:
        self.port = port
        self.uri = f"http://127.0.0.1:{port}"
        self.ros_home = ros_home
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self, timeout: float = 60.0) -> None:
        log = open(self.ros_home / f"roscore-{time.time():.0f}.log", "wb")
        self.proc = subprocess.Popen(
            ["roscore", "-p", str(self.port)],
            env=loopback_env(self.uri, self.ros_home),
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        deadline = time.monotonic() + timeout
        import xmlrpc.client

        while time.monotonic() < deadline:
            try:
                code, _, _ = xmlrpc.client.ServerProxy(self.uri).getSystemState("/test")
                if code == 1 and self._rosout_up():
                    return
            except OSError:
                pass
            time.sleep(0.2)
        raise RuntimeError(f"roscore on port {self.port} did not start within {timeout} s")

    def _rosout_up(self) -> bool:
        import xmlrpc.client

        code, _, uri = xmlrpc.client.ServerProxy(self.uri).lookupNode("/test", "/rosout")
        return code == 1

    def kill(self) -> None:
        """SIGKILL roscore and the rosmaster and rosout it started (roslaunch gives them sessions of their own)."""
        if self.proc is not None and self.proc.poll() is None:
            children = _children(self.proc.pid)
            os.killpg(self.proc.pid, signal.SIGKILL)
            for pid in children:
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            self.proc.wait(timeout=10)
        self.proc = None


def _children(pid: int) -> list[int]:
    """Direct children of `pid` (Linux /proc)."""
    out: list[int] = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    return out


class Node:
    """A Python node of the project run as a subprocess (`python -m MODULE ARGS`)."""

    def __init__(self, roscore: Roscore, module: str, *args: str, ready: str | None = None, timeout: float = 60.0) -> None:
        self.log_path = roscore.ros_home / f"{module.replace('.', '_')}-{time.time():.3f}.log"
        self._log = open(self.log_path, "wb")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", module, *args],
            env=loopback_env(roscore.uri, roscore.ros_home),
            stdout=self._log,
            stderr=subprocess.STDOUT,
            cwd=REPO,
            start_new_session=True,
        )
        if ready is not None:
            deadline = time.monotonic() + timeout
            while ready not in self.log_path.read_text(errors="replace"):
                if self.proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"{module} did not start: {self.log_path.read_text(errors='replace')[-2000:]}")
                time.sleep(0.1)

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=10)
        self._log.close()

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")


@pytest.fixture(scope="session")
def roscore() -> Iterator[Roscore]:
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


def read_report(node_topic_pub, path: Path, timeout: float = 5.0) -> dict:  # noqa: ANN001
    """Ask the stand-in for its report (std_msgs/String on /standin/report) and read it."""
    from std_msgs.msg import String

    if path.exists():
        path.unlink()
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        node_topic_pub.publish(String(data=str(path)))
        for _ in range(10):
            if path.exists():
                return json.loads(path.read_text(encoding="utf-8"))
            time.sleep(0.05)
    raise RuntimeError("the stand-in did not write its report")


def wait_for(predicate, timeout: float, what: str, period: float = 0.02) -> None:  # noqa: ANN001
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(period)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")
