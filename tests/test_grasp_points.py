"""Tests of grasp-point detection: Elliptic Fourier Descriptors, force closure, stability, depth."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_almost_equal

from estimators.sensing.elliptic_fourier import (
    contour_points_at,
    curvature_from_derivatives,
    curve_from_efd,
    efd_from_contour,
    inward_normals_from_tangents,
    oriented_contour,
)
from estimators.sensing.grasp_depth import CameraIntrinsics, points_3d_from_depth
from estimators.sensing.grasp_points import (
    GraspPair,
    GraspSettings,
    NoGraspError,
    cleaned_mask,
    detect_grasp_pair,
    grasp_pair_from_contour,
    largest_contour,
    mask_from_hsv,
)
from estimators.synthetic.grasp_samples_render import SAMPLE_HSV_RANGES, SAMPLES, box_depth_mm

SAMPLE_DIR = Path(__file__).resolve().parent.parent / "static" / "grasp_samples"
NAMES = ("cup", "bottle", "box")
MU = GraspSettings().friction_coefficient


def load(name: str) -> np.ndarray:
    image = cv2.imread(str(SAMPLE_DIR / f"{name}.png"), cv2.IMREAD_COLOR)
    assert image is not None, f"missing sample {name}.png"
    return image


def background_bgr(image: np.ndarray) -> tuple[int, int, int]:
    border = np.concatenate([image[0], image[-1], image[:, 0], image[:, -1]])
    return tuple(int(c) for c in np.median(border, axis=0))


def rotated_scaled(image: np.ndarray, degrees: float, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """The image rotated and scaled about its centre (background-coloured border), and the 2x3 map."""
    h, w = image.shape[:2]
    matrix = cv2.getRotationMatrix2D(((w - 1) / 2.0, (h - 1) / 2.0), degrees, scale)
    warped = cv2.warpAffine(
        image, matrix, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=background_bgr(image)
    )
    return warped, matrix


def pair_deviation(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance between corresponding points of two pairs, shape (2, 2), either order."""
    return min(np.linalg.norm(a - b, axis=1).max(), np.linalg.norm(a[::-1] - b, axis=1).max())


def object_size(pair: GraspPair) -> float:
    return float(np.max(np.ptp(pair.contour_px, axis=0)))


@pytest.fixture(scope="module")
def pairs() -> dict[str, GraspPair]:
    return {name: detect_grasp_pair(load(name)) for name in NAMES}


# --- Elliptic Fourier Descriptors -------------------------------------------------------------


def circle(radius: float, centre: tuple[float, float], n: int = 720) -> np.ndarray:
    theta = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return np.stack([centre[0] + radius * np.cos(theta), centre[1] + radius * np.sin(theta)], axis=1)


def test_efd_of_a_circle_is_one_harmonic_with_curvature_one_over_radius() -> None:
    efd = efd_from_contour(circle(30.0, (50.0, 60.0)), order=8)
    # a1 = d1 = r (counter-clockwise, starting at angle 0), everything else ~0
    assert_allclose(efd.coefficients[0], [30.0, 0.0, 0.0, 30.0], atol=1e-3)
    assert_allclose(efd.coefficients[1:], 0.0, atol=1e-3)
    assert_allclose(efd.dc, [50.0, 60.0], atol=1e-9)
    s = np.linspace(0.0, 1.0, 37)
    first, second = curve_from_efd(efd, s, 1), curve_from_efd(efd, s, 2)
    assert_allclose(curvature_from_derivatives(first, second), 1.0 / 30.0, rtol=1e-4)
    centre_direction = np.array([50.0, 60.0]) - curve_from_efd(efd, s)
    centre_direction /= np.linalg.norm(centre_direction, axis=1, keepdims=True)
    assert_allclose(inward_normals_from_tangents(first), centre_direction, atol=1e-4)


