"""Paper cores whose winding band one dark occluder covers beside the core (a post, a strap or its shadow
over the winding alone): told by the winding clear of it, while envelope film is still refused."""

import pytest

from vision.detect import detect_core
from vision.recipes import builtin_recipe

from test_more_passes import MODEL, _bench_outcome, _bench_view  # the benchmark's rendered views

pytestmark = pytest.mark.integration


# benchmark (set, view): a post or a strap's shadow over a quarter of the winding band, clear of the annulus;
# main before the occluder was left out refused them (the winding's brightness ratio 0.30, 0.92)
@pytest.mark.parametrize("seed, index", [(14, 288), (19, 276)])
def test_a_paper_core_whose_winding_one_occluder_covers_is_found_right(seed, index):
    det, outcome = _bench_outcome(index, seed, "paper")
    assert det.found, det.reason
    assert outcome == "success"


def test_an_envelope_film_with_dark_sectors_is_not_a_paper_reel():
    # benchmark set 2026, view 245: the film's streaks leave dark sectors at the annulus's brightness; left
    # out as the face-band test leaves them out, the rest measures 1.69 (a paper winding's), but its highlights
    # are no even winding, so the paper recipe still refuses it
    image, _, hint = _bench_view(245, 2026, "envelope")
    assert not detect_core(image, builtin_recipe("paper"), MODEL, hint).found
