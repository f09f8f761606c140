"""Two-finger grasp points on an object held out by the giver (METHOD.md "Sensing"; thesis 4.1, 5.2).

Pipeline (`detect_grasp_pair`)
------------------------------
1. Segment: the colour image (optionally a crop rectangle of it) to HSV, then ``cv2.inRange``
   with a given range, or by default a saturation threshold (Otsu's, floored at
   ``min_saturation``): the objects are pure-coloured and the background is not.
   Morphological opening (removes speckle) then closing (fills highlights and seams).
2. Contour: the largest external contour (``cv2.findContours``), as in the thesis.
3. Elliptic Fourier Descriptors of order ``k`` (`estimators.sensing.elliptic_fourier`): a smooth closed
   curve with analytic first and second derivatives, hence inward normals and signed
   curvature at ``n_samples`` points spaced evenly in arc length. The reported points lie
   on the measured contour at the same arc-length parameter (the series picks *where*, the
   contour says exactly where the surface is: within a pixel, which the depth look-up needs).
4. Algorithm 1, a two-finger force-closure pair:

   * candidates (the curvature step): points that are not concave (curvature above
     ``-1 / (concave_radius_fraction * size)``) and not corners (curvature below
     ``1 / (corner_radius_fraction * size)``), ``size`` being the contour's diameter in pixels.
     A finger pad at a concavity touches at two places, and a corner's normal is not defined
     well enough to trust;
   * force closure (Nguyen 1988): with Coulomb friction ``mu`` two contacts hold the object
     against any disturbance exactly when the line joining them lies inside both friction
     cones, i.e. the angle between the grasp line and each inward normal is below
     ``atan(mu)``. The thesis models a frictionless gripper and accepts pairs whose
     ``A^2 + (pi - B)^2`` (A, B the angles of the two normals to the grasp line) is below a
     threshold; a small friction cone is that threshold made physical;
   * ranking: among the pairs that pass, the lowest
     ``cost = (theta1^2 + theta2^2) / atan(mu)^2 + centre_weight * offset / size
     + width_weight * width / size``: the thesis's closure measure (normalised by the cone),
     plus how far the grasp line passes from the object's area centroid (the object's weight
     then twists it about the grasp axis) and the opening needed (a short grasp fits the
     gripper and holds the faces that face each other most directly). The last two terms
     also make the choice unique on shapes with a continuum of antipodal pairs (parallel
     faces), which the closure measure alone leaves to pixel noise.

   The thesis ranks pairs by summed curvature first; on smooth shapes that favours the most
   curved convex points (a box's corners), so curvature here selects candidates and the cost
   ranks them.
5. Optionally 3-D: the two points back-projected through a pinhole camera with the median of
   the valid depth (non-zero, finite, on the object) in a small window around each.

Pixel coordinates are ``(u, v)`` = (column, row), OpenCV's, with pixel centres at integers.
Depth images are registered to the colour image: ``uint16`` means millimetres (Kinect and
RealSense raw depth), ``float32`` / ``float64`` means metres; 0 or NaN means no depth.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from estimators.sensing.elliptic_fourier import (
    EllipticFourier,
    check_contour,
    contour_points_at,
    curvature_from_derivatives,
    curve_from_efd,
    efd_from_contour,
    inward_normals_from_tangents,
    oriented_contour,
)
from estimators.sensing.grasp_depth import CameraIntrinsics, check_depth_image, points_3d_from_depth

HsvRange = tuple[Sequence[int], Sequence[int]]
Crop = tuple[int, int, int, int]


class NoGraspError(ValueError):
    """The contour has no pair of points that passes the force-closure test."""


@dataclass(frozen=True)
class GraspSettings:
    """Parameters of the grasp-point detector (pixels unless named otherwise).

    Attributes:
        order: EFD harmonics ``k``. Higher orders follow corners more closely but ring on
            flat faces, and the normals there wobble by a few degrees, which makes the choice
            along parallel faces noisy: on the samples, 12 kept the pair within 1% of the
            object's size under 5 deg rotation and 10% scaling, 16-24 let it wander 5-10%.
        n_samples: points of the Fourier curve tried as contacts (evenly spaced in arc length).
        friction_coefficient: Coulomb ``mu`` at the fingers; 0.3 (cone half-angle 16.7 deg) is
            conservative for rubber pads on plastic or ceramic.
        max_opening_px: the gripper's widest opening in image pixels, or None for no limit.
        corner_radius_fraction: points with a radius of curvature below this fraction of the
            object's size count as corners and are not contacts.
        concave_radius_fraction: points curving inward with a radius below this fraction of the
            size count as concave and are not contacts (the inverse allows the Fourier
            series' gentle ripple on flat faces).
        centre_weight: cost per object size of the grasp line's distance from the centroid.
        width_weight: cost per object size of the opening.
        min_saturation: floor of the default (Otsu) saturation threshold, 0-255.
        morph_kernel_px: side of the elliptical opening / closing kernel.
        min_area_px: smallest contour area accepted as an object, square pixels.
        depth_window_px: side of the window whose median valid depth is a point's depth.
    """

    order: int = 12
    n_samples: int = 200
    friction_coefficient: float = 0.3
    max_opening_px: float | None = None
    corner_radius_fraction: float = 0.03
    concave_radius_fraction: float = 0.15
    centre_weight: float = 2.0
    width_weight: float = 1.0
    min_saturation: int = 40
    morph_kernel_px: int = 5
    min_area_px: float = 100.0
    depth_window_px: int = 5

    def __post_init__(self) -> None:
        if self.order < 1 or self.n_samples < 8:
            raise ValueError(f"order must be >= 1 and n_samples >= 8; got {self.order}, {self.n_samples}")
        if not self.friction_coefficient > 0.0:
            raise ValueError(f"friction_coefficient must be > 0; got {self.friction_coefficient}")
        if self.depth_window_px < 1 or self.morph_kernel_px < 1:
            raise ValueError("depth_window_px and morph_kernel_px must be >= 1")


@dataclass(frozen=True)
class GraspPair:
    """Two finger contacts on the object's contour (arrays are read-only).

    Attributes:
        points_px: shape (2, 2), the contacts ``(u, v)`` on the measured contour, pixels.
        normals: shape (2, 2), unit inward normals of the Fourier curve at the contacts.
        angles_rad: shape (2,), angle between each inward normal and the grasp line toward
            the other contact (force closure: both below ``atan(mu)``).
        quality: ``1 - max(angles_rad) / atan(mu)``, in (0, 1]; 1 is exactly antipodal.
        cost: the ranking cost of the pair (module docstring); lower is better.
        width_px: distance between the contacts, pixels.
        curvature_per_px: shape (2,), signed curvature at the contacts, 1 / pixel.
        contour_px: shape (n, 2), the object's contour (counter-clockwise, as
            `estimators.sensing.elliptic_fourier` defines it), pixels, in full-image coordinates.
        curve_px: shape (m, 2), the Fourier curve at the sampled parameters, pixels.
        points_3d: shape (2, 3), the contacts in the camera frame, metres, or None without depth.
    """

    points_px: np.ndarray
    normals: np.ndarray
    angles_rad: np.ndarray
    quality: float
    cost: float
    width_px: float
    curvature_per_px: np.ndarray
    contour_px: np.ndarray
    curve_px: np.ndarray
    points_3d: np.ndarray | None = None

    def __post_init__(self) -> None:
        for name in ("points_px", "normals", "angles_rad", "curvature_per_px", "contour_px", "curve_px", "points_3d"):
            value = getattr(self, name)
            if value is not None:
                value.setflags(write=False)  # frozen means the arrays too


# --- validation -----------------------------------------------------------------------------


def check_bgr_image(image: np.ndarray) -> np.ndarray:
    """The image as an array if it is a non-empty BGR uint8 array of shape (h, w, 3).

    Raises:
        ValueError: saying what was expected, for any other type, dtype, shape or size.
    """
    image = np.asarray(image)  # a list or other sequence then fails on its dtype or shape below
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"image must be a BGR uint8 array of shape (h, w, 3); got dtype {image.dtype}, shape {image.shape}")
    if image.shape[0] == 0 or image.shape[1] == 0:
        raise ValueError(f"image is empty (shape {image.shape}); expected a BGR uint8 array of shape (h, w, 3) with h, w > 0")
    return image


def check_crop(crop: Sequence[int], image_shape: tuple[int, ...]) -> Crop:
    """A crop ``(x, y, w, h)`` in pixels clipped to the image; raises ValueError if empty."""
    values = np.asarray(crop, dtype=float).reshape(-1)
    if values.shape != (4,) or not np.all(np.isfinite(values)):
        raise ValueError(f"crop must be (x, y, width, height) in pixels; got {crop!r}")
    x, y, w, h = (round(float(v)) for v in values)
    x0, y0 = max(x, 0), max(y, 0)
    x1, y1 = min(x + w, image_shape[1]), min(y + h, image_shape[0])
    if x1 <= x0 or y1 <= y0:
        raise ValueError(f"crop {tuple(crop)} (x, y, width, height) does not overlap the {image_shape[1]}x{image_shape[0]} image")
    return x0, y0, x1 - x0, y1 - y0


def check_hsv_range(hsv_range: HsvRange) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)``, each ``(H, S, V)`` in OpenCV's ranges (H 0-179, S, V 0-255), as uint8."""
    try:
        low, high = (np.asarray(bound, dtype=float).reshape(-1) for bound in hsv_range)
    except (TypeError, ValueError) as error:
        raise ValueError(f"hsv_range must be ((h, s, v), (h, s, v)); got {hsv_range!r}") from error
    limits = np.array([179.0, 255.0, 255.0])
    if (
        low.shape != (3,)
        or high.shape != (3,)
        or np.any(low < 0)
        or np.any(high < 0)
        or np.any(low > limits)
        or np.any(high > limits)
    ):
        raise ValueError(f"hsv_range must be ((h, s, v), (h, s, v)) with H in 0-179 and S, V in 0-255; got {hsv_range!r}")
    return low.astype(np.uint8), high.astype(np.uint8)