def test_efd_does_not_depend_on_polygon_sampling() -> None:
    # Kuhl & Giardina integrate each straight segment exactly: extra collinear vertices change nothing
    rng = np.random.default_rng(0)
    polygon = np.array([[0.0, 0.0], [100.0, 0.0], [120.0, 60.0], [40.0, 90.0], [-10.0, 50.0]]) + rng.normal(0.0, 1.0, (5, 2))
    dense = np.concatenate([np.linspace(polygon[i], polygon[(i + 1) % 5], 17, endpoint=False) for i in range(5)])
    dense = np.vstack([dense, dense[-1:]])  # a repeated point is dropped, not divided by
    coarse_efd, dense_efd = efd_from_contour(polygon, 10), efd_from_contour(dense, 10)
    assert_array_almost_equal(coarse_efd.coefficients, dense_efd.coefficients, decimal=9)
    assert_array_almost_equal(coarse_efd.dc, dense_efd.dc, decimal=9)


def test_efd_derivatives_match_finite_differences() -> None:
    rng = np.random.default_rng(1)
    efd = efd_from_contour(circle(40.0, (0.0, 0.0), 64) + rng.normal(0.0, 2.0, (64, 2)), order=12)
    s, h = rng.uniform(0.0, 1.0, 25), 1e-5
    numeric_first = (curve_from_efd(efd, s + h) - curve_from_efd(efd, s - h)) / (2 * h)
    numeric_second = (curve_from_efd(efd, s + h, 1) - curve_from_efd(efd, s - h, 1)) / (2 * h)
    assert_allclose(curve_from_efd(efd, s, 1), numeric_first, rtol=1e-5, atol=1e-3)
    assert_allclose(curve_from_efd(efd, s, 2), numeric_second, rtol=1e-5, atol=1e-1)


def test_efd_reconstructs_a_rectangle_and_points_at_lie_on_it() -> None:
    rectangle = np.array([[0.0, 0.0], [120.0, 0.0], [120.0, 70.0], [0.0, 70.0]])
    efd = efd_from_contour(rectangle, order=40)
    s = np.linspace(0.0, 1.0, 400, endpoint=False)
    on_polygon = contour_points_at(rectangle, s)
    edge_distance = np.minimum.reduce(
        [np.abs(on_polygon[:, 0]), np.abs(on_polygon[:, 0] - 120), np.abs(on_polygon[:, 1]), np.abs(on_polygon[:, 1] - 70)]
    )
    assert edge_distance.max() < 1e-9
    assert np.median(np.linalg.norm(curve_from_efd(efd, s) - on_polygon, axis=1)) < 0.5


def test_oriented_contour_is_counter_clockwise() -> None:
    clockwise = circle(10.0, (0.0, 0.0))[::-1]
    turned = oriented_contour(clockwise)
    assert_array_almost_equal(turned, clockwise[::-1])
    efd = efd_from_contour(turned, 4)
    s = np.linspace(0.0, 1.0, 10)
    assert np.all(curvature_from_derivatives(curve_from_efd(efd, s, 1), curve_from_efd(efd, s, 2)) > 0)


# --- the chosen pair on the samples -----------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_pair_passes_force_closure(name: str, pairs: dict[str, GraspPair]) -> None:
    pair = pairs[name]
    p1, p2 = pair.points_px
    n1, n2 = pair.normals
    assert_allclose(np.linalg.norm(pair.normals, axis=1), 1.0, atol=1e-9)
    line = (p2 - p1) / np.linalg.norm(p2 - p1)
    # each finger pushes along its inward normal toward the other finger, inside its friction cone
    angle1 = math.acos(float(np.clip(n1 @ line, -1, 1)))
    angle2 = math.acos(float(np.clip(n2 @ -line, -1, 1)))
    assert angle1 < math.atan(MU) and angle2 < math.atan(MU)
    assert_allclose(pair.angles_rad, [angle1, angle2], atol=1e-9)
    assert 0.0 < pair.quality <= 1.0
    # the normals point into the object
    polygon = pair.contour_px.astype(np.float32)
    for point, normal in zip(pair.points_px, pair.normals):
        inside = point + 4.0 * normal
        assert cv2.pointPolygonTest(polygon, (float(inside[0]), float(inside[1])), False) > 0


