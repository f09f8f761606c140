"""The scene's legend and per-layer visibility, above the tabs (seen whatever tab is open).

Every row of the legend names what a colour means; each layer of the scene (`scene.LAYERS`)
has a checkbox that hides or shows it for every connected browser.
"""

from __future__ import annotations

from collections.abc import Callable

import viser

from console.command_queue import QueuedEvent
from console.scene import COLORS, LAYER_LABELS, LAYERS, SceneView

# (colour, shape, text) rows of the legend, grouped by the layer that draws them.
LEGEND_ROWS: dict[str, tuple[tuple[tuple[int, int, int], str, str], ...]] = {
    "robot": (((170, 170, 170), "box", "Baxter"), ((60, 60, 60), "axes", "Kinect")),
    "skeletons": (
        (COLORS["giver"], "line", "giver"),
        (COLORS["other"], "line", "others"),
        (COLORS["hand"], "dot", "handing hand"),
    ),
    "otp": (
        (COLORS["static"], "dot", "static"),
        (COLORS["dynamic"], "dot", "dynamic"),
        (COLORS["integrated"], "dot", "integrated (the arm's goal)"),
    ),
    "ellipsoids": (((120, 120, 120), "ring", "2σ ellipsoid around each OTP, in its colour"),),
    "paths": (
        (COLORS["hand_path"], "line", "predicted hand"),
        (COLORS["robot_path"], "line", "planned gripper"),
        (COLORS["clamped"], "dot", "gripper target"),
    ),
    "giver_frame": (((230, 40, 40), "axes", "x (red) toward the robot, z (blue) up"),),
}
# What the three OTPs are, under their row.
OTP_NOTE = "static: from the giver's body and position; dynamic: from the observed motion; integrated: their blend"


def _swatch(color: tuple[int, int, int], shape: str) -> str:
    rgb = f"rgb({color[0]},{color[1]},{color[2]})"
    style = {
        "dot": f"width:11px;height:11px;border-radius:50%;background:{rgb}",
        "ring": f"width:9px;height:9px;border-radius:50%;border:2px solid {rgb};opacity:0.7",
        "line": f"width:14px;height:4px;background:{rgb};margin-top:4px",
        "box": f"width:12px;height:10px;background:{rgb}",
        "axes": "width:12px;height:12px;background:linear-gradient(90deg,#e33 0 33%,#3b3 33% 66%,#33e 66%)",
    }[shape]
    return f'<span style="display:inline-block;{style};margin-right:6px;vertical-align:top"></span>'


def legend_html(layer: str) -> str:
    """The legend rows of one layer as HTML."""
    rows = "".join(
        f'<span style="display:inline-block;margin-right:9px;white-space:nowrap">{_swatch(c, s)}{text}</span>'
        for c, s, text in LEGEND_ROWS[layer]
    )
    if layer == "otp":
        rows += f'<div style="color:#666">{OTP_NOTE}</div>'
    return f'<div class="handover-legend" data-layer="{layer}" style="margin:-8px 0 2px 30px;font-size:0.75em;line-height:1.45em">{rows}</div>'


class ScenePanel:
    """Legend and layer checkboxes.

    Args:
        gui: where to build (the server's GUI, above the tabs).
        scene: the scene whose layers the checkboxes toggle.
        guard: wraps a callback so an error reaches the clicking client as a notification.
    """

    def __init__(
        self,
        gui: viser.GuiApi,
        scene: SceneView,
        guard: Callable[[Callable[..., None]], Callable[..., None]],
    ) -> None:
        self.scene = scene
        self.toggles: dict[str, viser.GuiCheckboxHandle] = {}
        with gui.add_folder("Legend and layers", expand_by_default=True):
            for layer in LAYERS:
                box = gui.add_checkbox(
                    LAYER_LABELS[layer],
                    initial_value=True,
                    hint=f"Show or hide the {LAYER_LABELS[layer].lower()} in every browser.",
                )
                gui.add_html(legend_html(layer))
                self.toggles[layer] = box
                box.on_update(guard(self._toggle(layer)))

    def _toggle(self, layer: str) -> Callable[[QueuedEvent], None]:
        def callback(event: QueuedEvent) -> None:
            self.scene.set_layer(layer, bool(event.value))

        return callback


__all__ = ["LEGEND_ROWS", "ScenePanel", "legend_html"]
