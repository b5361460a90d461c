"""Envelope cores partly out of frame: their borders' edge support counts over the part in the image."""

import pytest

from test_more_passes import _bench_outcome  # the benchmark's rendered views

pytestmark = pytest.mark.integration


# benchmark (set, view): 11/134 and 17/74 show 57-65 % of the inner border's normals in the image, 16/2 78 % of
# the faint outer one's; main before the seen support refused them (edge support 40-41 % below 45 %, or only
# one core border refining: the outer one's 24 % below the partner's 30 %)
@pytest.mark.parametrize("seed, index", [(11, 134), (17, 74), (16, 2)])
def test_a_core_partly_out_of_frame_is_found_right(seed, index):
    det, outcome = _bench_outcome(index, seed, "envelope")
    assert det.found, det.reason
    assert outcome == "success"
