"""Faint cores whose pose, from weaker evidence, the tube's far end confirms only in part: found where a
further pass from the pose confirms it, and only where no confirmed pose is."""

import dataclasses

import pytest

from vision import detect
from vision.recipes import builtin_recipe

from test_more_passes import MODEL, _bench_outcome, _bench_view  # the benchmark's rendered views

pytestmark = pytest.mark.integration


def test_a_pose_the_far_end_confirms_in_part_is_found_when_a_further_pass_confirms_it(monkeypatch):
    # benchmark set 17, envelope view 236: the hint-shaped vote's candidates refine to accurate poses whose far end
    # shows on 16-23 % of where they put it (30 % wanted of weaker evidence); a further pass from each agrees
    det, outcome = _bench_outcome(236, 17, "envelope")
    assert det.found, det.reason
    assert outcome == "success"
    monkeypatch.setattr(detect, "FIXED_POINT_FAR_END_SHARE", detect.UNSETTLED_FAR_END_SHARE)  # main before this
    det = _bench_outcome(236, 17, "envelope")[0]
    assert not det.found and "axis 12.0 deg from the hint" in det.reason


def test_a_pose_the_far_end_confirms_in_part_whose_further_pass_is_refused_is_not_accepted(monkeypatch):
    # benchmark set 19, envelope view 62: a vote candidate's pose, 9.7 mm off along the view, is confirmed by the far
    # end on 24 % of it; the pass from where it puts the inner border is refused (its outer border's own axis off)
    det = _bench_outcome(62, 19, "envelope")[0]
    assert not det.found, det.reason
    monkeypatch.setattr(detect, "_fixed_point", lambda first, *args, **kwargs: (first, ""))  # no further pass
    assert _bench_outcome(62, 19, "envelope")[1] == "inaccurate"


def test_a_later_methods_confirmed_pose_goes_before_a_provisional_one():
    # benchmark set 2026, envelope view 17: Hough's candidates give provisional poses only; RBrown's is confirmed
    image, _, hint = _bench_view(17, 2026, "envelope")
    recipe = builtin_recipe("envelope")
    assert recipe.methods == ("hough", "rbrown")
    hough_only = detect.detect_core(image, dataclasses.replace(recipe, methods=("hough",)), MODEL, hint)
    assert hough_only.found and hough_only.method == "hough"  # the provisional pose, where nothing else is
    det = detect.detect_core(image, recipe, MODEL, hint)
    assert det.found and det.method == "rbrown"
