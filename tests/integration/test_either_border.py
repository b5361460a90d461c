"""Envelope cores whose border the partners' edges cannot tell: as a last resort, each such candidate is
evaluated as the outer and as the inner border, and found only when exactly one passes."""

import numpy as np
import pytest

import vision.detect as detect
from bench import metrics
from vision.detect import _either_border, detect_core
from vision.recipes import builtin_recipe

from test_more_passes import MODEL, _bench_view  # the benchmark's rendered views

pytestmark = pytest.mark.integration


# benchmark set 8, view 236 (bright, blurred): the Hough's and RBrown's candidates lie on the inner border,
# whose partners' edges are 0.05-0.06 (inner) and 0.19-0.20 (outer) of its own, too close to tell; main
# before the last resort refused them ("cannot tell which core border was found")
def test_a_core_the_partners_edges_cannot_tell_is_found_as_the_one_border_that_passes(monkeypatch):
    image, truth, hint = _bench_view(236, 8)
    recipe = builtin_recipe("envelope")
    undecided = []
    outcome = detect._either_border_outcome

    def spy(found, *args, **kwargs):
        undecided.extend(found)
        return outcome(found, *args, **kwargs)

    monkeypatch.setattr(detect, "_either_border_outcome", spy)
    det = detect_core(image, recipe, MODEL, hint)
    assert det.found, det.reason
    assert metrics.classify(True, metrics.pose_errors(truth, det.reel2cam)) == "success"
    assert undecided  # found by the last resort: no candidate's border was told by its partners' edges
    image_f = image.astype(np.float32)
    verdicts = [[detect._evaluate(u.candidate, u.method, image_f, MODEL, recipe, hint, None, u.window_px, u.confirm,
                                  u.outside_in, [] if u.settle else None, border_as=b)[0] is not None
                 for b in ("outer", "inner")] for u in undecided]
    assert [True, False] not in verdicts  # as the outer border every one is refused ...
    assert [False, True] in verdicts      # ... and as the inner one some pass

    monkeypatch.setattr(detect, "_either_border_outcome", lambda *a, **k: (None, None))
    refused = detect_core(image, recipe, MODEL, hint)
    assert not refused.found and "cannot tell which core border was found" in refused.reason


def test_a_candidate_that_passes_as_either_border_is_refused(monkeypatch):
    """Both readings passing (the later checks cannot tell the border either) is doubt: not found."""
    image, truth, hint = _bench_view(236, 8)
    recipe = builtin_recipe("envelope")
    undecided = []
    outcome = detect._either_border_outcome
    monkeypatch.setattr(detect, "_either_border_outcome", lambda found, *a, **k: undecided.extend(found) or outcome(
        found, *a, **k))
    det = detect_core(image, recipe, MODEL, hint)
    assert det.found
    u = undecided[0]
    image_f = image.astype(np.float32)
    evaluate = detect._evaluate
    as_inner = evaluate(u.candidate, u.method, image_f, MODEL, recipe, hint, None, u.window_px, u.confirm,
                        u.outside_in, [] if u.settle else None, border_as="inner")[0]
    assert as_inner is not None and _either_border(u, image_f, MODEL, recipe, hint)[0] is not None
    # the outer reading made to pass as well
    monkeypatch.setattr(detect, "_evaluate", lambda *a, **k: (as_inner, "", None))
    accepted, why = _either_border(u, image_f, MODEL, recipe, hint)
    assert accepted is None and why == "it passes as either border"



def test_a_reading_a_further_pass_does_not_confirm_is_refused(monkeypatch):
    """Benchmark set 13, view 290 (found by a candidate whose border was told): an undecided Hough candidate
    passes as the inner border only, its far end confirming it, 7.5 mm off along the view; the further pass
    from where it puts the inner border gives a pose 5.3 mm from it, so it is refused."""
    image, truth, hint = _bench_view(290, 13)
    recipe = builtin_recipe("envelope")
    made, undecided = detect.Undecided, []
    monkeypatch.setattr(detect, "Undecided", lambda *a, **k: undecided.append(made(*a, **k)) or undecided[-1])
    assert detect_core(image, recipe, MODEL, hint).found  # by another candidate, before the last resort
    image_f = image.astype(np.float32)
    verdicts = [_either_border(u, image_f, MODEL, recipe, hint) for u in undecided]
    assert all(a is None for a, _ in verdicts)
    assert any("further pass disagree" in why for _, why in verdicts)
    monkeypatch.setattr(detect, "_fixed_point", lambda first, *a, **k: (first, ""))  # no further pass
    kept = [a for a in (_either_border(u, image_f, MODEL, recipe, hint)[0] for u in undecided) if a is not None]
    assert kept and metrics.classify(True, metrics.pose_errors(truth, kept[0].reel2cam)) == "inaccurate"
