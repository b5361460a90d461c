"""Full-resolution refinement of a candidate ellipse on sub-pixel edge points.

Along the normals of the candidate the full-resolution image is sampled (bilinear), the strongest
step of the dominant polarity nearest the candidate is located to sub-pixel by a parabola through
the derivative, and the ellipse is refitted robustly; twice, with a narrowing window. (A
candidate that may lie between two borders of one polarity can take each normal's outermost
strong step instead in the wide passes, and so settle on the outer border; one such pass
reaching a few annulus widths out of a candidate inside the borders is where to start for the
outer one.) The edge points are then undistorted through the camera model (with lens distortion
the image of a circle is not an ellipse) and fitted again, first by the direct fit and then by
the geometric (orthogonal-distance) Gauss-Newton fit, whose RMS residual is the refined fit's
quality.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

from calibration.camera_info import CameraModel
from vision.ellipse import Ellipse
from vision.fits import fit_geometric, geometric_covariance, median, robust_fit, row_medians

NORMALS = 360
STEP_PX = 0.5
NOISE_SIGMAS = 1.5   # an edge step must stand this many robust sigmas of the derivative above noise
MAX_PASSES = 4       # wide-window passes until the ellipse stops moving
CONVERGED_PX = 0.5
OUTERMOST_SHARE = 0.5  # a step this share of a normal's strongest counts for the outermost one


@dataclass(frozen=True)
class Refined:
    """A refined border.

    Attributes
    ----------
    image : Ellipse
        Fit to the edge points as they are in the image (distorted px).
    ideal : Ellipse
        Fit to the undistorted edge points (ideal px of the same camera matrix): the one for the pose.
    residual_px : float
        RMS orthogonal residual of the ideal fit, px.
    support : float
        Fraction of the normals with an inlier edge point (0..1).
    contrast : float
        Median edge step along the normals, grey levels per px (signed: > 0 brighter outside).
    points_ideal : ndarray (N, 2)
        The inlier undistorted edge points.
    """

    image: Ellipse
    ideal: Ellipse
    residual_px: float
    support: float
    contrast: float
    points_ideal: np.ndarray

    @functools.cached_property
    def cov(self) -> np.ndarray | None:
        """Covariance (5, 5) of the ideal fit's ``(cx, cy, a, b, theta)`` (:func:`vision.fits.geometric_covariance`),
        made on first use: only a near-frontal pose's spread takes it (some 0.3 ms a border)."""
        return geometric_covariance(self.points_ideal, self.ideal)


