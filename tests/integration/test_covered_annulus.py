"""An envelope core with a dark post lying along its annulus is found, and found right."""

import numpy as np
import pytest

from vision.detect import detect_core
from vision.recipes import builtin_recipe

from test_more_passes import MODEL, _bench_view  # the benchmark's rendered views

pytestmark = pytest.mark.integration


def test_a_core_whose_annulus_a_post_covers_is_found_right():
    # benchmark set 12, view 149: a dark post lies along a sixth of the annulus and crosses the winding at its ends
    image, truth, hint = _bench_view(149, 12)
    det = detect_core(image, builtin_recipe("envelope"), MODEL, hint)
    assert det.found, det.reason
    est = det.reel2cam
    axis = np.rad2deg(np.arccos(np.clip(est.rotation[:, 2] @ truth.rotation[:, 2], -1.0, 1.0)))
    assert axis <= 1.0
    assert np.linalg.norm(est.translation - truth.translation) <= 0.005
