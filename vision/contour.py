"""The reel paper's contour method: a dark closed contour around the core.

The coarse copy of the image (:attr:`vision.edges.WorkImage.coarse`, about 480p) is thresholded
at a level taken from its histogram (Otsu's split), dark pixels being the core; if no proper
contour appears the image is blurred further and tried again. A
proper contour encloses an area in the recipe's range and its least-squares ellipse has a
"goodness" (mean distance of the contour points to the fit) below the recipe's ``max_goodness``.
Contour points on the image border are left out of the fit (a core partly out of frame).
"""

from __future__ import annotations

import cv2
import numpy as np

from vision.edges import WorkImage
from vision.ellipse import Ellipse, ellipse_from_conic
from vision.fits import fit_direct, goodness
from vision.recipes import Recipe

BLUR_SIGMAS = (0.0, 1.5, 3.0)  # px of the working copy, one per round of blurring


def contour_candidates(work: WorkImage, recipe: Recipe) -> list[Ellipse]:
    """Ellipses of proper dark contours, full-resolution px (empty when none is found)."""
    f = 1.0 / work.coarse_factor
    small = work.coarse
    h, w = small.shape
    lo, hi = recipe.min_contour_area_px2 * f * f, recipe.max_contour_area_px2 * f * f
    # the inner border of an outer-border range is smaller by the radius ratio squared
    lo *= recipe.radius_ratio ** 2
    for sigma in BLUR_SIGMAS:
        img = small if sigma == 0 else cv2.GaussianBlur(small, (0, 0), sigma)
        level, binary = cv2.threshold(img, 0, 255, cv2.THRESH_BINARY_INV + cv2.THRESH_OTSU)
        contours, _ = cv2.findContours(binary, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
        found = []
        for c in contours:
            if len(c) < 20:
                continue
            area = cv2.contourArea(c)
            if not lo <= area <= hi:
                continue
            pts = c.reshape(-1, 2).astype(np.float64)
            inside = (pts[:, 0] > 1) & (pts[:, 0] < w - 2) & (pts[:, 1] > 1) & (pts[:, 1] < h - 2)
            pts = pts[inside]
            coeffs = fit_direct(pts)
            e = None if coeffs is None else ellipse_from_conic(coeffs)
            if e is None:
                continue
            if goodness(coeffs, pts) / f > recipe.max_goodness:
                continue
            found.append(e.scaled(1.0 / f))
        if found:
            return found
    return []