def edge_profiles(image: np.ndarray, ellipse: Ellipse, half_width: float, n: int = NORMALS
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Derivative profiles along ``n`` normals of ``ellipse`` (:func:`normal_profiles`, smoothed 1 px)."""
    base, normal = ellipse.points(n)
    return normal_profiles(image, base, normal, half_width, 1.0)


def windows_inside(base: np.ndarray, normal: np.ndarray, lo: float, hi: float, shape: tuple[int, int]
                   ) -> np.ndarray:
    """Which normals' windows, from ``lo`` to ``hi`` px along the unit ``normal`` (K, 2) through
    ``base`` (K, 2) px, lie inside an image of ``shape`` (with the 1 px bilinear sampling needs):
    (K,) bool."""
    h, w = shape
    ends = np.array([lo, hi])
    x = np.multiply.outer(normal[:, 0], ends)  # (K, 2): both ends at once
    x += base[:, 0, None]
    y = np.multiply.outer(normal[:, 1], ends)
    y += base[:, 1, None]
    return ((x >= 1) & (x <= w - 2) & (y >= 1) & (y <= h - 2)).all(axis=1)


def normal_profiles(image: np.ndarray, base: np.ndarray, normal: np.ndarray, half_width: float,
                    sigma_px: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Derivative profiles along the unit ``normal`` (K, 2) through the points ``base`` (K, 2) px.

    Each profile is sampled every :data:`STEP_PX` within ``half_width`` px of its point (bilinear)
    and smoothed along the normal by ``sigma_px`` before it is differentiated: noise, not the edge,
    is what goes.

    Returns
    -------
    base (K', 2), normal (K', 2), offsets (M,), derivative (K', M)
        The points and normals whose whole profile lies inside the image, the sample offsets along
        the normal, px, and the intensity derivative along it, grey levels per px.
    """
    offsets = np.arange(-half_width, half_width + 1e-9, STEP_PX)
    ok = windows_inside(base, normal, offsets[0], offsets[-1], image.shape)
    if not ok.all():
        base, normal = base[ok], normal[ok]
    if len(base) == 0:
        return base, normal, offsets, np.zeros((0, offsets.size))
    # one coordinate at a time: (K, M) arrays, not a (K, M, 2) broadcast with its short inner loop
    mx = np.multiply.outer(normal[:, 0], offsets)
    mx += base[:, 0, None]
    my = np.multiply.outer(normal[:, 1], offsets)
    my += base[:, 1, None]
    prof = cv2.remap(image, mx.astype(np.float32), my.astype(np.float32), cv2.INTER_LINEAR)
    prof = cv2.GaussianBlur(prof, (0, 0), sigmaX=sigma_px / STEP_PX, sigmaY=1e-3)
    # numpy.gradient's central differences, one-sided at the ends, of the profiles taken as float64: over
    # the profiles laid end to end (contiguous, some three times faster than row by row), the differences
    # across two profiles' ends then replaced by each profile's one-sided ones
    flat = prof.astype(np.float64).ravel()
    deriv = np.empty(flat.size)
    np.subtract(flat[2:], flat[:-2], out=deriv[1:-1])
    np.divide(deriv[1:-1], 2.0 * STEP_PX, out=deriv[1:-1])
    deriv, prof = deriv.reshape(prof.shape), flat.reshape(prof.shape)
    for end, (a, b) in ((0, (1, 0)), (-1, (-1, -2))):
        np.subtract(prof[:, a], prof[:, b], out=deriv[:, end])
        deriv[:, end] /= STEP_PX
    return base, normal, offsets, deriv


def _edge_points(image: np.ndarray, ellipse: Ellipse, half_width: float, polarity: float | None,
                 noise: float | None = None, outermost: bool = False) -> tuple[np.ndarray, float, float]:
    """Sub-pixel edge points near ``ellipse``, the signed median step and the derivative's noise level.

    Per normal the strongest step of the polarity is taken or, with ``outermost``, the outermost
    step at least :data:`OUTERMOST_SHARE` of that normal's strongest. ``noise`` (robust sigma of
    the derivative along the normals) is estimated here when not given; estimate it on a wide
    window, where most samples are off the edge.
    """
    base, normal, offsets, deriv = edge_profiles(image, ellipse, half_width)
    if len(base) == 0:
        return np.zeros((0, 2)), 0.0, 0.0
    if polarity is None:
        strongest = deriv[np.arange(len(deriv)), np.argmax(np.abs(deriv), axis=1)]
        polarity = 1.0 if median(strongest) >= 0 else -1.0
    d = deriv if polarity > 0 else -deriv
    k = np.argmax(d, axis=1)
    if outermost:
        mid = d[:, 1:-1]
        floor = OUTERMOST_SHARE * d[np.arange(len(d)), k]
        strong = (mid >= d[:, :-2]) & (mid > d[:, 2:]) & (mid >= floor[:, None])  # local peaks, k - 1
        k = np.where(strong.any(axis=1), offsets.size - 2 - np.argmax(strong[:, ::-1], axis=1), k)
    peak = d[np.arange(len(d)), k]
    ref = median(peak)
    if noise is None:
        noise = noise_level(deriv)
    good = np.flatnonzero((peak > max(0.35 * ref, NOISE_SIGMAS * noise, 1.0)) & (k > 0) & (k < offsets.size - 1))
    k, base, normal, peak = k[good], base[good], normal[good], peak[good]
    s = subpixel_offsets(d, good, k, offsets)  # the kept profiles' rows of d, not copied out
    return base + normal * s[:, None], polarity * median(peak) if len(peak) else 0.0, noise


def noise_level(deriv: np.ndarray) -> float:
    """Robust sigma of derivative profiles ``deriv`` (K, M): 1.4826 times the median absolute
    deviation of each profile from its own median, grey levels per px."""
    return 1.4826 * median(np.abs(deriv - row_medians(deriv)[:, None]).ravel())


def subpixel_offsets(d: np.ndarray, rows: np.ndarray, k: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Offsets along the normals, px, of the peaks ``d[rows, k]`` (interior samples of the derivative
    profiles ``d`` (K, M) sampled at ``offsets`` (M,)), each refined by a parabola through its neighbours."""
    y0, y1, y2 = d[rows, k - 1], d[rows, k], d[rows, k + 1]
    den = y0 - 2 * y1 + y2
    shift = np.where(np.abs(den) > 1e-12, 0.5 * (y0 - y2) / np.where(den == 0, 1, den), 0.0)
    return offsets[k] + np.clip(shift, -0.5, 0.5) * STEP_PX


def _pass(image: np.ndarray, e: Ellipse, width: float, polarity: float | None, noise: float | None,
          outermost: bool = False) -> tuple[Ellipse, np.ndarray, float, float] | None:
    """One refinement pass: the robust fit to the edge points near ``e`` (ellipse, inlier points,
    contrast, noise level)."""
    pts, contrast, noise = _edge_points(image, e, width, polarity, noise, outermost)
    if len(pts) < 20:
        return None
    fit = robust_fit(pts)
    if fit is None:
        return None
    return fit[0], pts[fit[1]], contrast, noise


def ellipse_change(a: Ellipse, b: Ellipse) -> float:
    """Largest change of centre and semi-axes between two ellipses, px."""
    return float(max(np.hypot(*np.subtract(a.center_px, b.center_px)),
                     abs(a.axes_px[0] - b.axes_px[0]) / 2, abs(a.axes_px[1] - b.axes_px[1]) / 2))


def refine(image: np.ndarray, camera: CameraModel, candidate: Ellipse, half_width: float,
           outermost: bool = False) -> Refined | None:
    """Refine ``candidate`` (full-resolution image px) on ``image``; None when no ellipse holds.

    Parameters
    ----------
    half_width : float
        Half-length of the first search window along the normals, px; keep it below half the gap to
        any neighbouring border (the other side of the core's annulus), or, with ``outermost``,
        below the gap from the outermost border to any texture outside it.
    outermost : bool
        The wide passes take each normal's outermost strong step (a candidate lying between two
        borders of one polarity, as a core's annulus, settles on the outer one), the last narrow
        pass the strongest one as always.
    """
    e, polarity, noise = candidate, None, None
    for _ in range(MAX_PASSES):  # wide passes until the ellipse settles on its edges
        step = _pass(image, e, half_width, polarity, noise, outermost)
        if step is None:
            return None
        new, pts, contrast, noise = step
        polarity = 1.0 if contrast >= 0 else -1.0
        moved, e = ellipse_change(e, new), new
        if moved <= CONVERGED_PX:
            break
    else:
        return None  # never settled: no ellipse of edges here
    if ellipse_change(e, candidate) > 2.5 * half_width:
        return None  # ran away from the candidate
    step = _pass(image, e, max(2.0, half_width / 3.0), polarity, noise)
    if step is None or ellipse_change(e, step[0]) > 2 * CONVERGED_PX:
        return None  # not a fixed point: the edges are not where the ellipse is
    e, pts, contrast, _ = step
    return refined_from_points(e, pts, contrast, camera)


def outermost_ellipse(image: np.ndarray, candidate: Ellipse, reach: float) -> Ellipse | None:
    """The robust fit to each normal's outermost strong step within ``reach`` px of ``candidate`` (one
    pass, polarity from the steps): where a candidate lying inside a border (a dark hole's contour
    inside the core's borders) puts the outermost of them; None when no ellipse holds.

    Not a refinement (the steps of one normal and the next may belong to different borders): a
    start for :func:`refine`.
    """
    step = _pass(image, candidate, reach, None, None, outermost=True)
    return None if step is None else step[0]


def refined_from_points(e: Ellipse, pts: np.ndarray, contrast: float, camera: CameraModel) -> Refined | None:
    """The :class:`Refined` border of edge points ``pts`` (N, 2, image px) fitted in the image by ``e``:
    undistorted through ``camera``, fitted robustly, then geometrically; None when no ellipse holds."""
    ideal_pts = camera.undistort_pixels(pts)
    fit = robust_fit(ideal_pts)
    if fit is None:
        return None
    start, keep = fit
    ideal_pts = ideal_pts[keep]
    geo = fit_geometric(ideal_pts, start)
    if geo is None:
        return None
    ideal, rms = geo
    return Refined(image=e, ideal=ideal, residual_px=rms, support=len(ideal_pts) / NORMALS,
                   contrast=contrast, points_ideal=ideal_pts)