# --- segmentation ---------------------------------------------------------------------------


def mask_from_hsv(image_bgr: np.ndarray, hsv_range: HsvRange | None = None, min_saturation: int = 40) -> np.ndarray:
    """Object mask of a BGR image by an HSV threshold.

    Parameters
    ----------
    image_bgr : array, shape (h, w, 3), uint8
    hsv_range : ((h, s, v), (h, s, v)) or None
        Inclusive bounds for ``cv2.inRange``; a low hue above the high hue wraps through 0
        (reds). None: every pixel more saturated than Otsu's threshold on the saturation
        channel, floored at ``min_saturation`` (a grey image has no object, not half of one).

    Returns
    -------
    array, shape (h, w), uint8
        255 on the object, 0 elsewhere.
    """
    hsv = cv2.cvtColor(check_bgr_image(image_bgr), cv2.COLOR_BGR2HSV)
    if hsv_range is None:
        saturation = np.ascontiguousarray(hsv[:, :, 1])
        otsu, _ = cv2.threshold(saturation, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
        return np.where(saturation > max(otsu, float(min_saturation)), 255, 0).astype(np.uint8)
    low, high = check_hsv_range(hsv_range)
    if low[0] <= high[0]:
        return cv2.inRange(hsv, low, high)
    upper = cv2.inRange(hsv, low, np.array([179, high[1], high[2]], np.uint8))
    lower = cv2.inRange(hsv, np.array([0, low[1], low[2]], np.uint8), high)
    return cv2.bitwise_or(upper, lower)


def cleaned_mask(mask: np.ndarray, kernel_px: int = 5) -> np.ndarray:
    """Opening (drops speckle) then closing (fills highlights, seams), shape (h, w), uint8."""
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (kernel_px, kernel_px))
    opened = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
    return cv2.morphologyEx(opened, cv2.MORPH_CLOSE, kernel)


