"""Dense linear algebra of the ProMP, sized for one BLAS thread: products, triangular solves, Cholesky.

Per-frame BLAS calls are kept below OpenBLAS's multithreading sizes (see `SINGLE_THREAD_MACS`);
the likelihood's large temporaries live in a per-thread workspace (fresh ones cost page faults
every frame).
"""

from __future__ import annotations

import math
import threading

import numpy as np
from scipy.linalg import lapack

from estimators.promp.numpy_kernels import batched_cholesky_kernel

LOG_2PI = math.log(2.0 * math.pi)
LOG_2PI = math.log(2.0 * math.pi)
# OpenBLAS (numpy's and scipy's copies) runs a product on several threads from about 2.6e5
# multiply-adds, a triangular solve from about 64 right-hand sides. On a 2-core machine with
# the other core busy, waking those threads stalled calls for 8 ms at the median (against
# 0.1 ms on one thread), so per-frame products and solves are split below those sizes.
SINGLE_THREAD_MACS = 250_000
SINGLE_THREAD_RHS = 48


def matmul_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` for 2-D arrays, in row blocks small enough for one BLAS thread."""
    rows = max(1, SINGLE_THREAD_MACS // max(1, a.shape[1] * b.shape[1]))
    if rows >= a.shape[0]:
        return a @ b
    out = np.empty((a.shape[0], b.shape[1]))
    for start in range(0, a.shape[0], rows):
        np.matmul(a[start : start + rows], b, out=out[start : start + rows])
    return out


def solve_lower(lower: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``lower^-1 rhs`` for a lower-triangular factor, in column blocks for one BLAS thread.

    LAPACK's ``trtrs`` directly (what ``scipy.linalg.solve_triangular`` calls, without its
    argument checks: those cost more than the solve at these sizes).
    """
    if rhs.shape[1] <= SINGLE_THREAD_RHS:
        return lapack.dtrtrs(lower, rhs, lower=1)[0]
    out = np.empty(rhs.shape)
    for start in range(0, rhs.shape[1], SINGLE_THREAD_RHS):
        block = slice(start, start + SINGLE_THREAD_RHS)
        out[:, block] = lapack.dtrtrs(lower, rhs[:, block], lower=1)[0]
    return out


def cholesky_lower(a: np.ndarray) -> np.ndarray:
    """Lower Cholesky factor of a symmetric positive definite matrix (upper triangle not cleared).

    LAPACK's ``potrf``, as ``scipy.linalg.cho_factor(a, lower=True)`` computes it.

    Raises:
        numpy.linalg.LinAlgError: if `a` is not positive definite.
    """
    c, info = lapack.dpotrf(a, lower=1, clean=0)
    if info != 0:
        raise np.linalg.LinAlgError(f"{info}-th leading minor not positive definite")
    return c


def batched_cholesky_lower(a: np.ndarray) -> np.ndarray:
    """Lower Cholesky factors of a stack of symmetric positive definite matrices, shape (k, n, n).

    Raises:
        numpy.linalg.LinAlgError: if one is not positive definite.
    """
    kernel = batched_cholesky_kernel()
    if kernel is not None:
        with np.errstate(invalid="ignore"):  # a failure is reported below, not as a warning
            chol = kernel(a)
        if math.isfinite(float(chol.reshape(a.shape[0], -1)[:, :: a.shape[1] + 1].sum())):
            return chol
        # The kernel marks a failed factor with NaN: the public function names the error.
    return np.linalg.cholesky(a)


def cho_solve_lower(chol: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``A^-1 rhs`` from the lower factor of `cholesky_lower` (LAPACK ``potrs``, as ``cho_solve``)."""
    return lapack.dpotrs(chol, rhs, lower=1)[0]


class Workspace(threading.local):
    """Per-thread scratch arrays, reused from frame to frame.

    The batched likelihood needs a few temporaries of some hundred kB; allocated afresh each
    call they come from new pages (glibc maps blocks that large and trims them on free) and
    the page faults made it up to twice as slow in measurements. Thread-local, so concurrent
    callers never share a buffer.
    """

    def __init__(self) -> None:
        self.arrays: dict[str, np.ndarray] = {}

    def get(self, name: str, shape: tuple[int, ...]) -> np.ndarray:
        a = self.arrays.get(name)
        if a is None or a.shape != shape:
            a = np.empty(shape)
            self.arrays[name] = a
        return a


WORKSPACE = Workspace()


# --------------------------------------------------------------------------- basis


def readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def symmetrised(a: np.ndarray) -> np.ndarray:
    return 0.5 * (a + a.T)


def pair_layout(cov: np.ndarray, n_dims: int, n_basis: int) -> np.ndarray:
    """Sigma rearranged as pairs[(k, l), a, b] = Sigma[(a, k), (b, l)], shape (K K, d, d)."""
    k = n_basis
    return np.ascontiguousarray(cov.reshape(n_dims, k, n_dims, k).transpose(1, 3, 0, 2)).reshape(k * k, n_dims, n_dims)


def trajectory_cov(phi: np.ndarray, pairs: np.ndarray, sel: np.ndarray | None) -> np.ndarray:
    """cov[t, a, b] = phi_t^T Sigma_ab phi_t for the selected channels (all if None), shape (n, d', d').

    Args:
        phi: basis activations, shape (n, K).
        pairs: Sigma in the layout of `pair_layout`, shape (K K, d, d).
        sel: channel indices or None.
    """
    n, k = phi.shape
    if sel is not None:
        pairs = pairs[:, sel][:, :, sel]
    outer = (phi[:, :, None] * phi[:, None, :]).reshape(n, k * k)  # phi_t phi_t^T, flattened
    d = pairs.shape[1]
    return matmul_rows(outer, pairs.reshape(k * k, d * d)).reshape(n, d, d)


__all__ = [
    "LOG_2PI",
    "SINGLE_THREAD_MACS",
    "SINGLE_THREAD_RHS",
    "WORKSPACE",
    "Workspace",
    "batched_cholesky_lower",
    "cho_solve_lower",
    "cholesky_lower",
    "matmul_rows",
    "pair_layout",
    "readonly",
    "solve_lower",
    "symmetrised",
    "trajectory_cov",
]
