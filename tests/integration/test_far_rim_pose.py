"""An envelope core whose faint outer border's shape is off: the tube's far rim pins the axis."""

import numpy as np
import pytest

import vision.detect as detect
from vision.edges import WorkImage
from vision.recipes import builtin_recipe

from test_more_passes import MODEL, _bench_view


@pytest.mark.parametrize("index", [248, 266])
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


def test_the_far_rim_pins_the_pose_where_the_outer_border_does_not_fit_it(monkeypatch):
    """Both borders refine but the faint outer one's shape does not fit one pose with the inner's:
    the inner border and the far rim give the pose, and the outer border must lie at the core's
    radius on it."""
    image, truth, hint = _bench_view(173, seed=11)
    recipe = builtin_recipe("envelope")
    image_f = image.astype(np.float32)
    cand = detect.METHODS["hough"](WorkImage.of(image), recipe)[0]
    accepted, why = detect.evaluate_candidate(cand, "hough", image_f, MODEL, recipe, hint, [])
    assert accepted is not None, why
    axis = np.rad2deg(np.arccos(np.clip(accepted.reel2cam.rotation[:, 2] @ truth.rotation[:, 2], -1.0, 1.0)))
    assert axis <= 1.0
    assert np.linalg.norm(accepted.reel2cam.translation - truth.translation) <= 0.005
    monkeypatch.setattr(detect, "FAINT_RADIUS_REL", 1e-4)  # the outer border's radius held to 0.01 %
    assert "lies at a radius" in detect.evaluate_candidate(cand, "hough", image_f, MODEL, recipe, hint, [])[1]
    monkeypatch.undo()
    monkeypatch.setattr(detect, "far_rim_points", lambda *args: None)
    assert "do not fit one circle pose" in detect.evaluate_candidate(cand, "hough", image_f, MODEL, recipe, hint,
                                                                     [])[1]
