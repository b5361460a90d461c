"""An envelope core seen nearly frontally: the far rim, searched clear of the front border, pins the axis."""

import numpy as np

import vision.detect as detect
from vision.recipes import builtin_recipe

from test_more_passes import MODEL, _bench_view


def _axis_deg(det, truth):
    return np.rad2deg(np.arccos(np.clip(det.reel2cam.rotation[:, 2] @ truth.rotation[:, 2], -1.0, 1.0)))


def test_the_far_rim_clear_of_the_front_border_pins_the_axis_the_two_borders_miss(monkeypatch):
    """Both borders fit a pose 1.1 deg off (their shapes, near-frontal, tell the axis loosely); the far rim's
    visible arc ends under the front inner border, and only the search clear of it finds the rim."""
    image, truth, hint = _bench_view(158, seed=11)
    recipe = builtin_recipe("envelope")
    det = detect.detect_core(image, recipe, MODEL, hint)
    assert det.found, det.reason
    assert _axis_deg(det, truth) <= 0.3
    assert np.linalg.norm(det.reel2cam.translation - truth.translation) <= 0.002
    whole_arc = detect.far_rim_points
    monkeypatch.setattr(detect, "far_rim_points", lambda *args: whole_arc(*args[:5]))  # never clear of the front
    fixed_point = detect._fixed_point  # and no further pass of a partly confirmed pose, which corrects it otherwise
    monkeypatch.setattr(detect, "_fixed_point", lambda first, *args, required=True, **kwargs:
                        fixed_point(first, *args, **kwargs) if required else (first, ""))
    without = detect.detect_core(image, recipe, MODEL, hint)
    assert without.found and _axis_deg(without, truth) > 1.0
