"""vision.lapack gives numpy.linalg's values and its errors.

Compared to a relative 1e-9, not bit for bit: numpy and scipy each bundle their own OpenBLAS, and a
new wheel of either may round the last bits otherwise (the detector's outcomes do not hang on them).
"""

import numpy as np
import pytest

from vision import lapack

RTOL = 1e-9


def _matrices(seed: int = 0):
    rng = np.random.default_rng(seed)
    for n in (2, 3, 5, 6):
        for _ in range(100):
            yield rng.normal(size=(n, n)) * 10.0 ** rng.integers(-3, 4)


def _close(x: np.ndarray, y: np.ndarray) -> bool:
    return x.shape == y.shape and np.allclose(x, y, rtol=RTOL, atol=RTOL * np.abs(y).max())


def _same_columns(V: np.ndarray, V0: np.ndarray) -> bool:
    """Eigenvector columns equal up to each one's sign."""
    signs = np.sign((V * V0).sum(axis=0))
    return _close(V * np.where(signs == 0, 1.0, signs), V0)


def test_solve_and_inv_as_numpy():
    rng = np.random.default_rng(1)
    for a in _matrices():
        n = len(a)
        for b in (rng.normal(size=n), rng.normal(size=(n, 3)), rng.normal(size=(3, n)).T):  # the last not C-ordered
            assert _close(lapack.solve(a, b), np.linalg.solve(a, b))
        assert _close(lapack.inv(a), np.linalg.inv(a))


def test_eig_real_as_numpy():
    complex_seen = real_seen = False
    for a in _matrices():
        m = a[::-1] * 0.5  # not Fortran-ordered, as fit_direct's
        w, V = lapack.eig_real(m)
        w0, V0 = np.linalg.eig(m)
        assert _close(w, np.real(w0)) and _same_columns(V, np.real(V0))
        complex_seen |= np.iscomplexobj(w0)
        real_seen |= not np.iscomplexobj(w0)
    assert complex_seen and real_seen


def test_eigh_as_numpy():
    for a in _matrices():
        s = a + a.T
        w, V = lapack.eigh(s)
        w0, V0 = np.linalg.eigh(s)
        assert _close(w, w0) and _same_columns(V, V0)


def test_errors_as_numpy():
    singular = np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 1.0, 1.0]])
    for solve in (np.linalg.solve, lapack.solve):
        for b in (np.eye(3), np.ones(3)):
            with pytest.raises(np.linalg.LinAlgError):
                solve(singular, b)
    with pytest.raises(np.linalg.LinAlgError):
        lapack.inv(singular)
    for eig in (np.linalg.eig, lapack.eig_real):
        with pytest.raises(np.linalg.LinAlgError):
            eig(np.array([[1.0, np.nan], [0.0, 1.0]]))
