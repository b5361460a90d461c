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

from vision.ellipse import Ellipse, conic_from_ellipse, conic_matrix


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
    w, V = np.linalg.eigh(Q)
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
    w, V = np.linalg.eigh(0.5 * (cov + cov.T))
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


def _plane_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (3,) spanning the plane of unit ``normal`` (3,), as :func:`ring_points` takes them."""
    n0, n1, n2 = normal
    x = np.array([0.0, n2, -n1]) if abs(n0) < 0.9 else np.array([-n2, 0.0, n0])  # normal x e_x or x e_y
    x /= np.sqrt(x @ x)
    y = np.array([n1 * x[2] - n2 * x[1], n2 * x[0] - n0 * x[2], n0 * x[1] - n1 * x[0]])
    return x, y


def _circles_sampson(center: np.ndarray, normal: np.ndarray, radii: np.ndarray, K: np.ndarray,
                     pts: np.ndarray) -> np.ndarray:
    """First-order geometric distance, px, of image points ``pts`` (N, 2) to the images of the
    concentric circles (centre (3,), unit normal (3,)) of radius ``radii`` (N,) m each, under ``K``.

    The image conic of a circle of radius r is ``Hi.T diag(1, 1, -r^2) Hi`` with ``Hi`` the inverse
    of the plane's homography ``K [x y c]``; with ``u = Hi p`` its value is ``u0^2 + u1^2 - r^2 u2^2``.
    """
    x, y = _plane_basis(normal)
    Hi = np.linalg.inv(K @ np.column_stack([x, y, center]))
    u = pts @ Hi[:, :2].T + Hi[:, 2]
    r2 = radii * radii
    q = u[:, 0] ** 2 + u[:, 1] ** 2 - r2 * u[:, 2] ** 2
    g = 2.0 * (u[:, :1] * Hi[0, :2] + u[:, 1:2] * Hi[1, :2] - (r2 * u[:, 2])[:, None] * Hi[2, :2])
    return q / np.maximum(np.hypot(g[:, 0], g[:, 1]), 1e-12)


@dataclass(frozen=True)
class ConcentricFit:
    """Pose of two concentric coplanar circles fitted to both borders' points at once."""

    pose: CirclePose
    rms_px: float
    spread: PoseSpread
    radii: tuple[float, ...] = ()  # each border's radius, m (fitted for the free one)


def fit_concentric(borders: list[tuple[np.ndarray, float]], K: np.ndarray, start: CirclePose,
                   free: int | None = None) -> ConcentricFit | None:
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

    Minimises the first-order geometric distances of all points to the circles' images over the
    centre (3) and the normal (2, a small rotation of the start's), with a soft-L1 loss so stray
    points count little; the spread is Gauss-Newton's covariance at the solution.
    """
    from scipy.optimize import least_squares

    n0 = start.normal
    e1, e2 = _plane_basis(n0)
    z = float(np.linalg.norm(start.center))

    npar = 5 if free is None else 6

    def unpack(p):
        w = p[0] * e1 + p[1] * e2
        n = n0 + w
        radii = [r * (1.0 + (p[5] if i == free else 0.0)) for i, (_, r) in enumerate(borders)]
        return start.center + p[2:5] * z * 1e-3, n / np.linalg.norm(n), radii

    pts_all = np.concatenate([pts for pts, _ in borders])
    owner = np.repeat(np.arange(len(borders)), [len(pts) for pts, _ in borders])

    def residuals(p):
        c, n, radii = unpack(p)
        return _circles_sampson(c, n, np.asarray(radii)[owner], K, pts_all)

    try:
        sol = least_squares(residuals, np.zeros(npar), loss="soft_l1", f_scale=0.7, method="trf",
                            x_scale=np.array([1e-3, 1e-3, 1.0, 1.0, 1.0, 1e-3][:npar]), max_nfev=60)
    except (ValueError, np.linalg.LinAlgError):
        return None
    if not sol.success and sol.status <= 0:
        return None
    c, n, radii = unpack(sol.x)
    if c[2] <= 0 or min(radii) <= 0:
        return None
    r = sol.fun
    m = len(r)
    J = sol.jac
    try:
        cov = np.linalg.inv(J.T @ J)[:5, :5] * float((r ** 2).sum()) / max(m - npar, 1)
    except np.linalg.LinAlgError:
        return None
    ray = c / np.linalg.norm(c)
    axis = float(np.sqrt(max(cov[0, 0] + cov[1, 1], 0.0)))
    Cc = cov[2:, 2:] * (z * 1e-3) ** 2
    axial = float(np.sqrt(max(ray @ Cc @ ray, 0.0)))
    lateral = float(np.sqrt(max(np.trace(Cc) - ray @ Cc @ ray, 0.0)))
    return ConcentricFit(CirclePose(c, n), float(np.sqrt(np.mean(r ** 2))), PoseSpread(axis, lateral, axial),
                         tuple(radii))


def ring_points(pose: CirclePose, radii: np.ndarray, n: int) -> np.ndarray:
    """Points on circles of ``radii`` (k,) m concentric with ``pose``, in its plane, at ``n`` angles.

    Returns shape (k * n, 3) in the camera frame, m, radius-major (``reshape(k, n, 3)`` gives the rings).
    """
    nrm = pose.normal
    x, y = _plane_basis(nrm)
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.outer(np.cos(t), x) + np.outer(np.sin(t), y)
    return (pose.center + np.asarray(radii, dtype=float)[:, None, None] * ring[None]).reshape(-1, 3)
