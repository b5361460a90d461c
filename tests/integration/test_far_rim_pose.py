"""An envelope core whose faint outer border's shape is off: the tube's far rim pins the axis."""

import numpy as np
import pytest

import vision.detect as detect
from vision.recipes import builtin_recipe

from test_more_passes import MODEL, _bench_view


@pytest.mark.parametrize("index", [74, 77])
def test_the_far_rim_gives_the_axis_the_outer_border_does_not(index, monkeypatch):
    image, truth, hint = _bench_view(index)
    recipe = builtin_recipe("envelope")
    det = detect.detect_core(image, recipe, MODEL, hint)
    assert det.found, det.reason
    axis = np.rad2deg(np.arccos(np.clip(det.reel2cam.rotation[:, 2] @ truth.rotation[:, 2], -1.0, 1.0)))
    assert axis <= 1.0
    assert np.linalg.norm(det.reel2cam.translation - truth.translation) <= 0.005
    monkeypatch.setattr(detect, "far_rim_points", lambda *args: None)  # the far end unseen: doubt
    without = detect.detect_core(image, recipe, MODEL, hint)
    assert not without.found
