"""A faint outer border shown on a short arc only is gated on the recipe's ranges as the pose puts it in the
image, not by its own loose ellipse."""

import pytest

from vision.gating import shape_reason
from vision.recipes import builtin_recipe

from test_more_passes import _bench_outcome  # the benchmark's rendered views

pytestmark = pytest.mark.integration


@pytest.mark.parametrize("seed, index", [(13, 131), (15, 281)])
def test_a_faint_border_on_a_short_arc_is_gated_where_the_pose_puts_it(seed, index):
    # set 13, view 131: the core partly out of frame; set 15, view 281: a dark view. The faint outer
    # border's refined ellipse, through its points on a short arc, is far shorter than the border (241 px
    # against 371 px, 128 px against 394 px), below the recipe's 300 px; the two borders' fit is right
    det, outcome = _bench_outcome(index, seed, "envelope")
    assert det.found, det.reason
    assert outcome == "success"
    assert det.border == "outer"
    assert shape_reason(det.ellipse, builtin_recipe("envelope")) is not None  # its own ellipse: out of range

