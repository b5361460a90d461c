"""Recipes, the three ellipse methods and the detection policy on drawn core images (seeded)."""

import dataclasses

import cv2
import numpy as np
import pytest

from calibration.camera_info import CameraModel
from cell.errors import ConfigError, InputError
from motion.pose import frame_with_z
from vision.contour import contour_candidates
from vision.detect import Detection, detect_core
from vision.edges import WorkImage
from vision.ellipse import Ellipse, ellipse_from_conic
from vision.fits import fit_direct
from vision import hint_hough
from vision.hint_hough import MIN_COVERAGE, MIN_COVERAGE_HIDDEN, _nested_circles, hinted_candidates
from vision.hough import hough_candidates
from vision.rbrown import rbrown_candidates
from vision.recipes import REEL_TYPES, builtin_recipe, load_recipe
from vision.refine import refine

MODEL = CameraModel(2064, 1544, np.array([[3486.4, 0.0, 1036.1], [0.0, 3483.1, 768.3], [0.0, 0.0, 1.0]]),
                    np.array([-0.08, 0.10, 4e-4, -3e-4, 0.0]))


def _view(distance, tilt_deg, azimuth, offset=(0.0, 0.0)):
    th = np.deg2rad(tilt_deg)
    n = np.array([np.sin(th) * np.cos(azimuth), np.sin(th) * np.sin(azimuth), np.cos(th)])
    return frame_with_z(n, np.array([offset[0], offset[1], distance]))


def draw_core(reel2cam, rng, outer=0.085, inner=0.077, levels=(12, 90, 190), noise=2.0, blur=1.0):
    """A core seen by MODEL: dark hole, mid-grey annulus, bright winding (anti-aliased, 4x supersampled)."""
    hole, core, winding = levels
    s = 4
    img = np.full((MODEL.height * s, MODEL.width * s), winding, np.float32)
    t = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    for d, level in ((outer, core), (inner, hole)):
        P = (reel2cam.rotation @ np.vstack([d / 2 * np.cos(t), d / 2 * np.sin(t), 0 * t])).T + reel2cam.translation
        px = (MODEL.project(P) + 0.5) * s - 0.5
        cv2.fillPoly(img, [np.round(px * 16).astype(np.int32)], level, cv2.LINE_AA, shift=4)
    img = cv2.resize(img, (MODEL.width, MODEL.height), interpolation=cv2.INTER_AREA)
    img = cv2.GaussianBlur(img, (0, 0), blur) + rng.normal(0, noise, img.shape).astype(np.float32)
    return np.clip(img, 0, 255).astype(np.uint8)


def _errors(truth, det):
    d = det.reel2cam.translation - truth.translation
    ang = np.degrees(np.arccos(np.clip(det.reel2cam.rotation[:, 2] @ truth.rotation[:, 2], -1, 1)))
    return np.linalg.norm(d), ang


@pytest.fixture(scope="module")
def scene():
    truth = _view(0.5, 20.0, 0.7, (0.01, -0.02))
    return truth, draw_core(truth, np.random.default_rng(1))


def test_builtin_recipes_hold_table_1_and_the_policy():
    paper, tags, env = (builtin_recipe(r) for r in REEL_TYPES)
    assert (paper.core_inner_diameter, paper.core_outer_diameter, paper.thickness) == (0.077, 0.085, 0.100)
    assert (tags.core_inner_diameter, tags.core_outer_diameter, tags.thickness) == (0.158, 0.166, 0.030)
    assert paper.methods == tags.methods == ("contour", "rbrown", "hough")
    assert env.methods == ("hough", "rbrown") and env.prefer == "smaller" and paper.prefer == "larger"
    assert env.sigma0 == 4.0 and env.min_feat == 4 and env.min_edge_size_px == 100
    with pytest.raises(ConfigError, match="spool"):
        builtin_recipe("spool")


