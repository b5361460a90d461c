"""A tag core partly out of frame whose hole's dark side shows only where its winding ring is out of frame."""

import pytest

from test_more_passes import _bench_outcome  # the benchmark's rendered views

pytestmark = pytest.mark.integration


def test_a_tag_core_whose_winding_is_out_of_frame_beside_its_dark_hole_is_found_right():
    # benchmark set 20, view 37 (bright close-up, blurred, the core's centre near the image's corner): the lit tube
    # wall reaches deeper than the hole check's depth, the hole shows dark only beside the image's edge, where the
    # winding ring lies out of frame; main before took those angles for covered ("no dark hole, dark at 4 %")
    det, outcome = _bench_outcome(37, 20, "tags")
    assert det.found, det.reason
    assert outcome == "success"
