"""Strong cores whose inner partner refines off the inner border (on the lit tube wall): the pose from the
outer border alone, or not found."""

import pytest

import vision.detect as detect
from vision.recipes import builtin_recipe
from test_more_passes import _bench_outcome  # the benchmark's rendered views

pytestmark = pytest.mark.integration


# benchmark (kind, set, view): a tag core seen nearly frontally in bright light (13/151), a dark blurred tag core
# (14/100), a paper core (7/171): the outer border refines, its inner partner partly on the lit tube wall's far
# edge (on 13/151 3.3 px RMS off the inner border), and the two borders' fit does not hold (RMS 1.6 to 2.2 px);
# main before the fallback refused them ("the borders do not fit one circle pose")
@pytest.mark.parametrize("kind, seed, index", [("tags", 13, 151), ("tags", 14, 100), ("paper", 7, 171)])
def test_an_outer_border_whose_inner_partner_does_not_fit_it_gives_the_pose_alone(kind, seed, index, monkeypatch):
    fits = []
    fit_concentric = detect.fit_concentric

    def spy(borders, *args, **kwargs):
        fit = fit_concentric(borders, *args, **kwargs)
        fits.append((len(borders), kwargs, fit))
        return fit

    monkeypatch.setattr(detect, "fit_concentric", spy)
    det, outcome = _bench_outcome(index, seed, kind)
    assert det.found, det.reason
    assert outcome == "success"
    assert det.border == "outer"
    # the two borders' fit did not hold, and the outer border's own did
    limit = builtin_recipe(kind).max_residual_px
    both_failed = [i for i, (n, kw, f) in enumerate(fits) if n == 2 and not kw and (f is None or f.rms_px > limit)]
    assert any(i + 1 < len(fits) and fits[i + 1][0] == 1 for i in both_failed)
