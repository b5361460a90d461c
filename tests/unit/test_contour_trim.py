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
