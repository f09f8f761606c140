"""Elliptic Fourier Descriptors of a closed contour (Kuhl & Giardina 1982; thesis eq. 4.1-4.5).

A closed polygon is a periodic curve of its arc length ``t`` in ``[0, T)``. Its truncated
Fourier series of order ``k`` is

    x(s) = A0 + sum_n a_n cos(2 pi n s) + b_n sin(2 pi n s)
    y(s) = C0 + sum_n c_n cos(2 pi n s) + d_n sin(2 pi n s),   s = t / T in [0, 1),

a smooth closed curve whose derivatives come analytically from the same coefficients
(thesis eq. 4.3: the tangent; eq. 4.4-4.5: the normal and the sign of the curvature).
Kuhl & Giardina's closed form integrates each straight segment exactly, so the coefficients
do not depend on how densely the polygon is sampled.

Coordinates are whatever the contour is in (pixels, ``(u, v)`` = (column, row) for OpenCV
contours). The sign convention used throughout: a contour with positive shoelace area (the
formula applied to ``(u, v)`` as plain numbers) runs "counter-clockwise"; for it the convex
parts have positive curvature and the left normal ``(-y', x')`` points inward.
`oriented_contour` brings any contour into that orientation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class EllipticFourier:
    """The Fourier series of a closed contour.

    Attributes:
        coefficients: shape (k, 4), row ``n - 1`` is ``(a_n, b_n, c_n, d_n)`` (contour units).
        dc: shape (2,), ``(A0, C0)``: the mean of the contour over its arc length.
        perimeter: the polygon's length ``T`` (contour units).
    """

    coefficients: np.ndarray
    dc: np.ndarray
    perimeter: float

    @property
    def order(self) -> int:
        """Number of harmonics ``k``."""
        return int(self.coefficients.shape[0])


def check_contour(contour: np.ndarray) -> np.ndarray:
    """A contour as a float array of shape (n, 2); accepts OpenCV's (n, 1, 2).

    Raises:
        ValueError: if it is not (n, 2) / (n, 1, 2) with n >= 3 finite points.
    """
    points = np.asarray(contour, dtype=float)
    if points.ndim == 3 and points.shape[1] == 1:
        points = points[:, 0, :]
    if points.ndim != 2 or points.shape[1] != 2 or points.shape[0] < 3:
        raise ValueError(f"contour must be an array of shape (n, 2) with n >= 3 points; got shape {np.shape(contour)}")
    if not np.all(np.isfinite(points)):
        raise ValueError("contour must hold finite coordinates; got NaN or inf")
    return points


def signed_area(contour: np.ndarray) -> float:
    """Shoelace area of a closed polygon, shape (n, 2): positive when counter-clockwise."""
    x, y = contour[:, 0], contour[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def oriented_contour(contour: np.ndarray) -> np.ndarray:
    """The contour, shape (n, 2), reversed if needed so that its signed area is positive."""
    points = check_contour(contour)
    return points if signed_area(points) >= 0.0 else points[::-1].copy()


def _segments(contour: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closed-polygon steps without repeated points.

    Returns:
        starts: shape (m, 2), the first point of each step.
        deltas: shape (m, 2), step ``p_i -> p_{i+1}`` (the last one closes the polygon).
        lengths: shape (m,), their lengths, all > 0.
    """
    deltas = np.roll(contour, -1, axis=0) - contour
    lengths = np.hypot(deltas[:, 0], deltas[:, 1])
    keep = lengths > 1e-12  # repeated points would divide by zero below
    return contour[keep], deltas[keep], lengths[keep]


def efd_from_contour(contour: np.ndarray, order: int) -> EllipticFourier:
    """Elliptic Fourier coefficients of a closed polygon (Kuhl & Giardina eq. 6-7).

    Parameters
    ----------
    contour : array, shape (n, 2) or (n, 1, 2)
        Polygon vertices in order; the last connects back to the first.
    order : int
        Number of harmonics ``k`` (>= 1).

    Returns
    -------
    EllipticFourier
        Coefficients, shape (k, 4), and the mean point, with the series parameter
        ``s = 0`` at ``contour[0]``.

    Raises
    ------
    ValueError
        If the contour is degenerate (fewer than 3 distinct points, zero length) or
        ``order < 1``.
    """
    if int(order) < 1:
        raise ValueError(f"order must be a positive number of harmonics; got {order}")
    points = check_contour(contour)
    starts, deltas, lengths = _segments(points)
    if deltas.shape[0] < 3:
        raise ValueError("contour must have at least 3 distinct points")
    t = np.concatenate([[0.0], np.cumsum(lengths)])  # arc length at each vertex, shape (m + 1,)
    perimeter = float(t[-1])
    n = np.arange(1, int(order) + 1)[:, None]  # shape (k, 1)
    phi = 2.0 * np.pi * n * t[None, :] / perimeter  # shape (k, m + 1)
    d_cos = np.cos(phi[:, 1:]) - np.cos(phi[:, :-1])
    d_sin = np.sin(phi[:, 1:]) - np.sin(phi[:, :-1])
    slope = deltas / lengths[:, None]  # dx/dt, dy/dt per segment, shape (m, 2)
    scale = perimeter / (2.0 * np.pi**2 * n[:, 0] ** 2)  # shape (k,)
    a = scale * (d_cos @ slope[:, 0])
    b = scale * (d_sin @ slope[:, 0])
    c = scale * (d_cos @ slope[:, 1])
    d = scale * (d_sin @ slope[:, 1])
    # The mean over arc length: each straight segment contributes its length times its midpoint
    # (exactly Kuhl & Giardina's A0, C0, in a simpler form).
    dc = (lengths @ (starts + 0.5 * deltas)) / perimeter
    return EllipticFourier(np.stack([a, b, c, d], axis=1), dc, perimeter)


