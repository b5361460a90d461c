"""Which core border: concentric partner edges, the dark hole inside the inner border, and the
occluder-aware checks of the hole and the tube's inside."""

import cv2
import numpy as np
import pytest

from vision.border import (COVERED_STRONG, MAX_OCCLUDED_WINDING, _ring_samples, annulus_reason, border_evidence,
                           bright_angles, covered_angles, dark_hole_share, finite_median_of_three, hole_reason,
                           median_of_three, partner_ellipse, winding_look, winding_occluder, winding_reason)
from vision.circle_pose import CirclePose, choose_by_hint, circle_poses, ring_points
from vision.ellipse import ellipse_from_conic
from vision.fits import fit_direct
from vision.refine import refine
from vision.tube import face_seen, tube_choice, wall_depth, winding_clear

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


def test_a_winding_clipped_at_white_passes_the_lower_ratio_it_bounds(core):
    # an over-exposed view: the annulus at 216, the winding clipped at 255 (a measured ratio of 1.18
    # that is only a lower bound); a winding as bright as the annulus is still refused
    truth, image = core
    right = CirclePose(truth.translation, truth.rotation[:, 2])
    bright = np.clip(image * 2.4, 0, 255)
    assert winding_reason(bright, MODEL, right, RO, RATIO, 1.2, None) is None
    assert "reel type" in winding_reason(bright, MODEL, right, RO, RATIO, 1.2, 1.1)  # the upper limit still holds
    flat = np.clip(image * 2.4, 0, 216)
    assert "reel type" in winding_reason(flat, MODEL, right, RO, RATIO, 1.2, None)


def test_a_winding_clipped_at_white_cannot_pass_an_upper_ratio(core):
    """An over-exposed paper-like winding (clipped at 255 over an annulus at 216: a measured ratio of
    1.18, only a lower bound) is not shown to be below an envelope's 1.25: refused."""
    truth, image = core
    right = CirclePose(truth.translation, truth.rotation[:, 2])
    bright = np.clip(image * 2.4, 0, 255)
    assert "at least 1.1" in winding_reason(bright, MODEL, right, RO, RATIO, None, 1.25)


def _streaky(truth, winding, streak, sectors=8, share=0.3):
    """A drawn core whose winding is at ``winding`` grey levels but for ``sectors`` radial streaks at
    ``streak`` over ``share`` of the angles round the core's image centre (a film's specular streaks)."""
    base = draw_core(truth, np.random.default_rng(7), levels=(12, 90, winding)).astype(np.float32)
    lit = draw_core(truth, np.random.default_rng(7), levels=(12, 90, streak)).astype(np.float32)
    cx, cy = MODEL.project(truth.translation[None, :])[0]
    y, x = np.mgrid[:MODEL.height, :MODEL.width]
    period = 2 * np.pi / sectors
    return np.where(np.mod(np.arctan2(y - cy, x - cx), period) < share * period, lit, base)


def test_a_streaky_winding_passes_the_upper_ratio_an_even_one_at_its_level_fails(core):
    """A film's radial streaks over an envelope's limit (darker fifth 1.4 times the annulus, streaks on 30 %
    of the angles) pass ``hi`` = 1.25, as a streaky one (weaker evidence); an evenly lit winding at the same
    darker fifth (paper-like) is refused, and so is a streaky one beyond :data:`STREAKY_WINDING_MAX`."""
    truth, _ = core
    right = CirclePose(truth.translation, truth.rotation[:, 2])
    even = draw_core(truth, np.random.default_rng(7), levels=(12, 90, 126)).astype(np.float32)
    assert "reel type" in winding_reason(even, MODEL, right, RO, RATIO, None, 1.25)
    assert winding_look(_streaky(truth, 126, 220), MODEL, right, RO, RATIO, None, 1.25) == (None, True)
    assert winding_look(_streaky(truth, 126, 220), MODEL, right, RO, RATIO, None, 1.5) == (None, False)  # within hi
    assert "reel type" in winding_reason(_streaky(truth, 162, 240), MODEL, right, RO, RATIO, None, 1.25)  # 1.8


def test_bright_angles_are_those_over_the_band_above_the_median():
    band = np.full(10, 100.0)
    band[[2, 3]] = 130.0
    band[5] = np.nan
    ok = np.isfinite(band)
    assert np.flatnonzero(bright_angles(band, ok)).tolist() == [2, 3]
    assert not bright_angles(band, np.zeros(10, bool)).any()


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


