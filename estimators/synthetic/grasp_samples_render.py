"""Render the synthetic grasp-point sample images shipped in ``static/grasp_samples/``.

The images are drawn here with OpenCV and numpy, not photographed: a blue cup with a handle, a
green bottle and an orange box, each a pure colour (as in the thesis, 5.2) with shading, a
highlight, fine texture and sensor-like noise, on a plain light-grey background with a soft
shadow. The box also gets a registered depth image (16-bit PNG, millimetres) of a tilted
plane, with missing pixels like a Kinect's, and the pinhole intrinsics it was rendered with.
Everything is seeded, so running this again writes the same files::

    python -m estimators.synthetic.grasp_samples_render static/grasp_samples
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

IMAGE_SIZE_PX = 256
BACKGROUND_BGR = (196, 198, 200)  # light grey, saturation about 4 of 255

# HSV ranges (OpenCV: H 0-179, S and V 0-255) that segment each sample; the default
# saturation (Otsu) segmentation finds the same objects without them.
SAMPLE_HSV_RANGES: dict[str, tuple[tuple[int, int, int], tuple[int, int, int]]] = {
    "cup": ((100, 80, 40), (125, 255, 255)),
    "bottle": ((45, 80, 30), (80, 255, 255)),
    "box": ((5, 90, 60), (25, 255, 255)),
}

# The box's depth: a plane tilted about the vertical image axis (millimetres).
BOX_DEPTH_AT_CENTRE_MM = 800.0
BOX_DEPTH_SLOPE_MM_PER_PX = 0.6
BACKGROUND_DEPTH_MM = 1500
INTRINSICS = {"fx": 260.0, "fy": 260.0, "cx": 127.5, "cy": 127.5}


@dataclass(frozen=True)
class RenderedSample:
    """One rendered sample.

    Attributes:
        bgr: shape (h, w, 3), uint8 colour image.
        mask: shape (h, w), uint8, 255 on the object (the ground truth, not shipped).
    """

    bgr: np.ndarray
    mask: np.ndarray


def box_depth_mm(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The rendered depth of the box's visible surface at pixels ``(u, v)`` (mm), any shape."""
    del v  # the plane tilts about the vertical axis only
    return BOX_DEPTH_AT_CENTRE_MM + BOX_DEPTH_SLOPE_MM_PER_PX * (np.asarray(u, dtype=float) - INTRINSICS["cx"])


def _background() -> np.ndarray:
    """Plain grey with a gentle vertical gradient, shape (h, w, 3) float."""
    ramp = np.linspace(6.0, -6.0, IMAGE_SIZE_PX)[:, None, None]
    return np.array(BACKGROUND_BGR, dtype=float)[None, None, :] + ramp + np.zeros((IMAGE_SIZE_PX, IMAGE_SIZE_PX, 1))


def _add_shadow(image: np.ndarray, mask: np.ndarray, offset_px: tuple[int, int]) -> None:
    """Darken the background under a blurred, shifted copy of the object mask (in place)."""
    shift = np.array([[1, 0, offset_px[0]], [0, 1, offset_px[1]]], dtype=np.float32)
    shadow = cv2.warpAffine(mask, shift, (mask.shape[1], mask.shape[0])).astype(np.float32) / 255.0
    shadow = np.asarray(cv2.GaussianBlur(shadow, (0, 0), 6.0), dtype=np.float32)
    image *= (1.0 - 0.25 * shadow)[:, :, None]


def _paint(image: np.ndarray, mask: np.ndarray, colour_bgr: tuple[int, int, int], shade: np.ndarray) -> None:
    """Fill the mask with a colour times a shading field, shape (h, w) (in place)."""
    inside = mask > 0
    image[inside] = np.array(colour_bgr, dtype=float)[None, :] * shade[inside][:, None]


