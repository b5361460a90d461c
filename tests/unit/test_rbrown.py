"""RBrown's outlier removal: fits of one fragment group agree; strays go, split groups stay."""

from vision.ellipse import Ellipse
from vision.rbrown import remove_outliers


def _cand(u: float, v: float, major: float = 400.0, aspect: float = 0.9) -> tuple[Ellipse, float]:
    return Ellipse((u, v), (major, aspect * major), 0.0), 0.3


def test_a_stray_fit_is_an_outlier():
    core = [_cand(800.0, 600.0), _cand(803.0, 598.0), _cand(798.0, 603.0)]
    stray = _cand(1600.0, 200.0)
    kept = remove_outliers(core + [stray])
    assert kept == core


def test_a_fit_of_another_shape_is_an_outlier():
    core = [_cand(800.0, 600.0), _cand(803.0, 598.0), _cand(798.0, 603.0)]
    flat = _cand(801.0, 601.0, aspect=0.6)
    assert remove_outliers(core + [flat]) == core


def test_two_equally_supported_groups_both_stay():
    # the coordinate-wise median of two groups of two lies between them: nothing would be kept
    core = [_cand(846.0, 587.0), _cand(846.0, 588.0)]
    streak = [_cand(2198.0, 238.0, 830.0, 0.75), _cand(2278.0, 220.0, 930.0, 0.8)]
    assert remove_outliers(core + streak) == core + streak
