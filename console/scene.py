"""The console's 3-D scene: Baxter, the sensor, the people, the OTP estimates and the paths.

`SceneView.draw(result)` re-poses everything from one `TickResult` inside one
`server.atomic()` batch, so every client gets the tick as a single update. All positions are
in Baxter's base frame (z up).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Literal

import numpy as np
import viser
import yourdfpy
from viser.extras import ViserUrdf

from console.label_layout import Quadrant, label_quadrants
from console.session import TickResult
from console.viser_internals import urdf_joint_frames
from estimators.engine import Estimate
from robot.kinematics import ArmKinematics
from robot.transforms import Pose
from robot.urdf_paths import baxter_urdf_path, resolve_package_uri

BONES = (
    ("head", "neck"), ("neck", "torso"), ("left_shoulder", "right_shoulder"),
    ("left_shoulder", "left_elbow"), ("left_elbow", "left_hand"),
    ("right_shoulder", "right_elbow"), ("right_elbow", "right_hand"),
    ("torso", "left_hip"), ("torso", "right_hip"), ("left_hip", "right_hip"),
    ("neck", "left_shoulder"), ("neck", "right_shoulder"),
)  # fmt: skip
COLORS = {
    "static": (40, 110, 255),
    "dynamic": (255, 140, 0),
    "integrated": (20, 190, 60),
    "giver": (230, 60, 60),
    "other": (150, 150, 150),
    "hand": (255, 215, 0),
    "hand_path": (255, 140, 0),
    "robot_path": (20, 190, 60),
    "clamped": (200, 0, 200),
}
OTP_KINDS = ("static", "dynamic", "integrated")
MAX_PEOPLE = 6  # skeleton slots drawn; more people than this are not drawn
ELLIPSOID_SIGMA = 2.0  # the uncertainty ellipsoids show 2 sigma
MARKER_RADIUS_M = 0.045  # ~10 px at the default camera (2.5 m away)
# Each OTP label sits in its own quadrant around its marker (viser anchors the padded text
# block at the point), so the labels of coinciding markers never overlap, whatever the zoom:
# (anchor, offset of the anchor from the marker's centre along z). Which quadrant: the one
# pointing away from the markers near it in the operator's view (`console.label_layout`,
# along `SceneView.view_right` and `view_up`).
LabelAnchor = Literal["bottom-right", "bottom-left", "top-right", "top-left"]  # the viser label anchors the slots use
LABEL_SLOTS: dict[Quadrant, tuple[LabelAnchor, float]] = {
    (-1, 1): ("bottom-right", MARKER_RADIUS_M),  # above, to the left
    (1, 1): ("bottom-left", MARKER_RADIUS_M),  # above, to the right
    (-1, -1): ("top-right", -MARKER_RADIUS_M),  # below, to the left
    (1, -1): ("top-left", -MARKER_RADIUS_M),  # below, to the right
}
LABEL_QUADRANTS_AT_START: dict[str, Quadrant] = {"static": (-1, 1), "dynamic": (1, -1), "integrated": (1, 1)}
# The layers an operator can hide, in the order the legend lists them.
LAYERS = ("robot", "skeletons", "otp", "ellipsoids", "paths", "giver_frame")
LAYER_LABELS = {
    "robot": "Robot and Kinect",
    "skeletons": "Skeletons",
    "otp": "OTP markers",
    "ellipsoids": "Uncertainty (2σ)",
    "paths": "Paths",
    "giver_frame": "Giver frame",
}
# Default camera: from the robot's right, high enough to see the floor between robot and
# giver; Baxter left, the givers (1.0-1.4 m in front) in the middle and the bystanders
# (2.3-3 m) right, all left of the GUI panel (which covers the right ~30 % of the page).
CAMERA_POSITION = (1.75, -2.9, 1.5)
CAMERA_LOOK_AT = (1.75, 0.3, -0.05)


def load_baxter_urdf(light: bool) -> yourdfpy.URDF:
    """Baxter's URDF with meshes resolved from example-robot-data (collision meshes when `light`)."""
    return yourdfpy.URDF.load(
        str(baxter_urdf_path()),
        load_meshes=not light,
        load_collision_meshes=light,
        build_collision_scene_graph=light,
        filename_handler=lambda fname: str(resolve_package_uri(fname)),
    )