def _shadowed(image, truth, offset=1.0, level=20.0):
    """``image`` darkened to ``level`` beyond a line in the core's plane ``offset`` outer radii from its
    centre: a shadow or a post beside the core over the winding band alone, clear of the annulus."""
    x, y = truth.rotation[:, 0], truth.rotation[:, 1]
    c = truth.translation
    corners = [c + RO * (offset * x + t * y) for t in (-3.0, 3.0)] + [c + RO * (3.0 * x + t * y) for t in (3.0, -3.0)]
    out = image.copy()
    cv2.fillPoly(out, [np.round(MODEL.project(np.array(corners))).astype(np.int32)], level)
    return out


def test_one_occluder_over_the_winding_alone_is_left_out_of_the_reel_type_check(core):
    """A shadow over about a quarter of the winding band beside the core (not over the annulus) makes the
    band's darker fifth dark: the plain check refuses the paper-like winding; with ``one_occluder`` its
    angles are left out and it passes, while a film-like winding under the same shadow is still refused."""
    truth, image = core
    right = CirclePose(truth.translation, truth.rotation[:, 2])
    shadowed = _shadowed(image, truth)
    assert "reel type" in winding_reason(shadowed, MODEL, right, RO, RATIO, 1.2, None)
    assert winding_reason(shadowed, MODEL, right, RO, RATIO, 1.2, None, one_occluder=True) is None
    film = _shadowed(draw_core(truth, np.random.default_rng(7), levels=(12, 90, 80)).astype(np.float32), truth)
    assert "reel type" in winding_reason(film, MODEL, right, RO, RATIO, 1.2, None, one_occluder=True)


def test_the_winding_occluder_is_one_dark_run_on_an_even_winding():
    """One dark run (here across the angles' wrap) on an even band is the occluder; two runs, a run over
    :data:`MAX_OCCLUDED_WINDING` of the angles or a highlight (an envelope film's streaks) are not."""
    rng = np.random.default_rng(3)
    band = 110.0 + rng.normal(0.0, 3.0, 180)
    clear = np.ones(180, bool)
    one = band.copy()
    one[list(range(170, 180)) + list(range(0, 25))] = 40.0
    mask = winding_occluder(one, clear)
    assert mask is not None and mask.sum() == 35 and mask[0] and mask[179] and not mask[100]
    two = one.copy()
    two[90:100] = 40.0
    assert winding_occluder(two, clear) is None
    wide = band.copy()
    wide[: int(MAX_OCCLUDED_WINDING * 180) + 2] = 40.0
    assert winding_occluder(wide, clear) is None
    streak = one.copy()
    streak[120] = 150.0  # over 1.2 x the median
    assert winding_occluder(streak, clear) is None
    assert winding_occluder(band, clear) is None  # no occluder at all
    unclear = clear.copy()
    unclear[90:100] = False  # where the annulus is covered the band is not judged: a dark run there is no second one
    assert winding_occluder(two, unclear) is not None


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


def test_a_dark_post_across_the_annulus_is_an_occluder_not_an_uneven_annulus(core):
    """A dark strap across the core covers about a third of the annulus's angles and the winding where it
    comes in: those angles are left out, so the right pose passes and a misplaced one still fails."""
    truth, image = core
    right = CirclePose(truth.translation, truth.rotation[:, 2])
    strapped = _strapped(image, truth).astype(np.float32)
    assert annulus_reason(strapped, MODEL, right, RO, RATIO) is None
    off = CirclePose(truth.translation + 0.003 * truth.rotation[:, 0], truth.rotation[:, 2])
    assert "uneven" in annulus_reason(strapped, MODEL, off, RO, RATIO)
    wide = _strapped(image, truth, width_px=280).astype(np.float32)  # 45 % of the annulus covered
    assert "covered" in annulus_reason(wide, MODEL, right, RO, RATIO)


def test_a_strong_cores_post_only_darker_than_the_faces_band_is_an_occluder_too(core):
    """A post at 0.7 of the face's level (a dark view) is not covered at the envelope's level but is at
    the strong cores' (darker than the face's band); a misplaced pose still fails there."""
    truth, image = core
    right = CirclePose(truth.translation, truth.rotation[:, 2])
    grey = _strapped(image, truth, level=63).astype(np.float32)  # the annulus is 90
    assert "uneven" in annulus_reason(grey, MODEL, right, RO, RATIO)
    assert annulus_reason(grey, MODEL, right, RO, RATIO, covered=COVERED_STRONG) is None
    off = CirclePose(truth.translation + 0.003 * truth.rotation[:, 0], truth.rotation[:, 2])
    assert "uneven" in annulus_reason(grey, MODEL, off, RO, RATIO, covered=COVERED_STRONG)