def test_user_recipe_overrides_and_errors_name_the_field(tmp_path):
    good = tmp_path / "r.yaml"
    good.write_text("reel: paper\nbase: paper\nmin_major_axis_px: 250\nmethods: [rbrown, hough]\n")
    r = load_recipe(good)
    assert r.min_major_axis_px == 250 and r.methods == ("rbrown", "hough") and r.core_outer_diameter == 0.085
    for text, field in [("max_aspect_ratio: 1.5\n", "max_aspect_ratio"), ("methods: [magic]\n", "methods"),
                        ("core_inner_diameter: 0.09\n", "core_inner_diameter"), ("colour: red\n", "colour"),
                        ("min_major_axis_px: big\n", "min_major_axis_px"), ("- 1\n", "mapping")]:
        bad = tmp_path / "bad.yaml"
        bad.write_text(text)
        with pytest.raises(ConfigError, match=field):
            load_recipe(bad)
    with pytest.raises(ConfigError, match="cannot read"):
        load_recipe(tmp_path / "missing.yaml")


def _border(truth, diameter):
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    P = (truth.rotation @ np.vstack([diameter / 2 * np.cos(t), diameter / 2 * np.sin(t), 0 * t])).T + truth.translation
    return ellipse_from_conic(fit_direct(MODEL.project(P)))


@pytest.mark.parametrize("method", [contour_candidates, rbrown_candidates, hough_candidates])
def test_each_method_finds_a_core_border(scene, method):
    truth, image = scene
    cands = method(WorkImage.of(image), builtin_recipe("paper"))
    assert cands
    borders = [_border(truth, d) for d in (0.085, 0.077)]
    # within a few px of the outer or the inner border (the full-resolution refinement does the rest)
    best = min(max(np.hypot(*np.subtract(c.center_px, b.center_px)), abs(c.axes_px[0] - b.axes_px[0]) / 2,
                   abs(c.axes_px[1] - b.axes_px[1]) / 2) for c in cands for b in borders)
    assert best < 6.0


def test_contour_method_finds_a_core_merged_with_a_shelfs_shadow(scene):
    # a shelf's dark front across the top of the core, from side to side, with its lit edge above:
    # the core's dark region merges with the shadow, and the lit edge is a proper contour of no core;
    truth, image = scene
    outer = _border(truth, 0.085)
    cy, b = outer.center_px[1], outer.axes_px[1] / 2
    image = image.copy()
    image[: int(cy - 0.4 * b), :] = 50
    image[int(cy - 1.5 * b): int(cy - 1.2 * b), 300:1800] = 200
    # and a neighbouring pile's core centred just outside the image: a proper contour, but not the framed core's
    cv2.ellipse(image, (-150, 1150), (300, 280), 0, 0, 360, 40, -1)
    cands = contour_candidates(WorkImage.of(image), builtin_recipe("paper"))
    assert cands and all(c.aspect >= 0.7 and c.center_px[0] >= 0 for c in cands)
    best = min(max(np.hypot(*np.subtract(c.center_px, outer.center_px)), abs(c.axes_px[0] - outer.axes_px[0]) / 2,
                   abs(c.axes_px[1] - outer.axes_px[1]) / 2) for c in cands)
    assert best < 6.0


def test_outside_in_refinement_settles_on_the_outer_border_from_between_the_borders():
    # a dark hole: the inner border is the stronger step, and a candidate midway between the borders
    truth = _view(0.6, 25.0, 2.0, (-0.02, 0.01))
    image = draw_core(truth, np.random.default_rng(3), levels=(5, 120, 190)).astype(np.float32)
    outer, inner = _border(truth, 0.085), _border(truth, 0.077)
    mid = Ellipse(tuple(np.add(outer.center_px, inner.center_px) / 2), tuple(np.add(outer.axes_px, inner.axes_px) / 2),
                  outer.angle_deg)
    gap = (outer.axes_px[1] - inner.axes_px[1]) / 2

    def off(a, b):
        return max(np.hypot(*np.subtract(a.center_px, b.center_px)), *np.abs(np.subtract(a.axes_px, b.axes_px)) / 2)

    assert off(refine(image, MODEL, mid, 0.75 * gap).image, inner) < 0.5  # the strongest step: the inner border
    assert off(refine(image, MODEL, mid, 0.75 * gap, outermost=True).image, outer) < 0.5
    # from the inner border the window does not reach the outer one: it stays where it is
    assert off(refine(image, MODEL, inner, 0.75 * gap, outermost=True).image, inner) < 0.5


