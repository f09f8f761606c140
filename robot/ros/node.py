"""One rospy node per process, shared by the arm, the TF source and the estimate publisher.

rospy allows a single `init_node` per process and never re-registers with a master that was
restarted. `ensure_node(master_uri)` starts the node once (no signal handlers: the console owns
Ctrl+C). `MasterWatch` checks the master's TCP port a few times a second and, when a master
comes back after an outage, registers this node's publishers and subscribers with it again, so
other nodes can find them without restarting the console (live connections survive an outage
on their own: topics flow peer to peer).
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable

from robot.ros.environment import master_host_port, require_ros, ros_environment

MASTER_CHECK_PERIOD_S = 0.25
MASTER_CONNECT_TIMEOUT_S = 0.2

_lock = threading.Lock()
_node_master: str | None = None


def ensure_node(master_uri: str, name: str = "handover_console") -> None:
    """Start this process's ROS node against `master_uri` (once); ValueError if the master differs or is down."""
    global _node_master
    with _lock:
        if _node_master is not None:
            if _node_master != master_uri:
                raise ValueError(f"ROS: this process already talks to the master at {_node_master}; cannot also use {master_uri}")
            return
        ros_environment(master_uri)
        require_ros()
        if not master_reachable(master_uri, timeout=1.0):
            raise ValueError(
                f"ROS master at {master_uri} is not reachable (is roscore / the robot running? is ROS_MASTER_URI right?)"
            )
        import rospy

        rospy.init_node(name, anonymous=True, disable_signals=True)
        _node_master = master_uri


def master_reachable(master_uri: str, timeout: float = MASTER_CONNECT_TIMEOUT_S) -> bool:
    """True when something accepts TCP connections on the master's port."""
    host, port = master_host_port(master_uri)
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return True
    except OSError:
        return False


def reregister_with_master() -> None:
    """Register every publisher and subscriber of this node with the (restarted) master."""
    from rospy.impl.registration import Registration, RegManager, get_registration_listeners, get_topic_manager

    managers = [listener for listener in get_registration_listeners().listeners if isinstance(listener, RegManager)]
    tm = get_topic_manager()
    for manager in managers:
        for name, data_type in tm.get_publications():
            manager.reg_added(name, data_type, Registration.PUB)
        for name, data_type in tm.get_subscriptions():
            manager.reg_added(name, data_type, Registration.SUB)


class MasterWatch:
    """Watches the ROS master in a thread; `up` says whether it is reachable now.

    Args:
        master_uri: the master to watch.
        on_change: called with the new `up` value after each transition (from the watch thread).
    """

    def __init__(self, master_uri: str, on_change: Callable[[bool], None] | None = None) -> None:
        self.master_uri = master_uri
        self.up = master_reachable(master_uri)
        self.outages = 0
        self._on_change = on_change
        self._running = True
        self._thread = threading.Thread(target=self._run, name="ros-master-watch", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while self._running:
            up = master_reachable(self.master_uri)
            if up != self.up:
                if up:
                    time.sleep(0.3)  # let the new master finish starting
                    try:
                        reregister_with_master()
                    except Exception:  # a master that went away again: try at the next transition
                        up = False
                else:
                    self.outages += 1
                if up != self.up:
                    self.up = up
                    if self._on_change is not None:
                        self._on_change(up)
            time.sleep(MASTER_CHECK_PERIOD_S)

    def close(self) -> None:
        self._running = False


__all__ = [
    "MASTER_CHECK_PERIOD_S",
    "MASTER_CONNECT_TIMEOUT_S",
    "MasterWatch",
    "ensure_node",
    "master_reachable",
    "reregister_with_master",
]
