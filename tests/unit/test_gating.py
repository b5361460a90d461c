"""Gating: recipe ranges, fit quality, pose uncertainty, axis against the hint, exactly one core."""

import dataclasses

import numpy as np
import pinocchio as pin

from motion.pose import frame_with_z
from vision.circle_pose import PoseSpread
from vision.ellipse import Ellipse
from vision.gating import (Accepted, axis_reason, border_shape_reason, distinct_cores, fit_reason, select_one,
                           shape_reason, spread_reason)
from vision.recipes import builtin_recipe

PAPER = builtin_recipe("paper")


def _accepted(x, z_axis=(0.0, 0.0, 1.0), border="outer", residual=0.3):
    pose = frame_with_z(np.asarray(z_axis, float), np.array([x, 0.0, 0.5]))
    return Accepted("contour", border, Ellipse((0.0, 0.0), (500.0, 450.0), 0.0), pose, residual, 0.9)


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
    assert spread_reason(PoseSpread(np.deg2rad(0.1), 1e-4, 5e-4), PAPER) is None
    assert "axis" in spread_reason(PoseSpread(np.deg2rad(PAPER.max_axis_spread_deg * 2), 1e-4, 5e-4), PAPER)
    assert "distance" in spread_reason(PoseSpread(0.0, 1e-4, PAPER.max_axial_spread_m * 2), PAPER)
    assert spread_reason(None, PAPER) is not None


def test_axis_against_the_hint():
    z = np.array([0.0, 0.0, 1.0])
    tol = np.deg2rad(PAPER.axis_tolerance_deg)
    near = np.array([np.sin(0.5 * tol), 0.0, np.cos(0.5 * tol)])
    far = np.array([np.sin(1.5 * tol), 0.0, np.cos(1.5 * tol)])
    assert axis_reason(z, near, PAPER) is None
    assert "hint" in axis_reason(z, far, PAPER)
    assert axis_reason(z, None, PAPER) is None


def test_exactly_one_core():
    one, twin, other = _accepted(0.0, residual=0.4), _accepted(0.001, residual=0.2), _accepted(0.05)
    assert len(distinct_cores([one, twin])) == 1
    best, why = select_one([one, twin])
    assert best is twin and why is None
    best, why = select_one([one, other])
    assert best is None and "2 different cores" in why
    best, why = select_one([])
    assert best is None and why
    tilted = _accepted(0.0, z_axis=(np.sin(0.1), 0.0, np.cos(0.1)))
    assert len(distinct_cores([one, tilted])) == 2


def test_a_border_taken_for_the_other_is_a_different_core():
    # the same ellipse as the inner border instead of the outer one: ~10% farther, a second group
    outer = _accepted(0.0)
    inner_taken = Accepted("rbrown", "outer", outer.ellipse,
                           pin.SE3(outer.reel2cam.rotation, outer.reel2cam.translation / (77 / 85)), 0.3, 0.9)
    best, why = select_one([outer, inner_taken])
    assert best is None and "different cores" in why