def test_normal_profiles_derivative_is_numpys_gradient_of_each_profile():
    from vision.refine import STEP_PX, normal_profiles

    rng = np.random.default_rng(5)
    image = rng.integers(0, 256, (40, 60)).astype(np.float32)
    base = np.array([[20.0, 10.0], [30.0, 11.0], [25.0, 30.0]])  # whole px, along the rows: the samples are
    normal = np.array([[1.0, 0.0], [1.0, 0.0], [-1.0, 0.0]])     # the pixels and the means of neighbours
    _, _, offsets, deriv = normal_profiles(image, base, normal, 6.0, 1e-3)  # (a blur of one tap)
    for row, (p, n) in enumerate(zip(base, normal)):
        x = p[0] + n[0] * offsets
        lo = np.floor(x).astype(int)
        frac = (x - lo).astype(np.float32)
        samples = image[int(p[1]), lo] * (1 - frac) + image[int(p[1]), np.minimum(lo + 1, 59)] * frac
        assert np.array_equal(deriv[row], np.gradient(samples.astype(np.float64), STEP_PX))


def test_a_refined_borders_covariance_is_made_once_and_only_when_asked_for(monkeypatch):
    import vision.refine as refine_module

    truth = _view(0.6, 25.0, 2.0, (-0.02, 0.01))
    image = draw_core(truth, np.random.default_rng(3), levels=(5, 120, 190)).astype(np.float32)
    made = []
    real = refine_module.geometric_covariance
    monkeypatch.setattr(refine_module, "geometric_covariance", lambda *a: made.append(1) or real(*a))
    ref = refine(image, MODEL, _border(truth, 0.085), 4.0)
    assert ref is not None and made == []
    cov = ref.cov
    assert ref.cov is cov and made == [1]
    assert np.array_equal(cov, real(ref.points_ideal, ref.ideal))


def test_a_candidate_inside_the_hole_is_grown_to_the_outer_border(monkeypatch):
    # a tag core (thin annulus); the only candidate lies inside the hole, 1.5 annulus widths within the
    # inner border (a dark contour cut short by the lit tube wall): no border refines where it is
    import vision.detect as detect
    from vision.detect import evaluate_candidate
    from vision.refine import outermost_ellipse
    truth = _view(0.75, 20.0, 0.9, (0.01, 0.02))
    image = draw_core(truth, np.random.default_rng(5), outer=0.166, inner=0.158)
    outer, inner = _border(truth, 0.166), _border(truth, 0.158)
    gap = (outer.axes_px[1] - inner.axes_px[1]) / 2
    inside = Ellipse(inner.center_px, tuple(np.subtract(inner.axes_px, 3.0 * gap)), inner.angle_deg)
    rec, hint = builtin_recipe("tags"), truth.rotation[:, 2]

    def off(a, b):
        return max(np.hypot(*np.subtract(a.center_px, b.center_px)), *np.abs(np.subtract(a.axes_px, b.axes_px)) / 2)

    grown = outermost_ellipse(image.astype(np.float32), inside, 3.0 * gap)
    assert off(grown, outer) < 2.0  # within reach of both borders: the outermost one
    assert evaluate_candidate(inside, "contour", image.astype(np.float32), MODEL, rec, hint)[0] is None
    # the detection's only candidate is that one: its growth finds the core
    monkeypatch.setitem(detect.METHODS, "contour", lambda work, recipe: [inside])
    det = detect_core(image, dataclasses.replace(rec, methods=("contour",)), MODEL, hint)
    assert det.found and det.method == "contour" and det.border == "outer", det.reason
    dist, ang = _errors(truth, det)
    assert dist < 0.003 and ang < 0.5


def test_contours_merged_with_a_post_are_looked_at_when_the_proper_ones_are_no_core():
    # a dark post across the core merges its hole with the image border, and a dark face of no core
    # elsewhere is a proper contour: the contour method gives that alone, the detection then its merged ones
    from vision.contour import merged_candidates
    truth = _view(0.6, 15.0, 0.4, (0.06, 0.0))
    image = draw_core(truth, np.random.default_rng(7))
    outer = _border(truth, 0.085)
    cx = int(outer.center_px[0])
    image[:, cx + 60: cx + 160] = 14
    cv2.ellipse(image, (420, 770), (210, 185), 10, 0, 360, 14, -1)
    rec = dataclasses.replace(builtin_recipe("paper"), methods=("contour",))

    def off(a, b):
        return max(np.hypot(*np.subtract(a.center_px, b.center_px)), *np.abs(np.subtract(a.axes_px, b.axes_px)) / 2)

    proper = contour_candidates(WorkImage.of(image), rec)
    assert len(proper) == 1 and off(proper[0], outer) > 500
    assert min(off(c, outer) for c in merged_candidates(WorkImage.of(image), rec)) < 10
    det = detect_core(image, rec, MODEL, truth.rotation[:, 2])
    assert det.found and det.method == "contour", det.reason
    dist, ang = _errors(truth, det)
    assert dist < 0.003 and ang < 0.5


