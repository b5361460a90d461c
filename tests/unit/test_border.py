"""Which core border: concentric partner edges, and the dark hole inside the inner border."""

import cv2
import numpy as np
import pytest

from vision.border import _ring_samples, annulus_reason, border_evidence, hole_reason, partner_ellipse, winding_reason
from vision.circle_pose import CirclePose, choose_by_hint, circle_poses
from vision.refine import refine

from test_vision_methods import MODEL, _border, _view, draw_core  # the drawn-core helpers

RATIO = 77 / 85
RO = 0.0425


@pytest.fixture(scope="module")
def core():
    truth = _view(0.6, 25.0, 2.0, (-0.02, 0.01))
    return truth, draw_core(truth, np.random.default_rng(7)).astype(np.float32)


def _refined(image, truth, diameter):
    e = _border(truth, diameter)
    ref = refine(image, MODEL, e, 5.0)
    assert ref is not None
    pose, _, _ = choose_by_hint(circle_poses(ref.ideal, MODEL.K, RO), truth.rotation[:, 2])
    return ref, pose


def test_the_partner_curve_is_the_other_border(core):
    truth, image = core
    _, pose = _refined(image, truth, 0.085)
    pred, true_inner = partner_ellipse(pose, RO, RATIO, MODEL), _border(truth, 0.077)
    assert np.hypot(*np.subtract(pred.center_px, true_inner.center_px)) < 0.5
    assert abs(pred.axes_px[0] - true_inner.axes_px[0]) < 1.0


def test_outer_and_inner_borders_are_told_apart(core):
    truth, image = core
    for diameter, expected in ((0.085, "outer"), (0.077, "inner")):
        ref, pose = _refined(image, truth, diameter)
        ev = border_evidence(image, MODEL, ref, pose, RO, RATIO)
        assert ev.decide() == expected, ev


def test_a_lone_edge_is_undecided():
    truth = _view(0.6, 25.0, 2.0)
    # a dark disc on a bright winding: one border only (annulus as dark as the hole)
    image = draw_core(truth, np.random.default_rng(8), levels=(20, 20, 190)).astype(np.float32)
    ref, pose = _refined(image, truth, 0.085)
    assert border_evidence(image, MODEL, ref, pose, RO, RATIO).decide() is None


def test_the_hole_is_dark_only_for_the_right_border(core):
    truth, image = core
    right = CirclePose(truth.translation, truth.rotation[:, 2])
    assert hole_reason(image, MODEL, right, RO, RATIO, 0.1) is None
    # the outer border taken one ring further out (a winding ring taken for it): the lit annulus
    # is where the hole should be
    assert "hole" in hole_reason(image, MODEL, right, RO / RATIO, RATIO, 0.1)


def test_the_winding_tells_the_reel_type(core):
    truth, image = core
    right = CirclePose(truth.translation, truth.rotation[:, 2])
    # the drawn winding is about twice as bright as the annulus: a paper-like reel, not film
    assert winding_reason(image, MODEL, right, RO, RATIO, 1.2, None) is None
    assert "reel type" in winding_reason(image, MODEL, right, RO, RATIO, None, 1.25)
    assert winding_reason(image, MODEL, right, RO, RATIO, None, None) is None


def _strapped(image, truth, width_px=240, level=20):
    """``image`` with a dark strap ``width_px`` wide across the core's centre (as a strap over a reel)."""
    out = image.copy()
    c = MODEL.project(truth.translation[None, :])[0]
    d = np.array([np.cos(0.7), np.sin(0.7)]) * 3000
    cv2.line(out, tuple(np.round(c - d).astype(int)), tuple(np.round(c + d).astype(int)), level, width_px)
    return out


def test_a_strap_across_the_core_does_not_hide_the_winding(core):
    """A strap over a quarter of the winding band's angles makes its darker fifth dark; those angles,
    dark on the annulus too, are left out, so a paper-like winding still passes and a film-like one still fails."""
    truth, image = core
    right = CirclePose(truth.translation, truth.rotation[:, 2])
    strapped = _strapped(image, truth).astype(np.float32)
    winding = _ring_samples(strapped, right, RO * np.array([1.15, 1.25, 1.35]), MODEL)
    annulus = _ring_samples(strapped, right, RO * RATIO + RO * (1 - RATIO) * np.array([0.4, 0.5, 0.6]), MODEL)
    assert np.nanpercentile(winding, 20) < 1.2 * np.nanmedian(annulus)  # the plain statistic would refuse
    assert winding_reason(strapped, MODEL, right, RO, RATIO, 1.2, None) is None
    film = _strapped(draw_core(truth, np.random.default_rng(7), levels=(12, 90, 80)), truth).astype(np.float32)
    assert "reel type" in winding_reason(film, MODEL, right, RO, RATIO, 1.2, None)


def test_the_annulus_is_even_only_where_the_pose_puts_it_right(core):
    truth, image = core
    right = CirclePose(truth.translation, truth.rotation[:, 2])
    assert annulus_reason(image, MODEL, right, RO, RATIO) is None
    # a border that follows the outer rim on one side and the inner one on the other: a circle
    # shifted in its plane by most of the annulus width puts the ring on the hole and the winding
    shift = 0.003 * truth.rotation[:, 0]
    off = CirclePose(truth.translation + shift, truth.rotation[:, 2])
    assert "annulus" in annulus_reason(image, MODEL, off, RO, RATIO)
    assert annulus_reason(image, MODEL, off, RO, RATIO, max_off=1.0) is None  # the limit is the caller's
