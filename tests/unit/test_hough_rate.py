"""The Hough vote threshold: a border seen on part of its perimeter only."""

import numpy as np

from vision.hough import MIN_VOTE_RATE, MIN_VOTE_RATE_FAINT, hough_search


def _arc(share, rng):
    """Points (1 px apart) and tangents of an ellipse (a 60, b 50 px) on about ``share`` of its
    perimeter, spread all round (as a border broken by the lit tube wall and noise)."""
    t = np.linspace(0, 2 * np.pi, 346, endpoint=False)  # ~1 px apart
    t = t[rng.random(t.size) < share]
    pts = np.column_stack([200 + 60 * np.cos(t), 150 + 50 * np.sin(t)])
    tangent = np.arctan2(50 * np.cos(t), -60 * np.sin(t))
    return pts, (tangent + np.pi / 2) % np.pi - np.pi / 2


def test_a_border_on_a_third_of_its_perimeter_needs_the_faint_threshold():
    assert MIN_VOTE_RATE_FAINT < MIN_VOTE_RATE
    pts, tan = _arc(0.38, np.random.default_rng(3))
    args = (pts, tan, (40.0, 80.0), (0.7, 1.0))
    assert hough_search(*args, np.random.default_rng(0)) is None
    found = hough_search(*args, np.random.default_rng(0), min_rate=MIN_VOTE_RATE_FAINT)
    assert found is not None
    e, rate, _ = found
    assert MIN_VOTE_RATE_FAINT <= rate < MIN_VOTE_RATE
    assert np.allclose(e.center_px, (200, 150), atol=1.5) and np.allclose(e.axes_px, (120, 100), atol=3.0)