def ellipsoid_of(cov: np.ndarray, sigma: float = ELLIPSOID_SIGMA) -> tuple[np.ndarray, tuple[float, float, float]]:
    """(wxyz (4,), semi-axes (3,)) of the `sigma` ellipsoid of a covariance (3, 3)."""
    cov = 0.5 * (np.asarray(cov, dtype=float) + np.asarray(cov, dtype=float).T)
    values, vectors = np.linalg.eigh(cov)
    if np.linalg.det(vectors) < 0:
        vectors[:, 0] *= -1.0
    semi = sigma * np.sqrt(np.clip(values, 1e-8, 4.0))
    return Pose.from_matrix(_homogeneous(vectors)).quat_wxyz, (float(semi[0]), float(semi[1]), float(semi[2]))


def _homogeneous(rotation: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rotation
    return m


class SceneView:
    """Everything drawn in 3-D.

    Args:
        server: the viser server.
        kinematics: the simulated arm's kinematics (joint names of the URDF configuration).
        sensor_pose: where the sensor sits on Baxter.
        light: collision meshes (~19k faces) instead of the ~12 MB visual meshes.
    """

    def __init__(self, server: viser.ViserServer, kinematics: ArmKinematics, sensor_pose: Pose, light: bool) -> None:
        self.server = server
        self.kin = kinematics
        scene = server.scene
        scene.set_up_direction("+z")
        scene.add_grid("/floor", width=5.0, height=5.0, position=(1.2, 0.0, -0.93), cell_size=0.25)
        # One root node per layer: hiding a root hides everything under it.
        self.layers: dict[str, list[viser.SceneNodeHandle]] = {
            "robot": [scene.add_frame("/baxter", show_axes=False)],
            "skeletons": [scene.add_frame("/people", show_axes=False)],
            "otp": [scene.add_frame("/otp", show_axes=False)],
            "ellipsoids": [scene.add_frame("/otp_uncertainty", show_axes=False)],
            "paths": [scene.add_frame("/paths", show_axes=False)],
            "giver_frame": [scene.add_frame("/giver", show_axes=False)],
        }
        self.urdf = ViserUrdf(
            server, load_baxter_urdf(light), root_node_name="/baxter", load_meshes=not light, load_collision_meshes=light
        )
        self._urdf_names = list(self.urdf.get_actuated_joint_names())
        self._arm_index = [
            (i, self.kin.joint_names.index(n)) for i, n in enumerate(self._urdf_names) if n in self.kin.joint_names
        ]
        self._arm_frames = self._arm_joint_frames()
        self._shown_q: np.ndarray | None = None
        self.sensor = scene.add_frame(
            "/sensor", wxyz=tuple(sensor_pose.quat_wxyz), position=tuple(sensor_pose.xyz), axes_length=0.12, axes_radius=0.006
        )
        self.layers["robot"].append(self.sensor)
        scene.add_label("/sensor/label", "Kinect", position=(0.0, 0.0, 0.05), anchor="bottom-center")
        self._giver_axes = scene.add_frame("/giver/frame", axes_length=0.3, axes_radius=0.01, visible=False)
        scene.add_label("/giver/frame/label", "giver frame", position=(0.0, 0.0, 0.12), anchor="bottom-center")
        self._markers = {}
        self._ellipsoids = {}
        self.labels: dict[str, viser.LabelHandle] = {}
        self._cov_drawn: dict[str, bytes] = {}
        self.label_quadrant: dict[str, Quadrant] = dict(LABEL_QUADRANTS_AT_START)
        forward = np.subtract(CAMERA_LOOK_AT, CAMERA_POSITION)
        forward = forward / np.linalg.norm(forward)
        # The operator's view axes, set from a client's camera (`set_view`); the default camera's at start.
        right = np.cross(forward, [0.0, 0.0, 1.0])
        self.view_right = right / np.linalg.norm(right)
        self.view_up = np.cross(self.view_right, forward)
        for kind in OTP_KINDS:
            self._markers[kind] = scene.add_icosphere(f"/otp/{kind}", radius=MARKER_RADIUS_M, color=COLORS[kind], visible=False)
            anchor, dz = LABEL_SLOTS[LABEL_QUADRANTS_AT_START[kind]]
            self.labels[kind] = scene.add_label(f"/otp/{kind}/label", f"{kind} OTP", position=(0.0, 0.0, dz), anchor=anchor)
            self._ellipsoids[kind] = scene.add_icosphere(
                f"/otp_uncertainty/{kind}", radius=1.0, color=COLORS[kind], opacity=0.18, visible=False
            )
        self._clamp_label = scene.add_label(
            "/otp/integrated/clamped",
            "out of reach: clamped",
            position=(0.0, 0.0, -MARKER_RADIUS_M),
            anchor="top-right",
            visible=False,
        )
        self._slots = [self._add_skeleton(f"/people/slot{k}") for k in range(MAX_PEOPLE)]
        self._slot_of: dict[int, int] = {}  # tracker user id -> index of the slot that draws them
        self._hand_marker = scene.add_icosphere(
            "/people/handing_hand", radius=0.05, color=COLORS["hand"], opacity=0.6, visible=False
        )
        self._gripper_target = scene.add_icosphere("/paths/robot_target", radius=0.025, color=COLORS["clamped"], visible=False)
        empty = np.zeros((1, 2, 3), np.float32)
        self._hand_path = scene.add_line_segments("/paths/hand", empty, COLORS["hand_path"], thickness=0.015, visible=False)
        self._gripper_path = scene.add_line_segments(
            "/paths/gripper", empty, COLORS["robot_path"], thickness=0.015, visible=False
        )

    def _place_labels(self, values: Mapping[str, tuple[np.ndarray | None, object]]) -> None:
        _place_labels_of(self, values)

    @property
    def label_slot(self) -> dict[str, tuple[LabelAnchor, float]]:
        """Each OTP label's (anchor, offset along z) as drawn: its quadrant's slot."""
        return {k: LABEL_SLOTS[q] for k, q in self.label_quadrant.items()}

    def set_view(self, camera_wxyz: np.ndarray) -> None:
        """The operator's view (a client camera's orientation, OpenCV convention: +x right, +y down)."""
        axes = viser.transforms.SO3(np.asarray(camera_wxyz, dtype=float)).as_matrix()
        right, up = axes[:, 0], -axes[:, 1]
        if np.all(np.isfinite(axes)) and np.linalg.norm(right) > 0.5 and np.linalg.norm(up) > 0.5:
            self.view_right, self.view_up = right, up

    def set_layer(self, layer: str, visible: bool) -> None:
        """Show or hide one layer (one of LAYERS) for every client."""
        if layer not in self.layers:
            raise ValueError(f"layer: expected one of {', '.join(LAYERS)}, got {layer!r}")
        for handle in self.layers[layer]:
            handle.visible = bool(visible)

    def layer_visible(self, layer: str) -> bool:
        return bool(self.layers[layer][0].visible)

    def set_sensor_pose(self, pose: Pose) -> None:
        """Move the drawn Kinect to `pose` (robot base frame)."""
        self.sensor.position = tuple(float(v) for v in pose.xyz)
        self.sensor.wxyz = tuple(float(v) for v in pose.quat_wxyz)

    def set_arm(self, q: np.ndarray) -> None:
        """Pose Baxter's simulated arm (7,) (the other joints stay at zero).

        `ViserUrdf.update_cfg` re-poses all of Baxter's ~60 links (10-30 ms); the scene tree is
        hierarchical, so after the first call only the 7 arm joints' frames need a new pose,
        and only when the arm moved.
        """
        q = np.asarray(q, dtype=float)
        if self._shown_q is not None and np.max(np.abs(q - self._shown_q)) < 1e-4:
            return
        if self._shown_q is None or not self._arm_frames:
            cfg = np.zeros(len(self._urdf_names))
            for i, j in self._arm_index:
                cfg[i] = q[j]
            self.urdf.update_cfg(cfg)
        else:
            for j, joint, handles in self._arm_frames:
                rotation = joint.origin[:3, :3] @ viser.transforms.SO3.exp(np.asarray(joint.axis, dtype=float) * q[j]).as_matrix()
                wxyz = viser.transforms.SO3.from_matrix(rotation).wxyz
                for handle in handles:
                    handle.wxyz = wxyz
        self._shown_q = q.copy()

    def _arm_joint_frames(self) -> list[tuple[int, object, list[viser.SceneNodeHandle]]]:
        """(arm joint index, yourdfpy joint, its scene frames) for the 7 arm joints (visual and collision trees)."""
        pairs = urdf_joint_frames(self.urdf)
        if pairs is None:
            return []  # another viser version: fall back to update_cfg
        out: dict[str, tuple[int, object, list[viser.SceneNodeHandle]]] = {}
        for joint, handle in pairs:
            if joint.name in self.kin.joint_names and joint.type in ("revolute", "continuous"):
                entry = out.setdefault(joint.name, (self.kin.joint_names.index(joint.name), joint, []))
                entry[2].append(handle)
        return list(out.values())

    def draw(self, r: TickResult) -> None:
        """Re-pose the scene from one tick, as one update to every client."""
        with self.server.atomic():
            self.set_arm(r.arm_q)
            self._draw_people(r)
            self._draw_estimate(r.estimate, r)

    # ------------------------------------------------------------------ people
    def _draw_people(self, r: TickResult) -> None:
        bodies = {uid: joints for uid, joints in list(r.bodies.items())[:MAX_PEOPLE] if joints}
        for uid in set(self._slot_of) - set(bodies):
            del self._slot_of[uid]  # gone: their slot is free for whoever comes next
        free = sorted(set(range(MAX_PEOPLE)) - set(self._slot_of.values()))
        for uid, joints in bodies.items():
            k = self._slot_of.get(uid)
            if k is None:
                k = self._slot_of[uid] = free.pop(0)
            pts = np.array(list(joints.values()), dtype=np.float32).reshape(-1, 3)
            segs = np.array([(joints[a], joints[b]) for a, b in BONES if a in joints and b in joints], dtype=np.float32).reshape(
                -1, 2, 3
            )
            color = np.array(COLORS["giver"] if uid == r.giver_id else COLORS["other"], dtype=np.uint8)
            cloud, bones = self._slots[k]
            cloud.points, cloud.colors = pts, np.tile(color, (len(pts), 1))
            seg_points = segs if len(segs) else np.zeros((1, 2, 3), np.float32)
            bones.points, bones.colors = seg_points, np.broadcast_to(color, seg_points.shape).copy()
            cloud.visible, bones.visible = True, bool(len(segs))
        for k in free:
            cloud, bones = self._slots[k]
            cloud.visible = bones.visible = False
        e = r.estimate
        hand = e.hand_position if e is not None and e.hand is not None and r.giver_id in bodies else None
        self._hand_marker.visible = hand is not None and e is not None and e.state.value != "idle"
        if hand is not None:
            self._hand_marker.position = tuple(float(v) for v in hand)

    def _add_skeleton(self, name: str) -> tuple[viser.PointCloudHandle, viser.LineSegmentsHandle]:
        """The (hidden) nodes of one skeleton slot: its joints and its bones.

        People are drawn in MAX_PEOPLE fixed slots whose nodes are made once, then only
        re-posed and hidden: re-adding nodes costs several ms and resends their whole definition
        to every client. Nor are they removed when a person leaves: the tracker gives every new
        person a new id, and nodes named after it left three removal messages in viser's replay
        buffer per person who ever left, kept until a browser next connects (viser culls them
        only then): 348 more messages after a 10-minute soak with the same 8 clients.
        """
        scene = self.server.scene
        cloud = scene.add_point_cloud(
            f"{name}/joints", np.zeros((1, 3), np.float32), COLORS["other"], point_size=0.045, point_shape="circle", visible=False
        )
        bones = scene.add_line_segments(
            f"{name}/bones", np.zeros((1, 2, 3), np.float32), COLORS["other"], thickness=0.02, visible=False
        )
        return cloud, bones

    # ------------------------------------------------------------------ estimates
    def _draw_estimate(self, e: Estimate | None, r: TickResult) -> None:
        values: dict[str, tuple[np.ndarray | None, np.ndarray | None]] = {
            "static": (None, None),
            "dynamic": (None, None),
            "integrated": (None, None),
        }
        if not giver_in_view(r):
            e = None  # the giver left: nothing of theirs stays drawn (markers, frame, paths)
        if e is not None:
            values = {
                "static": (e.static_otp, e.static_cov),
                "dynamic": (e.dynamic_otp, e.dynamic_cov),
                "integrated": (e.integrated_otp, e.integrated_cov),
            }
        active = e is not None and e.state.value != "idle"
        for kind, (otp, cov) in values.items():
            # While idle only the static OTP (where a handover would go) is meaningful.
            show = otp is not None and np.all(np.isfinite(otp)) and (active or kind == "static")
            marker, ellipsoid = self._markers[kind], self._ellipsoids[kind]
            marker.visible = bool(show)
            ellipsoid.visible = bool(show and cov is not None)
            if show:
                marker.position = tuple(float(v) for v in otp)  # type: ignore[union-attr]  # show implies otp is not None
                if cov is not None:
                    key = np.asarray(cov, dtype=float).tobytes()
                    if self._cov_drawn.get(kind) != key:  # the static covariance stays put while the giver does
                        self._cov_drawn[kind] = key
                        wxyz, semi = ellipsoid_of(cov)
                        ellipsoid.wxyz, ellipsoid.scale = tuple(wxyz), semi
                    ellipsoid.position = marker.position
        self._place_labels(values)
        self._clamp_label.visible = bool(active and r.clamped and e is not None)
        if e is not None and e.giver_frame is not None:
            gf = e.giver_frame
            self._giver_axes.visible = True
            self._giver_axes.position = tuple(float(v) for v in gf.origin)
            self._giver_axes.wxyz = tuple(float(v) for v in Pose.from_matrix(_homogeneous(gf.rotation)).quat_wxyz)
        else:
            self._giver_axes.visible = False
        path = e.hand_path if active and e is not None else None
        _set_polyline(self._hand_path, path, COLORS["hand_path"])
        robot = r.planned_gripper_path if active and e is not None else None
        _set_polyline(self._gripper_path, robot, COLORS["robot_path"])
        self._gripper_target.visible = robot is not None and len(robot) > 1
        if robot is not None and len(robot) > 1:
            self._gripper_target.position = tuple(float(v) for v in robot[-1])


def _place_labels_of(scene: SceneView, values: Mapping[str, tuple[np.ndarray | None, object]]) -> None:
    """Give the OTP labels their quadrants, away from the markers near them in the operator's view."""
    shown = [k for k in OTP_KINDS if values[k][0] is not None and np.all(np.isfinite(values[k][0]))]  # type: ignore[arg-type]  # checked not None just before; mypy does not narrow an indexed value
    if len(shown) < 2:
        return
    points: dict[str, tuple[float, float]] = {}  # (right, up) in the operator's view
    for k in shown:
        p = np.asarray(values[k][0], dtype=float)
        points[k] = (float(p @ scene.view_right), float(p @ scene.view_up))
    quadrants = label_quadrants(points, scene.label_quadrant)
    for kind, quadrant in quadrants.items():
        if scene.label_quadrant[kind] != quadrant:
            scene.label_quadrant[kind] = quadrant
            slot = LABEL_SLOTS[quadrant]
            label = scene.labels[kind]
            label.anchor = slot[0]
            label.position = (0.0, 0.0, slot[1])


def giver_in_view(r: TickResult) -> bool:
    """The chosen giver is among this tick's tracked bodies, with at least one joint."""
    return r.giver_id is not None and bool(r.bodies.get(r.giver_id))


def _set_polyline(handle: viser.LineSegmentsHandle, path: np.ndarray | None, color: tuple[int, int, int]) -> None:
    """Show the polyline `path` (k, 3) with a line-segments node (hidden for None or k < 2)."""
    if path is None or len(path) < 2 or not np.all(np.isfinite(path)):
        handle.visible = False
        return
    segs = np.stack([path[:-1], path[1:]], axis=1).astype(np.float32)
    handle.points = segs
    handle.colors = np.broadcast_to(np.array(color, dtype=np.uint8), segs.shape).copy()
    handle.visible = True


__all__ = [
    "BONES",
    "CAMERA_LOOK_AT",
    "CAMERA_POSITION",
    "COLORS",
    "ELLIPSOID_SIGMA",
    "LABEL_QUADRANTS_AT_START",
    "LABEL_SLOTS",
    "LAYERS",
    "LAYER_LABELS",
    "LabelAnchor",
    "MARKER_RADIUS_M",
    "MAX_PEOPLE",
    "OTP_KINDS",
    "SceneView",
    "ellipsoid_of",
    "giver_in_view",
    "load_baxter_urdf",
]
