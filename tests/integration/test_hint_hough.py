"""The Hough's fallback on rendered envelope views: borders shaped by the axis hint, found by their centre."""

import numpy as np

from fakes.camera import true_camera_model
from tests.integration.test_more_passes import _bench_view
import vision.detect as detect
from vision.border import clear_of_wall, partner_ellipse
from vision.circle_pose import CirclePose
from vision.detect import detect_core, evaluate_candidate
from vision.edges import WorkImage
from vision import hint_hough
from vision.hint_hough import hinted_candidates
from vision.hough import hough_candidates
from vision.recipes import builtin_recipe
from vision.refine import ellipse_change

MODEL = true_camera_model()


def _axis_deg(est, truth):
    return np.rad2deg(np.arccos(np.clip(est.rotation[:, 2] @ truth.rotation[:, 2], -1.0, 1.0)))


def test_a_core_whose_borders_no_point_pair_gives_is_found_by_the_hint_shaped_vote():
    image, truth, hint = _bench_view(272)
    recipe = builtin_recipe("envelope")
    assert hough_candidates(WorkImage.of(image), recipe) == []  # the inner border shows on about half its perimeter
    det = detect_core(image, recipe, MODEL, hint)
    assert det.found and det.method == "hough", det.reason
    assert _axis_deg(det.reel2cam, truth) <= 1.0
    assert np.linalg.norm(det.reel2cam.translation - truth.translation) <= 0.005


def test_a_faint_border_pose_from_a_hint_shaped_candidate_needs_the_far_end_to_confirm_it(monkeypatch):
    # the candidate is within 2 px of the inner border, but its refinement settles 3 deg off
    # (the lit tube wall's edge taken for part of the border): not contradicted by the far end,
    # yet not confirmed by it either. (With the far rim's points found, they pin the pose within
    # 0.3 deg here: left out, this is a view whose far end is too dim for them. The inner border's
    # points beside the dim wall are left as refined, as before vision.wall_ramp: the ramp's points
    # leave the outer border's own axis 1.4 deg off the fit, which refuses the loose candidate too.)
    monkeypatch.setattr(detect, "far_rim_points", lambda *args: None)
    monkeypatch.setattr(detect, "inner_points_clear_of_wall", lambda image, camera, inner, pose:
                        inner.points_ideal[clear_of_wall(inner.points_ideal, camera.K, pose)])
    image, truth, hint = _bench_view(71)
    recipe = builtin_recipe("envelope")
    cand = hinted_candidates(WorkImage.of(image), recipe, MODEL, hint)[0]
    image_f = image.astype(np.float32)
    loose, _ = evaluate_candidate(cand, "hough", image_f, MODEL, recipe, hint, [], shaped=False)
    assert loose is not None and _axis_deg(loose.reel2cam, truth) > 2.0
    shaped, why = evaluate_candidate(cand, "hough", image_f, MODEL, recipe, hint, [], shaped=True)
    assert shaped is None and why


def test_the_vote_looks_inside_a_better_covered_circle_about_the_cores_centre():
    # a dark reel (set 8, view 47): about the core's centre the winding's outer edge, whole round the
    # reel, covers more of its circle than the dark hole's border does of its own; that circle's
    # ellipses are too large for the recipe, and no candidate came near the core before
    image, truth, hint = _bench_view(47, 8)
    recipe = builtin_recipe("envelope")
    inner = partner_ellipse(CirclePose(truth.translation, truth.rotation[:, 2]), recipe.core_outer_diameter / 2.0,
                            recipe.radius_ratio, MODEL)
    cands = hinted_candidates(WorkImage.of(image), recipe, MODEL, hint)[:detect.MAX_CANDIDATES]
    assert min(ellipse_change(c, inner) for c in cands) < 4.0


def test_a_core_no_circle_of_the_vote_covers_as_a_core_in_full_view_is_found_from_a_less_covered_one():
    # a dark view (set 16, view 221): the inner border's circle is covered on 0.296 of its perimeter,
    # and the one that is covered more (the winding's outer edge about the core's centre) gives no
    # ellipse of the recipe's shape; so nothing but the less covered circle gives a candidate
    image, truth, hint = _bench_view(221, 16)
    recipe = builtin_recipe("envelope")
    det = detect_core(image, recipe, MODEL, hint)
    assert det.found and det.method == "hough", det.reason
    assert _axis_deg(det.reel2cam, truth) <= 1.0
    assert np.linalg.norm(det.reel2cam.translation - truth.translation) <= 0.005


def test_less_covered_circles_stay_out_beside_a_candidate_covered_as_a_core_in_full_view(monkeypatch):
    # set 11, view 293: beside the inner border's circle the vote finds the tube's far rim inside it,
    # covered on 0.25; its candidates stay out (admitted, they give poses 3.6 mm from the border's along
    # the view, which vision.gating counts as one core's)
    image, truth, hint = _bench_view(293, 11)
    recipe = builtin_recipe("envelope")
    det = detect_core(image, recipe, MODEL, hint)
    assert det.found, det.reason
    assert np.linalg.norm(det.reel2cam.translation - truth.translation) <= 0.005
    in_full_view = hinted_candidates(WorkImage.of(image), recipe, MODEL, hint)
    monkeypatch.setattr(hint_hough, "MIN_COVERAGE", hint_hough.MIN_COVERAGE_HIDDEN)
    assert len(hinted_candidates(WorkImage.of(image), recipe, MODEL, hint)) > len(in_full_view)
