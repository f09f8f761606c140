"""Integrated OTP: the thesis' homotopy between static and dynamic estimates (METHOD.md 4.4)."""

from __future__ import annotations

import numpy as np


def blend_weight(phase: float) -> float:
    """lambda = (phi - 1)^3 + 1, phi clipped to [0, 1]: 0 at the start, 1 at the end, steep early."""
    phi = min(max(float(phase), 0.0), 1.0)
    return (phi - 1.0) ** 3 + 1.0


def integrate(static_otp: np.ndarray, static_cov: np.ndarray, dynamic_otp: np.ndarray, dynamic_cov: np.ndarray, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """OTP_I = (1 - lambda) OTP_s + lambda OTP_d, with the covariance of that linear blend.

    The two estimates are treated as independent: cov_I = (1 - lambda)^2 cov_s + lambda^2 cov_d.

    Returns:
        (otp (3,), covariance (3, 3)).
    """
    otp = (1.0 - lam) * np.asarray(static_otp) + lam * np.asarray(dynamic_otp)
    cov = (1.0 - lam) ** 2 * np.asarray(static_cov) + lam**2 * np.asarray(dynamic_cov)
    return otp, cov
