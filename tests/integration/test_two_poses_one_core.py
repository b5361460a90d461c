"""Two candidates of one envelope core with two poses: the one whose axis the far rim refuses goes."""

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