def _face_edge_view():
    """A core whose reel's wound face ends 1.6 core radii out against a dark background: its truth, the
    image (float32) and that face's edge (the image ellipse of the ring)."""
    truth = _view(0.7, 20.0, 0.3, (0.0, 0.01))
    image = draw_core(truth, np.random.default_rng(9), levels=(12, 90, 190)).astype(np.float32)
    rim = _border(truth, 1.6 * 0.085)
    mask = np.zeros(image.shape, np.uint8)
    cv2.ellipse(mask, (rim.center_px, rim.axes_px, rim.angle_deg), 255, -1)
    image[mask == 0] = 20.0
    return truth, image, rim


def test_a_winding_edge_darker_outside_is_no_core_border_and_no_core_seen():
    # the reel's wound face ends 1.6 core radii out against a dark background: a ring of the core's
    # shape whose edge is darker outside, which a core's border (hole or annulus inside) never is
    from vision.detect import evaluate_candidate
    truth, image, rim = _face_edge_view()
    # and a weak step where that ring's outer partner would be (the background's texture): taken for
    # the core's inner border, the ring's border is decided
    beyond = _border(truth, 1.6 * 0.085 * 85 / 77)
    mask = np.zeros(image.shape, np.uint8)
    cv2.ellipse(mask, (beyond.center_px, beyond.axes_px, beyond.angle_deg), 255, -1)
    image[mask == 0] = 50.0
    seen = []
    a, why = evaluate_candidate(rim, "contour", image, MODEL, builtin_recipe("paper"), truth.rotation[:, 2], seen)
    assert a is None and "darker outside than inside" in why and not seen
    det = detect_core(np.clip(image, 0, 255).astype(np.uint8), builtin_recipe("paper"), MODEL, truth.rotation[:, 2])
    assert det.found, det.reason


def test_contour_fallback_candidates_within_a_quarter_of_the_annulus_are_one():
    from vision.contour import _same
    a = Ellipse((1000.0, 700.0), (600.0, 540.0), 30.0)  # paper: the annulus is 25 px wide at this size
    assert _same(a, Ellipse((1004.0, 703.0), (608.0, 550.0), 32.0), 77 / 85)   # 5 px: the same border
    assert not _same(a, Ellipse((1000.0, 700.0), (600.0, 560.0), 30.0), 77 / 85)  # 10 px off: maybe the other
    assert not _same(a, Ellipse((1010.0, 700.0), (600.0, 540.0), 30.0), 77 / 85)


def test_policy_finds_the_core_with_an_accurate_pose(scene):
    truth, image = scene
    hint = truth.rotation[:, 2] + np.array([0.02, -0.01, 0.0])
    det = detect_core(image, builtin_recipe("paper"), MODEL, hint / np.linalg.norm(hint))
    assert isinstance(det, Detection) and det.found, det.reason
    assert det.method == "contour" and det.border == "outer"
    dist, ang = _errors(truth, det)
    assert dist < 0.003 and ang < 0.5
    assert det.elapsed_s > 0


def test_edge_methods_alone_find_it_too(scene):
    truth, image = scene
    for methods in (("rbrown",), ("hough",)):
        rec = dataclasses.replace(builtin_recipe("paper"), methods=methods)
        det = detect_core(image, rec, MODEL, truth.rotation[:, 2])
        assert det.found and det.method == methods[0], det.reason
        dist, ang = _errors(truth, det)
        assert dist < 0.003 and ang < 0.5


def test_without_a_hint_or_a_visible_tube_a_tilted_view_is_not_guessed(scene):
    # the drawn hole is uniformly dark: no wall crescent tells the two pose solutions apart
    truth, image = scene
    det = detect_core(image, builtin_recipe("paper"), MODEL, None)
    assert not det.found and "hint" in det.reason


