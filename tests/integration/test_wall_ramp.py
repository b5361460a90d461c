"""The inner border beside the dim tube wall is located at the face's step, not inside it."""

import numpy as np
import pytest

from bench import metrics
from vision.border import partner_ellipse, wall_slope
from vision.circle_pose import CirclePose, on_plane
from vision.detect import detect_core
from vision.recipes import builtin_recipe
from vision.refine import refine
from vision.wall_ramp import face_edge_beside_wall

from test_more_passes import MODEL, _bench_view  # the benchmark's rendered views

pytestmark = pytest.mark.integration

INNER_R = 0.077 / 2.0  # the envelope core's inner radius, m


def _radial_error_px(points_ideal, pose):
    """Signed distance (px, > 0 outside) of ideal-px points from the circle of ``pose``, on its plane."""
    on_face = on_plane(points_ideal, MODEL.K, pose) - pose.center
    return (np.linalg.norm(on_face, axis=1) - INNER_R) * MODEL.K[0, 0] / pose.center[2]


def test_the_inner_border_beside_the_dim_wall_is_found_at_its_step():
    # benchmark set 12, view 191: a far core (0.83 m) 7 deg off axis, the tube wall dim behind a third of the border
    image, truth, _ = _bench_view(191, 12)
    pose = CirclePose(truth.translation.copy(), truth.rotation[:, 2].copy())
    true_inner = partner_ellipse(pose, INNER_R, 1.0, MODEL)
    ref = refine(image.astype(np.float32), MODEL, true_inner, 3.0)
    slope = wall_slope(ref.points_ideal, MODEL.K, pose)
    beside = (slope >= 0.0) & (slope < 0.09)
    # the steepest step lies inside the border there (the wall's ramp), by about a px
    assert _radial_error_px(ref.points_ideal[beside], pose).mean() < -0.6
    # the step from the face onto the ramp lies at the border
    pts = face_edge_beside_wall(image.astype(np.float32), MODEL, ref.image, pose)
    assert len(pts) >= 0.8 * beside.sum()
    assert abs(_radial_error_px(pts, pose).mean()) < 0.3
    assert np.all((wall_slope(pts, MODEL.K, pose) > -0.01) & (wall_slope(pts, MODEL.K, pose) < 0.1))


def test_a_far_tilted_core_is_found_right():
    # main refused it: the inner border's points beside the wall tilted the two borders' fit 1.1 deg
    image, truth, hint = _bench_view(191, 12)
    det = detect_core(image, builtin_recipe("envelope"), MODEL, hint)
    assert det.found, det.reason
    assert metrics.classify(det.found, metrics.pose_errors(truth, det.reel2cam)) == "success"
