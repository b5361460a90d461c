"""Pose of a circle of known radius from its image ellipse, in closed form.

The ellipse's conic ``C`` (ideal, undistorted pixels) and the camera matrix ``K`` give the cone
of rays ``Q = K^T C K`` through the circle. With ``Q``'s eigenvalues ``l1 >= l2 > 0 > l3`` (sign
fixed so that two are positive) and eigenvectors ``V``, ``Q(x) - l2 |x|^2`` factors into two planes,
so the planes whose sections of the cone are circles have the normals
``(+-sqrt(l1 - l2), 0, sqrt(l2 - l3))`` in the eigen frame (Safaee-Rad et al. 1992; Chen, Wu &
Wada 2004). Each plane meets the cone in a circle that lies on a sphere through the camera centre;
its centre and radius follow in closed form and scale to the known radius. Two solutions always
exist; they coincide for a frontal view.

The circle centre is taken from the solution, not from the ellipse centre (the projected centre
differs from the ellipse centre under perspective).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vision import lapack
from vision.ellipse import Ellipse, conic_from_ellipse, conic_matrix, unit_circle
from vision.fits import row_dots


@dataclass(frozen=True)
class CirclePose:
    """One solution: ``center`` (3,) m and unit ``normal`` (3,) in the camera frame.

    ``normal`` points away from the camera (into the reel when the circle is the core's front face).
    """

    center: np.ndarray
    normal: np.ndarray


def circle_poses(ellipse: Ellipse, K: np.ndarray, radius: float) -> tuple[CirclePose, CirclePose] | None:
    """Both poses of a circle of ``radius`` (m) whose image under ``K`` is ``ellipse`` (ideal px).

    Returns None when the ellipse does not define a real cone (degenerate input).
    """
    C = conic_matrix(conic_from_ellipse(ellipse))
    Q = K.T @ C @ K
    Q = Q / np.abs(Q).max()
    w, V = lapack.eigh(Q)
    if (w > 0).sum() == 1:  # make two eigenvalues positive
        w, V = -w[::-1], V[:, ::-1]
    if not (w[2] >= w[1] > 0 > w[0]):
        return None
    l1, l2, l3 = w[2], w[1], w[0]
    e1, e2, e3 = V[:, 2], V[:, 1], V[:, 0]
    p = np.sqrt(max(l1 - l2, 0.0))
    q = np.sqrt(l2 - l3)
    out = []
    for sign in (1.0, -1.0):
        a = sign * p * e1 - q * e3  # Q(x) - l2 |x|^2 = (a.x)(b.x)
        b = sign * p * e1 + q * e3
        # plane b.x = 1 meets the cone on the sphere |x|^2 + (a.x) / l2 = 0 (centre -a / (2 l2))
        s = -a / (2.0 * l2)
        bb = b @ b
        c = s + (1.0 - b @ s) / bb * b
        rho2 = s @ s - (1.0 - b @ s) ** 2 / bb
        if rho2 <= 0:
            return None
        scale = radius / np.sqrt(rho2)
        if c[2] < 0:  # the other nappe: the circle must lie in front of the camera
            scale = -scale
        centre = c * scale
        n = b / np.sqrt(bb)
        if n @ centre < 0:
            n = -n
        out.append(CirclePose(centre, n))
    return out[0], out[1]


def choose_by_hint(poses: tuple[CirclePose, CirclePose], hint: np.ndarray) -> tuple[CirclePose, float, float]:
    """The solution whose normal is closer to ``hint`` (3,), its angle to the hint and the other's, rad."""
    h = np.asarray(hint, dtype=float)
    h = h / np.linalg.norm(h)
    ang = [float(np.arccos(np.clip(p.normal @ h, -1.0, 1.0))) for p in poses]
    i = int(np.argmin(ang))
    return poses[i], ang[i], ang[1 - i]


def mean_pose(poses: tuple[CirclePose, CirclePose]) -> CirclePose:
    """The bisecting pose of two close solutions (a near-frontal view, where either is as good)."""
    n = poses[0].normal + poses[1].normal
    return CirclePose((poses[0].center + poses[1].center) / 2.0, n / np.linalg.norm(n))


def separation(poses: tuple[CirclePose, CirclePose]) -> float:
    """Angle between the two solutions' normals, rad."""
    return float(np.arccos(np.clip(poses[0].normal @ poses[1].normal, -1.0, 1.0)))


@dataclass(frozen=True)
class PoseSpread:
    """Spread of a pose solution under the ellipse's fit uncertainty (RMS over samples).

    ``axis`` rad; ``lateral`` and ``axial`` m (across and along the viewing ray of the centre).
    """

    axis: float
    lateral: float
    axial: float


def pose_spread(ellipse: Ellipse, cov: np.ndarray, K: np.ndarray, radius: float, chosen: CirclePose,
                bisector: bool = False, samples: int = 32, seed: int = 0) -> PoseSpread | None:
    """How much ``chosen`` moves when the ellipse ``(cx, cy, a, b, theta)`` varies with ``cov`` (5, 5).

    Each sample's solution nearest to ``chosen`` (by normal), or with ``bisector`` the mean of its
    two solutions, is compared with it. Sampling rather than linearising, because near-frontal the
    tilt depends on the aspect ratio like a square root. None when the covariance is not usable.
    """
    if cov is None or not np.all(np.isfinite(cov)):
        return None
    w, V = lapack.eigh(0.5 * (cov + cov.T))
    L = V * np.sqrt(np.clip(w, 0.0, None))
    rng = np.random.default_rng(seed)
    p0 = np.array([*ellipse.center_px, ellipse.axes_px[0] / 2, ellipse.axes_px[1] / 2,
                   np.deg2rad(ellipse.angle_deg)])
    ray = chosen.center / np.linalg.norm(chosen.center)
    ang, lat, axl = [], [], []
    for z in rng.standard_normal((samples, 5)):
        p = p0 + L @ z
        if p[2] <= 0 or p[3] <= 0:
            return None
        major, minor = (p[2], p[3]) if p[2] >= p[3] else (p[3], p[2])
        th = p[4] if p[2] >= p[3] else p[4] + np.pi / 2
        sols = circle_poses(Ellipse((p[0], p[1]), (2 * major, 2 * minor), float(np.rad2deg(th) % 180.0)), K, radius)
        if sols is None:
            return None
        s = mean_pose(sols) if bisector else max(sols, key=lambda q: q.normal @ chosen.normal)
        ang.append(np.arccos(np.clip(s.normal @ chosen.normal, -1.0, 1.0)))
        d = s.center - chosen.center
        a = d @ ray
        axl.append(a)
        lat.append(np.linalg.norm(d - a * ray))
    rms = lambda v: float(np.sqrt(np.mean(np.square(v))))  # noqa: E731
    return PoseSpread(rms(ang), rms(lat), rms(axl))


def plane_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (3,) spanning the plane of unit ``normal`` (3,), as :func:`ring_points` takes them."""
    n0, n1, n2 = normal.tolist()  # Python floats: the same arithmetic, without NumPy's scalar overhead
    x = np.array([0.0, n2, -n1]) if abs(n0) < 0.9 else np.array([-n2, 0.0, n0])  # normal x e_x or x e_y
    x /= np.sqrt(x @ x)
    x0, x1, x2 = x.tolist()
    y = np.array([n1 * x2 - n2 * x1, n2 * x0 - n0 * x2, n0 * x1 - n1 * x0])
    return x, y


def _circles_sampson(center: np.ndarray, normal: np.ndarray, radii: np.ndarray, K: np.ndarray,
                     pts: np.ndarray, d_normal: np.ndarray, d_center: np.ndarray, d_radii: np.ndarray | None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """First-order geometric distance, px, of image points ``pts`` (N, 3: homogeneous, ``(u, v, 1)``)
    to the images of the concentric circles (centre (3,), unit normal (3,)) of radius ``radii`` (N,) m each, under ``K``,
    and its Jacobian (N, P) over P parameters that move the normal by ``d_normal`` (P, 3), the
    centre by ``d_center`` (P, 3) and each point's radius by ``d_radii`` (P, N) (or None: fixed).

    The image conic of a circle of radius r is ``Hi.T diag(1, 1, -r^2) Hi`` with ``Hi`` the inverse
    of the plane's homography ``H = K [x y c]``; with ``u = Hi p`` its value is
    ``q = u0^2 + u1^2 - r^2 u2^2`` and the distance ``q / |grad q|``. The circle does not depend on
    how the in-plane axes x, y turn, so a change ``dn`` of the normal moves them by
    ``-(x . dn) n`` and ``-(y . dn) n``; with ``dHi = -Hi dH Hi`` every change of centre or normal is
    ``dHi = a b^T``, ``du = a (b . p)``.
    """
    x, y = plane_basis(normal)
    Hi = lapack.inv(K @ np.column_stack([x, y, center]))
    u = pts[:, :2] @ Hi[:, :2].T + Hi[:, 2]
    minus_r2 = -(radii * radii)  # D = diag(1, 1, -r^2) per point, applied by scaling the last column
    Du = u.copy()
    Du[:, 2] *= minus_r2
    q = row_dots(Du, u)
    g = 2.0 * (Du @ Hi[:, :2])
    norm_g = np.maximum(np.hypot(g[:, 0], g[:, 1]), 1e-12)
    res = q / norm_g
    HiK = Hi @ K
    # per parameter, the normal's change: a = Hi K n, b = (x . dn) Hi[0] + (y . dn) Hi[1];
    # the centre's: a = -Hi K dc, b = Hi[2] (filled in place: the same values, fewer small arrays)
    npar = len(d_normal)
    a, b = np.empty((2 * npar, 3)), np.empty((2 * npar, 3))  # (2P, 3)
    a[:npar] = HiK @ normal
    np.negative(d_center @ HiK.T, out=a[npar:])
    np.multiply((d_normal @ x)[:, None], Hi[0], out=b[:npar])
    b[:npar] += (d_normal @ y)[:, None] * Hi[1]
    b[npar:] = Hi[2]
    s = pts @ b.T  # (N, 2P): du = a s
    Dua = Du @ a.T
    # dq = 2 (D u . du) and the change of g along it, dg = 2 (D du) Hi[:, :2], taken as g . dg (all the
    # Jacobian needs of it) = 2 (s (D h . a) + (D u . a) (g . b[:2])) with h = Hi[:, :2] g
    Dh = g @ Hi[:, :2].T
    Dh[:, 2] *= minus_r2
    sa = s * Dua
    dq = 2.0 * (sa[:, :npar] + sa[:, npar:])  # the normal's and the centre's parts summed (N, P)
    sa = s * (Dh @ a.T) + Dua * (g @ b[:, :2].T)
    gdg = 2.0 * (sa[:, :npar] + sa[:, npar:])
    if d_radii is not None:
        dr2 = 2.0 * radii * d_radii  # (P, N)
        dq -= (dr2 * u[:, 2] ** 2).T
        gdg -= (2.0 * dr2 * (u[:, 2] * (g @ Hi[2, :2]))).T
    gdg *= res[:, None]
    gdg /= (norm_g * norm_g)[:, None]
    dq /= norm_g[:, None]
    dq -= gdg  # the Jacobian: dq / |g| - q dg / |g|^3, in place
    return res, dq


def circle_distances(points_ideal: np.ndarray, K: np.ndarray, pose: CirclePose, radius: float,
                     depth: float = 0.0) -> np.ndarray:
    """First-order geometric distances, px, of ``points_ideal`` (N, 2) ideal px to the image of the circle
    of ``radius`` m concentric with ``pose`` and ``depth`` m down its normal (a tube's far rim): (N,)."""
    pts = np.column_stack([points_ideal, np.ones(len(points_ideal))])
    fixed = np.zeros((0, 3))  # no parameters: the distances alone
    return _circles_sampson(pose.center + depth * pose.normal, pose.normal, np.full(len(pts), radius), K, pts,
                            fixed, fixed, None)[0]


SOFT_L1_SCALE_PX = 0.7   # residual beyond which a point's weight falls off (soft-L1 loss)
GN_MAX_ITERATIONS = 30
GN_TOL = 1e-8            # relative cost decrease or scaled step below which the fit has converged


def _robust_gauss_newton(residuals, x_scale: np.ndarray, f_scale: float, predict: bool = True
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Minimise ``sum(rho(r(p)^2))`` from ``p = 0`` with the soft-L1 loss
    ``rho(z) = 2 f^2 (sqrt(1 + z / f^2) - 1)``, by iteratively reweighted Gauss-Newton.

    ``residuals(p)`` gives ``r`` (M,) and its Jacobian (M, npar). A step that raises the cost is
    halved, and one that cannot lower it ends the fit. Converged when the cost falls by less than
    :data:`GN_TOL` of itself or the step, in units of ``x_scale`` (npar,: the parameters' typical
    sizes), is below :data:`GN_TOL` of the parameters' (scipy's ``ftol`` and ``xtol``), or, with
    ``predict``, when the next step would lower the cost by less than :data:`GN_TOL` of itself:
    reweighted, the fit converges linearly, each fall about the last one times its ratio to the one
    before (over the paper and tag views of seed 2026 that ratio was 0.02 at the median, 0.42 at
    most), so the step the last two falls predict below that is not taken while that ratio is at most
    a half (the falls left then sum to at most the last one: the fit stops within 2 GN_TOL of the cost
    it would stop at). That saves one residual evaluation of the five or six a fit makes. Returns
    the solution (npar,), its raw residuals (M,) and the Jacobian scaled as scipy's
    ``least_squares`` reports it for this loss (rows times ``(1 + r^2 / f^2)^(-3/4)``, so that
    ``J^T J`` is the Gauss-Newton Hessian of the cost), or None when it does not converge.
    """
    def root(r):  # sqrt(1 + r^2 / f^2): the cost's terms are this minus 1, rho'(r^2) its inverse
        return np.sqrt(1.0 + (r / f_scale) ** 2)

    def result(p, r, J):
        return p, r, J * ((1.0 + (r / f_scale) ** 2) ** -0.75)[:, None]

    p = np.zeros(len(x_scale))
    r, J = residuals(p)
    w = root(r)
    c0 = float(np.sum(w - 1.0))
    fall_before = None  # the last step's fall of the cost
    for _ in range(GN_MAX_ITERATIONS):
        Jw = J / w[:, None]  # rows times rho'(r^2)
        try:
            step = -lapack.solve(Jw.T @ J, Jw.T @ r)
        except np.linalg.LinAlgError:
            return None
        for _ in range(6):
            r_new, J_new = residuals(p + step)
            w_new = root(r_new)
            c_new = float(np.sum(w_new - 1.0))
            if c_new <= c0:
                break
            step = step / 2.0
        else:
            return result(p, r, J)  # no step lowers the cost: at the minimum
        small_step = np.linalg.norm(step / x_scale) <= GN_TOL * (GN_TOL + np.linalg.norm(p / x_scale))
        fall = c0 - c_new
        predicted = (predict and fall_before is not None and 2.0 * fall <= fall_before
                     and fall * fall <= GN_TOL * c_new * fall_before)
        small_fall = fall <= GN_TOL * c_new or predicted
        p, r, J, w, c0, fall_before = p + step, r_new, J_new, w_new, c_new, fall
        if small_step or small_fall:
            return result(p, r, J)
    return None


@dataclass(frozen=True)
class ConcentricFit:
    """Pose of two concentric coplanar circles fitted to both borders' points at once."""

    pose: CirclePose
    rms_px: float
    spread: PoseSpread
    radii: tuple[float, ...] = ()  # each border's radius, m (fitted for the free one)


def fit_concentric(borders: list[tuple[np.ndarray, float]], K: np.ndarray, start: CirclePose,
                   free: int | None = None, depths: list[float] | None = None,
                   fit_normal: bool = True) -> ConcentricFit | None:
    """Refine ``start`` on the edge points of one or more concentric coplanar circles.

    Parameters
    ----------
    borders : list of (points (N_i, 2) ideal px, radius m)
        Each border's undistorted edge points and its true radius.
    K : ndarray (3, 3)
    start : CirclePose
        Initial pose (one closed-form solution).
    free : int or None
        Index of a border whose radius is fitted too (its given radius the start): a border whose
        edge sits a little off its true radius (a faint rim) then gives the axis by its shape and
        leaves the distance to the other border's known radius.
    depths : list of float or None
        Each border's circle's distance along the normal from the centre's plane, m (None: all 0):
        a circle further down the same axis (the tube's far rim) pins the normal by its lever arm.
    fit_normal : bool
        False: the normal stays the start's and only the centre (and a free radius) is fitted, for
        borders whose size is sound but whose shape would tilt the axis; the spread's axis is then 0.

    Minimises the first-order geometric distances of all points to the circles' images over the
    centre (3) and the normal (2, a small rotation of the start's), with a soft-L1 loss so stray
    points count little (:func:`_robust_gauss_newton`, the step the last falls predict too small not
    taken where no radius is free and the circles share one plane: a free radius against the
    distance, or a far rim's short arc against the axis, leaves the cost flat along one direction,
    where its fall does not tell how far the minimum is: stopped a step earlier there, 40 of seed
    2026's envelope poses moved, by up to 0.6 mm along the view); the spread is Gauss-Newton's
    covariance at the solution.
    """
    n0 = start.normal
    e1, e2 = plane_basis(n0)
    z = float(np.linalg.norm(start.center))

    npar = 5 if free is None else 6
    first = 0 if fit_normal else 2  # the first parameter fitted: the normal's two, or the centre's

    def unpack(q):
        """Centre, unit normal, radii and the normal's length before normalising, of the fitted ``q``."""
        p = np.concatenate([np.zeros(first), q])
        nn = n0 + p[0] * e1 + p[1] * e2
        radii = [r * (1.0 + (p[5] if i == free else 0.0)) for i, (_, r) in enumerate(borders)]
        length = np.linalg.norm(nn)
        return start.center + p[2:5] * z * 1e-3, nn / length, radii, length

    pts_all = np.concatenate([np.column_stack([pts, np.ones(len(pts))]) for pts, _ in borders])  # homogeneous
    owner = np.repeat(np.arange(len(borders)), [len(pts) for pts, _ in borders])
    planes = [(0.0, slice(None))]  # each plane's points (all of them, uncopied, when there is one plane)
    if depths is not None:
        depth = np.repeat(np.asarray(depths, dtype=float), [len(pts) for pts, _ in borders])
        levels = np.unique(depth)
        planes = [(levels[0], slice(None))] if len(levels) == 1 else [(t, depth == t) for t in levels]
    d_center = np.zeros((npar, 3))
    d_center[2:5] = np.eye(3) * z * 1e-3
    d_radii = None
    if free is not None:
        d_radii = np.zeros((npar, len(pts_all)))
        d_radii[5] = np.where(owner == free, borders[free][1], 0.0)

    def residuals(q):
        """Residuals and Jacobian (M, npar - first) over the fitted parameters ``q`` alone."""
        c, n, radii, length = unpack(q)
        d_normal = np.zeros((npar, 3))
        d_normal[0] = (e1 - n * (n @ e1)) / length
        d_normal[1] = (e2 - n * (n @ e2)) / length
        d_normal, d_c = d_normal[first:], d_center[first:]
        r_all = np.asarray(radii)[owner]
        parts = [_circles_sampson(c + t * n, n, r_all[at], K, pts_all[at], d_normal, d_c + t * d_normal,
                                  None if d_radii is None else d_radii[first:, at])
                 for t, at in planes]
        if len(parts) == 1:  # one plane: its residuals and Jacobian as they are, not copied
            return parts[0]
        return np.concatenate([r for r, _ in parts]), np.concatenate([j for _, j in parts])

    sol = _robust_gauss_newton(residuals, np.array([1e-3, 1e-3, 1.0, 1.0, 1.0, 1e-3][first:npar]),
                               SOFT_L1_SCALE_PX, predict=free is None and depths is None)
    if sol is None:
        return None
    q, r, J_fitted = sol
    c, n, radii, _ = unpack(q)
    if c[2] <= 0 or min(radii) <= 0:
        return None
    m = len(r)
    try:
        cov = np.zeros((npar, npar))
        cov[first:, first:] = lapack.inv(J_fitted.T @ J_fitted) * float((r ** 2).sum()) / max(m - npar + first, 1)
        cov = cov[:5, :5]
    except np.linalg.LinAlgError:
        return None
    ray = c / np.linalg.norm(c)
    axis = float(np.sqrt(max(cov[0, 0] + cov[1, 1], 0.0)))
    Cc = cov[2:, 2:] * (z * 1e-3) ** 2
    axial = float(np.sqrt(max(ray @ Cc @ ray, 0.0)))
    lateral = float(np.sqrt(max(np.trace(Cc) - ray @ Cc @ ray, 0.0)))
    return ConcentricFit(CirclePose(c, n), float(np.sqrt(np.mean(r ** 2))), PoseSpread(axis, lateral, axial),
                         tuple(radii))


def on_plane(points_ideal: np.ndarray, K: np.ndarray, pose: CirclePose) -> np.ndarray:
    """Where the camera rays through ``points_ideal`` (N, 2) ideal px meet the plane of ``pose``:
    (N, 3) m in the camera frame."""
    rays = np.column_stack([points_ideal, np.ones(len(points_ideal))]) @ np.linalg.inv(K).T
    return rays * ((pose.center @ pose.normal) / (rays @ pose.normal))[:, None]


def ring_points(pose: CirclePose, radii: np.ndarray, n: int) -> np.ndarray:
    """Points on circles of ``radii`` (k,) m concentric with ``pose``, in its plane, at ``n`` angles.

    Returns shape (k * n, 3) in the camera frame, m, radius-major (``reshape(k, n, 3)`` gives the rings).
    """
    nrm = pose.normal
    x, y = plane_basis(nrm)
    cos_t, sin_t = unit_circle(n)
    ring = np.outer(cos_t, x) + np.outer(sin_t, y)
    return (pose.center + np.asarray(radii, dtype=float)[:, None, None] * ring[None]).reshape(-1, 3)