def test_a_view_without_a_core_is_not_found():
    rng = np.random.default_rng(4)
    image = np.clip(cv2.GaussianBlur(rng.normal(120, 30, (1544, 2064)).astype(np.float32), (0, 0), 6), 0, 255)
    det = detect_core(image.astype(np.uint8), builtin_recipe("paper"), MODEL, np.array([0.0, 0.0, 1.0]))
    assert not det.found and det.reason and det.reel2cam is None and det.ellipse is None


def test_a_hint_far_from_both_solutions_refuses(scene):
    truth, image = scene
    hint = _view(1.0, 20.0, 0.7 + np.pi / 2).rotation[:, 2]  # 20 deg tilt, a quarter turn away
    det = detect_core(image, builtin_recipe("paper"), MODEL, hint)
    assert not det.found and "hint" in det.reason


def test_non_images_raise_input_error():
    with pytest.raises(InputError):
        detect_core("not an image", builtin_recipe("paper"), MODEL)
    with pytest.raises(InputError):
        detect_core(np.zeros((100, 100), np.uint8), builtin_recipe("paper"), MODEL)


def test_hint_vote_finds_a_half_hidden_border_that_the_pair_hough_misses():
    # only the inner border shows (film over the outer one), and on little more than half its
    # perimeter: round one end of its major axis the lit tube wall is as bright as the core's face
    truth = _view(0.55, 25.0, 1.2, (0.015, 0.01))
    image = draw_core(truth, np.random.default_rng(5), levels=(12, 110, 110))
    inner = _border(truth, 0.077)
    _fill_sector(image, inner, -80.0, 80.0, 110)
    recipe, hint = builtin_recipe("envelope"), _hint_off(truth)
    assert all(_off(c, inner) > 6.0 for c in hough_candidates(WorkImage.of(image), recipe))  # no pair holds both ends
    cands = hinted_candidates(WorkImage.of(image), recipe, MODEL, hint)
    assert cands and _off(cands[0], inner) < 4.0


def _fill_sector(image, ellipse, lo_deg, hi_deg, level, scale=1.08):
    """Fill the sector of ``ellipse`` (its axes times ``scale``) between the parameter angles
    ``lo_deg``..``hi_deg`` from the major axis with grey ``level``: the border hidden there."""
    a, b, th = ellipse.axes_px[0] / 2 * scale, ellipse.axes_px[1] / 2 * scale, np.deg2rad(ellipse.angle_deg)
    t = np.deg2rad(np.linspace(lo_deg, hi_deg, 81))
    turn = np.array([[np.cos(th), np.sin(th)], [-np.sin(th), np.cos(th)]])
    arc = np.column_stack([a * np.cos(t), b * np.sin(t)]) @ turn
    cv2.fillPoly(image, [np.round(np.vstack([[0.0, 0.0], arc]) + ellipse.center_px).astype(np.int32)], level,
                 cv2.LINE_AA)


def _hint_off(truth):
    """An axis hint 1.5 deg off the core's axis."""
    tilt = frame_with_z(truth.rotation[:, 2], np.zeros(3)).rotation
    return tilt @ np.array([np.sin(np.deg2rad(1.5)), 0.0, np.cos(np.deg2rad(1.5))])


def _off(c, e):
    """Largest change of centre and semi-axes from ellipse ``e`` to ``c``, px."""
    return max(np.hypot(*np.subtract(c.center_px, e.center_px)), abs(c.axes_px[0] - e.axes_px[0]) / 2,
               abs(c.axes_px[1] - e.axes_px[1]) / 2)


def test_hint_vote_takes_a_less_covered_border_when_no_circle_is_covered_as_a_core_in_full_view(monkeypatch):
    # the inner border beside the lit wall (as above) and an occluder as bright as the face over its
    # other end: a quarter of its perimeter shows, less than a core in full view shows
    truth = _view(0.55, 25.0, 1.2, (0.015, 0.01))
    image = draw_core(truth, np.random.default_rng(5), levels=(12, 110, 110))
    inner = _border(truth, 0.077)
    _fill_sector(image, inner, -80.0, 80.0, 110)
    _fill_sector(image, inner, 140.0, 220.0, 110)
    work, recipe, hint = WorkImage.of(image), builtin_recipe("envelope"), _hint_off(truth)
    cands = hinted_candidates(work, recipe, MODEL, hint)
    assert cands and _off(cands[0], inner) < 6.0  # a start the refinement's window (~8 px here) reaches
    monkeypatch.setattr(hint_hough, "MIN_COVERAGE_HIDDEN", MIN_COVERAGE)
    assert hinted_candidates(work, recipe, MODEL, hint) == []