def _cylinder_shade(x0: float, x1: float, light: float = 0.35) -> np.ndarray:
    """Lambert-like shading across a vertical cylinder spanning columns x0..x1, shape (h, w)."""
    u = (np.arange(IMAGE_SIZE_PX) - 0.5 * (x0 + x1)) / (0.5 * (x1 - x0))
    u = np.clip(u, -1.0, 1.0)
    lit = np.clip(np.sqrt(1.0 - u**2) * np.cos(light) + u * np.sin(light), 0.0, 1.0)
    return np.broadcast_to(0.55 + 0.5 * lit, (IMAGE_SIZE_PX, IMAGE_SIZE_PX))


def _highlight(image: np.ndarray, mask: np.ndarray, centre_x: float, half_width: float) -> None:
    """A soft white vertical stripe kept inside the object (a specular highlight), in place."""
    columns = np.arange(IMAGE_SIZE_PX, dtype=float)
    stripe = np.exp(-0.5 * ((columns - centre_x) / half_width) ** 2)
    inner = cv2.erode(mask, np.ones((9, 9), np.uint8)).astype(float) / 255.0
    weight = 0.45 * stripe[None, :] * cv2.GaussianBlur(inner, (0, 0), 2.0)
    image[:] = image * (1.0 - weight[:, :, None]) + 250.0 * weight[:, :, None]


def _finish(image: np.ndarray, mask: np.ndarray, rng: np.random.Generator, texture: float) -> np.ndarray:
    """Texture on the object, sensor noise everywhere, a slight blur of the edges; to uint8."""
    grain = cv2.GaussianBlur(rng.normal(0.0, 1.0, mask.shape).astype(np.float32), (0, 0), 1.2)
    image += (texture * grain * (mask > 0))[:, :, None]
    blurred = np.asarray(cv2.GaussianBlur(image.astype(np.float32), (3, 3), 0.7), dtype=np.float32)
    blurred += rng.normal(0.0, 1.4, blurred.shape)  # in place: stays float32, as the shipped samples were made
    return np.clip(np.rint(blurred), 0, 255).astype(np.uint8)


def render_cup(seed: int = 1) -> RenderedSample:
    """A blue cup seen from the side: a tapered body with a rounded base and a handle."""
    rng = np.random.default_rng(seed)
    mask = np.zeros((IMAGE_SIZE_PX, IMAGE_SIZE_PX), np.uint8)
    top, bottom = 84, 180
    body = np.array([[78, top], [162, top], [154, bottom - 8], [146, bottom], [94, bottom], [86, bottom - 8]], np.int32)
    cv2.fillPoly(mask, [body], 255)
    cv2.ellipse(mask, (160, 130), (26, 28), 0, -90, 90, 255, thickness=13)
    image = _background()
    _add_shadow(image, mask, (6, 5))
    _paint(image, mask, (200, 90, 30), _cylinder_shade(78, 190))
    _highlight(image, mask, 104.0, 5.0)
    return RenderedSample(_finish(image, mask, rng, texture=3.0), mask)


def render_bottle(seed: int = 2) -> RenderedSample:
    """A green bottle seen from the side: body, shoulders, neck and cap."""
    rng = np.random.default_rng(seed)
    mask = np.zeros((IMAGE_SIZE_PX, IMAGE_SIZE_PX), np.uint8)
    cv2.rectangle(mask, (96, 108), (160, 210), 255, thickness=-1)
    shoulder = np.array([[96, 110], [116, 80], [140, 80], [160, 110]], np.int32)
    cv2.fillPoly(mask, [shoulder], 255)
    cv2.rectangle(mask, (116, 56), (140, 82), 255, thickness=-1)
    cv2.rectangle(mask, (113, 44), (143, 58), 255, thickness=-1)  # the cap
    mask = np.asarray(cv2.GaussianBlur(mask, (0, 0), 1.5))  # rounded corners
    mask = np.where(mask > 127, 255, 0).astype(np.uint8)
    image = _background()
    _add_shadow(image, mask, (6, 5))
    _paint(image, mask, (60, 150, 40), _cylinder_shade(96, 160))
    cap = np.zeros_like(mask)
    cv2.rectangle(cap, (113, 44), (143, 58), 255, thickness=-1)
    image[(cap > 0) & (mask > 0)] *= 0.7  # a darker cap of the same colour
    _highlight(image, mask, 116.0, 4.0)
    return RenderedSample(_finish(image, mask, rng, texture=2.5), mask)