def test_only_dark_runs_the_winding_outside_shares_are_covered():
    level = 100.0
    annulus = np.full(12, 100.0)
    outside = np.full(12, 100.0)
    annulus[[11, 0, 1, 2]] = 10.0   # a run over the wrap-round, dark outside at one end only (a post
    outside[11] = 10.0              # lying along the annulus)
    annulus[[5, 6]] = 10.0          # a run into the hole: the outside is the lit face
    annulus[8], outside[8] = np.nan, 10.0  # outside the image
    covered = covered_angles(annulus, outside, level)
    assert covered.tolist() == [True, True, True] + [False] * 8 + [True]
    assert not covered_angles(np.full(4, 10.0), np.full(4, 100.0), level).any()
    assert covered_angles(np.full(4, 10.0), np.array([100.0, 10.0, 100.0, 100.0]), level).all()


def _along_the_deep_side(pose, inner_radius, ring, depth, shape):
    """Per pixel of an image of ``shape``, its distance (px) from the core's centre towards the
    hole's deep side: where the rays through a ring of ``ring`` inner radii meet the tube's wall
    deeper than ``depth`` (m), by ``pose``."""
    c = MODEL.project(pose.center[None])[0]
    pts = ring_points(pose, np.array([ring * inner_radius]), 120)
    deep = MODEL.project(pts)[wall_depth(pose, inner_radius, pts) > depth] - c
    d = deep.mean(axis=0) / np.linalg.norm(deep.mean(axis=0))
    yy, xx = np.mgrid[0:shape[0], 0:shape[1]]
    return (xx - c[0]) * d[0] + (yy - c[1]) * d[1]


def test_the_hole_check_leaves_out_the_angles_an_occluder_covers(core):
    """A bright shelf over the deep side of the hole (and the annulus beside it, under half of its
    angles): the covered angles are left out, so the hole shows dark where it is seen."""
    truth, image = core
    right = CirclePose(truth.translation, truth.rotation[:, 2])
    along = _along_the_deep_side(right, RO * RATIO, 0.95, 0.012, image.shape)
    shelf = image.copy()
    shelf[along > 0.2 * _border(truth, 0.085).axes_px[1] / 2] = 160
    assert dark_hole_share(shelf, MODEL, right, RO, RATIO, 0.1)[0] > 0.9  # all samples: under a quarter
    assert hole_reason(shelf, MODEL, right, RO, RATIO, 0.1) is None
    assert "hole" in hole_reason(shelf, MODEL, right, RO / RATIO, RATIO, 0.1)  # a ring too far out still fails


def test_the_hole_check_of_a_strong_core_tells_an_occluder_as_bright_as_the_face_by_the_winding(core):
    """An occluder as bright as the annulus over the deep side of the hole: the face beside the hole
    cannot tell it, the winding it covers too (far brighter than the face) can."""
    truth, image = core
    right = CirclePose(truth.translation, truth.rotation[:, 2])
    along = _along_the_deep_side(right, RO * RATIO, 0.95, 0.012, image.shape)
    s = along / (_border(truth, 0.085).axes_px[1] / 2)
    post = image.copy()
    post[(s > 0.0) & (s < 1.0)] = 90  # a post across the deep side of the hole, the annulus and the winding
    assert "hole" in hole_reason(post, MODEL, right, RO, RATIO, 0.1)
    assert hole_reason(post, MODEL, right, RO, RATIO, 0.1, strong=True) is None
    assert "hole" in hole_reason(post, MODEL, right, RO / RATIO, RATIO, 0.1, strong=True)  # a ring too far out


def test_face_seen_leaves_out_an_occluders_run_of_angles():
    face = np.full(180, 90.0)
    face[40:70] = 160.0   # a bright shelf
    face[100:110] = 20.0  # a dark post
    face[150:] = np.nan   # out of the image
    seen = face_seen(face)
    assert seen[:40].all() and seen[70:100].all() and seen[110:150].all()
    assert not seen[40:70].any() and not seen[100:110].any() and not seen[150:].any()


def test_a_winding_sample_out_of_the_image_is_no_occluder():
    winding = np.full(180, 190.0)
    winding[40:70] = 90.0   # a post as bright as the face over the winding
    winding[150:] = np.nan  # out of the image
    clear = winding_clear(winding)
    assert clear[:40].all() and clear[70:].all()
    assert not clear[40:70].any()


