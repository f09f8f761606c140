"""Adapter for the two viser internals the console reads (viser 1.1): one place, tested by version.

- `ViserUrdf._joint_map_values` / `_joint_frames`: the scene node of each URDF joint. Moving
  Baxter's 7 arm joints through them sends 14 small updates per frame; the public
  `ViserUrdf.update_cfg` re-poses all 50 joints of both trees (the fallback when this viser
  lacks them, at a higher per-frame cost).
- `ViserServer._websock_server._broadcast_buffer.message_from_id`: how many messages viser
  keeps for clients that connect later (the load test watches it stay bounded).

`tests/test_private_apis.py` fails, naming the viser version, when either changes shape; the
console itself only loses speed (update_cfg) or a test loses a measurement (None).
"""

from __future__ import annotations

from typing import Any

import viser
from viser.extras import ViserUrdf

__all__ = ["broadcast_buffer_size", "urdf_joint_frames"]


def urdf_joint_frames(urdf: ViserUrdf) -> list[tuple[Any, viser.SceneNodeHandle]] | None:
    """(yourdfpy joint, its scene frame) for every joint viser drew, or None if this viser keeps them elsewhere."""
    joints = getattr(urdf, "_joint_map_values", None)
    frames = getattr(urdf, "_joint_frames", None)
    if joints is None or frames is None or len(joints) != len(frames):
        return None
    return list(zip(joints, frames))


def broadcast_buffer_size(server: viser.ViserServer) -> int | None:
    """Messages in viser's persistent broadcast buffer (None if this viser keeps it elsewhere)."""
    buffer = getattr(getattr(server, "_websock_server", None), "_broadcast_buffer", None)
    messages = getattr(buffer, "message_from_id", None)
    return len(messages) if messages is not None else None
