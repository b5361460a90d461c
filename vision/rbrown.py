"""The reel paper's RBrown method: ellipses from single solid edge fragments.

Each fragment of the shared edge map gets two fits, the Bookstein-constrained linear least squares
and the geometric Gauss-Newton fit started from the trace-constrained linear fit; each fit must
pass the goodness check and the recipe's ranges (as the outer border or as the inner one).
Candidates whose centre or aspect ratio is far from the others' median are outliers. What remains
is ordered by the reel type's preference, the larger ellipse first (paper, tags) or the smaller
(outer envelope), near-duplicates merged.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from vision.edges import WorkImage
from vision.ellipse import Ellipse, ellipse_from_conic
from vision.fits import fit_bookstein, fit_geometric, fit_trace, goodness
from vision.gating import border_shape_reason
from vision.recipes import Recipe

MAX_GOODNESS_PX = 0.8      # mean fragment-to-fit distance, px of the working copy
OUTLIER_CENTRE = 0.25      # of the median major axis
OUTLIER_ASPECT = 0.08
MAX_FRAGMENTS = 60         # the longest ones
DUPLICATE = 0.02           # relative difference of centre and axes below which two candidates merge


def fragment_fits(frag: np.ndarray, plausible=lambda e: True) -> list[tuple[Ellipse, float]]:
    """The two fits of one fragment (those that are ellipses) with their goodness, px.

    The geometric fit is only run from a trace-constrained start that is ``plausible`` (it costs
    the most, and a start far off the recipe does not end inside it).
    """
    out = []
    c = fit_bookstein(frag)
    e = None if c is None else ellipse_from_conic(c)
    if e is not None:
        out.append((e, goodness(e, frag)))
    c = fit_trace(frag)
    e = None if c is None else ellipse_from_conic(c)
    if e is not None and plausible(e):
        g = fit_geometric(frag, e, iterations=10)
        if g is not None:
            out.append((g[0], g[1]))
    return out


def remove_outliers(cands: list[tuple[Ellipse, float]]) -> list[tuple[Ellipse, float]]:
    """Drop candidates whose centre or aspect ratio is far from the median of all."""
    if len(cands) < 3:
        return cands
    centres = np.array([e.center_px for e, _ in cands])
    aspects = np.array([e.aspect for e, _ in cands])
    major = float(np.median([e.axes_px[0] for e, _ in cands]))
    dc = np.linalg.norm(centres - np.median(centres, axis=0), axis=1)
    keep = (dc <= OUTLIER_CENTRE * major) & (np.abs(aspects - np.median(aspects)) <= OUTLIER_ASPECT)
    return [c for c, k in zip(cands, keep) if k]


def merge_duplicates(cands: list[tuple[Ellipse, float]]) -> list[tuple[Ellipse, float]]:
    """Keep the best-fitting one of candidates that are the same ellipse within :data:`DUPLICATE`."""
    out: list[tuple[Ellipse, float]] = []
    for e, g in sorted(cands, key=lambda c: c[1]):
        size = e.axes_px[0]
        same = any(np.hypot(*(np.subtract(e.center_px, o.center_px))) <= DUPLICATE * size
                   and abs(e.axes_px[0] - o.axes_px[0]) <= DUPLICATE * size
                   and abs(e.axes_px[1] - o.axes_px[1]) <= DUPLICATE * size for o, _ in out)
        if not same:
            out.append((e, g))
    return out


def rbrown_candidates(work: WorkImage, recipe: Recipe) -> list[Ellipse]:
    """Candidate ellipses, full-resolution px, in the order of the reel type's preference."""
    f = work.scale
    loose = replace(recipe, min_major_axis_px=0.7 * recipe.min_major_axis_px,
                    max_major_axis_px=1.4 * recipe.max_major_axis_px, min_aspect_ratio=0.8 * recipe.min_aspect_ratio)
    cands = []
    for frag in work.edges(recipe).fragments[:MAX_FRAGMENTS]:
        for e, g in fragment_fits(frag, lambda e: border_shape_reason(e.scaled(1.0 / f), loose) is None):
            if g > MAX_GOODNESS_PX:
                continue
            full = e.scaled(1.0 / f)
            if border_shape_reason(full, recipe) is None:
                cands.append((full, g))
    cands = merge_duplicates(remove_outliers(cands))
    cands.sort(key=lambda c: c[0].axes_px[0], reverse=recipe.prefer == "larger")
    return [e for e, _ in cands]
