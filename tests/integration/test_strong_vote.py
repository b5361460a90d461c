"""The hint-shaped centre vote as the last proposal for strong borders (tag reels): cores hidden in large part."""

import numpy as np
import pytest

from fakes.camera import true_camera_model
from bench import metrics
from test_more_passes import _bench_outcome, _bench_view  # the benchmark's rendered views
import vision.detect as detect
from vision import hint_hough
from vision.detect import _grown, detect_core, evaluate_candidate
from vision.edges import WorkImage
from vision.hint_hough import hinted_candidates
from vision.recipes import builtin_recipe

pytestmark = pytest.mark.integration

MODEL = true_camera_model()


@pytest.mark.parametrize("seed, index", [(8, 274), (20, 22), (18, 52)])
def test_a_tag_core_no_earlier_method_proposes_is_found_by_the_hint_shaped_vote(seed, index, monkeypatch):
    # set 8, view 274 (bright): a contour's ellipse 9 deg off the hint, nothing else near the core; set 20,
    # view 22 (blurred): posts over much of the borders, every earlier candidate off the core; set 18, view
    # 52 (bright, out of frame): the outer border shows only on its arc beside the lit tube wall, whose test
    # (for the faint inner border's points) would leave none of it to the vote's circle fit
    det, outcome = _bench_outcome(index, seed, "tags")
    assert det.found and det.method == "hough", det.reason
    assert outcome == "success"
    monkeypatch.setattr(detect, "hinted_candidates", lambda *args: [])
    assert not _bench_outcome(index, seed, "tags")[0].found


def _vote_as_for_faint_borders(monkeypatch, max_points: int, voters: int):
    """The strong borders' vote made on ``max_points`` edge points, ``voters`` of them voting, and its
    circles fitted to their points clear of the lit tube wall only, as the faint borders' are: a vote
    that gives starts off the core's border."""
    monkeypatch.setattr(hint_hough, "MAX_POINTS_STRONG", max_points)
    monkeypatch.setattr(hint_hough, "VOTERS_STRONG", voters)
    clear_circle = hint_hough._clear_circle
    monkeypatch.setattr(hint_hough, "_clear_circle", lambda *args: clear_circle(*args[:-1], True))


def test_a_strong_border_pose_from_the_vote_needs_the_far_end_to_confirm_it(monkeypatch):
    # set 15, view 241 (dark, a post over the core), the vote made as for faint borders: its first candidate
    # passes every other check 1.0 deg off the axis (0.8 mm across, 3.0 mm along the view); the far end
    # confirms that pose on 21 % of its rim
    _vote_as_for_faint_borders(monkeypatch, hint_hough.MAX_POINTS, hint_hough.VOTERS)
    image, truth, hint = _bench_view(241, 15, "tags")
    recipe = builtin_recipe("tags")
    cand = hinted_candidates(WorkImage.of(image), recipe, MODEL, hint)[0]
    image_f = image.astype(np.float32)
    loose, _ = evaluate_candidate(cand, "hough", image_f, MODEL, recipe, hint, [], shaped=False)
    assert loose is not None
    assert metrics.classify(True, metrics.pose_errors(truth, loose.reel2cam)) == "inaccurate"
    shaped, why = evaluate_candidate(cand, "hough", image_f, MODEL, recipe, hint, [], shaped=True)
    assert shaped is None and "far end" in why


def test_the_votes_candidates_are_not_grown_to_the_outermost_border(monkeypatch):
    # set 17, view 289 (dark, out of frame), the vote made as for faint borders on 1500 points: its two
    # candidates reach no core, and the outermost strong border outside one of them gives a pose 23 mm off
    # along the view, 1.9 deg off the axis, its far end agreeing
    _vote_as_for_faint_borders(monkeypatch, 1500, 750)
    image, truth, hint = _bench_view(289, 17, "tags")
    recipe = builtin_recipe("tags")
    image_f = image.astype(np.float32)
    cands = hinted_candidates(WorkImage.of(image), recipe, MODEL, hint)[:detect.MAX_CANDIDATES]
    assert all(evaluate_candidate(c, "hough", image_f, MODEL, recipe, hint, [], shaped=True)[0] is None for c in cands)
    grown = [evaluate_candidate(g, "hough", image_f, MODEL, recipe, hint, [], shaped=True, grown=True)[0]
             for g in _grown(cands, image_f, recipe, list(cands))]
    assert any(a is not None and metrics.classify(True, metrics.pose_errors(truth, a.reel2cam)) != "success"
               for a in grown)
    det = detect_core(image, recipe, MODEL, hint)
    assert not det.found or metrics.classify(True, metrics.pose_errors(truth, det.reel2cam)) == "success"
