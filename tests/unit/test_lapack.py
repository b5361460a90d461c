"""vision.lapack gives numpy.linalg's values to the last bit, and its errors."""

import numpy as np
import pytest

from vision import lapack


def _matrices(seed: int = 0):
    rng = np.random.default_rng(seed)
    for n in (2, 3, 5, 6):
        for _ in range(100):
            yield rng.normal(size=(n, n)) * 10.0 ** rng.integers(-3, 4)


def test_solve_and_inv_same_bits_as_numpy():
    rng = np.random.default_rng(1)
    for a in _matrices():
        n = len(a)
        for b in (rng.normal(size=n), rng.normal(size=(n, 3)), rng.normal(size=(3, n)).T):  # the last not C-ordered
            x = lapack.solve(a, b)
            assert x.shape == b.shape and np.array_equal(x, np.linalg.solve(a, b))
        assert np.array_equal(lapack.inv(a), np.linalg.inv(a))


def test_eig_real_same_bits_as_numpy():
    complex_seen = real_seen = False
    for a in _matrices():
        w, V = lapack.eig_real(a[::-1] * 0.5)  # not Fortran-ordered, as fit_direct's
        w0, V0 = np.linalg.eig(a[::-1] * 0.5)
        assert np.array_equal(w, np.real(w0)) and np.array_equal(V, np.real(V0))
        complex_seen |= np.iscomplexobj(w0)
        real_seen |= not np.iscomplexobj(w0)
    assert complex_seen and real_seen


def test_eigh_same_bits_as_numpy():
    for a in _matrices():
        s = a + a.T
        w, V = lapack.eigh(s)
        w0, V0 = np.linalg.eigh(s)
        assert np.array_equal(w, w0) and np.array_equal(V, V0)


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