@pytest.mark.parametrize("name", NAMES)
def test_pair_lies_on_the_contour(name: str, pairs: dict[str, GraspPair]) -> None:
    pair = pairs[name]
    polygon = pair.contour_px.astype(np.float32)
    for u, v in pair.points_px:
        assert abs(cv2.pointPolygonTest(polygon, (float(u), float(v)), True)) < 2.0
    assert_allclose(pair.width_px, np.linalg.norm(pair.points_px[1] - pair.points_px[0]))


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize(("degrees", "scale"), [(5.0, 1.1), (-5.0, 0.9), (5.0, 0.9), (-5.0, 1.1)])
def test_pair_is_stable_under_rotation_and_scaling(name: str, degrees: float, scale: float, pairs: dict[str, GraspPair]) -> None:
    # Tolerance 5% of the object's size (6-9 px here). The warp resamples the edges (about a
    # pixel) and, on parallel faces where many pairs are antipodal, the pair may slide along
    # them: the centroid term pins it, the Fourier series' ripple in the normals loosens it by a
    # few pixels. A different pair altogether (rim vs. handle, front vs. side) would be 20% or
    # more away. Measured on these samples: at most 0.6%.
    original = pairs[name]
    warped, matrix = rotated_scaled(load(name), degrees, scale)
    moved = detect_grasp_pair(warped)
    inverse = cv2.invertAffineTransform(matrix)
    back = moved.points_px @ inverse[:, :2].T + inverse[:, 2]
    assert pair_deviation(back, original.points_px) < 0.05 * object_size(original)


def test_pair_does_not_depend_on_contour_orientation_or_start() -> None:
    contour = largest_contour(cleaned_mask(mask_from_hsv(load("bottle"))))
    forward = grasp_pair_from_contour(contour)
    backward = grasp_pair_from_contour(np.roll(contour[::-1], 37, axis=0))
    assert pair_deviation(forward.points_px, backward.points_px) < 3.0


def test_crop_finds_the_object_inside_it_among_distractors() -> None:
    image = load("box").copy()
    cv2.circle(image, (30, 30), 24, (40, 40, 220), thickness=-1)  # a red blob outside the crop
    whole = detect_grasp_pair(load("box"))
    cropped = detect_grasp_pair(image, crop=(60, 80, 140, 115))
    assert pair_deviation(cropped.points_px, whole.points_px) < 2.0
    assert cropped.contour_px[:, 0].min() >= 60 and cropped.contour_px[:, 1].min() >= 80  # full-image coordinates


def test_largest_blob_wins_without_crop() -> None:
    image = np.full((200, 300, 3), 200, np.uint8)
    cv2.rectangle(image, (20, 20), (60, 50), (30, 140, 220), thickness=-1)
    cv2.rectangle(image, (120, 40), (260, 160), (200, 80, 30), thickness=-1)
    pair = detect_grasp_pair(image)
    assert pair.contour_px[:, 0].min() >= 118


