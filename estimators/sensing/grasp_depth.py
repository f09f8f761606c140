"""Depth for a grasp pair: the camera's pinhole intrinsics and the 3-D points of the pair from a registered depth image."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

__all__ = ["CameraIntrinsics", "check_depth_image", "points_3d_from_depth"]


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of the (colour-registered) depth image, pixels."""

    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        values = (self.fx, self.fy, self.cx, self.cy)
        if not all(math.isfinite(float(x)) for x in values) or self.fx <= 0.0 or self.fy <= 0.0:
            raise ValueError(
                f"intrinsics must be finite with fx, fy > 0; got fx={self.fx}, fy={self.fy}, cx={self.cx}, cy={self.cy}"
            )

    @staticmethod
    def from_json(data: Mapping[str, float]) -> CameraIntrinsics:
        """From a mapping with keys ``fx``, ``fy``, ``cx``, ``cy`` (others ignored)."""
        missing = [k for k in ("fx", "fy", "cx", "cy") if k not in data]
        if missing:
            raise ValueError(f"intrinsics need keys fx, fy, cx, cy; missing {', '.join(missing)}")
        return CameraIntrinsics(float(data["fx"]), float(data["fy"]), float(data["cx"]), float(data["cy"]))


def check_depth_image(depth: np.ndarray, image_shape: tuple[int, ...]) -> np.ndarray:
    """Depth in metres, float64 shape (h, w), from uint16 millimetres or float metres.

    Raises:
        ValueError: if the dtype is neither, or the shape is not the colour image's (h, w).
    """
    if not isinstance(depth, np.ndarray) or depth.ndim != 2:
        raise ValueError(f"depth must be an array of shape (h, w) registered to the colour image; got shape {np.shape(depth)}")
    if depth.shape != tuple(image_shape[:2]):
        raise ValueError(f"depth must have the colour image's shape {tuple(image_shape[:2])}; got {depth.shape}")
    if depth.dtype == np.uint16:
        return depth.astype(float) / 1000.0
    if depth.dtype in (np.float32, np.float64):
        return depth.astype(float)
    raise ValueError(f"depth must be uint16 (millimetres) or float32/float64 (metres); got dtype {depth.dtype}")


def points_3d_from_depth(
    points_px: np.ndarray,
    depth: np.ndarray,
    intrinsics: CameraIntrinsics,
    mask: np.ndarray | None = None,
    window_px: int = 5,
) -> np.ndarray:
    """Back-project pixels through a pinhole camera with the median depth around each.

    Parameters
    ----------
    points_px : array, shape (n, 2)
        ``(u, v)`` pixels.
    depth : array, shape (h, w)
        uint16 millimetres or float metres; 0 or NaN is no depth.
    intrinsics : CameraIntrinsics
    mask : array, shape (h, w), optional
        Non-zero on the object: only those depths count, so a window on the object's edge
        does not mix in the background behind it.
    window_px : int
        Side of the square window around each point.

    Returns
    -------
    array, shape (n, 3)
        ``(X, Y, Z)`` in the camera frame (x right, y down, z forward), metres.

    Raises
    ------
    ValueError
        If a point has no valid depth in its window, naming the point and why.
    """
    depth_m = check_depth_image(depth, np.shape(depth))
    if mask is not None and mask.shape != depth.shape:
        raise ValueError(f"mask must have the depth image's shape {depth.shape}; got {mask.shape}")
    half = max(int(window_px), 1) // 2
    out = np.empty((len(points_px), 3))
    for k, (u, v) in enumerate(np.asarray(points_px, dtype=float)):
        col, row = round(float(u)), round(float(v))
        if not (0 <= col < depth.shape[1] and 0 <= row < depth.shape[0]):
            raise ValueError(
                f"point {k + 1} at pixel ({u:.1f}, {v:.1f}) lies outside the {depth.shape[1]}x{depth.shape[0]} depth image"
            )
        rows = slice(max(row - half, 0), row + half + 1)
        cols = slice(max(col - half, 0), col + half + 1)
        window = depth_m[rows, cols]
        valid = np.isfinite(window) & (window > 0.0)
        if mask is not None:
            valid &= mask[rows, cols] > 0
        if not valid.any():
            raise ValueError(
                f"no valid depth for point {k + 1} at pixel ({u:.1f}, {v:.1f}): every depth in its {2 * half + 1}x{2 * half + 1} window on the object is zero or NaN"
            )
        z = float(np.median(window[valid]))
        out[k] = ((u - intrinsics.cx) * z / intrinsics.fx, (v - intrinsics.cy) * z / intrinsics.fy, z)
    return out
