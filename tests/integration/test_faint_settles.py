"""A faint outer border predicted several px off on one side is refined at the border all round, and
where settling it misleads, the single narrowed pass is kept."""

import numpy as np
import pytest

from bench import metrics
from vision.circle_pose import CirclePose, on_plane
from vision.detect import detect_core
from vision.ellipse import Ellipse
from vision.faint import refine_faint
from vision.recipes import builtin_recipe

from test_more_passes import MODEL, _bench_view  # the benchmark's rendered views

pytestmark = pytest.mark.integration

OUTER_R = 0.085 / 2.0  # the envelope core's outer radius, m


def test_a_partner_predicted_off_on_one_side_is_refined_at_the_border():
    # benchmark set 12, view 230: a far core (0.86 m) 11 deg off axis; the inner border's own pose
    # (its points beside the lit tube wall on the far edge) predicts the outer border 5.7 px inside
    # it on the side away from the camera's foot and 0.2 px on the other (the detector's partner)
    image, truth, _ = _bench_view(230, 12)
    pose = CirclePose(truth.translation.copy(), truth.rotation[:, 2].copy())
    predicted = Ellipse((1385.18, 598.06), (341.65, 329.83), 10.67)
    ref = refine_faint(image.astype(np.float32), MODEL, predicted, 6.2, settle=True)
    assert ref is not None
    on_face = on_plane(ref.points_ideal, MODEL.K, pose) - pose.center
    err = (np.linalg.norm(on_face, axis=1) - OUTER_R) * MODEL.K[0, 0] / pose.center[2]  # px, > 0 outside
    n = pose.normal
    away = pose.center @ n * n - pose.center  # in the face's plane, from the camera's foot to the centre
    away = -away / np.linalg.norm(away)
    angle = np.arctan2(on_face @ np.cross(n, away), on_face @ away)
    far, near = np.abs(angle) < np.pi / 4, np.abs(angle) > 3 * np.pi / 4
    # narrowed once, the far side stopped half way: -0.5 px there against +0.33 px on the near side
    assert abs(np.median(err[far]) - np.median(err[near])) < 0.25
    assert np.median(err[far]) > -0.1


def test_a_core_whose_settled_partner_is_refused_is_found_by_the_single_pass():
    # benchmark set 7, view 131: settled, the two borders' fit is within 0.3 deg of the truth, but the
    # outer border's own closed-form axis (its shape biased on the sides) 1.3 to 1.8 deg off it on
    # every pass (limit 1.2 deg); the partner refined by one narrowed pass passes, as before settling
    image, truth, hint = _bench_view(131, 7)
    det = detect_core(image, builtin_recipe("envelope"), MODEL, hint)
    assert det.found, det.reason
    assert metrics.classify(det.found, metrics.pose_errors(truth, det.reel2cam)) == "success"


def test_a_shaped_candidates_partner_is_not_settled():
    # benchmark set 11, view 263: a shaped candidate of the inner border (dark, blurred) settled its
    # partner to a pose 2.1 deg off, 2.1 deg from the outer border's candidate's: two cores, refused
    image, truth, hint = _bench_view(263, 11)
    det = detect_core(image, builtin_recipe("envelope"), MODEL, hint)
    assert det.found, det.reason
    assert metrics.classify(det.found, metrics.pose_errors(truth, det.reel2cam)) == "success"