def test_hint_vote_leaves_out_less_covered_circles_beside_one_covered_as_a_core_in_full_view(monkeypatch):
    # the inner border beside the lit wall (as above) and, inside it, a quarter of a smaller circle
    # (as the tube's far rim shows against the lit wall): its candidates would be a second core
    truth = _view(0.55, 25.0, 1.2, (0.015, 0.01))
    image = draw_core(truth, np.random.default_rng(5), levels=(12, 110, 110))
    inner = _border(truth, 0.077)
    _fill_sector(image, inner, -80.0, 80.0, 110)
    _fill_sector(image, inner, 120.0, 240.0, 80, scale=0.85)
    work, recipe, hint = WorkImage.of(image), builtin_recipe("envelope"), _hint_off(truth)
    cands = hinted_candidates(work, recipe, MODEL, hint)
    assert len(cands) == 2 and _off(cands[0], inner) < 4.0  # the inner border and its partner
    monkeypatch.setattr(hint_hough, "MIN_COVERAGE", MIN_COVERAGE_HIDDEN)  # every circle as a core in full view
    assert any(_off(c, inner.axes_scaled(0.85)) < 6.0 for c in hinted_candidates(work, recipe, MODEL, hint))


@pytest.mark.parametrize("x", [0.0, 0.16, 0.3])
def test_hint_vote_frame_share_is_the_share_of_the_circle_the_frame_holds(x):
    # the inner border of a core in the frame, half out of it at the right edge, and wholly out
    truth = _view(0.55, 25.0, 1.2, (x, 0.01))
    hint, centre = truth.rotation[:, 2], truth.translation
    radius = 0.077 / 2
    _, H = hint_hough.hinted_view(MODEL, hint, 0.25)
    t = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    px = MODEL.project((truth.rotation @ np.vstack([radius * np.cos(t), radius * np.sin(t), 0 * t])).T + centre)
    shown = np.mean((px[:, 0] >= 0) & (px[:, 0] <= MODEL.width - 1) & (px[:, 1] >= 0) & (px[:, 1] <= MODEL.height - 1))
    # in the turned view the border is a circle: its centre's image and its radius at the centre's depth
    at = hint_hough._map(H, (MODEL.K @ centre / centre[2])[None, :2])[0]
    rho = 0.25 * MODEL.K[0, 0] * radius / (hint @ centre)
    assert abs(hint_hough.frame_shares(at, np.array([rho]), H, MODEL)[0] - shown) <= 1.5 / hint_hough.FRAME_SAMPLES
    assert (x == 0.16) == (0.3 < shown < 0.7)  # the three cases are what they say


def test_hint_vote_counts_a_circle_partly_out_of_frame_over_its_part_in_the_frame(monkeypatch):
    # the core's centre near the right edge of the frame (the lit wall's side out of it) and its inner
    # border hidden on a third of its half in the frame: under a fifth of its whole perimeter shows (less
    # than MIN_COVERAGE_HIDDEN), over a third of its part in the frame (more than MIN_COVERAGE)
    truth = _view(0.55, 15.0, 1.2, (0.16, 0.01))
    image = draw_core(truth, np.random.default_rng(5), levels=(12, 110, 110))
    inner = _border(truth, 0.077)
    _fill_sector(image, inner, 140.0, 260.0, 110)
    work, recipe, hint = WorkImage.of(image), builtin_recipe("envelope"), _hint_off(truth)
    cands = hinted_candidates(work, recipe, MODEL, hint)
    window = np.clip(0.4 * cands[0].annulus_px(recipe.radius_ratio), 2.0, 15.0)  # detect's first refinement's
    assert _off(cands[0], inner) < window
    monkeypatch.setattr(hint_hough, "frame_shares", lambda centre, radii, H, camera: np.ones(len(radii)))
    assert hinted_candidates(work, recipe, MODEL, hint) == []


