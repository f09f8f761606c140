"""The Set-up tab: where the sensor is on the robot, when a handover may start, which hand hands, what the engine reads.

- Sensor pose (the Kinect in Baxter's base frame): xyz in metres and roll / pitch / yaw in
  degrees (extrinsic x-y-z: R = Rz(yaw) Ry(pitch) Rx(roll)), or dragged in the scene. It comes
  from the replayed recording's sidecar, else from the model in use; an edit applies at once.
- Intent start distance: the largest giver-robot distance at which a handover may start.
- Giver hand: auto (the engine decides from the motion), left or right.
- Engine input: what the engine reads of the giver, the cleaner's output (the default) or the
  joints as tracked (`console.session.ENGINE_INPUTS`; `handover console --engine-input`).
- Skeleton left/right: the tracker's convention, auto / as labelled / mirrored (shown only with
  an engine that has the setting); a replay takes its sidecar's `skeleton_labels`.
- "Save as a new model" writes the model in use with these settings into the models folder
  (a new folder: models are never overwritten), so `handover predict --models` and the next
  console start use them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import viser
from scipy.spatial.transform import Rotation

from console.command_queue import QueuedEvent
from console.scene import SceneView
from console.session import ENGINE_INPUTS, MAX_INTENT_DISTANCE_M, LiveSession, supports_skeleton_labels
from console.storage.model_store import ModelStore
from robot.transforms import Pose

HANDS = ("auto", "right", "left")
LABEL_CHOICES = {"auto": "auto", "as labelled": "as_labelled", "mirrored": "mirrored"}  # shown -> engine setting


def rpy_deg_of(pose: Pose) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in degrees, extrinsic x-y-z, of a pose's rotation."""
    w, x, y, z = pose.quat_wxyz
    r, p, yaw = Rotation.from_quat([x, y, z, w]).as_euler("xyz", degrees=True)
    return float(r), float(p), float(yaw)


def pose_from_xyz_rpy(xyz: tuple[float, float, float], rpy_deg: tuple[float, float, float]) -> Pose:
    """The pose with translation `xyz` (m) and extrinsic x-y-z angles `rpy_deg` (degrees)."""
    values = (*xyz, *rpy_deg)
    if not all(np.isfinite(values)):
        raise ValueError(f"sensor pose: expected finite numbers, got xyz {xyz} and roll/pitch/yaw {rpy_deg}")
    x, y, z, w = Rotation.from_euler("xyz", rpy_deg, degrees=True).as_quat()
    return Pose(tuple(float(v) for v in xyz), (float(w), float(x), float(y), float(z)))  # type: ignore[arg-type]  # tuple() of a generator is tuple[float, ...]; xyz has 3 entries


