"""The reel paper's contour method: a dark closed contour around the core.

The coarse copy of the image (:attr:`vision.edges.WorkImage.coarse`, about 480p) is thresholded
at a level taken from its histogram (Otsu's split), dark pixels being the core; if no proper
contour appears the image is blurred further and tried again. A proper contour encloses an area
in the recipe's range, its least-squares ellipse has a "goodness" (mean distance of the
contour points to the fit) below the recipe's ``max_goodness`` and a size and shape the recipe
allows for one of the core's borders (a shelf's lit face is a proper contour of no core), centred
in the image (the framing puts the core's centre in view). Contour points on the image border are
left out of the fit (a core partly out of frame).

When no round gives a proper contour (or, as the detection asks, when none of the proper ones is the
core's: :func:`merged_candidates`), the core's dark inside may have merged with a dark occluder (a
strap, a post) or the background: the unblurred threshold image is opened by a disc well inside the
smallest hole (:func:`vision.opening.disc_opening`), which cuts strips narrower than the disc and
leaves the hole as it is, and each contour left gets a trimmed fit (:func:`trimmed_fit`) that drops
the pieces off the ellipse, and the fits of its arcs between corners, single or in pairs
(:func:`arc_fits`: a wide occluder stays merged with the hole, but its edges meet the hole's in
corners, and it may leave an arc of the hole on either side of it). The opening rounds those corners
off, so the single arcs of the unopened image's contours are fitted too (a shelf's shadow across the
top of the core merges it with the background).
"""

from __future__ import annotations

import cv2
import numpy as np

from vision.edges import WorkImage
from vision.ellipse import Ellipse, ellipse_from_conic, perimeter, sampson_distance
from vision.fits import fit_direct, goodness
from vision.gating import border_shape_reason
from vision.opening import disc_opening
from vision.recipes import Recipe
from vision.refine import ellipse_change

BLUR_SIGMAS = (0.0, 1.5, 3.0)  # px of the working copy, one per round of blurring
ARCS = 16                 # pieces a contour is cut into for the trimmed fit
MIN_KEPT_ARCS = 7         # of them, the fewest a trimmed fit may keep
TRIMMED_GOODNESS_PX = 0.8  # mean distance of the kept pieces to their fit, px of the working copy
OPEN_SHARE = 0.4          # opening disc radius over the smallest hole's semi-minor axis
MIN_TRIM_POINTS = 60      # shortest contour worth trimming (and shortest arc fitted), px of the working copy
CORNER_STEP = 4           # px along the contour over which its turning is measured
CORNER_RAD = np.deg2rad(35.0)  # a turn sharper than this is a corner (an occluder's edge meets the hole)
MIN_ARC_SHARE = 0.3       # of its ellipse's perimeter, the shortest arc whose fit counts
SAME_SHARE = 0.25         # of the annulus width: fallback candidates closer than this refine to one border


def trimmed_fit(pts: np.ndarray) -> np.ndarray | None:
    """Conic of the ellipse on most of an ordered contour ``pts`` (N, 2) px, or None.

    The contour is cut into :data:`ARCS` pieces along its length; the piece farthest (on average)
    from the direct fit to the pieces kept is dropped and the rest refitted, until the kept pieces
    lie within :data:`TRIMMED_GOODNESS_PX` of their fit, as long as at least :data:`MIN_KEPT_ARCS`
    remain. The pieces dropped are the dark occluder's or the background's that merged with the
    core's dark inside in the thresholded image.
    """
    q, r = divmod(len(pts), ARCS)
    ends = np.cumsum([q + 1] * r + [q] * (ARCS - r)).tolist()  # numpy.array_split's pieces
    arcs = [slice(a, b) for a, b in zip([0] + ends[:-1], ends)]
    keep = list(range(ARCS))
    while len(keep) >= MIN_KEPT_ARCS:
        sel = np.concatenate([pts[arcs[i]] for i in keep])
        coeffs = fit_direct(sel)
        if coeffs is None:
            return None
        d = sampson_distance(coeffs, pts)
        if np.concatenate([d[arcs[i]] for i in keep]).mean() <= TRIMMED_GOODNESS_PX:
            return coeffs
        keep.pop(int(np.argmax([d[arcs[i]].mean() for i in keep])))
    return None


