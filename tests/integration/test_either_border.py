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

