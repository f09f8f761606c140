"""Facts about Baxter that need no kinematics library: its arms, their joint names, the floor under it.

Kept apart from `robot.kinematics` so that reading a recording or running the engine does
not load Pinocchio.
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from typing import Literal

import numpy as np

from robot.urdf_paths import example_robot_data_share

__all__ = ["ARMS", "ARM_JOINT_SUFFIXES", "FLOOR_Z_FALLBACK_M", "Arm", "arm_joint_names", "check_arm", "floor_z"]

Arm = Literal["right", "left"]
ARMS: tuple[Arm, Arm] = ("right", "left")
ARM_JOINT_SUFFIXES = ("s0", "s1", "e0", "e1", "w0", "w1", "w2")


def arm_joint_names(arm: Arm) -> tuple[str, ...]:
    """URDF names of the 7 joints of `arm`, shoulder to wrist."""
    check_arm(arm)
    return tuple(f"{arm}_{s}" for s in ARM_JOINT_SUFFIXES)


def check_arm(arm: str) -> Arm:
    """Raise ValueError unless `arm` is 'right' or 'left'."""
    if arm not in ARMS:
        raise ValueError(f"arm: expected 'right' or 'left', got {arm!r}")
    return "right" if arm == "right" else "left"  # narrowed to the Literal without a cast


# Lowest vertex of `pedestal_link_collision.DAE` (pedestal frame == base frame in the URDF,
# joint `pedestal_fixed` at the origin): the pedestal's feet stand on the floor.
FLOOR_Z_FALLBACK_M = -0.92418


@functools.cache
def floor_z() -> float:
    """Height of the floor in Baxter's base frame (m, negative: the base is above the floor).

    Read from the lowest vertex of the pedestal's collision mesh in the installed URDF
    package; :data:`FLOOR_Z_FALLBACK_M` (-0.92418 m, the same number) when the file cannot
    be read.
    """
    try:
        mesh = (
            example_robot_data_share()
            / "example-robot-data"
            / "robots"
            / "baxter_description"
            / "meshes"
            / "base"
            / "pedestal_link_collision.DAE"
        )
        root = ET.parse(mesh).getroot()
        ns = root.tag.split("}")[0] + "}" if root.tag.startswith("{") else ""
        zs = [
            np.asarray(arr.text.split(), dtype=float).reshape(-1, 3)[:, 2].min()
            for arr in root.iter(f"{ns}float_array")
            if "position" in arr.attrib.get("id", "").lower() and arr.text
        ]
        unit = root.find(f".//{ns}unit")
        scale = float(unit.attrib.get("meter", 1.0)) if unit is not None else 1.0
        if zs:
            return float(min(zs) * scale)
    except (OSError, ET.ParseError, ValueError):
        pass
    return FLOOR_Z_FALLBACK_M
