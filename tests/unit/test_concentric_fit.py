"""The concentric two-border pose fit: its analytic Jacobian and its robust Gauss-Newton solve."""

import numpy as np

from vision import circle_pose
from vision.circle_pose import CirclePose, _circles_sampson, fit_concentric, ring_points

K = np.array([[3486.0, 0.0, 1032.0], [0.0, 3486.0, 772.0], [0.0, 0.0, 1.0]])


def _border_points(pose, radii, n, noise, rng):
    out = []
    for r in radii:
        uv = (K @ ring_points(pose, np.array([r]), n).T).T
        out.append(uv[:, :2] / uv[:, 2:] + rng.normal(0.0, noise, (n, 2)))
    return out


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(2)
    for normal in ([0.2, -0.3, 1.0], [0.95, 0.1, 0.3]):  # both branches of the in-plane basis
        n = np.asarray(normal) / np.linalg.norm(normal)
        c = np.array([0.02, -0.01, 0.5])
        pts = np.vstack(_border_points(CirclePose(c, n), (0.0425, 0.0385), 50, 1.0, rng))
        pts = np.column_stack([pts, np.ones(len(pts))])  # homogeneous
        radii = np.r_[np.full(50, 0.0425), np.full(50, 0.0385)]
        d_normal = rng.normal(size=(3, 3))
        d_normal -= np.outer(d_normal @ n, n)
        d_center = rng.normal(size=(3, 3)) * 1e-3
        d_radii = np.zeros((3, 100))
        d_radii[2, :50] = 0.0425
        r0, J = _circles_sampson(c, n, radii, K, pts, d_normal, d_center, d_radii)
        h = 1e-7
        for k in range(3):
            nk = (n + h * d_normal[k]) / np.linalg.norm(n + h * d_normal[k])
            r1, _ = _circles_sampson(c + h * d_center[k], nk, radii + h * d_radii[k], K, pts, d_normal, d_center,
                                     d_radii)
            assert np.allclose(J[:, k], (r1 - r0) / h, rtol=1e-4, atol=1e-5 * np.abs(J).max())


def test_fit_recovers_the_pose_past_stray_points_and_frees_a_radius():
    rng = np.random.default_rng(7)
    n = np.array([0.1, 0.2, 1.0]) / np.linalg.norm([0.1, 0.2, 1.0])
    truth = CirclePose(np.array([0.02, -0.01, 0.5]), n)
    outer, inner = _border_points(truth, (0.0425 * 1.01, 0.0385), 330, 0.3, rng)
    outer[:20] += 8.0  # a few stray edge points
    start = CirclePose(truth.center + 0.001, n)
    fit = fit_concentric([(outer, 0.0425), (inner, 0.0385)], K, start, free=0)
    assert np.linalg.norm(fit.pose.center - truth.center) < 2e-4
    assert np.degrees(np.arccos(min(1.0, fit.pose.normal @ n))) < 0.2
    assert abs(fit.radii[0] / 0.0425 - 1.01) < 0.003 and fit.radii[1] == 0.0385
    assert fit.spread.axis < np.deg2rad(0.2)


def test_fit_with_the_normal_kept_fits_the_centre_only():
    rng = np.random.default_rng(11)
    n = np.array([0.1, 0.2, 1.0]) / np.linalg.norm([0.1, 0.2, 1.0])
    truth = CirclePose(np.array([0.02, -0.01, 0.5]), n)
    borders = list(zip(_border_points(truth, (0.0425, 0.0385), 330, 0.3, rng), (0.0425, 0.0385)))
    tilted = n + np.array([0.02, 0.0, 0.0])
    start = CirclePose(truth.center + 0.002, tilted / np.linalg.norm(tilted))
    kept = fit_concentric(borders, K, start, fit_normal=False)
    assert np.allclose(kept.pose.normal, start.normal, atol=1e-12)  # the normal is not fitted ...
    assert kept.spread.axis == 0.0
    assert np.linalg.norm(kept.pose.center - truth.center) < 2e-3  # ... the centre is
    assert np.linalg.norm(kept.pose.center - truth.center) < np.linalg.norm(start.center - truth.center)
    free = fit_concentric(borders, K, start)
    assert np.degrees(np.arccos(min(1.0, free.pose.normal @ n))) < 0.2


def test_gauss_newton_stops_where_the_next_step_would_not_lower_the_cost(monkeypatch):
    # a linear model with outliers: the reweighted fit converges linearly, and the step after the one
    # whose fall, by the last two, predicts a next fall below GN_TOL of the cost is not taken
    rng = np.random.default_rng(7)
    A = rng.normal(size=(400, 3))
    y = A @ np.array([0.3, -1.2, 2.0]) + rng.normal(0.0, 0.2, 400)
    y[:40] += rng.normal(0.0, 5.0, 40)  # outliers: the reweighting matters
    calls = []

    def cost(q):  # the soft-L1 cost the fit minimises
        return np.sum(np.sqrt(1.0 + ((A @ q - y) / 0.7) ** 2) - 1.0)

    def residuals(p):
        calls.append(p.copy())
        return A @ p - y, A

    p, _, _ = circle_pose._robust_gauss_newton(residuals, np.ones(3), 0.7)
    made = len(calls)
    tol, calls[:] = circle_pose.GN_TOL, []
    monkeypatch.setattr(circle_pose, "GN_TOL", 1e-14)  # the same fit to a far tighter tolerance: the minimum
    best, _, _ = circle_pose._robust_gauss_newton(residuals, np.ones(3), 0.7)
    assert cost(p) - cost(best) <= tol * cost(best)
    falls = -np.diff([cost(q) for q in calls])  # the tight fit's falls, step by step
    plain = 1 + next(k for k, f in enumerate(falls, 1) if f <= tol * cost(calls[k]))  # evaluations by the fall alone
    assert made < plain
    monkeypatch.setattr(circle_pose, "GN_TOL", tol)
    calls[:] = []
    circle_pose._robust_gauss_newton(residuals, np.ones(3), 0.7, predict=False)  # (a free radius, a far rim)
    assert len(calls) == plain
