"""`handover grasp IMAGE`: the two-finger grasp pair of an object image, printed and drawn.

Reads a colour image (any format OpenCV reads), optionally a registered depth image and the
camera intrinsics (JSON with fx, fy, cx, cy), runs `estimators.sensing.grasp_points.detect_grasp_pair`
and prints the pair in pixels (and metres in the camera frame with depth); `--out` writes the
image with the contour, the normals and the pair drawn on it.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # cv2, numpy and the detector load only when the command runs (`handover --help` stays fast)
    import numpy as np

    from estimators.sensing.grasp_depth import CameraIntrinsics
    from estimators.sensing.grasp_points import GraspPair


def _read_image(path: Path, flags: int, what: str) -> np.ndarray:
    import cv2

    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file ({what})")
    image = cv2.imread(str(path), flags)
    if image is None:
        raise ValueError(f"{path}: not an image OpenCV can read ({what})")
    return image


def _read_intrinsics(path: Path) -> CameraIntrinsics:
    from estimators.sensing.grasp_depth import CameraIntrinsics

    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"{path}: expected camera intrinsics as JSON with fx, fy, cx, cy ({err})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object with fx, fy, cx, cy")
    return CameraIntrinsics.from_json(data)


def _crop(text: str | None) -> tuple[int, int, int, int] | None:
    if text is None:
        return None
    parts = text.split(",")
    if len(parts) != 4 or not all(p.strip().lstrip("-").isdigit() for p in parts):
        raise ValueError(f"--crop {text!r}: expected X,Y,WIDTH,HEIGHT in pixels")
    x, y, w, h = (int(p) for p in parts)
    return x, y, w, h


def draw_grasp(image: np.ndarray, pair: GraspPair) -> np.ndarray:
    import cv2
    import numpy as np

    """A copy of `image` (h, w, 3) with the contour (grey), the pair (red) and its normals (green)."""
    out = image.copy()
    cv2.polylines(out, [np.round(pair.contour_px).astype(np.int32).reshape(-1, 1, 2)], True, (160, 160, 160), 1, cv2.LINE_AA)
    a, b = (tuple(int(round(v)) for v in p) for p in pair.points_px)
    cv2.line(out, a, b, (0, 0, 255), 2, cv2.LINE_AA)
    for p, n in zip(pair.points_px, pair.normals):
        tip = tuple(int(round(v)) for v in p + 20.0 * n)
        cv2.arrowedLine(out, tuple(int(round(v)) for v in p), tip, (0, 170, 0), 2, cv2.LINE_AA, tipLength=0.3)
        cv2.circle(out, tuple(int(round(v)) for v in p), 4, (0, 0, 255), -1, cv2.LINE_AA)
    return out


def run_grasp(args: argparse.Namespace) -> int:
    import cv2
    import numpy as np

    from estimators.sensing.grasp_points import detect_grasp_pair

    image = _read_image(Path(args.image), cv2.IMREAD_COLOR, "colour image")
    depth = _read_image(Path(args.depth), cv2.IMREAD_UNCHANGED, "depth image") if args.depth else None
    if (depth is None) != (args.intrinsics is None):
        raise ValueError("--depth and --intrinsics go together (3-D points need both)")
    intrinsics = _read_intrinsics(Path(args.intrinsics)) if args.intrinsics else None
    started = time.perf_counter()
    pair = detect_grasp_pair(image, crop=_crop(args.crop), depth=depth, intrinsics=intrinsics)
    ms = (time.perf_counter() - started) * 1e3
    (u1, v1), (u2, v2) = pair.points_px
    print(f"{args.image}: grasp pair at ({u1:.1f}, {v1:.1f}) and ({u2:.1f}, {v2:.1f}) px, opening {pair.width_px:.1f} px, "
          f"angles to the normals {np.degrees(pair.angles_rad[0]):.1f} / {np.degrees(pair.angles_rad[1]):.1f} deg, {ms:.1f} ms")  # fmt: skip
    if pair.points_3d is not None:
        p, q = pair.points_3d
        print(f"  in the camera frame: ({p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}) and ({q[0]:.4f}, {q[1]:.4f}, {q[2]:.4f}) m")
    if args.out:
        if not cv2.imwrite(str(args.out), draw_grasp(image, pair)):
            raise ValueError(f"{args.out}: cannot write the image (unknown extension or folder)")
        print(f"  drawn to {args.out}")
    return 0


def add_grasp_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "grasp",
        help="find a two-finger force-closure grasp pair on an object image",
        description="Segment the object (HSV), fit elliptic Fourier descriptors to its contour and pick the two-finger force-closure pair (thesis Algorithm 1).",
    )
    p.add_argument("image", metavar="IMAGE", help="colour image of the object (PNG, JPEG, ...)")
    p.add_argument("--crop", metavar="X,Y,W,H", help="the object's bounding box in pixels (default: the largest coloured blob)")
    p.add_argument("--depth", metavar="DEPTH.png", help="registered depth image (16-bit millimetres) for 3-D points")
    p.add_argument("--intrinsics", metavar="CAMERA.json", help="camera intrinsics fx, fy, cx, cy (with --depth)")
    p.add_argument("--out", metavar="FILE.png", help="write the image with the grasp drawn on it")
    p.set_defaults(handler=run_grasp)


__all__ = ["add_grasp_parser", "draw_grasp", "run_grasp"]
