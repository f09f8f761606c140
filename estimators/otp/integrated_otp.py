"""Integrated OTP: the thesis' homotopy between static and dynamic estimates (METHOD.md 4.4)."""

from __future__ import annotations

import math

import numpy as np


def blend_weight(phase: float) -> float:
    """lambda = (phi - 1)^3 + 1, phi clipped to [0, 1]: 0 at the start, 1 at the end, steep early."""
    phi = min(max(float(phase), 0.0), 1.0)
    return (phi - 1.0) ** 3 + 1.0


def integrate(
    static_otp: np.ndarray, static_cov: np.ndarray, dynamic_otp: np.ndarray, dynamic_cov: np.ndarray, lam: float
) -> tuple[np.ndarray, np.ndarray]:
    """OTP_I = (1 - lambda) OTP_s + lambda OTP_d, with the covariance of that linear blend.

    The two estimates are treated as independent: cov_I = (1 - lambda)^2 cov_s + lambda^2 cov_d.

    Returns:
        (otp (3,), covariance (3, 3)).
    """
    otp = (1.0 - lam) * np.asarray(static_otp) + lam * np.asarray(dynamic_otp)
    cov = (1.0 - lam) ** 2 * np.asarray(static_cov) + lam**2 * np.asarray(dynamic_cov)
    return otp, cov


# The static OTP's honest spread per axis (m): its median error is 0.19-0.21 m on every shared
# data set (kinesthetic leave-one-out, ipromps across sessions, the Kinect study), about
# 0.12 m per axis. The trees' own spread is far smaller: agreeing trees are not a right answer.
STATIC_STD_FLOOR = 0.12


_STATIC_FLOOR_COV = np.eye(3) * STATIC_STD_FLOOR**2
_STATIC_FLOOR_COV.flags.writeable = False


# The spreads set from median errors (the static floor above, the hand's noise and settling in
# the evidence gate) are Gaussian-consistent standard deviations, and a 3-D Gaussian's 2-sigma
# ellipsoid holds only 73.8% of its draws. The matched mixture's covariance is calibrated so that
# its 2-sigma ellipsoid holds 90% of held-out errors (matched_otp.TARGET_COVERAGE); this variance
# factor, chi2_3(0.90) / 4, makes every other reported ellipsoid a 90% region as well. It scales
# what is reported, never what the fusion or the prior weighs.
NINETY_PERCENT_VARIANCE = 1.5628


def static_prior_cov(static_cov: np.ndarray) -> np.ndarray:
    """The static OTP's covariance (3, 3) as the fusion and the prior weigh it: the trees' spread plus `STATIC_STD_FLOOR` squared per axis."""
    return np.asarray(static_cov, dtype=float) + _STATIC_FLOOR_COV


def reported_static_cov(static_cov: np.ndarray) -> np.ndarray:
    """The static OTP's covariance (3, 3) as estimates report it: `static_prior_cov` scaled to a 90% ellipsoid."""
    return static_prior_cov(static_cov) * NINETY_PERCENT_VARIANCE


