"""A roscore and project nodes on this machine's loopback, for benchmarks and tests.

Everything stays on 127.0.0.1: `ROS_MASTER_URI=http://127.0.0.1:<port>` and `ROS_IP=127.0.0.1`
for roscore and for every node started as a subprocess. The Baxter stand-in
(`robot.ros.baxter_standin`) reports what it received on request (`read_report`).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import xmlrpc.client
from pathlib import Path
from typing import Any

PROJECT_ROOT = Path(__file__).resolve().parents[2]  # for `python -m robot.ros...` in a checkout


def free_loopback_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def loopback_env(master_uri: str, ros_home: Path) -> dict[str, str]:
    """This process's environment for a node on `master_uri`, loopback only, logs under `ros_home`."""
    env = dict(os.environ)
    env.update({"ROS_MASTER_URI": master_uri, "ROS_IP": "127.0.0.1", "ROS_HOME": str(ros_home), "PYTHONUNBUFFERED": "1"})
    env.pop("ROS_HOSTNAME", None)
    env["PYTHONPATH"] = str(PROJECT_ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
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
        while time.monotonic() < deadline:
            try:
                if self._master_code("getSystemState") == 1 and self._rosout_up():
                    return
            except OSError:
                pass
            time.sleep(0.2)
        raise RuntimeError(f"roscore on port {self.port} did not start within {timeout} s")

    def is_up(self) -> bool:
        """Whether this roscore's process runs and its master answers."""
        if self.proc is None or self.proc.poll() is not None:
            return False
        try:
            return self._master_code("getSystemState") == 1
        except OSError:
            return False

    def _rosout_up(self) -> bool:
        return self._master_code("lookupNode", "/rosout") == 1

    def _master_code(self, method: str, *args: str) -> int:
        """The status code (1: success) of a ROS master API call (XML-RPC: code, message, value)."""
        reply: Any = getattr(xmlrpc.client.ServerProxy(self.uri), method)("/handover", *args)
        return int(reply[0])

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
    """A Python node of the project run as a subprocess (`python -m MODULE ARGS`); `ready`: a line its log prints once up."""

    def __init__(self, roscore: Roscore, module: str, *args: str, ready: str | None = None, timeout: float = 60.0) -> None:
        self.log_path = roscore.ros_home / f"{module.replace('.', '_')}-{time.time():.3f}.log"
        self._log = open(self.log_path, "wb")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", module, *args],
            env=loopback_env(roscore.uri, roscore.ros_home),
            stdout=self._log,
            stderr=subprocess.STDOUT,
            cwd=PROJECT_ROOT,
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


def read_report(report_pub, path: Path, timeout: float = 5.0) -> dict:  # noqa: ANN001 (a rospy Publisher of std_msgs/String)
    """Ask the stand-in for its report (the file name on /standin/report) and read it."""
    from std_msgs.msg import String

    if path.exists():
        path.unlink()
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        report_pub.publish(String(data=str(path)))
        for _ in range(10):
            if path.exists():
                return dict(json.loads(path.read_text(encoding="utf-8")))
            time.sleep(0.05)
    raise RuntimeError("the Baxter stand-in did not write its report")


__all__ = ["PROJECT_ROOT", "Node", "Roscore", "free_loopback_port", "loopback_env", "read_report"]
