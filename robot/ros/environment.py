"""Reaching ROS 1 (Debian's packages) from the project's Python, only when asked for.

Debian bookworm's `ros-core`, `python3-rospy`, `python3-genpy`, `python3-tf2-ros` and the
`python3-*-msgs` packages install into `/usr/lib/python3/dist-packages` for Debian's
`/usr/bin/python3` (3.11). The ROS client libraries are pure Python (tf2's small C extension is
built for CPython 3.11), so any 3.11 venv can use them. `require_ros()` appends that folder to
the END of `sys.path` (the venv's own packages keep precedence) the first time `--robot ros`,
`--source ros-tf` or a ROS test needs rospy, and only if rospy is not importable already.
`HANDOVER_ROS_PYTHONPATH` (colon-separated) overrides the folder. Nothing here runs when ROS is
not used, so the console without ROS installs and runs as before.

`ros_environment(master_uri)` sets `ROS_MASTER_URI` and, for a loopback master, `ROS_IP` =
127.0.0.1 (otherwise rospy advertises the host name, which may resolve to a network address).
"""

from __future__ import annotations

import os
import sys
from urllib.parse import urlparse

DEBIAN_ROS_PYTHON = "/usr/lib/python3/dist-packages"
DEFAULT_MASTER_URI = "http://127.0.0.1:11311"
LOOPBACK = ("127.0.0.1", "localhost", "::1")
INSTALL_HINT = (
    "install Debian's ROS 1 packages: apt-get install ros-core python3-rospy python3-genpy python3-sensor-msgs "
    "python3-std-msgs python3-geometry-msgs python3-visualization-msgs python3-tf2-ros (README: Real robot)"
)


class RosUnavailable(ImportError):
    """ROS 1's Python packages cannot be imported (the message says what to install)."""


def ros_python_paths() -> list[str]:
    """Folders searched for rospy when the interpreter cannot import it on its own."""
    override = os.environ.get("HANDOVER_ROS_PYTHONPATH")
    return [p for p in (override.split(":") if override else [DEBIAN_ROS_PYTHON]) if p]


def require_ros() -> None:
    """Make rospy, genpy, tf2_ros and the message packages importable, or raise RosUnavailable."""
    try:
        import rospy  # noqa: F401

        return
    except ImportError:
        pass
    for path in ros_python_paths():
        if os.path.isdir(path) and path not in sys.path:
            sys.path.append(path)  # at the end: never shadows the venv's numpy & co.
    try:
        import genpy  # noqa: F401
        import rospy  # noqa: F401
        import tf2_ros  # noqa: F401
    except ImportError as err:
        raise RosUnavailable(f"ROS 1 is not available to {sys.executable} ({err}); {INSTALL_HINT}") from None


def ros_installed() -> bool:
    """True when rospy can be found (without touching `sys.path`)."""
    import importlib.util

    if importlib.util.find_spec("rospy") is not None:
        return True
    return any(
        os.path.isfile(os.path.join(p, "rospy", "__init__.py")) and os.path.isdir(os.path.join(p, "tf2_ros"))
        for p in ros_python_paths()
    )


def ros_available() -> bool:
    """True when `require_ros()` succeeds (for skipping tests and greying out options)."""
    try:
        require_ros()
        return True
    except RosUnavailable:
        return False


def check_master_uri(uri: str) -> str:
    """`uri` if it is http://HOST:PORT, else ValueError saying what is expected."""
    parsed = urlparse(uri)
    if parsed.scheme != "http" or not parsed.hostname or parsed.port is None:
        raise ValueError(f"ROS master URI {uri!r}: expected http://HOST:PORT, e.g. http://011502P0001.local:11311")
    return uri


def master_uri_from_spec(spec: str, prefix: str) -> str:
    """The master URI in `--robot ros[:URI]` / `--source ros-tf[:URI]` (default $ROS_MASTER_URI or loopback)."""
    if spec == prefix:
        return check_master_uri(os.environ.get("ROS_MASTER_URI", DEFAULT_MASTER_URI))
    if not spec.startswith(prefix + ":"):
        raise ValueError(f"expected {prefix} or {prefix}:http://HOST:PORT, got {spec!r}")
    return check_master_uri(spec[len(prefix) + 1 :])


def ros_environment(master_uri: str) -> None:
    """Point this process's ROS nodes at `master_uri`; loopback masters get ROS_IP=127.0.0.1."""
    os.environ["ROS_MASTER_URI"] = check_master_uri(master_uri)
    if urlparse(master_uri).hostname in LOOPBACK and not os.environ.get("ROS_IP") and not os.environ.get("ROS_HOSTNAME"):
        os.environ["ROS_IP"] = "127.0.0.1"


def master_host_port(master_uri: str) -> tuple[str, int]:
    parsed = urlparse(check_master_uri(master_uri))
    return parsed.hostname or "127.0.0.1", int(parsed.port or 11311)


__all__ = [
    "DEBIAN_ROS_PYTHON",
    "DEFAULT_MASTER_URI",
    "INSTALL_HINT",
    "LOOPBACK",
    "RosUnavailable",
    "check_master_uri",
    "master_host_port",
    "master_uri_from_spec",
    "require_ros",
    "ros_available",
    "ros_environment",
    "ros_installed",
    "ros_python_paths",
]