@pytest.mark.parametrize("name", NAMES)
def test_default_and_given_hsv_ranges_segment_the_rendered_object(name: str) -> None:
    rendered = SAMPLES[name]()
    truth = np.zeros_like(rendered.mask)
    outline, _ = cv2.findContours(rendered.mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(truth, outline, -1, 255, thickness=cv2.FILLED)
    for hsv_range in (None, SAMPLE_HSV_RANGES[name]):
        contour = largest_contour(cleaned_mask(mask_from_hsv(load(name), hsv_range)))
        filled = np.zeros_like(truth)
        cv2.drawContours(filled, [np.rint(contour).astype(np.int32)[:, None, :]], -1, 255, thickness=cv2.FILLED)
        iou = np.sum((filled > 0) & (truth > 0)) / np.sum((filled > 0) | (truth > 0))
        assert iou > 0.98


def test_hue_range_wraps_through_zero_for_reds() -> None:
    image = np.full((120, 120, 3), 190, np.uint8)
    cv2.rectangle(image, (20, 30), (60, 90), (30, 30, 210), thickness=-1)  # hue ~0
    cv2.rectangle(image, (70, 30), (100, 90), (120, 20, 200), thickness=-1)  # magenta-red, hue ~163
    cv2.rectangle(image, (20, 95), (100, 110), (30, 200, 30), thickness=-1)  # green, hue ~60
    mask = mask_from_hsv(image, ((160, 100, 50), (8, 255, 255)))
    assert mask[60, 40] == 255 and mask[60, 85] == 255
    assert mask[5, 5] == 0 and mask[100, 60] == 0


def test_samples_regenerate_from_the_render_module() -> None:
    for name, render in SAMPLES.items():
        difference = np.abs(render().bgr.astype(int) - load(name).astype(int))
        assert difference.mean() < 0.5, name  # exact on the versions that wrote them


# --- gripper opening, no grasp ------------------------------------------------------------------


def test_max_opening_limits_the_width() -> None:
    image = load("bottle")
    free = detect_grasp_pair(image)  # across the body, 64 px
    limited = detect_grasp_pair(image, settings=GraspSettings(max_opening_px=free.width_px - 10.0))
    assert limited.width_px <= free.width_px - 10.0  # the neck or the cap
    assert limited.points_px[:, 1].max() < free.points_px[:, 1].min()
    with pytest.raises(NoGraspError, match="no two-finger force-closure pair.*opening of 5 px"):
        detect_grasp_pair(image, settings=GraspSettings(max_opening_px=5.0))


def test_pair_is_immutable() -> None:
    pair = detect_grasp_pair(load("cup"))
    with pytest.raises(AttributeError):
        pair.quality = 0.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        pair.points_px[0, 0] = 0.0


# --- depth ------------------------------------------------------------------------------------


def box_depth() -> tuple[np.ndarray, dict[str, float]]:
    depth = cv2.imread(str(SAMPLE_DIR / "box_depth_mm.png"), cv2.IMREAD_UNCHANGED)
    intrinsics = json.loads((SAMPLE_DIR / "box_intrinsics.json").read_text())
    assert depth.dtype == np.uint16 and intrinsics["depth_unit"] == "mm"
    return depth, intrinsics


def expected_points_3d(points_px: np.ndarray, intrinsics: dict[str, float]) -> np.ndarray:
    u, v = points_px[:, 0], points_px[:, 1]
    z = box_depth_mm(u, v) / 1000.0
    return np.stack([(u - intrinsics["cx"]) * z / intrinsics["fx"], (v - intrinsics["cy"]) * z / intrinsics["fy"], z], axis=1)


def test_points_3d_match_the_rendered_depth() -> None:
    depth, intrinsics = box_depth()
    pair = detect_grasp_pair(load("box"), depth=depth, intrinsics=intrinsics)
    assert pair.points_3d is not None and pair.points_3d.shape == (2, 3)
    # the window median of a tilted plane, on the object's side of the edge: within 2 mm
    assert_allclose(pair.points_3d, expected_points_3d(pair.points_px, intrinsics), atol=2e-3)
    metres = np.where(depth > 0, depth / 1000.0, np.nan).astype(np.float32)
    in_metres = detect_grasp_pair(load("box"), depth=metres, intrinsics=CameraIntrinsics.from_json(intrinsics))
    assert_allclose(in_metres.points_3d, pair.points_3d, atol=1e-6)


def test_points_3d_ignore_background_and_holes_in_the_window() -> None:
    depth, intrinsics = box_depth()
    camera = CameraIntrinsics.from_json(intrinsics)
    mask = np.zeros(depth.shape, np.uint8)
    mask[:, :150] = 255
    at_edge = np.array([[149.0, 130.0]])  # half the window is background at 1.5 m
    point = points_3d_from_depth(at_edge, depth, camera, mask=mask, window_px=7)
    assert_allclose(point, expected_points_3d(at_edge, intrinsics), atol=3e-3)


def test_missing_depth_at_a_contact_is_a_clear_error() -> None:
    depth, intrinsics = box_depth()
    pair = detect_grasp_pair(load("box"))
    u, v = np.rint(pair.points_px[1]).astype(int)
    holed = depth.copy()
    holed[v - 4 : v + 5, u - 4 : u + 5] = 0
    with pytest.raises(ValueError, match=r"no valid depth for point 2 at pixel .* zero or NaN"):
        detect_grasp_pair(load("box"), depth=holed, intrinsics=intrinsics)
    nan_metres = np.where(holed > 0, holed / 1000.0, np.nan)
    with pytest.raises(ValueError, match="no valid depth for point 2"):
        detect_grasp_pair(load("box"), depth=nan_metres, intrinsics=intrinsics)


# --- bad input --------------------------------------------------------------------------------


def one_line(error: pytest.ExceptionInfo[BaseException]) -> str:
    message = str(error.value)
    assert "\n" not in message and message
    return message


@pytest.mark.parametrize(
    ("image", "expected"),
    [
        (np.zeros((0, 0, 3), np.uint8), "image is empty"),
        (np.zeros((50, 0, 3), np.uint8), "image is empty"),
        (np.zeros((50, 50, 3), np.float32), r"BGR uint8 array of shape \(h, w, 3\); got dtype float32"),
        (np.zeros((50, 50), np.uint8), r"shape \(h, w, 3\); got dtype uint8, shape \(50, 50\)"),
        (np.zeros((50, 50, 4), np.uint8), r"shape \(50, 50, 4\)"),
        ([[0, 0, 0]], r"got dtype int64, shape \(1, 3\)"),
        (np.full((60, 60, 3), 128, np.uint8), "no object found"),
    ],
)
def test_bad_images_raise_one_clear_line(image: np.ndarray, expected: str) -> None:
    with pytest.raises(ValueError, match=expected) as error:
        detect_grasp_pair(image)
    one_line(error)


def test_speck_below_min_area_is_no_object() -> None:
    image = np.full((80, 80, 3), 200, np.uint8)
    cv2.rectangle(image, (10, 10), (17, 17), (200, 60, 20), thickness=-1)  # 64 px^2 < 100
    with pytest.raises(ValueError, match="no object found: the largest segmented blob has") as error:
        detect_grasp_pair(image)
    one_line(error)


@pytest.mark.parametrize(
    ("kwargs", "expected"),
    [
        ({"crop": (400, 400, 20, 20)}, "does not overlap the 256x256 image"),
        ({"crop": (0, 0, 10)}, r"crop must be \(x, y, width, height\)"),
        ({"hsv_range": ((0, 0), (10, 255, 255))}, r"hsv_range must be"),
        ({"hsv_range": ((0, 0, 0), (200, 255, 255))}, "H in 0-179"),
        ({"hsv_range": ((100, 80, 40), (125, 255, 255)), "crop": (0, 0, 40, 40)}, "no object found"),
        (
            {"depth": np.zeros((10, 10), np.uint16), "intrinsics": {"fx": 1, "fy": 1, "cx": 0, "cy": 0}},
            r"colour image's shape \(256, 256\)",
        ),
        (
            {"depth": np.zeros((256, 256), np.int32), "intrinsics": {"fx": 1, "fy": 1, "cx": 0, "cy": 0}},
            "uint16 .millimetres. or float32/float64 .metres.; got dtype int32",
        ),
        ({"depth": np.zeros((256, 256), np.uint16)}, "without camera intrinsics"),
        ({"depth": np.zeros((256, 256), np.uint16), "intrinsics": {"fx": 1, "fy": 1}}, "missing cx, cy"),
        ({"depth": np.zeros((256, 256), np.uint16), "intrinsics": {"fx": 0, "fy": 1, "cx": 0, "cy": 0}}, "fx, fy > 0"),
    ],
)
def test_bad_arguments_raise_one_clear_line(kwargs: dict[str, object], expected: str) -> None:
    with pytest.raises(ValueError, match=expected) as error:
        detect_grasp_pair(load("cup"), **kwargs)  # type: ignore[arg-type]
    one_line(error)


def test_bad_contours_raise() -> None:
    with pytest.raises(ValueError, match=r"shape \(n, 2\) with n >= 3"):
        grasp_pair_from_contour(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="finite"):
        grasp_pair_from_contour(np.array([[0.0, 0.0], [1.0, np.nan], [2.0, 0.0]]))
    with pytest.raises(ValueError, match="at least 3 distinct points"):
        grasp_pair_from_contour(np.array([[0.0, 0.0], [0.0, 0.0], [5.0, 5.0]]))
