"""numpy.linalg's ``solve``, ``inv``, ``eig`` and ``eigh`` of small real matrices, at a fraction of its cost.

The LAPACK drivers numpy.linalg calls (``dgesv``, ``dgeev`` with its optimal workspace, ``dsyevd`` of
the lower triangle), through :mod:`scipy.linalg.lapack`, so the same values (to the last bit while numpy's and scipy's
wheels bundle one OpenBLAS version, as 0.3.30 here), and
:class:`numpy.linalg.LinAlgError` where numpy.linalg raises it; without numpy.linalg's argument checks
and conversions, which for 2x2 to 6x6 matrices cost several times the LAPACK call itself (``eig``
of a 3x3 matrix: some 45 us through numpy.linalg, 9 us here). Arguments are real float64 arrays:
square ``a`` (M, M), ``b`` (M,) or (M, K).
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.linalg import LinAlgError
from scipy.linalg import lapack


def solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``numpy.linalg.solve(a, b)``: ``x`` of ``b``'s shape with ``a x = b``."""
    _, _, x, info = lapack.dgesv(a, b)
    if info != 0:
        raise LinAlgError("Singular matrix")
    return x.reshape(np.shape(b))


def inv(a: np.ndarray) -> np.ndarray:
    """``numpy.linalg.inv(a)`` (the solve against the identity that numpy.linalg makes)."""
    return solve(a, np.eye(len(a)))


@functools.lru_cache(maxsize=8)
def _eig_work(n: int) -> int:
    """``dgeev``'s optimal workspace for right eigenvectors of an n x n matrix (what numpy.linalg
    queries; a smaller one changes the back-transformation's blocking, and so the last bits)."""
    return int(lapack.dgeev_lwork(n, compute_vl=0)[0])


def eig_real(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The real parts of ``numpy.linalg.eig(a)``: of the eigenvalues (M,) and of the eigenvectors
    (M, M, one a column)."""
    if not np.isfinite(a).all():
        raise LinAlgError("Array must not contain infs or NaNs")
    wr, wi, _, vr, info = lapack.dgeev(a, compute_vl=0, lwork=_eig_work(len(a)))
    if info != 0:
        raise LinAlgError("Eigenvalues did not converge")
    for j, imag in enumerate(wi.tolist()):
        if imag > 0:  # a complex pair: columns j, j+1 hold the real and imaginary parts
            vr[:, j + 1] = vr[:, j]
    return wr, vr


def eigh(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``numpy.linalg.eigh(a)`` of the symmetric ``a`` (its lower triangle): ascending eigenvalues (M,)
    and eigenvectors (M, M, one a column)."""
    w, v, info = lapack.dsyevd(a, compute_v=1, lower=1)
    if info != 0:
        raise LinAlgError("Eigenvalues did not converge")
    return w, v
