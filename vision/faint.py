"""Refinement of a faint border near a predicted curve, without asking it to converge on its own.

The outer envelope's outer core border is the core's face against the film's, whose radial
streaks are brighter than the face at some angles and darker at others: only a part of the
border shows a step of the dominant sign, and :func:`vision.refine.refine`, which iterates its
fit until it stops moving, wanders on such a sparse, noisy arc and gives up. Here the border's
place is known to a few px from its concentric partner (the strong inner border), so along the
normals of the predicted curve only the normals whose whole window steps with the dominant sign
(the film darker than the face there, not a streak) are taken, the strongest step of that sign
on each is located to sub-pixel, the points are fitted robustly, the window is narrowed round
that fit once or, for a partner predicted by the other border's pose, re-centred on each new fit
until it settles (the inner border's own pose, biased by the tube wall, predicts the outer border
several px off on one side, which leaves the true edge near the window's end, and a single
narrowed pass stops halfway towards it: on the benchmark's far views 0.5 to 1.4 px inside, all on
one side), and the undistorted points are fitted as in :func:`vision.refine.refine`. The
envelope's inner border, patchy beside the lit tube wall, is refined so too when it does not
settle under :func:`vision.refine.refine` (the partner, pose and tube checks then decide). The
sign of the steps may also be given: in a dark view the film darker than the face hardly shows, and
the border does only where its bright streaks step up from the face.
"""

from __future__ import annotations

import numpy as np

from calibration.camera_info import CameraModel
from vision.ellipse import Ellipse
from vision.fits import median, robust_fit
from vision.refine import (NOISE_SIGMAS, NORMALS, STEP_PX, Refined, edge_profiles, ellipse_change, noise_level,
                           refined_from_points, subpixel_offsets)

NARROW_PX = 2.5      # half-width of the narrowed passes round the previous fit, px
NARROW_PASSES = 6    # at most this many narrowed passes (each moves about half the way left to the edge)
SETTLED_PX = 0.1     # the narrowed passes stop when the fit changes less than this (centre, semi-axes), px:
                     # above the change of a settled fit from pass to pass (0.05 to 0.1 px on the far views)
MIN_POINTS = 20
STEP_SHARE = 0.3     # a normal's total step across the window, of the median one, for it to count
PEAK_SHARE = 0.35    # a normal's strongest step, of the median one (as vision.refine keeps them)


def dominant_steps(image: np.ndarray, curve: Ellipse, half_width: float, polarity: float | None = None
                   ) -> tuple[np.ndarray, float]:
    """Sub-pixel points of the strongest step of the dominant sign (or of ``polarity``'s: > 0
    brighter outside) along the normals of ``curve``.

    A normal counts when its strongest step stands :data:`vision.refine.NOISE_SIGMAS` robust
    sigmas above the derivative's noise and :data:`PEAK_SHARE` of the median strongest step, and
    the intensity change across its whole window has the dominant sign and :data:`STEP_SHARE` of
    the median change (a normal across a bright streak, or with no border on it, does not).

    Returns
    -------
    points (K, 2), contrast
        Image px; the median step, grey levels per px, signed (> 0 brighter outside).
    """
    base, normal, offsets, deriv = edge_profiles(image, curve, half_width, NORMALS)
    if len(base) == 0:
        return np.zeros((0, 2)), 0.0
    if polarity is None:
        strongest = deriv[np.arange(len(deriv)), np.argmax(np.abs(deriv), axis=1)]
        polarity = 1.0 if median(strongest) >= 0 else -1.0
    d = deriv * polarity
    k = np.argmax(d, axis=1)
    rows = np.arange(len(d))
    peak = d[rows, k]
    noise = noise_level(deriv)
    good = (peak > max(NOISE_SIGMAS * noise, 1.0)) & (k > 0) & (k < offsets.size - 1)
    if not good.any():
        return np.zeros((0, 2)), 0.0
    change = d.sum(axis=1) * STEP_PX
    good &= (change > STEP_SHARE * max(median(change[good]), 0.0)) & (peak > PEAK_SHARE * median(peak))
    rows, k = rows[good], k[good]
    s = subpixel_offsets(d, rows, k, offsets)
    contrast = polarity * median(peak[good]) if good.any() else 0.0
    return base[rows] + normal[rows] * s[:, None], contrast


def refine_faint(image: np.ndarray, camera: CameraModel, predicted: Ellipse, half_width: float,
                 settle: bool = False, polarity: float | None = None) -> Refined | None:
    """Refine a faint border near ``predicted`` (full-resolution image px).

    Parameters
    ----------
    half_width : float
        Half-length of the first window along the normals, px: below the distance to any other
        border (the concentric partner), above the uncertainty of ``predicted``.
    settle : bool
        Re-centre the narrowed window on each new fit until it settles (changes less than
        :data:`SETTLED_PX`), for a prediction that may be several px off on one side (a partner
        predicted by the other border's pose); when it has not settled after
        :data:`NARROW_PASSES` passes (it wanders, as along an occluder's edge or a wrong edge), or a
        further pass fails, the first narrowed pass's fit stands, as without ``settle``.
    polarity : float or None
        The border's contrast, > 0 brighter outside; None: each pass's dominant sign
        (:func:`dominant_steps`).

    Returns
    -------
    Refined or None
        As :func:`vision.refine.refine`; None when too few normals show the border.
    """
    e, once = predicted, None
    for n, width in enumerate([half_width] + [min(NARROW_PX, half_width)] * (NARROW_PASSES if settle else 1)):
        pts, contrast = dominant_steps(image, e, width, polarity)
        if len(pts) < MIN_POINTS:
            break
        fit = robust_fit(pts)
        if fit is None:
            break
        previous, (e, keep) = e, fit
        found = (e, pts[keep], contrast)
        once = found if n == 1 else once
        if n > 0 and ellipse_change(previous, e) < SETTLED_PX:
            return refined_from_points(*found, camera)
    return None if once is None else refined_from_points(*once, camera)