def curve_from_efd(efd: EllipticFourier, s: np.ndarray, derivative: int = 0) -> np.ndarray:
    """The Fourier curve or one of its derivatives with respect to ``s`` (eq. 4.1-4.3).

    Parameters
    ----------
    efd : EllipticFourier
        The series.
    s : array, shape (m,)
        Curve parameter, arc-length fraction of the polygon; period 1.
    derivative : int
        0 for points, 1 for ``d/ds`` (tangents, eq. 4.3), 2 for ``d2/ds2``.

    Returns
    -------
    array, shape (m, 2)
        Points (contour units) or derivatives (contour units per unit ``s``).
    """
    if derivative not in (0, 1, 2):
        raise ValueError(f"derivative must be 0, 1 or 2; got {derivative}")
    s = np.asarray(s, dtype=float).reshape(-1)
    w = 2.0 * np.pi * np.arange(1, efd.order + 1)  # angular frequency per harmonic, shape (k,)
    phase = np.outer(s, w)  # shape (m, k)
    cos, sin = np.cos(phase), np.sin(phase)
    a, b, c, d = efd.coefficients.T
    if derivative == 0:
        return efd.dc + np.stack([cos @ a + sin @ b, cos @ c + sin @ d], axis=1)
    if derivative == 1:
        return np.stack([sin @ (-w * a) + cos @ (w * b), sin @ (-w * c) + cos @ (w * d)], axis=1)
    w2 = w**2
    return -np.stack([cos @ (w2 * a) + sin @ (w2 * b), cos @ (w2 * c) + sin @ (w2 * d)], axis=1)


def curvature_from_derivatives(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """Signed curvature ``(x' y'' - y' x'') / |(x', y')|^3`` of a parametric curve.

    Parameters
    ----------
    first, second : array, shape (m, 2)
        First and second derivatives at m parameters (any parametrisation).

    Returns
    -------
    array, shape (m,)
        Curvature, 1 / contour unit; positive where a counter-clockwise curve is convex
        (the sign of eq. 4.5). NaN where the speed is zero.
    """
    cross = first[:, 0] * second[:, 1] - first[:, 1] * second[:, 0]
    speed = np.hypot(first[:, 0], first[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(speed > 0.0, cross / speed**3, np.nan)


def inward_normals_from_tangents(first: np.ndarray) -> np.ndarray:
    """Unit inward normals, shape (m, 2), of a counter-clockwise curve from ``d/ds``, shape (m, 2).

    The left normal ``(-y', x')``: for a positive-area curve the interior lies on the left.
    """
    normals = np.stack([-first[:, 1], first[:, 0]], axis=1)
    return normals / np.linalg.norm(normals, axis=1, keepdims=True)


def contour_points_at(contour: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Points of the closed polygon at arc-length fractions ``s``, the series' parameter.

    Parameters
    ----------
    contour : array, shape (n, 2)
        The polygon `efd_from_contour` was given.
    s : array, shape (m,)
        Arc-length fractions (period 1).

    Returns
    -------
    array, shape (m, 2)
        Points on the polygon itself (not on the smooth curve).
    """
    points = check_contour(contour)
    closed = np.vstack([points, points[:1]])
    steps = np.hypot(*np.diff(closed, axis=0).T)
    t = np.concatenate([[0.0], np.cumsum(steps)])
    target = np.mod(np.asarray(s, dtype=float).reshape(-1), 1.0) * t[-1]
    return np.stack([np.interp(target, t, closed[:, 0]), np.interp(target, t, closed[:, 1])], axis=1)


__all__ = [
    "EllipticFourier",
    "check_contour",
    "contour_points_at",
    "curvature_from_derivatives",
    "curve_from_efd",
    "efd_from_contour",
    "inward_normals_from_tangents",
    "oriented_contour",
    "signed_area",
]