def _tags_tube_view(truth, rng, ri=0.079, thickness=0.03):
    """A tag core's face (grey) with its hole: the lit tube wall inside, dark beyond the far end."""
    pose = CirclePose(truth.translation, truth.rotation[:, 2])
    img = np.full((MODEL.height, MODEL.width), 100, np.uint8)
    front, far = np.zeros_like(img), np.zeros_like(img)
    far_pose = CirclePose(pose.center + thickness * pose.normal, pose.normal)
    for mask, p in ((front, pose), (far, far_pose)):
        cv2.fillPoly(mask, [np.round(MODEL.project(ring_points(p, np.array([ri]), 360))).astype(np.int32)], 255)
    img[front > 0] = 60
    img[(front > 0) & (far > 0)] = 5
    img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), 1.0) + rng.normal(0, 2.0, img.shape).astype(np.float32)
    return pose, img


def test_a_shelf_over_the_deep_side_of_the_hole_does_not_pick_the_mirror_pose():
    """A bright shelf over the deep side of the hole makes the deep inside look lit: leaving out
    the angles where the face beside the hole is covered, the tube picks the right solution or
    says it cannot tell, never the mirror one."""
    ri, thickness = 0.079, 0.03
    truth = _view(0.8, 20.0, 0.5)
    pose, img = _tags_tube_view(truth, np.random.default_rng(5), ri, thickness)
    e = ellipse_from_conic(fit_direct(MODEL.project(ring_points(pose, np.array([ri]), 90))))
    poses = circle_poses(e, MODEL.K, ri)
    right = int(np.argmax([p.normal @ pose.normal for p in poses]))
    assert tube_choice(img, MODEL, poses, ri, thickness, 6.0) == right
    s = _along_the_deep_side(pose, ri, 0.9, thickness, img.shape) / (e.axes_px[1] / 2)
    for cover, expected in ((0.4, {right}), (0.6, {right, None}), (0.8, {right, None})):
        shelf = img.copy()
        shelf[s > 1.0 - cover] = 170
        assert tube_choice(shelf, MODEL, poses, ri, thickness, 6.0) in expected, cover


def test_a_post_as_bright_as_the_face_is_told_by_the_winding_it_covers():
    """A post as bright as the core's face over the deep side of the hole: the face beside the hole
    cannot tell it, so the deep inside looks lit and the mirror solution scores; the winding it
    covers too (a strong core's, far brighter than the face) tells it, and the tube then picks the
    right solution or says it cannot tell."""
    ri, ro, thickness = 0.079, 0.083, 0.03
    truth = _view(0.8, 20.0, 0.5)
    pose, img = _tags_tube_view(truth, np.random.default_rng(6), ri, thickness)
    outside = np.zeros(img.shape, np.uint8)
    cv2.fillPoly(outside, [np.round(MODEL.project(ring_points(pose, np.array([ro]), 360))).astype(np.int32)], 255)
    img[outside == 0] = 190.0  # the winding round the core
    e = ellipse_from_conic(fit_direct(MODEL.project(ring_points(pose, np.array([ri]), 90))))
    poses = circle_poses(e, MODEL.K, ri)
    right = int(np.argmax([p.normal @ pose.normal for p in poses]))
    s = _along_the_deep_side(pose, ri, 0.9, thickness, img.shape) / (e.axes_px[1] / 2)
    post = img.copy()
    post[(s > 0.3) & (s < 1.5)] = 100.0
    assert tube_choice(post, MODEL, poses, ri, thickness, 6.0) == 1 - right
    assert tube_choice(post, MODEL, poses, ri, thickness, 6.0, ro) in {right, None}
    assert tube_choice(img, MODEL, poses, ri, thickness, 6.0, ro) == right


def test_a_strong_core_whose_holes_deep_side_is_out_of_frame_is_told_by_its_winding():
    """A tag core close up with its centre near the image's left edge and the hole's deep side out of
    frame: the hole in view is all near the lit wall, so the dark hole cannot be seen; a strong core's
    border is then told by the winding far brighter than the annulus, which a ring too far out lacks."""
    ro, ratio, thickness = 0.083, 0.158 / 0.166, 0.03
    truth = _view(0.45, 25.0, np.pi, (-0.13, 0.0))
    image = draw_core(truth, np.random.default_rng(7), outer=0.166, inner=0.158).astype(np.float32)
    right = CirclePose(truth.translation, truth.rotation[:, 2])
    assert dark_hole_share(image, MODEL, right, ro, ratio, thickness, strong=True)[0] is None
    assert hole_reason(image, MODEL, right, ro, ratio, thickness, strong=True) is None
    assert "too little" in hole_reason(image, MODEL, right, ro, ratio, thickness)  # a faint core's: no winding
    assert "too little" in hole_reason(image, MODEL, right, ro / ratio, ratio, thickness, strong=True)  # ring out