def render_box(seed: int = 3) -> RenderedSample:
    """An orange box in a three-quarter view: front, top and side faces shaded differently."""
    rng = np.random.default_rng(seed)
    front = np.array([[70, 110], [170, 110], [170, 185], [70, 185]], np.int32)
    top = np.array([[70, 110], [92, 88], [192, 88], [170, 110]], np.int32)
    side = np.array([[170, 110], [192, 88], [192, 163], [170, 185]], np.int32)
    mask = np.zeros((IMAGE_SIZE_PX, IMAGE_SIZE_PX), np.uint8)
    image = _background()
    for face in (front, top, side):
        cv2.fillPoly(mask, [face], 255)
    _add_shadow(image, mask, (7, 5))
    for face, shade in ((front, 0.95), (top, 1.15), (side, 0.7)):
        face_mask = np.zeros_like(mask)
        cv2.fillPoly(face_mask, [face], 255)
        _paint(image, face_mask, (30, 120, 215), np.full(mask.shape, shade))
    return RenderedSample(_finish(image, mask, rng, texture=5.0), mask)


def render_box_depth_mm(mask: np.ndarray, seed: int = 4) -> np.ndarray:
    """The box's depth image, shape (h, w), uint16 millimetres; 0 marks missing depth.

    The object is the plane `box_depth_mm`, the background a wall at `BACKGROUND_DEPTH_MM`;
    about 2% of the pixels, and a thin band along the object's edge on one side, read 0
    (no return), as a time-of-flight camera leaves them.
    """
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0 : mask.shape[0], 0 : mask.shape[1]]
    depth = np.where(mask > 0, box_depth_mm(u, v), float(BACKGROUND_DEPTH_MM))
    depth = np.rint(depth).astype(np.uint16)
    depth[rng.random(mask.shape) < 0.02] = 0
    edge = cv2.morphologyEx(mask, cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)) > 0
    depth[edge & (u > 180)] = 0  # flying-pixel dropout along the right edge
    return depth


SAMPLES: dict[str, Callable[[], RenderedSample]] = {"cup": render_cup, "bottle": render_bottle, "box": render_box}


def write_samples(folder: Path) -> list[Path]:
    """Render every sample into ``folder`` (PNG images, the box's depth PNG and intrinsics JSON)."""
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for name, render in SAMPLES.items():
        sample = render()
        path = folder / f"{name}.png"
        cv2.imwrite(str(path), sample.bgr, [cv2.IMWRITE_PNG_COMPRESSION, 9])
        written.append(path)
        if name == "box":
            depth_path = folder / "box_depth_mm.png"
            cv2.imwrite(str(depth_path), render_box_depth_mm(sample.mask), [cv2.IMWRITE_PNG_COMPRESSION, 9])
            intrinsics_path = folder / "box_intrinsics.json"
            intrinsics = {**INTRINSICS, "width": IMAGE_SIZE_PX, "height": IMAGE_SIZE_PX, "depth_unit": "mm"}
            intrinsics_path.write_text(json.dumps(intrinsics, indent=2) + "\n")
            written += [depth_path, intrinsics_path]
    return written


def main(argv: list[str] | None = None) -> int:
    """Write the samples into the folder given (default ``static/grasp_samples``)."""
    args = sys.argv[1:] if argv is None else argv
    folder = Path(args[0]) if args else Path(__file__).resolve().parents[2] / "static" / "grasp_samples"
    for path in write_samples(folder):
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = [
    "BACKGROUND_BGR",
    "BACKGROUND_DEPTH_MM",
    "BOX_DEPTH_AT_CENTRE_MM",
    "BOX_DEPTH_SLOPE_MM_PER_PX",
    "IMAGE_SIZE_PX",
    "INTRINSICS",
    "RenderedSample",
    "SAMPLES",
    "SAMPLE_HSV_RANGES",
    "box_depth_mm",
    "main",
    "render_bottle",
    "render_box",
    "render_box_depth_mm",
    "render_cup",
    "write_samples",
]
