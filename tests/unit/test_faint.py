"""A faint border of either contrast refined near its predicted curve; inner-border points clear of the tube wall."""

import numpy as np

from vision.border import clear_of_wall
from vision.detect import PARTNER_SUPPORT
from vision.circle_pose import CirclePose, ring_points
from vision.faint import refine_faint

from test_vision_methods import MODEL, _border, _view, draw_core  # the drawn-core helpers


def _streaky_core(truth, rng):
    """A core whose winding is darker than the annulus at some angles and brighter at others."""
    dark = draw_core(truth, rng, levels=(12, 90, 70)).astype(np.float32)
    bright = draw_core(truth, rng, levels=(12, 90, 160)).astype(np.float32)
    cx, cy = _border(truth, 0.085).center_px
    v, u = np.mgrid[0:MODEL.height, 0:MODEL.width]
    streak = np.sin(5 * np.arctan2(v - cy, u - cx)) > 0.3
    return np.where(streak, bright, dark)


def test_a_border_of_changing_contrast_is_refined_where_it_is():
    truth = _view(0.6, 20.0, 0.4)
    image = _streaky_core(truth, np.random.default_rng(3))
    true_outer = _border(truth, 0.085)
    # predicted a little off, as the inner border's partner is
    predicted = type(true_outer)((true_outer.center_px[0] + 1.5, true_outer.center_px[1] - 1.0),
                                 (true_outer.axes_px[0] - 2.0, true_outer.axes_px[1] + 1.5), true_outer.angle_deg)
    ref = refine_faint(image, MODEL, predicted, 6.0)
    assert ref is not None
    assert np.hypot(*np.subtract(ref.image.center_px, true_outer.center_px)) < 0.5
    assert np.allclose(ref.image.axes_px, true_outer.axes_px, atol=1.0)
    assert 0.3 < ref.support < 0.9  # the bright streaks' normals are left out
    assert ref.residual_px < 0.5


def test_a_dark_border_shown_by_its_bright_streaks_is_refined_with_their_sign():
    # a dark view: the film a little darker than the face at most angles (too little for a normal to
    # count), its streaks brighter; noise makes most normals' strongest step darker outside
    truth = _view(0.85, 10.0, 0.4)
    rng = np.random.default_rng(5)
    dark = draw_core(truth, rng, levels=(5, 20, 18), noise=0.8, blur=1.5).astype(np.float32)
    bright = draw_core(truth, rng, levels=(5, 20, 45), noise=0.8, blur=1.5).astype(np.float32)
    true_outer = _border(truth, 0.085)
    cx, cy = true_outer.center_px
    v, u = np.mgrid[0:MODEL.height, 0:MODEL.width]
    image = np.where(np.sin(5 * np.arctan2(v - cy, u - cx)) > 0.5, bright, dark)
    predicted = type(true_outer)((true_outer.center_px[0] + 1.0, true_outer.center_px[1] - 0.8),
                                 (true_outer.axes_px[0] - 1.5, true_outer.axes_px[1] + 1.0), true_outer.angle_deg)
    assert refine_faint(image, MODEL, predicted, 6.0) is None  # the dominant sign's steps: noise
    ref = refine_faint(image, MODEL, predicted, 6.0, polarity=1.0)
    assert ref is not None and ref.contrast > 0
    assert np.hypot(*np.subtract(ref.image.center_px, true_outer.center_px)) < 0.5
    assert np.allclose(ref.image.axes_px, true_outer.axes_px, atol=1.0)
    assert ref.support > PARTNER_SUPPORT


def test_noise_is_not_a_border():
    truth = _view(0.6, 20.0, 0.4)
    flat = np.full((MODEL.height, MODEL.width), 90.0, np.float32)
    flat += np.random.default_rng(4).normal(0, 2.0, flat.shape).astype(np.float32)
    ref = refine_faint(flat, MODEL, _border(truth, 0.085), 6.0)
    assert ref is None or ref.support < PARTNER_SUPPORT  # what the detector asks of a partner border


def _ideal_px(points):
    p = points @ MODEL.K.T
    return p[:, :2] / p[:, 2:]


def test_the_wall_side_of_a_tilted_hole_is_not_clear():
    truth = _view(0.6, 30.0, 0.0)  # tilted about the camera's y axis
    pose = CirclePose(truth.translation, truth.rotation[:, 2])
    pts = ring_points(pose, np.array([0.0385]), 72)
    clear = clear_of_wall(_ideal_px(pts), MODEL.K, pose)
    assert 0.2 < clear.mean() < 0.9
    # the wall seen right behind the border lies on one side of the hole only: the not-clear points
    # are one arc, on the side where the camera looks past the border into the tube
    u = _ideal_px(pts)[:, 0]
    centre_u = _ideal_px(pose.center[None, :])[0, 0]
    side = np.sign(u[~clear] - centre_u)
    assert abs(side.mean()) > 0.9


def test_a_frontal_hole_is_clear_all_round():
    truth = _view(0.6, 0.5, 0.0)
    pose = CirclePose(truth.translation, truth.rotation[:, 2])
    pts = ring_points(pose, np.array([0.0385]), 72)
    assert clear_of_wall(_ideal_px(pts), MODEL.K, pose).all()