def test_a_strong_core_whose_winding_is_out_of_frame_beside_the_holes_dark_side_shows_its_hole():
    """A tag core close up, its centre 650 px from the image's left edge and its hole's deep side towards
    it; the lit tube wall reaches deeper than the hole check's depth on this bright close-up, so the hole
    shows dark only near that edge, at angles where the winding ring beside the core lies out of frame
    (the annulus still in view). Out of frame is no occluder: those angles count, and the hole shows
    dark; a ring too far out still fails."""
    ro, ratio, thickness = 0.083, 0.158 / 0.166, 0.03
    truth = _view(0.45, 25.0, np.pi, (-0.05, 0.0))
    image = draw_core(truth, np.random.default_rng(7), outer=0.166, inner=0.158).astype(np.float32)
    right = CirclePose(truth.translation, truth.rotation[:, 2])
    lit_wall = (image < 40) & (np.arange(image.shape[1])[None, :] > 110)  # the hole but near the left edge
    image[lit_wall] = 60.0
    annulus, winding = _ring_samples(image, right, np.array([0.5 * (1.0 + ratio) * ro, 1.1 * ro]), MODEL)
    assert (np.isfinite(annulus) & np.isnan(winding)).sum() >= 20  # the winding out of frame, the face in view
    share, covered = dark_hole_share(image, MODEL, right, ro, ratio, thickness, strong=True)
    assert not covered and share >= 0.2
    assert hole_reason(image, MODEL, right, ro, ratio, thickness, strong=True) is None
    assert "hole" in hole_reason(image, MODEL, right, ro / ratio, ratio, thickness, strong=True)


def test_a_strong_core_whose_holes_deep_side_a_dark_post_covers_is_told_by_its_winding_and_a_tight_fit(core):
    """A dark post across the hole's deep side, the annulus and the winding beside it (half the angles):
    too few of the hole's deep samples are left clear of it, and over all of them the hole does not
    show dark. A strong core's border is then told by the winding where the post leaves it, when the
    border's fit is tight; a loose fit, a faint core (no winding) and a ring too far out fail."""
    truth, image = core
    right = CirclePose(truth.translation, truth.rotation[:, 2])
    s = _along_the_deep_side(right, RO * RATIO, 0.95, 0.012, image.shape) / (_border(truth, 0.085).axes_px[1] / 2)
    post = image.copy()
    post[(s > 0.0) & (s < 1.2)] = 20
    share, covered = dark_hole_share(post, MODEL, right, RO, RATIO, 0.1, strong=True)
    assert covered and share < 0.12
    assert hole_reason(post, MODEL, right, RO, RATIO, 0.1, strong=True, residual_px=0.05) is None
    assert "hole" in hole_reason(post, MODEL, right, RO, RATIO, 0.1, strong=True, residual_px=0.4)
    assert "hole" in hole_reason(post, MODEL, right, RO, RATIO, 0.1, residual_px=0.05)
    assert "hole" in hole_reason(post, MODEL, right, RO / RATIO, RATIO, 0.1, strong=True, residual_px=0.05)


def test_median_of_three_is_numpys_median_of_each_column_nan_where_one_is():
    rng = np.random.default_rng(2)
    rows = rng.integers(0, 6, (3, 500)).astype(float)  # ties too
    rows[rng.random((3, 500)) < 0.05] = np.nan
    assert np.array_equal(median_of_three(rows), np.median(rows, axis=0), equal_nan=True)
    assert np.isnan(median_of_three(rows)).sum() == np.isnan(rows).any(axis=0).sum() > 0


def test_finite_median_of_three_is_numpys_nanmedian_of_each_column():
    rng = np.random.default_rng(3)
    rows = rng.integers(0, 6, (3, 2000)).astype(float) + rng.choice([0.0, 0.25, 0.5], (3, 2000))  # ties too
    rows[rng.random((3, 2000)) < 0.4] = np.nan  # columns with 3, 2, 1 and no finite values
    counts = np.isfinite(rows).sum(axis=0)
    assert set(counts.tolist()) == {0, 1, 2, 3}
    seen = counts > 0
    mine = finite_median_of_three(rows)
    assert np.array_equal(mine[seen], np.nanmedian(rows[:, seen], axis=0)) and np.isnan(mine[~seen]).all()
