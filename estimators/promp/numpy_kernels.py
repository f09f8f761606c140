"""Adapter for numpy's private batched Cholesky kernel (`numpy.linalg._umath_linalg.cholesky_lo`).

The one place the project reaches into numpy's internals. `np.linalg.cholesky`'s argument
checks and error state cost as much as factorising the phase search's 15 small matrices, so
the kernel itself is called (measured in `handover bench`, phase stage). `tests/test_private_apis.py`
fails, naming the numpy version, if the kernel disappears or changes its results; without it
the public function is used and only speed is lost.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["KERNEL_NAME", "batched_cholesky_kernel"]

KERNEL_NAME = "numpy.linalg._umath_linalg.cholesky_lo"

try:
    from numpy.linalg import _umath_linalg

    _KERNEL: Callable[..., np.ndarray] | None = _umath_linalg.cholesky_lo
except (ImportError, AttributeError):  # a numpy without it: the public function
    _KERNEL = None


def _call(a: np.ndarray) -> np.ndarray:
    assert _KERNEL is not None
    return _KERNEL(a, signature="d->d")


def batched_cholesky_kernel() -> Callable[[np.ndarray], np.ndarray] | None:
    """numpy's gufunc computing lower Cholesky factors of a (k, n, n) stack, or None if this numpy lacks it.

    The kernel returns NaN in a factor that failed instead of raising; callers check.
    """
    return None if _KERNEL is None else _call
