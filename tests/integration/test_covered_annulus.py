"""A core with a dark post lying along its annulus is found, and found right (envelope and tags)."""

import numpy as np
import pytest

from vision.detect import detect_core
from vision.recipes import builtin_recipe

from test_more_passes import MODEL, _bench_view  # the benchmark's rendered views

pytestmark = pytest.mark.integration


@pytest.mark.parametrize("seed, index, kind", [
    (12, 149, "envelope"),  # a dark post lies along a sixth of the annulus and crosses the winding at its ends
    (12, 178, "tags"),      # a dark view: a post at 0.71 of the face's level across a third of the annulus,
])                          # a brighter box over a fifth more
def test_a_core_whose_annulus_a_post_covers_is_found_right(seed, index, kind):
    image, truth, hint = _bench_view(index, seed, kind)
    det = detect_core(image, builtin_recipe(kind), MODEL, hint)
    assert det.found, det.reason
    est = det.reel2cam
    axis = np.rad2deg(np.arccos(np.clip(est.rotation[:, 2] @ truth.rotation[:, 2], -1.0, 1.0)))
    assert axis <= 1.0
    assert np.linalg.norm(est.translation - truth.translation) <= 0.005