def arc_fits(pts: np.ndarray, pairs: bool = True) -> list[np.ndarray]:
    """Conics of the ellipses on single arcs, or (with ``pairs``) pairs of arcs, of an ordered contour
    ``pts`` (N, 2) px.

    The contour is cut at its corners (turns sharper than :data:`CORNER_RAD` over
    :data:`CORNER_STEP` px: where an occluder's edge meets the hole's) and at gaps (points left out
    on the image border); an arc of at least :data:`MIN_TRIM_POINTS` points, or two such arcs
    together, that lie within :data:`TRIMMED_GOODNESS_PX` of their direct fit and cover at least
    :data:`MIN_ARC_SHARE` of that ellipse's perimeter give their fit. Most points first.
    """
    n, k = len(pts), CORNER_STEP
    if n < max(MIN_TRIM_POINTS, 3 * k):
        return []
    ahead = np.roll(pts, -k, axis=0) - pts
    behind = pts - np.roll(pts, k, axis=0)
    cos = (ahead * behind).sum(axis=1) / np.maximum(np.hypot(*ahead.T) * np.hypot(*behind.T), 1e-12)
    step = np.hypot(*(np.roll(pts, -1, axis=0) - pts).T)
    cut = (cos < np.cos(CORNER_RAD)) | (step > 2.0)  # a contour steps by 1 or sqrt(2) px
    if not cut.any():
        return []
    start = int(np.argmax(cut))  # walk from a cut so no arc wraps round the end of the array
    order = np.roll(np.arange(n), -start)
    cuts = np.flatnonzero(cut[order]).tolist() + [n]  # the arcs lie between them
    arcs = [order[a + 1:b] for a, b in zip(cuts[:-1], cuts[1:]) if b - a - 1 >= MIN_TRIM_POINTS]
    # single arcs and pairs of arcs (the hole's on both sides of an occluder), the most points first
    pieces = list(arcs) + ([np.concatenate([a, b]) for i, a in enumerate(arcs) for b in arcs[i + 1:]] if pairs else [])
    out = []
    for arc in sorted(pieces, key=len, reverse=True):
        coeffs = fit_direct(pts[arc])
        e = None if coeffs is None else ellipse_from_conic(coeffs)
        if e is None or sampson_distance(coeffs, pts[arc]).mean() > TRIMMED_GOODNESS_PX:
            continue
        if len(arc) >= MIN_ARC_SHARE * perimeter(e.axes_px[0] / 2.0, e.axes_px[1] / 2.0):
            out.append(coeffs)
    return out


def _off_border(c: np.ndarray, w: int, h: int) -> np.ndarray:
    """Points (N, 2) of an OpenCV contour ``c`` that are not on the border of a ``w`` x ``h`` image."""
    pts = c.reshape(-1, 2).astype(np.float64)
    return pts[(pts[:, 0] > 1) & (pts[:, 0] < w - 2) & (pts[:, 1] > 1) & (pts[:, 1] < h - 2)]


def _area_range(work: WorkImage, recipe: Recipe) -> tuple[float, float]:
    """Contour areas (px^2 of the working copy) the recipe allows for the outer or the inner border."""
    f = 1.0 / work.coarse_factor
    # the inner border of an outer-border range is smaller by the radius ratio squared
    return recipe.min_contour_area_px2 * f * f * recipe.radius_ratio ** 2, recipe.max_contour_area_px2 * f * f


def _threshold(img: np.ndarray) -> tuple[np.ndarray, tuple]:
    """Otsu's dark pixels of ``img`` (255) and their contours."""
    _, binary = cv2.threshold(img, 0, 255, cv2.THRESH_BINARY_INV + cv2.THRESH_OTSU)
    return binary, cv2.findContours(binary, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)[0]