def largest_contour(mask: np.ndarray, min_area_px: float = 100.0) -> np.ndarray:
    """The largest external contour of a binary mask, shape (n, 2), float pixels.

    Raises:
        ValueError: if the mask is not 2-D or has no contour of at least ``min_area_px``.
    """
    if mask.ndim != 2 or mask.size == 0:
        raise ValueError(f"mask must be a non-empty array of shape (h, w); got shape {mask.shape}")
    contours, _ = cv2.findContours((mask > 0).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        raise ValueError("no object found: the HSV segmentation left no pixels (check the HSV range or crop)")
    best = max(contours, key=cv2.contourArea)
    area = cv2.contourArea(best)
    if area < min_area_px or len(best) < 3:
        raise ValueError(
            f"no object found: the largest segmented blob has {area:.0f} px^2, below the minimum {min_area_px:.0f} px^2"
        )
    return best[:, 0, :].astype(float)


# --- grasp pair -----------------------------------------------------------------------------


def centroid_from_contour(contour: np.ndarray) -> np.ndarray:
    """Area centroid of a closed polygon, shape (n, 2) -> (2,) (the vertex mean if degenerate)."""
    x, y = contour[:, 0], contour[:, 1]
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cross = x * y1 - x1 * y
    area = 0.5 * cross.sum()
    if abs(area) < 1e-9:
        return contour.mean(axis=0)
    return np.array([((x + x1) * cross).sum(), ((y + y1) * cross).sum()]) / (6.0 * area)


def diameter_from_points(points: np.ndarray) -> float:
    """Largest distance between two of the points, shape (n, 2) (over their convex hull: fast)."""
    hull = cv2.convexHull(points.astype(np.float32))[:, 0, :].astype(float)
    return float(np.max(np.hypot(hull[None, :, 0] - hull[:, None, 0], hull[None, :, 1] - hull[:, None, 1])))


def force_closure_angles(points_px: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Angles between the grasp line and each contact's inward normal.

    Parameters
    ----------
    points_px : array, shape (2, 2)
        The two contacts.
    normals : array, shape (2, 2)
        Their unit inward normals.

    Returns
    -------
    array, shape (2,)
        Radians; the pair is in force closure with friction ``mu`` when both are below
        ``atan(mu)`` (each finger pushes inside its friction cone, toward the other).
    """
    line = points_px[1] - points_px[0]
    line = line / np.linalg.norm(line)
    cosines = np.array([normals[0] @ line, -(normals[1] @ line)])
    return np.arccos(np.clip(cosines, -1.0, 1.0))


def _contacts_at(contour: np.ndarray, efd: EllipticFourier, s: np.ndarray) -> dict[str, np.ndarray]:
    """Contacts at series parameters ``s``, shape (m,): contour points, Fourier normals, curvature.

    Returns:
        Mapping with ``points`` (m, 2) on the contour, ``curve`` (m, 2) on the Fourier curve,
        ``normals`` (m, 2) inward, ``curvature`` (m,) per pixel.
    """
    first, second = curve_from_efd(efd, s, 1), curve_from_efd(efd, s, 2)
    return {
        "points": contour_points_at(contour, s),
        "curve": curve_from_efd(efd, s),
        "normals": inward_normals_from_tangents(first),
        "curvature": curvature_from_derivatives(first, second),
    }


def _candidates(curvature: np.ndarray, size: float, settings: GraspSettings) -> np.ndarray:
    """Which contacts may hold a finger, shape (m,) bool: neither concave nor a corner."""
    with np.errstate(invalid="ignore"):
        return (curvature > -1.0 / (settings.concave_radius_fraction * size)) & (
            curvature < 1.0 / (settings.corner_radius_fraction * size)
        )


def _pair_costs(
    first: dict[str, np.ndarray], second: dict[str, np.ndarray], centroid: np.ndarray, size: float, settings: GraspSettings
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cost of each pair (contact i of ``first``, contact j of ``second``), shape (m1, m2).

    Returns:
        cost: shape (m1, m2), inf where the pair fails force closure, a candidate filter,
            the minimum width (5% of the size) or the gripper's opening.
        theta1, theta2: shape (m1, m2), the angles at the first and second contact (radians;
            NaN where the pair fails).
    """
    cone = math.atan(settings.friction_coefficient)
    p, q = first["points"] - centroid, second["points"] - centroid  # centred: offsets are cross products
    n1, n2 = first["normals"], second["normals"]
    dx = q[None, :, 0] - p[:, None, 0]
    dy = q[None, :, 1] - p[:, None, 1]
    width = np.hypot(dx, dy)
    with np.errstate(divide="ignore", invalid="ignore"):
        cos1 = (n1[:, None, 0] * dx + n1[:, None, 1] * dy) / width  # finger 1 pushes toward 2
        cos2 = -(n2[None, :, 0] * dx + n2[None, :, 1] * dy) / width  # finger 2 pushes toward 1
        offset = np.abs(p[:, None, 0] * q[None, :, 1] - p[:, None, 1] * q[None, :, 0]) / width
    passes = (cos1 > math.cos(cone)) & (cos2 > math.cos(cone)) & (width > 0.05 * size)
    passes &= _candidates(first["curvature"], size, settings)[:, None] & _candidates(second["curvature"], size, settings)[None, :]
    if settings.max_opening_px is not None:
        passes &= width <= settings.max_opening_px
    theta1 = np.full(width.shape, np.nan)
    theta2 = np.full(width.shape, np.nan)
    theta1[passes] = np.arccos(np.clip(cos1[passes], -1.0, 1.0))  # only where needed: arccos is slow
    theta2[passes] = np.arccos(np.clip(cos2[passes], -1.0, 1.0))
    cost = np.full(width.shape, np.inf)
    cost[passes] = (theta1[passes] ** 2 + theta2[passes] ** 2) / cone**2 + (
        settings.centre_weight * offset[passes] + settings.width_weight * width[passes]
    ) / size
    return cost, theta1, theta2


def grasp_pair_from_contour(contour: np.ndarray, settings: GraspSettings | None = None) -> GraspPair:
    """The best two-finger force-closure pair on a closed contour (Algorithm 1).

    All pairs of ``n_samples`` contacts are scored, then the best pair is refined on a grid
    eight times finer around each of its two contacts, so the result does not hinge on where
    the coarse samples happen to fall.

    Parameters
    ----------
    contour : array, shape (n, 2) or (n, 1, 2)
        Closed polygon in pixels, any orientation.
    settings : GraspSettings, optional

    Returns
    -------
    GraspPair
        Without ``points_3d``.

    Raises
    ------
    NoGraspError
        If no pair of candidate points passes the force-closure test.
    ValueError
        If the contour is degenerate.
    """
    settings = settings or GraspSettings()
    contour = oriented_contour(check_contour(contour)).copy()  # the pair keeps it read-only
    efd = efd_from_contour(contour, settings.order)
    step = 1.0 / settings.n_samples
    coarse = _contacts_at(contour, efd, np.arange(settings.n_samples) * step)
    size = diameter_from_points(coarse["points"])
    if size <= 0.0:
        raise ValueError("contour has zero extent")
    centroid = centroid_from_contour(contour)
    cost, _, _ = _pair_costs(coarse, coarse, centroid, size, settings)
    cost[np.tril_indices_from(cost)] = np.inf  # each unordered pair once
    i, j = np.unravel_index(int(np.argmin(cost)), cost.shape)
    if not np.isfinite(cost[i, j]):
        opening = "" if settings.max_opening_px is None else f" within an opening of {settings.max_opening_px:g} px"
        raise NoGraspError(
            f"no two-finger force-closure pair on the contour with friction coefficient {settings.friction_coefficient:g}{opening}"
        )
    fine = np.linspace(-step, step, 17)  # the coarse pair is one of these (offset 0)
    near_i = _contacts_at(contour, efd, i * step + fine)
    near_j = _contacts_at(contour, efd, j * step + fine)
    cost, theta1, theta2 = _pair_costs(near_i, near_j, centroid, size, settings)
    a, b = np.unravel_index(int(np.argmin(cost)), cost.shape)
    angles = np.array([theta1[a, b], theta2[a, b]])
    pair_points = np.stack([near_i["points"][a], near_j["points"][b]])
    return GraspPair(
        points_px=pair_points,
        normals=np.stack([near_i["normals"][a], near_j["normals"][b]]),
        angles_rad=angles,
        quality=float(1.0 - angles.max() / math.atan(settings.friction_coefficient)),
        cost=float(cost[a, b]),
        width_px=float(np.linalg.norm(pair_points[1] - pair_points[0])),
        curvature_per_px=np.array([near_i["curvature"][a], near_j["curvature"][b]]),
        contour_px=contour,
        curve_px=coarse["curve"],
    )


# --- the whole pipeline ---------------------------------------------------------------------


def detect_grasp_pair(
    image_bgr: np.ndarray,
    crop: Sequence[int] | None = None,
    hsv_range: HsvRange | None = None,
    depth: np.ndarray | None = None,
    intrinsics: CameraIntrinsics | Mapping[str, float] | None = None,
    settings: GraspSettings | None = None,
) -> GraspPair:
    """Grasp points of the object in a colour image (thesis 5.2), optionally in 3-D.

    Parameters
    ----------
    image_bgr : array, shape (h, w, 3), uint8
        The colour image (OpenCV's BGR order).
    crop : (x, y, width, height), optional
        The object's bounding box in pixels (from a detector); None searches the whole image
        and keeps the largest segmented blob.
    hsv_range : ((h, s, v), (h, s, v)), optional
        The object's colour range; None: the salient saturated colour (`mask_from_hsv`).
    depth : array, shape (h, w), optional
        Depth registered to the colour image: uint16 millimetres or float metres.
    intrinsics : CameraIntrinsics or mapping with fx, fy, cx, cy, optional
        Needed with ``depth``.
    settings : GraspSettings, optional

    Returns
    -------
    GraspPair
        In full-image pixel coordinates; ``points_3d`` set when depth and intrinsics are given.

    Raises
    ------
    ValueError
        On a malformed image, crop, range or depth, when no object is found, when a contact
        has no valid depth; `NoGraspError` (a ValueError) when no pair is in force closure.
    """
    settings = settings or GraspSettings()
    image = check_bgr_image(image_bgr)
    x, y, w, h = check_crop(crop, image.shape) if crop is not None else (0, 0, image.shape[1], image.shape[0])
    mask = cleaned_mask(mask_from_hsv(image[y : y + h, x : x + w], hsv_range, settings.min_saturation), settings.morph_kernel_px)
    contour = largest_contour(mask, settings.min_area_px) + np.array([x, y], dtype=float)
    pair = grasp_pair_from_contour(contour, settings)
    if depth is None:
        return pair
    if intrinsics is None:
        raise ValueError("depth was given without camera intrinsics (fx, fy, cx, cy)")
    camera = intrinsics if isinstance(intrinsics, CameraIntrinsics) else CameraIntrinsics.from_json(intrinsics)
    check_depth_image(depth, image.shape)
    object_mask = np.zeros(image.shape[:2], np.uint8)
    cv2.drawContours(object_mask, [np.rint(contour).astype(np.int32)[:, None, :]], -1, 255, thickness=cv2.FILLED)
    points_3d = points_3d_from_depth(pair.points_px, depth, camera, object_mask, settings.depth_window_px)
    return GraspPair(**{**pair.__dict__, "points_3d": points_3d})


__all__ = [
    "Crop",
    "GraspPair",
    "GraspSettings",
    "HsvRange",
    "NoGraspError",
    "centroid_from_contour",
    "check_bgr_image",
    "check_crop",
    "check_hsv_range",
    "cleaned_mask",
    "detect_grasp_pair",
    "diameter_from_points",
    "force_closure_angles",
    "grasp_pair_from_contour",
    "largest_contour",
    "mask_from_hsv",
]
