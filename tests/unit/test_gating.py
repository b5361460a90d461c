"""Gating: recipe ranges, fit quality, pose uncertainty, axis against the hint, exactly one core."""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from motion.pose import frame_with_z
from vision.circle_pose import (CirclePose, ConcentricFit, PoseSpread, choose_by_hint, circle_poses, fit_concentric,
                                plane_basis, pose_spread)
from vision.detect import PRECISE_OUTER_SPREAD_RAD, _strong_fit_reason
from vision.ellipse import Ellipse, ellipse_from_conic
from vision.fits import fit_direct, fit_geometric
from vision.gating import (MIN_IN_IMAGE, Accepted, across_and_along, axis_reason, border_shape_reason, distinct_cores,
                           fit_reason, on_arcs, scatter_reason, seen_support, select_one, shape_reason, spread_reason)
from vision.recipes import builtin_recipe
from vision.refine import Refined

PAPER = builtin_recipe("paper")


def _accepted(x, z_axis=(0.0, 0.0, 1.0), border="outer", axis_spread=1e-3, depth=0.5):
    pose = frame_with_z(np.asarray(z_axis, float), np.array([x, 0.0, depth]))
    return Accepted("contour", border, Ellipse((0.0, 0.0), (500.0, 450.0), 0.0), pose,
                    PoseSpread(axis_spread, 1e-4, 1e-3))


def test_shape_ranges_of_the_recipe():
    assert shape_reason(Ellipse((1000, 700), (500, 450), 30), PAPER) is None
    assert "major axis" in shape_reason(Ellipse((1000, 700), (250, 240), 30), PAPER)
    assert "major axis" in shape_reason(Ellipse((1000, 700), (1200, 1000), 30), PAPER)
    assert "aspect" in shape_reason(Ellipse((1000, 700), (500, 300), 30), PAPER)


def test_a_candidate_may_fit_the_recipe_as_either_border():
    # the paper recipe's outer major axis runs from 300 px: an inner border of 290 px is an outer one of 320 px
    assert border_shape_reason(Ellipse((1000, 700), (290, 270), 30), PAPER) is None
    assert shape_reason(Ellipse((1000, 700), (290, 270), 30), PAPER) is not None
    # too small as either border, and a shelf's face (aspect 0.3) as either: the outer border's reason
    assert "major axis" in border_shape_reason(Ellipse((1000, 700), (250, 240), 30), PAPER)
    assert "aspect" in border_shape_reason(Ellipse((1000, 700), (900, 270), 0), PAPER)


def test_rotation_is_checked_only_when_set_and_the_ellipse_is_elongated():
    rec = dataclasses.replace(PAPER, rotation_deg=70.0, rotation_span_deg=15.0)
    assert shape_reason(Ellipse((1000, 700), (500, 450), 80), rec) is None
    assert "rotation" in shape_reason(Ellipse((1000, 700), (500, 450), 30), rec)
    assert shape_reason(Ellipse((1000, 700), (500, 495), 30), rec) is None  # near-circle: angle meaningless
    assert shape_reason(Ellipse((1000, 700), (500, 450), 178), dataclasses.replace(rec, rotation_deg=5.0)) is None


def test_fit_and_spread_limits():
    assert fit_reason(0.4, 0.9, PAPER) is None
    assert "residual" in fit_reason(PAPER.max_residual_px + 0.1, 0.9, PAPER)
    assert "support" in fit_reason(0.4, PAPER.min_support - 0.1, PAPER)
    # a shortfall lets the support lie that much below the recipe's limit, no further
    assert fit_reason(0.4, PAPER.min_support - 0.04, PAPER, 0.05) is None
    assert "support 44% below 45%" in fit_reason(0.4, PAPER.min_support - 0.06, PAPER, 0.05)
    assert spread_reason(PoseSpread(np.deg2rad(0.1), 1e-4, 5e-4), PAPER) is None
    assert "axis" in spread_reason(PoseSpread(np.deg2rad(PAPER.max_axis_spread_deg * 2), 1e-4, 5e-4), PAPER)
    assert "distance" in spread_reason(PoseSpread(0.0, 1e-4, PAPER.max_axial_spread_m * 2), PAPER)
    assert spread_reason(None, PAPER) is not None


def test_a_pose_whose_reel_type_only_the_streaks_tell_needs_a_tighter_axis():
    envelope = builtin_recipe("envelope")
    loose = PoseSpread(np.deg2rad(0.4), 1e-4, 5e-4)  # within the recipe's limit, over a third of a degree
    assert spread_reason(loose, envelope) is None
    assert "streaks" in spread_reason(loose, envelope, streaky=True)
    assert spread_reason(PoseSpread(np.deg2rad(0.3), 1e-4, 5e-4), envelope, streaky=True) is None


