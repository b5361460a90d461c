"""Ellipse fits against analytic ellipses: exact points, noisy points, arcs (property-based, seeded)."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from vision import fits
from vision.ellipse import Ellipse, conic_from_ellipse, ellipse_from_conic, sampson_distance
from vision.fits import (fit_bookstein, fit_direct, fit_geometric, fit_trace, goodness, median, percentile,
                         robust_fit)

ellipses = st.builds(
    lambda cx, cy, a, asp, ang: Ellipse((cx, cy), (a, a * asp), ang),
    st.floats(100, 1900), st.floats(100, 1400), st.floats(60, 1200), st.floats(0.6, 0.99), st.floats(0, 179.9))


def _angle_close(a, b, tol):
    d = abs((a - b + 90.0) % 180.0 - 90.0)
    return d <= tol


def _close(e: Ellipse, ref: Ellipse, tol_px: float, tol_deg: float = 0.5) -> bool:
    ok = (np.hypot(*np.subtract(e.center_px, ref.center_px)) <= tol_px
          and abs(e.axes_px[0] - ref.axes_px[0]) <= 2 * tol_px and abs(e.axes_px[1] - ref.axes_px[1]) <= 2 * tol_px)
    return ok and (ref.aspect > 0.97 or _angle_close(e.angle_deg, ref.angle_deg, tol_deg))


@settings(max_examples=60, deadline=None, derandomize=True)
@given(ellipses)
def test_conic_round_trip(e):
    back = ellipse_from_conic(conic_from_ellipse(e))
    assert _close(back, e, 1e-6 * e.axes_px[0], 1e-6)
    pts, _ = e.points(50)
    assert sampson_distance(conic_from_ellipse(e), pts).max() < 1e-6 * e.axes_px[0]


def test_row_dots_are_numpys_row_sums_of_the_products_to_the_last_bit():
    rng = np.random.default_rng(11)
    for n in (1, 7, 130, 1200):
        a, b = (rng.normal(size=(n, 3)) * 10.0 ** rng.uniform(-4, 4, (n, 3)) for _ in range(2))
        assert np.array_equal(fits.row_dots(a, b), (a * b).sum(axis=1))


def test_a_conic_whose_centre_overflows_is_no_ellipse():
    # A = C = 1e-160, B = 0: the discriminant is subnormal and the centre some 5e159 px out, whose square
    # overflows; NumPy's scalars made the conic's value there infinite, which gives no ellipse either
    assert ellipse_from_conic(np.array([1e-160, 0.0, 1e-160, 1.0, 0.0, -1.0])) is None


@settings(max_examples=40, deadline=None, derandomize=True)
@given(ellipses)
def test_linear_fits_recover_exact_points(e):
    pts, _ = e.points(64)
    for fit in (fit_direct, fit_bookstein, fit_trace):
        got = ellipse_from_conic(fit(pts))
        assert got is not None and _close(got, e, 1e-5 * e.axes_px[0] + 1e-6, 1e-3), fit.__name__


@settings(max_examples=30, deadline=None, derandomize=True)
@given(ellipses, st.integers(0, 2 ** 16))
def test_geometric_fit_on_noisy_arc_beats_its_start(e, seed):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 0.6 * 2 * np.pi, 150)
    a, b = e.axes_px[0] / 2, e.axes_px[1] / 2
    th = np.deg2rad(e.angle_deg)
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    pts = np.column_stack([a * np.cos(t), b * np.sin(t)]) @ R.T + e.center_px + rng.normal(0, 0.3, (150, 2))
    start = ellipse_from_conic(fit_trace(pts))
    assert start is not None
    got, rms = fit_geometric(pts, start)
    # the orthogonal residual is at the noise level and no worse than the linear start (first order)
    assert rms < 0.45
    assert rms <= 1.01 * np.sqrt((sampson_distance(conic_from_ellipse(start), pts) ** 2).mean()) + 1e-3
    assert _close(got, e, 0.02 * e.axes_px[0] + 1.0, 5.0)


def test_direct_fit_refuses_too_few_points():
    assert fit_direct(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])) is None


def test_bookstein_fit_can_return_a_hyperbola_the_direct_fit_cannot():
    rng = np.random.default_rng(3)
    x = np.linspace(1, 5, 40)
    pts = np.column_stack([x, 1.0 / x]) + rng.normal(0, 1e-3, (40, 2))
    assert ellipse_from_conic(fit_bookstein(pts)) is None
    assert ellipse_from_conic(fit_direct(pts)) is not None


def test_goodness_and_robust_fit_reject_outliers():
    rng = np.random.default_rng(5)
    e = Ellipse((500.0, 400.0), (600.0, 420.0), 30.0)
    pts, normals = e.points(300)
    noisy = pts + rng.normal(0, 0.2, pts.shape)[:, :1] * normals
    noisy[::10] += 25.0 * normals[::10]  # 10% gross outliers
    assert goodness(e, noisy) > 2.0
    got, inliers = robust_fit(noisy)
    assert inliers.sum() == pytest.approx(270, abs=3)
    assert _close(got, e, 0.2, 0.2)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("n", [1, 2, 7, 8, 151, 360, 43_560])
def test_median_is_numpys(n, dtype):
    x = np.random.default_rng(n).normal(size=n).astype(dtype)
    assert median(x) == float(np.median(x))
    x[: n // 3] = np.round(x[: n // 3])  # ties
    assert median(x) == float(np.median(x))


def test_median_partitions_round_one_index(monkeypatch):
    """NumPy's partition round two indices at once costs several times one round one (a refinement's
    noise level is the median of some 40 000 values)."""
    kths, partition = [], np.partition

    def recorded(a, kth, *args, **kwargs):
        kths.append(kth)
        return partition(a, kth, *args, **kwargs)

    monkeypatch.setattr(np, "partition", recorded)
    x = np.random.default_rng(0).normal(size=1000)
    assert median(x) == float(np.sort(x)[499:501].mean())
    assert kths and all(np.ndim(k) == 0 for k in kths)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("n", [1, 2, 7, 150, 307_200])
def test_percentile_is_numpys_to_the_last_bit(dtype, n):
    x = (np.random.default_rng(n).gamma(1.5, 8.0, size=n)).astype(dtype)
    x[: n // 3] = np.round(x[: n // 3])  # ties, as an image's gradient magnitudes have
    for pct in (0.0, 50.0, 78.0, 80.0, 85.0, 90.0, 94.0, 97.0, 99.99, 100.0):
        got, want = percentile(x.reshape(-1, 1) if n % 2 else x, pct), np.percentile(x, pct)
        assert got == want and np.asarray(got).dtype == np.asarray(want).dtype


@pytest.mark.parametrize("every", [fits.SELECT_SAMPLE, 7])
def test_neighbours_are_the_sorted_values_also_where_the_strided_sample_misleads(every):
    # every SELECT_SAMPLE-th value large: the sample's bound lies above most values, so all are partitioned;
    # with every 7th the sample is honest and only the values above its bound are
    x = np.random.default_rng(3).uniform(0.0, 1.0, 300_000).astype(np.float32)
    x[::every] += 10.0
    srt = np.sort(x)
    for lo in (0, 150_000, 270_000, 291_000, 299_998):
        assert fits._neighbours(x, lo) == (srt[lo], srt[lo + 1])
    for pct in (50.0, 90.0, 97.0):
        assert percentile(x, pct) == np.percentile(x, pct)
