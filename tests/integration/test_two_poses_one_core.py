"""Two candidates of one envelope core with two poses: the one whose axis the far rim refuses goes; two
apart along the view are one core, within the axial tolerance of each other, else a doubt."""

import pytest

from bench.metrics import classify, pose_errors
from vision.detect import detect_core
from vision.recipes import builtin_recipe

from test_more_passes import MODEL, _bench_view  # the benchmark's rendered views

pytestmark = pytest.mark.integration


def test_the_candidate_off_the_far_rim_its_partner_found_is_refused():
    # benchmark set 17, view 101: one candidate's pose is 2.3 deg off (the far rim not found from it), the
    # other's is pinned by the far rim; main before the far-rim agreement saw "2 different cores"
    image, truth, hint = _bench_view(101, 17)
    det = detect_core(image, builtin_recipe("envelope"), MODEL, hint)
    assert det.found, det.reason
    assert classify(True, pose_errors(truth, det.reel2cam)) == "success"


def test_two_poses_of_one_core_apart_along_the_view_give_the_better_pinned_one():
    # benchmark set 18, view 47: two candidates' poses 3.0 mm apart along the view, 0.16 mm across (a
    # 3 mm ball made them "2 different cores"); their residuals tie (0.885 px), the smaller axis spread's
    # pose is 2.1 mm off along the view, the other's 5.1 mm
    image, truth, hint = _bench_view(47, 18)
    det = detect_core(image, builtin_recipe("envelope"), MODEL, hint)
    assert det.found, det.reason
    assert classify(True, pose_errors(truth, det.reel2cam)) == "success"


def test_two_poses_of_one_core_farther_apart_along_the_view_than_its_tolerance_are_a_doubt():
    # benchmark set 2026, view 35: two candidates' poses 5.3 mm apart along the view: they cannot both be
    # within the 5 mm axial tolerance, and nothing tells which one is
    image, truth, hint = _bench_view(35)
    det = detect_core(image, builtin_recipe("envelope"), MODEL, hint)
    assert not det.found and "apart along the view" in det.reason