def test_edge_support_counts_over_the_part_of_the_border_in_the_image():
    shape = (1544, 2064)  # h, w
    envelope = builtin_recipe("envelope")
    assert seen_support(Ellipse((1000, 700), (800, 720), 0), 0.4, shape) == 0.4  # all of it in the image
    # the centre 0.25 semi-major axes inside the right edge: 58 % of the normals (evenly spaced in angle) in it
    cut = Ellipse((2063 - 100, 700), (800, 720), 0)
    share = np.arccos(-0.25) / np.pi
    assert share > MIN_IN_IMAGE
    assert seen_support(cut, 0.3, shape) == pytest.approx(0.3 / share, abs=0.01)
    assert fit_reason(0.2, 0.3, envelope) and fit_reason(0.2, seen_support(cut, 0.3, shape), envelope) is None
    assert seen_support(cut, 0.59, shape) == 1.0
    # less than half of it in the image: the arc leaves the shape loose, the support counts over all of it
    assert seen_support(Ellipse((2063 + 100, 700), (800, 720), 0), 0.3, shape) == 0.3


def test_axis_against_the_hint():
    z = np.array([0.0, 0.0, 1.0])
    tol = np.deg2rad(PAPER.axis_tolerance_deg)
    near = np.array([np.sin(0.5 * tol), 0.0, np.cos(0.5 * tol)])
    far = np.array([np.sin(1.5 * tol), 0.0, np.cos(1.5 * tol)])
    assert axis_reason(z, near, PAPER) is None
    assert "hint" in axis_reason(z, far, PAPER)
    assert axis_reason(z, None, PAPER) is None


def test_exactly_one_core():
    one, twin, other = _accepted(0.0), _accepted(0.001, axis_spread=5e-4), _accepted(0.05)
    assert len(distinct_cores([one, twin])) == 1
    best, why = select_one([one, twin])
    assert best is twin and why is None
    best, why = select_one([one, other])
    assert best is None and "2 different cores" in why
    best, why = select_one([])
    assert best is None and why
    tilted = _accepted(0.0, z_axis=(np.sin(0.1), 0.0, np.cos(0.1)))
    assert len(distinct_cores([one, tilted])) == 2


def test_distance_across_and_along_the_view():
    # the camera at the origin, the midpoint's ray close to z: 3 mm across, 4 mm along
    a = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.5]))
    b = pin.SE3(np.eye(3), np.array([0.003, 0.0, 0.504]))
    across, along = across_and_along(a, b)
    assert across == pytest.approx(0.003, abs=2e-5) and along == pytest.approx(0.004, abs=2e-5)
    assert across_and_along(b, a) == pytest.approx((across, along))


def test_one_core_apart_along_the_view():
    # one core's poses differ mostly along the view (the ellipse's size): 4 mm along is one core, which
    # a 3 mm ball made two (benchmark envelope 18/47); 4 mm across is two; 6 mm along is a doubt
    near = _accepted(0.0)
    assert len(distinct_cores([near, _accepted(0.0, depth=0.504)])) == 1
    assert len(distinct_cores([near, _accepted(0.004)])) == 2
    best, why = select_one([near, _accepted(0.0, depth=0.506)])
    assert best is None and "6.0 mm apart along the view" in why


def test_the_member_the_view_pins_best():
    # the member listed first is not the pick; the smaller axis spread is
    loose = _accepted(0.0, axis_spread=np.deg2rad(0.4))
    pinned = _accepted(0.0, axis_spread=np.deg2rad(0.1), depth=0.503)
    best, why = select_one([loose, pinned])
    assert best is pinned and why is None


def test_a_confirmed_member_goes_before_a_provisional_one():
    # a provisional pose (the far end confirmed it only in part) is picked only where no confirmed one is,
    # however small its spread
    provisional = dataclasses.replace(_accepted(0.0, axis_spread=np.deg2rad(0.05)), provisional=True)
    confirmed = _accepted(0.0, axis_spread=np.deg2rad(0.3), depth=0.502)
    assert select_one([provisional, confirmed])[0] is confirmed
    assert select_one([provisional])[0] is provisional


def test_a_border_taken_for_the_other_is_a_different_core():
    # the same ellipse as the inner border instead of the outer one: ~10% farther, a second group
    outer = _accepted(0.0)
    inner_taken = Accepted("rbrown", "outer", outer.ellipse,
                           pin.SE3(outer.reel2cam.rotation, outer.reel2cam.translation / (77 / 85)), outer.spread)
    best, why = select_one([outer, inner_taken])
    assert best is None and "different cores" in why


def test_points_on_arcs_and_scattered_ones():
    t = np.deg2rad(np.r_[np.arange(0.0, 120.0, 1.0), [200.0, 260.0, 300.0]])  # an arc and three strays
    pts = np.column_stack([500 + 300 * np.cos(t), 400 + 250 * np.sin(t)])
    arcs = on_arcs(pts, np.array([500.0, 400.0]))
    assert arcs[:120].all() and not arcs[120:].any()


