"""Which side a tracker's `left_*` / `right_*` labels mean: as labelled, or mirrored.

Trackers of the OpenNI family (OpenNI, NI mate, the ipromps data) can report a person facing
the sensor as in a mirror: `left_hand` is then the person's right hand. Taken literally, such
a giver faces away from the robot, the intent detector never fires, and the giver frame's
sides are swapped. The convention is a setting of the tracker, so the engine takes one of:

- ``"as_labelled"``: the labels are the person's own sides;
- ``"mirrored"``: every `left_*` is the person's right side and vice versa;
- ``"auto"`` (default): decided from the body. Trackers of this class follow people who face
  the sensor, and a giver faces the robot: if, over the first `AUTO_FRAMES` frames with both
  shoulders tracked, most bodies taken literally face away from the robot, the labels are
  mirrored. The decision is then kept (a convention does not change mid-session).

Only the engine's view is changed: recordings and sidecars keep the tracker's labels, and a
sidecar's `giver_hand` names a *label* (as the ipromps sidecars do).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

SkeletonLabels = Literal["auto", "as_labelled", "mirrored"]
SKELETON_LABELS: tuple[SkeletonLabels, ...] = ("auto", "as_labelled", "mirrored")
# Frames with both shoulders tracked that the automatic decision looks at.
AUTO_FRAMES = 10


def check_skeleton_labels(value: object, where: str = "skeleton_labels") -> SkeletonLabels:
    """`value` if it is a known convention.

    Raises:
        ValueError: naming `where` and the allowed values.
    """
    if value not in SKELETON_LABELS:
        raise ValueError(f"{where}: expected one of {', '.join(repr(v) for v in SKELETON_LABELS)}, got {value!r}")
    return value  # narrowed to the Literal by the membership test above


def other_side(name: str) -> str:
    """`left_x` <-> `right_x`, `left` <-> `right`; other names unchanged."""
    if name == "left":
        return "right"
    if name == "right":
        return "left"
    if name.startswith("left_"):
        return "right_" + name[5:]
    if name.startswith("right_"):
        return "left_" + name[6:]
    return name


def swap_sides(joints: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The joints with every left/right label exchanged (a new dict, arrays shared)."""
    return {other_side(k): v for k, v in joints.items()}


def faces_robot_as_labelled(joints: dict[str, np.ndarray]) -> bool | None:
    """Whether a robot-frame body taken literally faces the robot (at the base origin).

    Returns:
        None when either shoulder is missing or not finite.
    """
    ls, rs = joints.get("left_shoulder"), joints.get("right_shoulder")
    if ls is None or rs is None:
        return None
    ls, rs = np.asarray(ls, dtype=float), np.asarray(rs, dtype=float)
    if ls.shape != (3,) or rs.shape != (3,) or not (np.all(np.isfinite(ls)) and np.all(np.isfinite(rs))):
        return None
    return bool(_facing(ls[None], rs[None])[0])


def _facing(ls: np.ndarray, rs: np.ndarray) -> np.ndarray:
    """Shoulders (n, 3) each, finite -> (n,) whether the chest faces the robot (base origin)."""
    across = ls - rs  # from the right shoulder to the left one
    forward = np.column_stack([across[:, 1], -across[:, 0]])  # across x up: the chest's horizontal normal
    to_robot = -0.5 * (ls + rs)[:, :2]
    return np.einsum("ij,ij->i", forward, to_robot) > 0.0


# `auto` keeps counting bodies up to this many (about 10 s at 30 Hz) and follows their majority.
AUTO_REVISE_FRAMES = 300


class LabelConvention:
    """Resolves the convention frame by frame; `auto` decides from the first bodies, then follows their majority.

    Args:
        setting: "auto", "as_labelled" or "mirrored".
    """

    def __init__(self, setting: SkeletonLabels = "auto") -> None:
        self.setting = check_skeleton_labels(setting)
        self._votes: list[bool] = []
        self._decided: bool | None = None if setting == "auto" else setting == "mirrored"

    @property
    def mirrored(self) -> bool | None:
        """True / False once known; None while `auto` is still undecided (treated as labelled)."""
        return self._decided

    @property
    def resolved(self) -> str:
        """What is in force, for display: "as labelled", "mirrored", or "auto (deciding)"."""
        if self._decided is None:
            return "auto (deciding)"
        word = "mirrored" if self._decided else "as labelled"
        return f"{word} (auto)" if self.setting == "auto" else word

    def apply(self, joints: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The joints as the person's own sides (robot frame in, robot frame out)."""
        if self.setting == "auto" and len(self._votes) < AUTO_REVISE_FRAMES:
            # Decided after AUTO_FRAMES bodies, then revised by the majority of the first
            # AUTO_REVISE_FRAMES (a giver turned away at first, e.g. fetching an object, would
            # otherwise swap the hands for the whole session). Only idle frames come here.
            facing = faces_robot_as_labelled(joints)
            if facing is not None:
                self._votes.append(facing)
                if len(self._votes) >= AUTO_FRAMES:
                    self._decided = sum(self._votes) * 2 < len(self._votes)
        return swap_sides(joints) if self._decided else joints

    def hand_side(self, label: str | None) -> str | None:
        """A hand named by its label (e.g. a sidecar's `giver_hand`) as the person's side."""
        if label is None or not self._decided:
            return label
        return other_side(label)


def positions_mirrored(positions: dict[str, np.ndarray], setting: SkeletonLabels = "auto") -> bool:
    """Whether a whole recording's labels are mirrored (robot-frame positions, name -> (n, 3)).

    `auto` looks at every row with both shoulders tracked (majority facing away: mirrored);
    without shoulders the labels are taken as they are.
    """
    check_skeleton_labels(setting)
    if setting != "auto":
        return setting == "mirrored"
    ls, rs = positions.get("left_shoulder"), positions.get("right_shoulder")
    if ls is None or rs is None:
        return False
    ok = np.all(np.isfinite(ls), axis=1) & np.all(np.isfinite(rs), axis=1)
    if not np.any(ok):
        return False
    facing = _facing(ls[ok], rs[ok])
    return bool(facing.sum() * 2 < facing.size)


__all__ = [
    "AUTO_FRAMES",
    "AUTO_REVISE_FRAMES",
    "LabelConvention",
    "SKELETON_LABELS",
    "SkeletonLabels",
    "check_skeleton_labels",
    "faces_robot_as_labelled",
    "other_side",
    "positions_mirrored",
    "swap_sides",
]
