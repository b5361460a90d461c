"""Ellipse fits to 2D points: algebraic (direct, Bookstein, trace-constrained) and geometric.

- :func:`fit_direct`: Fitzgibbon, Pilu & Fisher 1999 in the numerically stable form of Halir &
  Flusser 1998; always an ellipse.
- :func:`fit_bookstein`: linear least squares under Bookstein's constraint
  ``A^2 + B^2/2 + C^2 = 1`` (invariant to rotation and translation); may give a hyperbola.
- :func:`fit_trace`: linear least squares under ``A + C = 1``.
- :func:`fit_geometric`: Gander, Golub & Strebel 1994, parametric Gauss-Newton minimising the
  orthogonal distances, started from an ellipse (the paper starts it from :func:`fit_trace`).

Points are (N, 2) arrays of px. The algebraic fits work on points centred and scaled to unit RMS
radius (the conditioning the fits need) and return the conic in the original pixels.
"""

from __future__ import annotations

import math

import numpy as np

from vision import lapack
from vision.ellipse import Ellipse, conic_from_ellipse, ellipse_from_conic, sampson_distance


def _normalise(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    pts = np.asarray(pts, dtype=float)
    n = len(pts)
    m = np.add.reduce(pts, axis=0) / n  # pts.mean(axis=0), without its overhead
    d = pts - m
    dd = d * d
    s = math.sqrt(float(np.add.reduce(dd[:, 0] + dd[:, 1])) / n) or 1.0
    d /= s
    return d, m, s


_CONIC_INDEX = np.array([[0, 1, 3], [1, 2, 4], [3, 4, 5]])  # conic vector -> symmetric matrix entries
_CONIC_HALVES = np.array([[1.0, 0.5, 0.5], [0.5, 1.0, 0.5], [0.5, 0.5, 1.0]])
_VECTOR_INDEX = np.array([0, 1, 4, 2, 5, 8])  # symmetric matrix (raveled) -> conic vector entries
_VECTOR_DOUBLES = np.array([1.0, 2.0, 1.0, 2.0, 2.0, 1.0])


def _denormalise(coeffs: np.ndarray, m: np.ndarray, s: float) -> np.ndarray:
    """Conic in normalised coords (x = (p - m) / s) to pixel coords p."""
    m0, m1 = m.tolist()
    T = np.array([[1 / s, 0.0, -m0 / s], [0.0, 1 / s, -m1 / s], [0.0, 0.0, 1.0]])
    P = T.T @ (coeffs[_CONIC_INDEX] * _CONIC_HALVES) @ T
    out = P.ravel()[_VECTOR_INDEX] * _VECTOR_DOUBLES
    return out / np.sqrt(out @ out)


def _design(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    u, v = x[:, 0], x[:, 1]
    return np.column_stack([u * u, u * v, v * v]), np.column_stack([u, v, np.ones_like(u)])


def _scatter(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Blocks ``D1^T D1, D1^T D2, D2^T D2`` of the scatter matrix of the design ``[D1 D2]`` (:func:`_design`)
    of normalised points ``x`` (N, 2), from one product."""
    u, v = x[:, 0], x[:, 1]
    D = np.empty((len(x), 6))
    D[:, 0], D[:, 1], D[:, 2], D[:, 3], D[:, 4], D[:, 5] = u * u, u * v, v * v, u, v, 1.0
    S = D.T @ D
    return S[:3, :3], S[:3, 3:], S[3:, 3:]


def fit_direct(pts: np.ndarray) -> np.ndarray | None:
    """Direct least-squares ellipse (Halir & Flusser); conic vector, or None for < 6 or degenerate points."""
    if len(pts) < 6:
        return None
    x, m, s = _normalise(pts)
    S1, S2, S3 = _scatter(x)
    try:
        T = -lapack.solve(S3, S2.T)
    except np.linalg.LinAlgError:
        return None
    M = S1 + S2 @ T
    M = M[::-1] * _C1_INV  # C1^-1 M with C1 = [[0,0,2],[0,-1,0],[2,0,0]]
    w, V = lapack.eig_real(M)
    (v0, v1, v2), w = V.tolist(), w.tolist()  # three values each: Python floats, the same arithmetic
    ok = [j for j in range(3) if 4 * v0[j] * v2[j] - v1[j] * v1[j] > 0]
    if not ok:
        return None
    a1 = V[:, min(ok, key=lambda j: abs(w[j]))]  # the first of equals, as numpy.argmin
    return _denormalise(np.concatenate([a1, T @ a1]), m, s)


_C1_INV = np.array([[0.5], [-1.0], [0.5]])  # C1^-1 of fit_direct, applied to the rows reversed


def fit_bookstein(pts: np.ndarray) -> np.ndarray | None:
    """Linear LS conic under Bookstein's constraint; conic vector (maybe not an ellipse), or None."""
    if len(pts) < 5:
        return None
    x, m, s = _normalise(pts)
    D1, D2 = _design(x)
    D1 = D1 * np.array([1.0, np.sqrt(0.5), 1.0])  # so that the constraint is |v1| = 1
    S11, S12, S22 = D1.T @ D1, D1.T @ D2, D2.T @ D2
    try:
        T = -lapack.solve(S22, S12.T)
    except np.linalg.LinAlgError:
        return None
    w, V = lapack.eigh(S11 + S12 @ T)
    v1 = V[:, 0]
    v2 = T @ v1
    return _denormalise(np.concatenate([v1 * np.array([1.0, np.sqrt(0.5), 1.0]), v2]), m, s)


def fit_trace(pts: np.ndarray) -> np.ndarray | None:
    """Linear LS conic under ``A + C = 1``; conic vector (maybe not an ellipse), or None."""
    if len(pts) < 5:
        return None
    x, m, s = _normalise(pts)
    u, v = x[:, 0], x[:, 1]
    G = np.column_stack([u * u - v * v, u * v, u, v, np.ones_like(u)])
    sol, *_ = np.linalg.lstsq(G, -v * v, rcond=None)
    A, B, D, E, F = sol
    return _denormalise(np.array([A, B, 1.0 - A, D, E, F]), m, s)


def fit_geometric(pts: np.ndarray, start: Ellipse, iterations: int = 20, tol: float = 1e-6
                  ) -> tuple[Ellipse, float] | None:
    """Orthogonal-distance ellipse by Gauss-Newton (Gander, Golub & Strebel).

    Parameters are the centre, semi-axes, angle and one ellipse parameter ``phi_i`` per point; the
    ``phi`` block is eliminated in each step (Schur complement), so a step costs O(N).

    Returns
    -------
    (Ellipse, rms) or None
        The fit and its RMS orthogonal residual, px; None when it diverges or degenerates.
    """
    pts = np.asarray(pts, dtype=float)
    if len(pts) < 6:
        return None
    p = np.array([*start.center_px, start.axes_px[0] / 2, start.axes_px[1] / 2, np.deg2rad(start.angle_deg)])
    c, s = np.cos(p[4]), np.sin(p[4])
    d = pts - p[:2]
    phi = np.arctan2((-s * d[:, 0] + c * d[:, 1]) / p[3], (c * d[:, 0] + s * d[:, 1]) / p[2])
    phi = _closest_phi(p, phi, pts)
    r = _model(p, phi) - pts
    cost = float((r ** 2).sum())
    lam = 1e-4
    for _ in range(iterations):
        gx, gy, Jx, Jy = _jacobians(p, phi)
        gJ = gx[:, None] * Jx + gy[:, None] * Jy
        gr = gx * r[:, 0] + gy * r[:, 1]
        H0 = Jx.T @ Jx + Jy.T @ Jy
        b0 = Jx.T @ r[:, 0] + Jy.T @ r[:, 1]
        g2 = gx * gx + gy * gy
        for _ in range(8):
            gg = g2 * (1 + lam)
            H = H0 - (gJ.T / gg) @ gJ  # Schur complement of the diagonal phi block
            H.flat[::6] *= 1 + lam  # the diagonal
            try:
                dp = -lapack.solve(H, b0 - gJ.T @ (gr / gg))
            except np.linalg.LinAlgError:
                return None
            dphi = -(gr + gJ @ dp) / gg
            p_new, phi_new = p + dp, phi + dphi
            if p_new[2] > 0 and p_new[3] > 0 and np.isfinite(p_new).all():
                r_new = _model(p_new, phi_new) - pts
                cost_new = float((r_new ** 2).sum())
                if cost_new <= cost:
                    break
            lam *= 10.0
        else:
            break
        p, phi, r = p_new, phi_new, r_new
        done = cost - cost_new <= tol * cost
        cost = cost_new
        lam = max(lam / 10.0, 1e-9)
        if done:
            break
    cx, cy, a, b, th = p
    rms = float(np.sqrt(cost / len(pts)))
    if b > a:
        a, b, th = b, a, th + np.pi / 2
    return Ellipse((float(cx), float(cy)), (float(2 * a), float(2 * b)), float(np.rad2deg(th) % 180.0)), rms


def _jacobians(p: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Derivatives of the model points (:func:`_model`) at ``phi`` (N,): by each point's ``phi``,
    x and y (N,) each, and by ``p = (cx, cy, a, b, theta)``, x and y rows (N, 5) each."""
    _, _, a, b, th = p
    c, s = np.cos(th), np.sin(th)
    cp, sp = np.cos(phi), np.sin(phi)
    ex, ey = a * cp, b * sp
    Jx, Jy = np.empty((len(phi), 5)), np.empty((len(phi), 5))
    Jx[:, 0], Jx[:, 1], Jx[:, 2], Jx[:, 3], Jx[:, 4] = 1.0, 0.0, c * cp, -s * sp, -s * ex - c * ey
    Jy[:, 0], Jy[:, 1], Jy[:, 2], Jy[:, 3], Jy[:, 4] = 0.0, 1.0, s * cp, c * sp, c * ex - s * ey
    return -c * a * sp - s * b * cp, -s * a * sp + c * b * cp, Jx, Jy


def _model(p: np.ndarray, phi: np.ndarray) -> np.ndarray:
    cx, cy, a, b, th = p
    c, s = np.cos(th), np.sin(th)
    ex, ey = a * np.cos(phi), b * np.sin(phi)
    return np.column_stack([cx + c * ex - s * ey, cy + s * ex + c * ey])


def _closest_phi(p: np.ndarray, phi: np.ndarray, pts: np.ndarray, steps: int = 4) -> np.ndarray:
    """Newton steps of each point's ellipse parameter towards its closest point on the ellipse."""
    cx, cy, a, b, th = p
    c, s = np.cos(th), np.sin(th)
    d = pts - [cx, cy]
    x, y = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
    ab, xa, yb = a * a - b * b, x * a, y * b  # the products every step takes first
    for _ in range(steps):
        cp, sp = np.cos(phi), np.sin(phi)
        f = ab * sp * cp - xa * sp + yb * cp
        df = ab * (cp * cp - sp * sp) - xa * cp - yb * sp
        phi = phi - f / np.where(np.abs(df) > 1e-12, df, 1e-12)
    return phi


def geometric_covariance(pts: np.ndarray, e: Ellipse) -> np.ndarray | None:
    """Covariance (5, 5) of ``(cx, cy, a, b, theta)`` (px, px, px, px, rad) of a geometric fit ``e``.

    Gauss-Newton's ``sigma^2 (J^T J)^-1`` at the solution, the per-point ellipse parameters
    eliminated, with ``sigma^2`` from the orthogonal residuals (N - 5 degrees of freedom).
    None when the normal matrix is singular.
    """
    pts = np.asarray(pts, dtype=float)
    p = np.array([*e.center_px, e.axes_px[0] / 2, e.axes_px[1] / 2, np.deg2rad(e.angle_deg)])
    c, s = np.cos(p[4]), np.sin(p[4])
    d = pts - p[:2]
    phi = _closest_phi(p, np.arctan2((-s * d[:, 0] + c * d[:, 1]) / p[3], (c * d[:, 0] + s * d[:, 1]) / p[2]),
                       pts, steps=6)
    r = _model(p, phi) - pts
    gx, gy, Jx, Jy = _jacobians(p, phi)
    gJ = gx[:, None] * Jx + gy[:, None] * Jy
    gg = np.maximum(gx * gx + gy * gy, 1e-12)
    H = Jx.T @ Jx + Jy.T @ Jy - (gJ.T / gg) @ gJ
    dof = max(len(pts) - 5, 1)
    sigma2 = float((r ** 2).sum()) / dof
    try:
        return sigma2 * lapack.inv(H)
    except np.linalg.LinAlgError:
        return None


def goodness(coeffs_or_ellipse: np.ndarray | Ellipse, pts: np.ndarray) -> float:
    """Mean first-order geometric distance of the points to the fit, px (the paper's "goodness")."""
    coeffs = (conic_from_ellipse(coeffs_or_ellipse) if isinstance(coeffs_or_ellipse, Ellipse)
              else coeffs_or_ellipse)
    return float(sampson_distance(coeffs, np.asarray(pts, dtype=float)).mean())


def rms_residual(e: Ellipse, pts: np.ndarray) -> float:
    """RMS first-order geometric distance of the points to ``e``, px."""
    return float(np.sqrt((sampson_distance(conic_from_ellipse(e), np.asarray(pts, dtype=float)) ** 2).mean()))


def median(x: np.ndarray) -> float:
    """Median of the finite 1-D array ``x``: :func:`numpy.median`'s value without its overhead.

    One partition round the upper middle value, the lower one the largest value before it
    (NumPy's partition round both middle indices at once costs several times one round one).
    """
    h = x.size // 2
    p = np.partition(x, h)
    if x.size % 2:
        return float(p[h])
    return float((p[:h].max() + p[h]) / 2)


def percentile(x: np.ndarray, pct: float) -> np.floating:
    """:func:`numpy.percentile`'s value (linear interpolation) of the finite float array ``x`` (any
    shape, not empty), to the last bit, at a third of its cost on large arrays and without its
    overhead on small ones: NumPy partitions round four indices (the extremes and both neighbours),
    this round one, the upper neighbour being the smallest value above it."""
    flat = x.ravel()
    t = flat.dtype.type  # NumPy computes the index and the interpolation in the values' precision
    at = t(flat.size - 1) * (t(pct) / t(100))
    if at >= flat.size - 1:
        return flat.max()
    lo = int(np.floor(at))
    gamma = at - t(lo)
    below, above = _neighbours(flat, lo)
    diff = above - below
    return above - diff * (t(1) - gamma) if gamma >= 0.5 else below + diff * gamma


SELECT_SAMPLE = 16         # a large array's order statistic: one value in this many ...
SELECT_MARGIN = 0.01       # ... gives a bound this share of the values below it (7 sigmas of a 20 000 sample's
                           # quantile), and only the values above the bound are partitioned
SELECT_MIN_SIZE = 65536    # (arrays at least this large; on smaller ones a partition of all is as fast)


def _neighbours(flat: np.ndarray, lo: int) -> tuple[np.floating, np.floating]:
    """The ``lo``-th and ``lo + 1``-th smallest values of the 1-D array ``flat`` (``lo < flat.size - 1``).

    Every value below a bound precedes every value at or above it in the sorted order, so with
    ``k`` values below a bound (``k <= lo``) they are the ``lo - k``-th and next smallest of the
    values at or above it: a bound from a strided sample (:data:`SELECT_SAMPLE`, :data:`SELECT_MARGIN`)
    leaves a few percent of a large array to partition. When the sample misleads (more than ``lo``
    values below its bound) all are partitioned.
    """
    if flat.size >= SELECT_MIN_SIZE:
        sample = flat[::SELECT_SAMPLE]
        j = int((lo / flat.size - SELECT_MARGIN) * sample.size)
        if j > 0:
            bound = np.partition(sample, j)[j]
            below = int(np.count_nonzero(flat < bound))
            if below <= lo:
                flat, lo = flat[flat >= bound], lo - below
    part = np.partition(flat, lo)
    return part[lo], part[lo + 1:].min()


def row_dots(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot products (N,) of the rows of ``a`` and ``b`` (N, 3): ``(a * b).sum(axis=1)``'s values to the
    last bit (NumPy adds a row's three products in order), without its reduction over a short axis (some
    three times the cost of the two additions)."""
    p = a * b
    return p[:, 0] + p[:, 1] + p[:, 2]


def row_medians(x: np.ndarray) -> np.ndarray:
    """Medians (K,) of the rows of the finite 2-D array ``x`` (K, M): :func:`numpy.median`'s values
    along ``axis=1``, from a sort of the rows (for short rows faster than its partition)."""
    srt = np.sort(x, axis=1)
    h = x.shape[1] // 2
    return srt[:, h] if x.shape[1] % 2 else (srt[:, h - 1] + srt[:, h]) / 2


def robust_fit(pts: np.ndarray, rounds: int = 3, k: float = 3.0, floor_px: float = 0.3
               ) -> tuple[Ellipse, np.ndarray] | None:
    """Direct fit with iterative rejection of points farther than ``k`` robust sigmas (>= ``floor_px``).

    Returns
    -------
    (Ellipse, inlier mask (N,)) or None
    """
    pts = np.asarray(pts, dtype=float)
    keep = np.ones(len(pts), dtype=bool)
    e = None
    for _ in range(rounds + 1):
        coeffs = fit_direct(pts[keep])
        e = None if coeffs is None else ellipse_from_conic(coeffs)
        if e is None:
            return None
        d = sampson_distance(coeffs, pts)
        sigma = 1.4826 * float(median(d[keep]))
        new = d <= max(k * sigma, floor_px)
        if np.count_nonzero(new) < 6:
            return None
        if (new == keep).all():
            break
        keep = new
    return e, keep