def test_a_pose_that_moves_far_past_its_spread_without_the_scattered_points_is_refused():
    spread = PoseSpread(np.deg2rad(0.05), 1e-4, 1e-4)
    assert scatter_reason(0.0, spread) is None
    assert scatter_reason(np.deg2rad(0.4), spread) is None  # 8 times the spread
    assert "scattered" in scatter_reason(np.deg2rad(0.6), spread)  # 12 times
    assert "scattered" in scatter_reason(None, spread)


def _circle_px(pose, radius, t):
    x, y = plane_basis(pose.normal)
    P = pose.center + radius * (np.outer(np.cos(t), x) + np.outer(np.sin(t), y))
    uv = P @ K_TEST.T
    return uv[:, :2] / uv[:, 2:]


K_TEST = np.array([[3486.0, 0.0, 1032.0], [0.0, 3486.0, 772.0], [0.0, 0.0, 1.0]])


def test_a_fit_pinned_by_stray_points_or_tilted_off_the_outer_border_is_doubted():
    rng = np.random.default_rng(5)
    truth = CirclePose(np.array([0.01, -0.02, 0.5]), np.array([0.2, 0.1, 1.0]) / np.linalg.norm([0.2, 0.1, 1.0]))
    tilted = CirclePose(truth.center, np.array([0.25, 0.1, 1.0]) / np.linalg.norm([0.25, 0.1, 1.0]))  # 2.7 deg off
    r = 0.0425
    arc = _circle_px(truth, r, np.deg2rad(np.arange(-60.0, 60.0, 1.0))) + rng.normal(0, 0.15, (120, 2))
    full = _circle_px(truth, r, np.deg2rad(np.arange(0.0, 360.0, 1.0))) + rng.normal(0, 0.15, (360, 2))
    # a 120 deg arc and a few isolated points 4 % outside the border far round it (another edge): they pin the
    # fit 3 deg off with a spread of 0.16 deg, and it moves 18 times that without them
    strays = _circle_px(truth, r * 1.04, np.deg2rad(np.arange(150.0, 210.0, 10.0)))
    for pts, doubted in ((full, False), (np.vstack([arc, strays]), True)):
        fit = fit_concentric([(pts, r)], K_TEST, truth)
        why = _strong_fit_reason([(pts, r)], fit, K_TEST, None)
        assert (why is not None and "scattered" in why) == doubted, why
    fit = fit_concentric([(full, r)], K_TEST, truth)
    outer = _refined(full)
    assert _strong_fit_reason([(full, r)], fit, K_TEST, (outer, truth)) is None
    assert "outer border's own axis" in _strong_fit_reason([(full, r)], fit, K_TEST, (outer, tilted))


def _refined(pts):
    """A refined border of edge points ``pts`` (N, 2) ideal px: their geometric ellipse fit."""
    ellipse, rms = fit_geometric(pts, ellipse_from_conic(fit_direct(pts)))
    return Refined(ellipse, ellipse, rms, 1.0, 10.0, pts)


def _tilted(pose, deg):
    """``pose`` with its normal turned by ``deg`` about an axis across it."""
    x, _ = plane_basis(pose.normal)
    t = np.deg2rad(deg)
    return CirclePose(pose.center, np.cos(t) * pose.normal + np.sin(t) * x)


def test_a_precise_outer_border_may_lie_further_off_the_two_borders_fit_its_pose_is_on():
    rng = np.random.default_rng(11)
    truth = CirclePose(np.array([0.01, -0.02, 0.5]), np.array([0.2, 0.1, 1.0]) / np.linalg.norm([0.2, 0.1, 1.0]))
    r = 0.0425
    full = _circle_px(truth, r, np.deg2rad(np.arange(0.0, 360.0, 1.0))) + rng.normal(0, 0.15, (360, 2))
    short = _circle_px(truth, r, np.deg2rad(np.arange(-40.0, 40.0, 1.0))) + rng.normal(0, 0.5, (80, 2))
    for pts, precise in ((full, True), (short, False)):
        outer = _refined(pts)
        own, _, _ = choose_by_hint(circle_poses(outer.ideal, K_TEST, r), truth.normal)
        assert (pose_spread(outer.ideal, outer.cov, K_TEST, r, own).axis <= PRECISE_OUTER_SPREAD_RAD) == precise
        for deg, agrees in ((1.0, True), (1.5, precise), (2.5, False)):  # the two borders' fit tilted off it
            fit = ConcentricFit(_tilted(own, deg), 0.2, PoseSpread(np.deg2rad(0.2), 1e-4, 1e-3))
            why = _strong_fit_reason([(pts, r)], fit, K_TEST, (outer, own))
            assert (why is None) == agrees, (precise, deg, why)
