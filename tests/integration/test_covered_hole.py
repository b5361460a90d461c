"""Tag cores whose hole's deep side a dark post covers: told by the winding and a tight fit, or not found."""

import pytest

from test_more_passes import _bench_outcome  # the benchmark's rendered views

pytestmark = pytest.mark.integration


# benchmark (set, view): a dark post lies across the core over the hole's deep side; main before the covered
# hole's winding check refused them (no dark hole inside the inner border, dark at 0-1 % of the angles)
@pytest.mark.parametrize("seed, index", [(11, 88), (11, 256), (14, 85)])
def test_a_tag_core_whose_holes_deep_side_a_post_covers_is_found_right(seed, index):
    det, outcome = _bench_outcome(index, seed, "tags")
    assert det.found, det.reason
    assert outcome == "success"


def test_a_blurred_arc_under_a_post_is_not_taken_for_the_border():
    # benchmark set 8, view 172 (dark, blurred): a post over the hole's deep side, the outer border's fit 0.38 px
    # off a blurred arc puts the axis 1.9 deg off; without the residual limit the winding alone accepted it
    det, _ = _bench_outcome(172, 8, "tags")
    assert not det.found
