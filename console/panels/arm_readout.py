"""The arm read-out of the Live tab: the seven joints against their URDF limits, the gripper
target, and the frames in use (base, sensor, giver) with their poses.

One HTML block, redrawn at most READOUT_HZ times a second and only when something shown
changed (each redraw goes to every browser).
"""

from __future__ import annotations

import html
import math
import time

import numpy as np
import viser

from console.scene import giver_in_view
from console.session import LiveSession, TickResult
from robot.transforms import Pose

READOUT_HZ = 4.0
NEAR_LIMIT_RAD = 0.1  # a joint this close to a limit is drawn red


def _rpy_deg(rotation: np.ndarray) -> tuple[float, float, float]:
    """Extrinsic x-y-z angles (degrees) of a rotation matrix (3, 3)."""
    from scipy.spatial.transform import Rotation

    r, p, y = Rotation.from_matrix(rotation).as_euler("xyz", degrees=True)
    return float(r), float(p), float(y)


def _vec(v: np.ndarray | tuple[float, ...], digits: int = 2) -> str:
    return "(" + ", ".join(f"{float(x):+.{digits}f}" for x in v) + ")"


def joint_bars_html(names: tuple[str, ...], q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> str:
    """One bar per joint: its range (grey), the position (a tick), red near a limit.

    Args:
        names: joint names (7,).
        q, lower, upper: shape (7,), radians.
    """
    rows = []
    for name, v, lo, hi in zip(names, q, lower, upper):
        frac = float(np.clip((v - lo) / max(hi - lo, 1e-9), 0.0, 1.0))
        near = min(v - lo, hi - v) < NEAR_LIMIT_RAD
        color = "#d23c3c" if near else "#2868ff"
        rows.append(
            f'<div class="joint-bar" data-joint="{name}" data-fraction="{frac:.3f}" style="display:flex;align-items:center;font-size:0.75em;line-height:1.35em">'
            f'<span style="width:62px">{html.escape(name)}</span>'
            f'<span style="position:relative;flex:1;height:8px;background:#e3e3e3;border-radius:2px;margin:0 6px">'
            f'<span style="position:absolute;left:calc({100 * frac:.1f}% - 2px);top:-2px;width:4px;height:12px;background:{color}"></span></span>'
            f'<span style="width:118px;text-align:right">{math.degrees(v):+6.1f}° [{math.degrees(lo):+.0f}, {math.degrees(hi):+.0f}]</span></div>'
        )
    return "".join(rows)


class ArmReadout:
    """Joints, gripper target and frames.

    Args:
        gui: where to build (a folder of the Live tab).
        session: the live session (its arm, kinematics and sensor pose).
    """

    def __init__(self, gui: viser.GuiApi, session: LiveSession) -> None:
        self.session = session
        self._html = gui.add_html("")
        self._drawn_at = -1e9
        self._last = ""

    def content(self, r: TickResult) -> str:
        """The read-out for one tick, as HTML."""
        s = self.session
        kin = s.kin
        parts = [f'<div style="font-size:0.8em;font-weight:600">{kin.arm} arm joints against their URDF limits</div>']
        parts.append(joint_bars_html(kin.joint_names, np.asarray(r.arm_q, dtype=float), kin.lower, kin.upper))
        gripper = s.arm.gripper_position()
        target = r.planned_gripper_path[-1] if r.planned_gripper_path is not None and len(r.planned_gripper_path) else None
        parts.append('<div style="font-size:0.75em;margin-top:4px">')
        parts.append(f"gripper {_vec(gripper)} m<br>")
        clamp = " (out of reach: clamped)" if r.clamped else ""
        parts.append(f"gripper target {_vec(target) + ' m' + clamp if target is not None else '- (no reach planned)'}<br>")
        parts.append("<b>frames</b> (position in the base frame, m; roll/pitch/yaw °)<br>")
        parts.append("base: Baxter's base link, the origin (x forward, y left, z up)<br>")
        pose: Pose = s.sensor_pose
        parts.append(f"sensor: {_vec(pose.xyz)}; {_vec(_rpy_deg(pose.rotation), 1)}<br>")
        e = r.estimate
        if e is not None and e.giver_frame is not None and giver_in_view(r):
            gf = e.giver_frame
            yaw = math.degrees(math.atan2(gf.rotation[1, 0], gf.rotation[0, 0]))
            parts.append(f"giver: {_vec(gf.origin)}; yaw {yaw:+.1f}°{' (approximated from the hand)' if gf.approximate else ''}")
        else:
            parts.append("giver: - (no giver in view)")
        parts.append("</div>")
        return "".join(parts)

    def update(self, r: TickResult) -> None:
        now = time.monotonic()
        if now - self._drawn_at < 1.0 / READOUT_HZ:
            return
        self._drawn_at = now
        text = self.content(r)
        if text != self._last:
            self._last = text
            self._html.content = text


__all__ = ["ArmReadout", "joint_bars_html"]
