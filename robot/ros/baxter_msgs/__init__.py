"""Baxter's ROS messages (`baxter_core_msgs`), generated at run time with genpy.

`baxter_core_msgs` is not packaged in Debian. The four messages the project uses are kept as
their published `.msg` text beside this file (Rethink Robotics' baxter_common, unchanged) and
turned into Python classes by `genpy.dynamic`, so the MD5 sums in every connection header are
the ones a real Baxter checks. `PUBLISHED_MD5` holds those sums (as generated for
baxter_core_msgs by catkin); `baxter_messages()` refuses to return classes that differ.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from robot.ros.environment import require_ros

MSG_DIR = Path(__file__).resolve().parent
PACKAGE = "baxter_core_msgs"
PUBLISHED_MD5 = {
    "JointCommand": "19bfec8434dd568ab3c633d187c36f2e",
    "AssemblyState": "356d9dd237ce73b2667da9235f541933",
    "EndEffectorCommand": "c003234e90416f2ca02ac7837c42cbb7",
    "EndEffectorState": "ade777f069d738595bc19e246b8ec7a0",
}


@dataclass(frozen=True)
class BaxterMessages:
    """The generated message classes (genpy.Message subclasses)."""

    JointCommand: Any
    AssemblyState: Any
    EndEffectorCommand: Any
    EndEffectorState: Any


def msg_text(name: str) -> str:
    """The published definition of `baxter_core_msgs/<name>`."""
    return (MSG_DIR / f"{name}.msg").read_text(encoding="utf-8")


@functools.cache
def baxter_messages() -> BaxterMessages:
    """Generate (once per process) and return Baxter's message classes; RuntimeError on an MD5 mismatch."""
    require_ros()
    import genpy.dynamic

    classes = {}
    for name in PUBLISHED_MD5:
        full = f"{PACKAGE}/{name}"
        classes[name] = genpy.dynamic.generate_dynamic(full, msg_text(name))[full]
        if classes[name]._md5sum != PUBLISHED_MD5[name]:
            raise RuntimeError(
                f"{MSG_DIR / (name + '.msg')}: MD5 {classes[name]._md5sum} differs from Baxter's {PUBLISHED_MD5[name]}: the file was changed"
            )
    return BaxterMessages(**classes)
