"""An envelope core whose faint outer border shows only on the film's bright streaks (a dark view):
refined with the sign of those steps when the dominant sign's refinement is refused."""

import pytest

from bench import metrics
from vision.detect import detect_core
from vision.recipes import builtin_recipe

from test_more_passes import MODEL, _bench_view  # the benchmark's rendered views

pytestmark = pytest.mark.integration


def test_a_dark_cores_outer_border_seen_on_the_films_streaks_is_found():
    # benchmark set 2026, view 182: dark, blurred, partly out of frame; the film 0.2 to 0.6 grey
    # levels/px darker than the face at most angles, its streaks 1 to 3.5 brighter; the dominant
    # sign's (darker outside) fit of the outer border kept 7 % of it
    image, truth, hint = _bench_view(182, 2026)
    det = detect_core(image, builtin_recipe("envelope"), MODEL, hint)
    assert det.found, det.reason
    assert det.border == "outer"
    assert metrics.classify(det.found, metrics.pose_errors(truth, det.reel2cam)) == "success"