def contour_candidates(work: WorkImage, recipe: Recipe) -> list[Ellipse]:
    """Ellipses of proper dark contours (else of trimmed ones and arcs, :func:`merged_candidates`),
    full-resolution px, each of a shape the recipe allows for the outer or the inner border (empty
    when none)."""
    f = 1.0 / work.coarse_factor
    small = work.coarse
    h, w = small.shape
    lo, hi = _area_range(work, recipe)
    for sigma in BLUR_SIGMAS:
        binary, contours = _threshold(small if sigma == 0 else cv2.GaussianBlur(small, (0, 0), sigma))
        found = []
        for c in contours:
            if len(c) < 20:
                continue
            area = cv2.contourArea(c)
            if not lo <= area <= hi:
                continue
            pts = _off_border(c, w, h)
            coeffs = fit_direct(pts)
            e = None if coeffs is None else ellipse_from_conic(coeffs)
            if e is None:
                continue
            if goodness(coeffs, pts) / f > recipe.max_goodness:
                continue
            if border_shape_reason(e.scaled(1.0 / f), recipe) or not _centred_inside(e, w, h):
                continue  # not the framed core's border (a shelf's face, a neighbour): not a proper contour
            found.append(e.scaled(1.0 / f))
        if found:
            return found
        if sigma == 0:
            first = (binary, contours)
    return merged_candidates(work, recipe, first)


def merged_candidates(work: WorkImage, recipe: Recipe, first: tuple | None = None) -> list[Ellipse]:
    """Ellipses of the trimmed fits and arcs of the dark contours (module docstring): the core's dark
    inside merged with an occluder or the background, full-resolution px, each of a shape the recipe
    allows for the outer or the inner border (empty when none).

    ``first`` is the unblurred round's threshold image and contours when already made. The detection
    also asks for these when the proper contours (:func:`contour_candidates`) were none of the core's:
    a neighbour's face may be a proper contour while the core's own merged with a post. They are
    made once per image and recipe (:meth:`vision.edges.WorkImage.cached`).
    """
    return list(work.cached(("merged", recipe), lambda: _merged(work, recipe, first)))


def _merged(work: WorkImage, recipe: Recipe, first: tuple | None) -> list[Ellipse]:
    """:func:`merged_candidates`, made."""
    f = 1.0 / work.coarse_factor
    h, w = work.coarse.shape
    lo, hi = _area_range(work, recipe)
    first_binary, unopened = _threshold(work.coarse) if first is None else first
    hole_semi_minor = recipe.min_major_axis_px * recipe.radius_ratio * recipe.min_aspect_ratio / 2.0 * f
    r = max(1, int(OPEN_SHARE * hole_semi_minor))
    opened, _ = cv2.findContours(disc_opening(first_binary, r), cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    # the unopened contours (the first round's) keep the sharp corners where an occluder's straight
    # edge meets the core's (an occluder wider than the disc stays merged, and the opening rounds
    # those corners off)
    found = []
    for c, trim in [(c, True) for c in opened] + [(c, False) for c in unopened]:
        if len(c) < MIN_TRIM_POINTS or cv2.contourArea(c) < lo:
            continue
        pts = _off_border(c, w, h)
        if len(pts) < MIN_TRIM_POINTS:
            continue
        trimmed = trimmed_fit(pts) if trim else None
        for coeffs in ([trimmed] if trimmed is not None else []) + arc_fits(pts, pairs=trim):
            e = ellipse_from_conic(coeffs)
            if e is None or not lo <= np.pi * e.axes_px[0] * e.axes_px[1] / 4.0 <= hi:
                continue
            if not _centred_inside(e, w, h):
                continue
            e = e.scaled(1.0 / f)
            if not border_shape_reason(e, recipe) and not any(_same(e, g, recipe.radius_ratio) for g in found):
                found.append(e)
    return found


def _centred_inside(e: Ellipse, w: int, h: int) -> bool:
    """Whether the centre of ``e`` lies in a ``w`` x ``h`` image (the framing puts the core's centre in
    view, its border at most partly out of it)."""
    return 0.0 <= e.center_px[0] <= w - 1 and 0.0 <= e.center_px[1] <= h - 1


def _same(a: Ellipse, b: Ellipse, ratio: float) -> bool:
    """Whether two candidates differ in centre and semi-axes by less than :data:`SAME_SHARE` of the
    annulus width (:meth:`vision.ellipse.Ellipse.annulus_px`): they refine to the same border."""
    return ellipse_change(a, b) < SAME_SHARE * min(a.annulus_px(ratio), b.annulus_px(ratio))
