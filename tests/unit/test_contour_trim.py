"""The contour method's trimmed fit: a core's dark inside merged with an occluder."""

import numpy as np

from vision.contour import trimmed_fit
from vision.ellipse import ellipse_from_conic


def test_trimmed_fit_drops_the_pieces_of_a_merged_occluder():
    rng = np.random.default_rng(11)
    t = np.linspace(0.0, 2 * np.pi, 400, endpoint=False)
    hole = np.column_stack([200 + 60 * np.cos(t), 150 + 45 * np.sin(t)])
    # a strap merged with the hole: a quarter of the contour runs straight out and back
    strap = np.column_stack([np.linspace(260, 330, 60), np.linspace(150, 220, 60)])
    pts = np.vstack([hole[:50], strap, strap[::-1] + [4.0, -4.0], hole[50:]]) + rng.normal(0, 0.2, (520, 2))
    e = ellipse_from_conic(trimmed_fit(pts))
    assert np.allclose(e.center_px, (200, 150), atol=0.5)
    assert np.allclose(e.axes_px, (120, 90), atol=1.0)
    # a ragged contour (no piece on an ellipse within the tolerance) gives none
    assert trimmed_fit(hole + rng.normal(0, 4.0, hole.shape)) is None


def test_arc_fits_take_the_hole_arc_between_an_occluders_corners():
    from vision.contour import arc_fits
    rng = np.random.default_rng(5)
    # the hole cut by a post: 60 % of the ellipse, closed by the post's straight edge (two corners)
    t = np.linspace(0.3 * np.pi, 1.5 * np.pi, 400)  # contour points about 0.9 px apart
    arc = np.column_stack([300 + 90 * np.cos(t), 200 + 70 * np.sin(t)])
    edge = np.linspace(arc[-1], arc[0], 200)[1:-1]
    pts = np.vstack([arc, edge]) + rng.normal(0, 0.15, (598, 2))
    fits = arc_fits(pts)
    assert fits, "the hole's arc gives an ellipse"
    e = ellipse_from_conic(fits[0])
    assert np.allclose(e.center_px, (300, 200), atol=1.0)
    assert np.allclose(e.axes_px, (180, 140), atol=2.0)
    # a short arc (a fifth of its ellipse) is not enough to go by
    short = np.vstack([arc[:100], np.linspace(arc[99], arc[0], 80)[1:-1]])
    assert arc_fits(short) == []


def test_arc_fits_join_the_hole_arcs_on_both_sides_of_an_occluder():
    from vision.contour import arc_fits
    rng = np.random.default_rng(9)
    # a post across the middle of the hole: two arcs of a quarter each, joined by the post's edges
    left = np.linspace(0.6 * np.pi, 1.4 * np.pi, 180)
    right = np.linspace(-0.4 * np.pi, 0.4 * np.pi, 180)
    ell = lambda t: np.column_stack([300 + 90 * np.cos(t), 200 + 70 * np.sin(t)])  # noqa: E731
    a, b = ell(left), ell(right)
    pts = np.vstack([a, np.linspace(a[-1], b[0], 160)[1:-1], b, np.linspace(b[-1], a[0], 160)[1:-1]])
    pts = pts + rng.normal(0, 0.15, pts.shape)
    e = ellipse_from_conic(arc_fits(pts)[0])  # the pair: most points
    assert np.allclose(e.center_px, (300, 200), atol=0.5)
    assert np.allclose(e.axes_px, (180, 140), atol=4.0)  # the minor axis is least seen from the major ends