class SetupPanel:
    """Sensor pose, intent start distance, giver hand, engine input and skeleton convention.

    Args:
        server: the viser server (the draggable Kinect lives in its scene).
        gui: where to build (a tab).
        session: the live session the settings apply to.
        scene: the scene (its Kinect follows the pose).
        store: where "Save as a new model" writes.
        guard: wraps a callback so an error reaches the clicking client as a notification.
        on_model_saved: called after a model was saved (to refresh the Train tab's list).
    """

    def __init__(
        self,
        server: viser.ViserServer,
        gui: viser.GuiApi,
        session: LiveSession,
        scene: SceneView,
        store: ModelStore,
        guard: Callable[[Callable[..., None]], Callable[..., None]],
        on_model_saved: Callable[[], None] | None = None,
    ) -> None:
        self.session = session
        self.scene = scene
        self.store = store
        self.on_model_saved = on_model_saved
        self._shown_pose: Pose | None = None
        self._shown_source: object = None
        self._shown_model: object = None
        self._shown_engine_input = session.engine_input  # what the dropdown was last set to from the session
        with gui.add_folder("Sensor pose (Kinect in the robot base frame)"):
            self._origin = gui.add_markdown("")
            self.xyz = gui.add_vector3("xyz (m)", initial_value=(0.0, 0.0, 0.0), step=0.005)
            self.rpy = gui.add_vector3(
                "roll/pitch/yaw (°)",
                initial_value=(0.0, 0.0, 0.0),
                step=0.5,
                hint="Extrinsic x-y-z angles: R = Rz(yaw) Ry(pitch) Rx(roll).",
            )
            self.drag = gui.add_checkbox("Drag the Kinect in the scene", initial_value=False)
            self._reset = gui.add_button("Back to the model's / the recording's pose")
        with gui.add_folder("Handover"):
            self.distance = gui.add_number(
                "Intent start distance (m)", initial_value=float(session.model.intent.max_distance), min=0.3, max=MAX_INTENT_DISTANCE_M, step=0.05,
                hint="A handover may start when the giver is at most this far from the robot (default 1.8 m; the thesis: 1.5 m).",
            )  # fmt: skip
            self.hand = gui.add_dropdown(
                "Giver hand", HANDS, initial_value="auto", hint="auto: the engine picks the hand that moves toward the robot."
            )
            self.engine_input = gui.add_dropdown(
                "Engine input", ENGINE_INPUTS, initial_value=session.engine_input,
                hint="cleaned: the skeleton cleaner's giver (jumps held back, smoothed; fewer false starts on a glitchy "
                "tracker). tracked: the joints as the tracker sent them, as `handover predict` reads a recording "
                "(the accuracy tables). A switch starts the engine afresh.",
            )  # fmt: skip
            # Only with an engine that has the setting (`estimators.sensing.skeleton_labels`).
            self.labels = (
                gui.add_dropdown(
                    "Skeleton left/right",
                    tuple(LABEL_CHOICES),
                    initial_value="auto",
                    hint="How the tracker names sides: as labelled (left_* is the person's left), mirrored (OpenNI / NI mate facing the sensor), or auto (decided from the body).",
                )  # fmt: skip
                if supports_skeleton_labels()
                else None
            )
        self._save_name = gui.add_text("Model name", initial_value="my_setup")
        self._save = gui.add_button(
            "Save as a new model", hint="The model in use with this sensor pose and start distance, as a new model folder."
        )
        self._status = gui.add_markdown("")
        self._gizmo = server.scene.add_transform_controls("/sensor_handle", scale=0.25, visible=False)
        self._pose_from_source = session.sensor_pose
        self.refresh()

        @self.xyz.on_update
        @self.rpy.on_update
        @guard
        def _(event: QueuedEvent) -> None:
            if event.client is not None:
                xyz = event.value if event.target is self.xyz else self.xyz.value
                rpy = event.value if event.target is self.rpy else self.rpy.value
                self.apply_pose(pose_from_xyz_rpy(xyz, rpy))

        @self.drag.on_update
        @guard
        def _(event: QueuedEvent) -> None:
            pose = self.session.sensor_pose
            self._gizmo.position, self._gizmo.wxyz = tuple(pose.xyz), tuple(pose.quat_wxyz)
            self._gizmo.visible = bool(event.value)

        @self._gizmo.on_update
        @guard
        def _(event: QueuedEvent) -> None:
            position, wxyz = event.value
            self.apply_pose(Pose(position, wxyz))

        @self._reset.on_click
        @guard
        def _(_: QueuedEvent) -> None:
            self.apply_pose(self._pose_from_source, edited=False)

        @self.distance.on_update
        @guard
        def _(event: QueuedEvent) -> None:
            if event.client is not None:
                self.session.set_intent_distance(float(event.value))

        @self.hand.on_update
        @guard
        def _(event: QueuedEvent) -> None:
            if event.client is not None:
                self.session.set_giver_hand(None if event.value == "auto" else event.value)

        @self.engine_input.on_update
        @guard
        def _(event: QueuedEvent) -> None:
            if event.client is not None:
                self.session.set_engine_input(event.value)

        if self.labels is not None:

            @self.labels.on_update
            @guard
            def _(event: QueuedEvent) -> None:
                if event.client is not None:
                    self.session.set_skeleton_labels(LABEL_CHOICES[event.value])

        @self._save.on_click
        @guard
        def _(_: QueuedEvent) -> None:
            self.save_model(self._save_name.value.strip())

    def apply_pose(self, pose: Pose, edited: bool = True) -> None:
        """Use `pose` for the sensor now (engine, cleaning, recordings, the drawn Kinect)."""
        self.session.set_sensor_pose(pose)
        self.scene.set_sensor_pose(pose)
        self._edited = edited
        self.refresh()

    def save_model(self, name: str) -> str:
        """Save the model in use with the current sensor pose and start distance; returns the folder name."""
        changes: dict[str, object] = {"sensor_pose": self.session.sensor_pose}
        if self.session.skeleton_labels is not None and hasattr(self.session.model, "skeleton_labels"):
            changes["skeleton_labels"] = self.session.skeleton_labels
        model = dataclasses.replace(self.session.model, **changes)  # type: ignore[arg-type]  # changes holds a Pose and a SkeletonLabels for fields of those types
        model.info = {**model.info, "giver_hand": self.session.giver_hand or "auto"}
        entry = self.store.save(model, name)
        self._status.content = f"Saved as **{entry.name}** in `{entry.path}`: use it from the Train tab, or `handover predict --models {entry.path}`."
        if self.on_model_saved is not None:
            self.on_model_saved()
        return entry.path.name

    def refresh(self) -> None:
        """Show the session's settings (after a source or model switch, or an edit)."""
        s = self.session
        if (
            s.source is not self._shown_source or s.model is not self._shown_model
        ):  # a new source or model: its settings are the reference again
            self._shown_source, self._shown_model = s.source, s.model
            self._pose_from_source = s.sensor_pose
            self._edited = False
            self.scene.set_sensor_pose(s.sensor_pose)
            self.hand.value = s.giver_hand or "auto"
            if self.labels is not None:
                current = s.skeleton_labels or getattr(s.model, "skeleton_labels", "auto")
                self.labels.value = next(k for k, v in LABEL_CHOICES.items() if v == current)
            self.distance.value = round(float(s.model.intent.max_distance), 3)
        # Followed when the session's input changes, not whenever the dropdown differs: a choice
        # waiting for its tick would be set back.
        if s.engine_input != self._shown_engine_input:
            self._shown_engine_input = s.engine_input
            self.engine_input.value = s.engine_input
        pose = s.sensor_pose
        if pose != self._shown_pose:
            self._shown_pose = pose
            self.xyz.value = tuple(round(float(v), 4) for v in pose.xyz)  # type: ignore[assignment]  # tuple() of a generator is tuple[float, ...]; pose.xyz has 3 entries
            self.rpy.value = tuple(round(v, 2) for v in rpy_deg_of(pose))  # type: ignore[assignment]  # tuple() of a generator is tuple[float, ...]; rpy_deg_of gives 3 angles
        sidecar = getattr(s.source, "pose_from_sidecar", False)
        origin = (
            "edited here" if self._edited else ("from the recording's sidecar" if sidecar else f"from the model ({s.model.name})")
        )
        self._origin.content = f"Now: **{origin}**"


__all__ = ["HANDS", "SetupPanel", "pose_from_xyz_rpy", "rpy_deg_of"]