def test_hint_vote_takes_no_votes_from_views_more_oblique_than_the_recipe_allows(scene):
    # a hint 75 deg off the view: every ray is far more oblique to it than an aspect ratio of 0.7 allows
    _, image = scene
    hint = np.array([np.sin(np.deg2rad(75.0)), 0.0, np.cos(np.deg2rad(75.0))])
    assert hinted_candidates(WorkImage.of(image), builtin_recipe("envelope"), MODEL, hint) == []


def test_the_merged_contours_are_made_once_per_view(scene, monkeypatch):
    """Asked for by the contour method's fallback and by the detection's second look, they are the
    same candidates, made once."""
    import vision.contour as contour

    work = WorkImage.of(scene[1])
    calls = []
    real = contour._merged
    monkeypatch.setattr(contour, "_merged", lambda *a: calls.append(1) or real(*a))
    rec = builtin_recipe("tags")
    first = contour.merged_candidates(work, rec)
    assert contour.merged_candidates(work, rec) == first and len(calls) == 1


def test_hint_vote_keeps_the_circle_inside_a_better_covered_one_about_the_same_centre():
    # points 1 px apart on two concentric circles: the outer one whole, the inner one on 60 % of it
    t_out = np.linspace(0.0, 2 * np.pi, 754, endpoint=False)
    t_in = np.linspace(0.0, 1.2 * np.pi, 151, endpoint=False)
    centre = np.array([200.0, 150.0])
    radial = np.vstack([np.column_stack([np.cos(t_out), np.sin(t_out)]), np.column_stack([np.cos(t_in), np.sin(t_in)])])
    pts = centre + radial * np.r_[np.full(len(t_out), 120.0), np.full(len(t_in), 40.0)][:, None]
    circles = _nested_circles(pts, radial, centre, np.arange(30.0, 131.0), 1.0, 0.9)
    assert len(circles) == 2
    assert abs(circles[0][1] - 120.0) <= 1.0 and abs(circles[1][1] - 40.0) <= 1.0
    assert circles[0][2] > circles[1][2] >= MIN_COVERAGE


def test_a_winding_edge_darker_outside_is_refused_for_its_polarity_before_its_border_is_sought(monkeypatch):
    # the wound face's outer edge against a dark background, no partner edge either side of it: its
    # polarity refuses it before the partners' edges, the far rim and (the hint picking the solution,
    # 20 deg of tilt) the tube's inside are looked at (those would only say the border cannot be told)
    import vision.detect as detect
    truth, image, rim = _face_edge_view()
    looked = []
    for name in ("border_evidence", "border_by_far_rim", "tube_choice"):
        monkeypatch.setattr(detect, name,
                            lambda *a, _f=getattr(detect, name), _n=name, **k: looked.append(_n) or _f(*a, **k))
    seen = []
    a, why = detect.evaluate_candidate(rim, "contour", image, MODEL, builtin_recipe("paper"), truth.rotation[:, 2],
                                       seen)
    assert a is None and "darker outside than inside" in why and not seen and not looked


def test_hint_settled_pose_is_choose_poses_pick_whatever_the_tube_says():
    from vision.circle_pose import CirclePose
    from vision.detect import choose_pose, hint_settled_pose
    rec = builtin_recipe("tags")  # hint good to 2.5 deg: it picks between solutions over 5 deg apart
    rng = np.random.default_rng(3)
    for _ in range(200):
        n = rng.normal(size=(2, 3))
        n[:, 2] = np.abs(n[:, 2]) + rng.uniform(0.0, 40.0)  # from near-frontal pairs to ones far apart
        poses = tuple(CirclePose(np.array([0.0, 0.0, 0.7]), v / np.linalg.norm(v)) for v in n)
        hint = poses[int(rng.integers(2))].normal + rng.normal(scale=0.02, size=3)
        for h in (hint, None):
            settled = hint_settled_pose(poses, h, rec)
            picks = [choose_pose(poses, h, rec, tube) for tube in (None, 0, 1)]
            if settled is None:  # the tube may change the pick (or there is no hint to pick)
                assert h is None or len({id(p) for p, _, _ in picks}) > 1
            else:  # the tube can only refuse it
                assert all(p is settled or (p is None and why) for p, why, _ in picks)
                assert picks[0][0] is settled