def fuse(
    static_otp: np.ndarray, static_cov: np.ndarray, dynamic_otp: np.ndarray, dynamic_cov: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """Precision-weighted fusion of the static and dynamic OTP (the "matched" estimator's blend).

    The static estimate acts as a prior, its covariance floored at `STATIC_STD_FLOOR`; the
    dynamic one (whose spread covers its competing goals) takes over as it sharpens, instead
    of on the thesis' fixed schedule lambda(phase).

    Returns:
        (otp (3,), covariance (3, 3), the dynamic estimate's share of the weight in [0, 1]
        (trace-based: shown as lambda)).
    """
    s_cov = static_prior_cov(static_cov)
    d_cov = np.asarray(dynamic_cov, dtype=float)
    s_otp = np.asarray(static_otp, dtype=float)
    # (S^-1 + D^-1)^-1 in its gain form K = S (S + D)^-1, from closed-form 3x3 inverses: this
    # runs twice on every frame of a handover, where numpy's general solver costs more than the
    # arithmetic.
    total_adj, total_det = adjugate_and_determinant(s_cov + d_cov)
    gain = s_cov @ (total_adj / total_det)
    otp = s_otp + gain @ (np.asarray(dynamic_otp, dtype=float) - s_otp)
    cov = s_cov - gain @ s_cov
    s_info, d_info = trace_of_inverse(s_cov), trace_of_inverse(d_cov)
    return otp, 0.5 * (cov + cov.T), d_info / (s_info + d_info)


def adjugate_and_determinant(a: np.ndarray) -> tuple[np.ndarray, float]:
    """The adjugate (3, 3) and determinant of a symmetric (3, 3) matrix: its inverse is adjugate / determinant."""
    c00, c01, c02, c11, c12, c22, det = _cofactors(a)
    return np.array([[c00, c01, c02], [c01, c11, c12], [c02, c12, c22]]), det


def trace_of_inverse(a: np.ndarray) -> float:
    """trace(a^-1) of a symmetric positive definite (3, 3) matrix: its principal 2x2 minors over its determinant."""
    c00, _, _, c11, _, c22, det = _cofactors(a)
    return (c00 + c11 + c22) / det


def largest_eigenvalue(a: np.ndarray) -> float:
    """The largest eigenvalue of a symmetric (3, 3) matrix, in closed form (the trigonometric
    solution of its characteristic cubic): np.linalg.eigvalsh costs 4x more on a 3x3, and the
    mixture caps three covariances on every frame of novel motion. Agrees with eigvalsh to
    about 1e-15 of the matrix's norm while the two largest eigenvalues are 1% of the norm apart
    or more; as they approach, the cubic's root grows ill-conditioned: about 1e-13 of the norm
    at 1e-4 apart, 1e-8 when they coincide (harmless for a cap)."""
    (a00, a01, a02), (_, a11, a12), (_, _, a22) = a.tolist()
    q = (a00 + a11 + a22) / 3.0
    off = a01 * a01 + a02 * a02 + a12 * a12
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p2 = (b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * off) / 6.0
    p = math.sqrt(p2) if p2 > 0.0 else 0.0
    scale = 2.0 * p2 * p
    if scale == 0.0:
        return q + 2.0 * p  # (nearly) a multiple of the identity: every eigenvalue within 2 p of q
    # det(A - q I) / (2 p^3): the cosine of three times the largest root's angle, in [-1, 1].
    det = b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02)
    r = min(max(det / scale, -1.0), 1.0)
    return q + 2.0 * p * math.cos(math.acos(r) / 3.0)


def adjugate_form(offset: np.ndarray, a: np.ndarray) -> tuple[float, float]:
    """offset^T adj(a) offset and det(a), for an offset (3,) and a symmetric (3, 3) matrix a.

    Their ratio, where the determinant is nonzero, is the squared Mahalanobis distance
    offset^T a^-1 offset; in plain floats (every frame of a handover).
    """
    c00, c01, c02, c11, c12, c22, det = _cofactors(a)
    d0, d1, d2 = offset.tolist()
    form = c00 * d0 * d0 + c11 * d1 * d1 + c22 * d2 * d2 + 2.0 * (c01 * d0 * d1 + c02 * d0 * d2 + c12 * d1 * d2)
    return form, det


def _cofactors(a: np.ndarray) -> tuple[float, float, float, float, float, float, float]:
    """The upper-triangle cofactors c00, c01, c02, c11, c12, c22 of a symmetric (3, 3) matrix, and its determinant."""
    (a00, a01, a02), (_, a11, a12), (_, _, a22) = a.tolist()
    c00, c01, c02 = a11 * a22 - a12 * a12, a02 * a12 - a01 * a22, a01 * a12 - a02 * a11
    c11, c12, c22 = a00 * a22 - a02 * a02, a01 * a02 - a00 * a12, a00 * a11 - a01 * a01
    return c00, c01, c02, c11, c12, c22, a00 * c00 + a01 * c01 + a02 * c02


__all__ = [
    "NINETY_PERCENT_VARIANCE",
    "STATIC_STD_FLOOR",
    "adjugate_and_determinant",
    "adjugate_form",
    "blend_weight",
    "fuse",
    "integrate",
    "largest_eigenvalue",
    "reported_static_cov",
    "static_prior_cov",
    "trace_of_inverse",
]
