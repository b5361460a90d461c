"""Reel core detection: the selection policy from an image to the core's pose in the camera frame.

The recipe's methods are tried in order (paper and tag reels: contour, RBrown, Hough; the outer
envelope: Hough, RBrown), the edge methods sharing one edge extraction of the 480p copy. Every
candidate of a method is refined at full resolution (undistorted sub-pixel edge points), its
border (outer or inner) identified by its concentric partner, the other border refined too, the
circle pose solved (closed form, then fitted to both borders at once; a faint outer border, as
the envelope's, refined by :mod:`vision.faint` and fitted with its radius free, the inner one
only where it is clear of the lit tube wall) and gated: recipe ranges, fit, pose uncertainty, axis
against the hint, the dark hole inside the inner border, an evenly lit annulus (strictly for
faint outer borders), the winding's look and, for faint outer borders, the tube's far end
(:mod:`vision.far_end`); for strong borders also the pose's footing: it must not rest on scattered
edge points off the borders' arcs, and the outer border's own axis must agree with the two
borders'. A faint border's candidate that does not settle under the refinement is refined as the
faint partner is (:mod:`vision.faint`), and then its pose must be confirmed by the far end, not
only not contradicted; one refused after its two borders' fit gets further passes, each from where
the last fit puts the inner border, in a narrow window. Which of the two pose solutions is real
is told by the axis hint and by the inside of the core's tube (:mod:`vision.tube`), which must not
contradict each other. The first method that leaves exactly one core, with no other core seen,
wins. Any doubt gives ``found=False`` with the reason.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from calibration.camera_info import CameraModel
from cell.errors import InputError
from motion.pose import frame_with_z
from vision.border import (ANNULUS_MAX_OFF, ANNULUS_MAX_OFF_STRONG, annulus_reason, border_evidence,
                           clear_of_wall, hole_reason, partner_ellipse, winding_reason)
from vision.circle_pose import (CirclePose, ConcentricFit, choose_by_hint, circle_poses, fit_concentric, mean_pose,
                                pose_spread, separation)
from vision.contour import contour_candidates
from vision.edges import WorkImage
from vision.ellipse import Ellipse
from vision.faint import refine_faint
from vision.far_end import far_end_reason
from vision.gating import (Accepted, axis_reason, border_shape_reason, fit_reason, on_arcs, scatter_reason,
                           select_one, shape_reason, spread_reason)
from vision.hough import hough_candidates
from vision.image_io import to_mono8
from vision.rbrown import rbrown_candidates
from vision.recipes import Recipe
from vision.refine import Refined, refine
from vision.tube import tube_choice

__all__ = ["Ellipse", "Detection", "detect_core"]

METHODS = {"contour": contour_candidates, "rbrown": rbrown_candidates, "hough": hough_candidates}
MAX_CANDIDATES = 4        # per method, in the method's order of preference
# Two solutions this close (a near-frontal view) are averaged: the bisector is off by the true tilt,
# which noise can only make look larger than it is, so the bisector is within ~1.5 deg of the truth.
FRONTAL_SEPARATION = np.deg2rad(3.0)
TUBE_MIN_CONTRAST = 6.0  # grey levels between the lit wall and the deep inside, for the tube to tell
AMBIGUOUS = "two pose solutions"  # reasons starting so: the view itself cannot tell them apart
OTHER_CORE_M = 0.015     # a core seen this far from the accepted one is another core: doubt
PARTNER_SUPPORT = 0.3   # the other border counts when this share of it refines
OUTER_AGREEMENT_RAD = np.deg2rad(1.2)  # the outer border's own axis and the two borders' (faint and strong)
FAINT_RADIUS_REL = 0.03  # a faint outer border's fitted radius within this of the core's (the inner
                         # border taken for the outer one is 10 % off)
FAINT_WINDOW = 0.4       # of the gap to the inner border: half-width of the faint outer border's search
INNER_AGREEMENT_RAD = np.deg2rad(4.0)  # the inner border's own axis and the two borders' (both_borders): a
                                       # gross check, the lit tube wall biases the former by up to ~3.5 deg
UNSETTLED_FAR_END_SHARE = 0.3  # a candidate that only the faint refinement settles needs its far end to
                               # confirm the pose on this share of the rim (an unconfirmed one was 3.2 deg off)
OUTERMOST_WINDOW = 0.75  # of the gap between the borders: half-width of the outside-in refinement's search
                         # (from between the borders it reaches the outer one, not the texture 1 gap beyond)
MORE_PASSES = 4           # further passes of a faint candidate, each from the last two-border fit's inner border ...
MORE_PASS_WINDOW_PX = 3.0  # ... refined within this of it
MIN_CLEAR_POINTS = 40    # inner-border points clear of the lit tube wall, for the two borders' fit
MIN_ARC_POINTS_FIT = 40  # strong borders' points on arcs, for the fit without the scattered ones


@dataclass(frozen=True)
class Detection:
    """Result of :func:`detect_core`.

    Attributes
    ----------
    found : bool
    reason : str or None
        Why nothing was found (None when found).
    method : str or None
        ``contour``, ``rbrown`` or ``hough``.
    border : str or None
        ``outer`` or ``inner``: which core border the ellipse is.
    ellipse : Ellipse or None
        The refined border in full-resolution image px.
    reel2cam : pinocchio.SE3 or None
        Reel frame in the camera frame: origin at the centre of the core's front-face circle, z the
        insertion axis (into the reel).
    elapsed_s : float
        Time from the image in memory to the pose, s.
    """

    found: bool
    reason: str | None
    method: str | None
    border: str | None
    ellipse: Ellipse | None
    reel2cam: pin.SE3 | None
    elapsed_s: float


def _as_mono8(image) -> np.ndarray:
    if not isinstance(image, np.ndarray) or image.size == 0:
        raise InputError("detect_core: the image must be a non-empty numpy array")
    return to_mono8(image)


def choose_pose(poses: tuple[CirclePose, CirclePose], hint: np.ndarray | None, recipe: Recipe,
                tube: int | None = None) -> tuple[CirclePose | None, str | None, bool]:
    """The pose solution to take, or None and why no pick is safe; and whether it is the bisector.

    ``tube`` is the solution the tube's inside confirms (:func:`vision.tube.tube_choice`) or None.
    The hint picks when the solutions are more than twice ``hint_error_deg`` apart (the true one
    lies within that of the hint), and the tube must not contradict it; otherwise the tube picks.
    Near-frontal solutions (closer than :data:`FRONTAL_SEPARATION`) the tube cannot tell are
    averaged.
    """
    sep = separation(poses)
    if sep <= FRONTAL_SEPARATION and tube is None:
        return mean_pose(poses), None, True
    hint_decides = hint is not None and sep > 2.0 * np.deg2rad(recipe.hint_error_deg)
    if hint_decides:
        chosen, _, _ = choose_by_hint(poses, hint)
        if tube is not None and poses[tube] is not chosen:
            return None, "the axis hint and the inside of the tube pick different pose solutions", False
        return chosen, None, False
    if tube is not None:
        return poses[tube], None, False
    if hint is None:
        return None, (f"{AMBIGUOUS}: {np.rad2deg(sep):.1f} deg apart, no axis hint and the inside of the "
                      f"tube does not tell"), False
    return None, (f"{AMBIGUOUS}: {np.rad2deg(sep):.1f} deg apart, too close for a hint good to "
                  f"{recipe.hint_error_deg:.1f} deg, and the inside of the tube does not tell"), False


def _refined_pose(ref: Refined, camera: CameraModel, recipe: Recipe, hint: np.ndarray | None,
                  image_f: np.ndarray) -> tuple[CirclePose | None, str | None, bool]:
    """The chosen circle pose of a refined border taken as the OUTER border (scale it for the inner)."""
    outer_r = recipe.core_outer_diameter / 2.0
    poses = circle_poses(ref.ideal, camera.K, outer_r)
    if poses is None:
        return None, "degenerate ellipse", False
    tube = tube_choice(image_f, camera, poses, recipe.radius_ratio * outer_r, recipe.thickness,
                       TUBE_MIN_CONTRAST)
    return choose_pose(poses, hint, recipe, tube)


def evaluate_candidate(candidate: Ellipse, method: str, image_f: np.ndarray, camera: CameraModel,
                       recipe: Recipe, hint: np.ndarray | None, seen: list | None = None
                       ) -> tuple[Accepted | None, str]:
    """Refine, identify the border, solve and gate one candidate; the accepted one or the reason.

    A candidate that does not refine where it is may lie between the two borders (a coarse
    contour of a blurred or dim annulus): unless both borders are wanted, it is refined again with
    a window as wide as the annulus from outside in (:func:`vision.refine.refine` with
    ``outermost``), which settles on the outer border.

    Once the candidate's border is known, its concentric partner (the annulus's other border) is
    refined too where it shows, and the pose is fitted to both borders' points at once (two
    concentric coplanar circles of known radii). The reported ellipse is the outer border's when
    it refined, else the inner one's. A candidate that got as far as a known border, a pose inside
    the recipe and an axis along the hint is a core in view: its centre (m, camera frame) is
    appended to ``seen`` whether or not it passes the remaining checks.

    For faint borders (``recipe.both_borders``) a candidate refused after its two borders' fit,
    with that fit's axis within the hint's tolerance, gets another pass from where the fit puts
    the inner border, refined in a narrow window (:data:`MORE_PASS_WINDOW_PX`), and so on, up to
    :data:`MORE_PASSES` times: a candidate a few px off lets the first refinement's window reach
    the lit tube wall's edge beside the inner border and take it for the border, and each fit
    (which uses only the border's part clear of the wall) starts the next one closer. Each pass
    must pass every check itself; when none does, the first pass's reason stands.
    """
    accepted, why, fit = _evaluate(candidate, method, image_f, camera, recipe, hint, seen)
    for _ in range(MORE_PASSES if recipe.both_borders else 0):
        if accepted is not None or fit is None or axis_reason(fit.pose.normal, hint, recipe) is not None:
            break
        start = partner_ellipse(fit.pose, recipe.core_outer_diameter / 2.0, recipe.radius_ratio, camera)
        if start is None:
            break
        again, why_again, fit = _evaluate(start, method, image_f, camera, recipe, hint, seen, MORE_PASS_WINDOW_PX)
        if again is not None:
            return again, why_again
    return accepted, why


def _evaluate(candidate: Ellipse, method: str, image_f: np.ndarray, camera: CameraModel, recipe: Recipe,
              hint: np.ndarray | None, seen: list | None, window_px: float | None = None
              ) -> tuple[Accepted | None, str, ConcentricFit | None]:
    """One pass of :func:`evaluate_candidate`: the accepted candidate or the reason, and the faint
    borders' two-border fit when one was made (also when a later check refuses).

    ``window_px`` is the candidate's refinement window (half-width, px); None: from the annulus's
    width.
    """
    ratio = recipe.radius_ratio
    outer_r = recipe.core_outer_diameter / 2.0
    why = border_shape_reason(candidate, recipe)  # a candidate may be either border
    if why:
        return None, why, None
    gap = (1.0 - ratio) * candidate.axes_px[1] / 2.0
    window = float(np.clip(0.4 * gap, 2.0, 15.0)) if window_px is None else window_px
    ref = refine(image_f, camera, candidate, window)
    if ref is None and not recipe.both_borders:  # it may lie between the two borders: the outer one, from outside
        ref = refine(image_f, camera, candidate, float(np.clip(OUTERMOST_WINDOW * gap, 2.0, 30.0)), outermost=True)
    unsettled = ref is None and recipe.both_borders
    if unsettled:  # a faint, patchy border that does not settle on its own: weaker evidence
        ref = refine_faint(image_f, camera, candidate, window)
    if ref is None:
        return None, "no ellipse on the full-resolution edges", None
    why = fit_reason(ref.residual_px, ref.support, recipe)
    if why:
        return None, why, None
    # the choice between the two solutions does not depend on the radius (it only scales the centre)
    pose, why, bisector = _refined_pose(ref, camera, recipe, hint, image_f)
    if pose is None:
        return None, why, None
    evidence = border_evidence(image_f, camera, ref, pose, outer_r, ratio)
    border = None if evidence is None else evidence.decide()
    if border is None:
        ev = "" if evidence is None else (f" (inner partner {evidence.inner_partner:.2f}, "
                                          f"outer partner {evidence.outer_partner:.2f})")
        return None, "cannot tell which core border was found" + ev, None
    # the other border: its concentric partner, refined too when it is there
    partner = evidence.inner_curve if border == "outer" else evidence.outer_curve
    gap_p = abs(partner.axes_px[1] - ref.image.axes_px[1]) / 2.0
    if recipe.both_borders and border == "inner":  # the faint outer border, near where the inner one puts it
        other = refine_faint(image_f, camera, partner, float(np.clip(FAINT_WINDOW * gap_p, 2.0, 12.0)))
    else:
        other = refine(image_f, camera, partner, float(np.clip(0.3 * gap_p, 2.0, 8.0)))
    if other is not None and (other.residual_px > recipe.max_residual_px or other.support < PARTNER_SUPPORT):
        other = None
    ref_o, ref_i = (ref, other) if border == "outer" else (other, ref)
    faint_fit = None
    if recipe.both_borders:
        if other is None:
            return None, "only one core border refines (the recipe wants both)", None
        faint_fit, why = _faint_outer_fit(ref_o, ref_i, camera, recipe, hint, image_f, (border, pose))
        if why:
            return None, why, faint_fit
    if border == "inner":
        pose = CirclePose(pose.center * ratio, pose.normal)
    main, main_border = (ref_o, "outer") if ref_o is not None else (ref_i, "inner")
    own_outer = pose if border == "outer" else None  # the outer border's own closed-form pose
    strong_fit = None  # the strong borders' points and their fit
    if bisector:  # near-frontal: the closed-form bisector of the candidate's border
        spread = pose_spread(ref.ideal, ref.cov, camera.K, recipe.border_diameter(border) / 2.0, pose, True)
    elif recipe.both_borders:
        pose, spread = faint_fit.pose, faint_fit.spread
    else:
        borders = [(r.points_ideal, recipe.border_diameter(b) / 2.0)
                   for r, b in ((ref_o, "outer"), (ref_i, "inner")) if r is not None]
        fit = fit_concentric(borders, camera.K, pose)
        if fit is None or fit.rms_px > recipe.max_residual_px:
            return None, "the borders do not fit one circle pose", None
        if ref_o is not None and ref_i is not None and own_outer is None:
            own_outer, _, own_bisector = _refined_pose(ref_o, camera, recipe, hint, image_f)
            own_outer = None if own_bisector else own_outer
        strong_fit = (borders, fit)
        pose, spread = fit.pose, fit.spread
    outer_eq = main.image if main_border == "outer" else main.image.axes_scaled(1.0 / ratio)
    why = shape_reason(outer_eq, recipe) or axis_reason(pose.normal, hint, recipe)
    if why:
        return None, why, faint_fit
    if seen is not None:
        seen.append(pose.center)
    if strong_fit is not None:
        outer_axis = None if ref_i is None or own_outer is None else own_outer.normal
        why = _strong_fit_reason(*strong_fit, camera.K, outer_axis)
        if why:
            return None, why, None
    why = hole_reason(image_f, camera, pose, outer_r, ratio, recipe.thickness)
    if not why:  # a faint outer border merges with the inner one where the annulus is thin
        why = annulus_reason(image_f, camera, pose, outer_r, ratio,
                             ANNULUS_MAX_OFF if recipe.both_borders else ANNULUS_MAX_OFF_STRONG)
    why = why or winding_reason(image_f, camera, pose, outer_r, ratio, recipe.winding_ratio_min,
                                recipe.winding_ratio_max)
    if not why and recipe.both_borders:  # the faint border's pose, checked through the tube's length
        why = far_end_reason(image_f, camera, pose, ratio * outer_r, recipe.thickness,
                             UNSETTLED_FAR_END_SHARE if unsettled else None)
    if why:
        return None, why, faint_fit
    why = spread_reason(spread, recipe)
    if why:
        return None, why, faint_fit
    reel2cam = frame_with_z(pose.normal, pose.center)
    return Accepted(method, main_border, main.image, reel2cam, main.residual_px, main.support, spread), "", faint_fit


def _strong_fit_reason(borders: list[tuple[np.ndarray, float]], fit: ConcentricFit, K: np.ndarray,
                       outer_axis: np.ndarray | None) -> str | None:
    """Why the fit of strong borders (paper, tags) is doubtful although it holds its points, or None.

    ``borders`` are the fit's (ideal px points, radius m), ``outer_axis`` (3,) the outer border's own
    closed-form axis when both borders were fitted (else None). Left out, the points off the
    borders' arcs must not move the axis by more than the fit's spread allows
    (:func:`vision.gating.scatter_reason`), and the outer border's own axis must agree with the two
    borders' within :data:`OUTER_AGREEMENT_RAD` (a biased arc of the inner border tilts the fit).
    """
    c = K @ fit.pose.center
    arcs = [(pts[on_arcs(pts, c[:2] / c[2])], r) for pts, r in borders]
    arcs = [(pts, r) for pts, r in arcs if len(pts)]
    moved, kept = 0.0, sum(len(p) for p, _ in arcs)
    if kept < sum(len(p) for p, _ in borders):
        alone = fit_concentric(arcs, K, fit.pose) if kept >= MIN_ARC_POINTS_FIT else None
        moved = None if alone is None else float(np.arccos(np.clip(alone.pose.normal @ fit.pose.normal, -1, 1)))
    why = scatter_reason(moved, fit.spread)
    if why or outer_axis is None:
        return why
    return _agreement_reason("outer", outer_axis, fit.pose.normal, OUTER_AGREEMENT_RAD)


def _faint_outer_fit(ref_o: Refined, ref_i: Refined, camera: CameraModel, recipe: Recipe,
                     hint: np.ndarray | None, image_f: np.ndarray, found: tuple[str, CirclePose]
                     ) -> tuple[ConcentricFit | None, str]:
    """Both borders fitted to one circle pose with the faint outer border's radius free, and why it
    is refused ('' when it is not); the fit is None when none holds the points.

    ``found`` is the candidate's border (``outer`` or ``inner``) and its chosen pose taken as the
    outer border (:func:`_refined_pose`), which is not solved again here.

    A faint outer border's edge sits a little off its true radius, so it gives the axis by its
    shape and leaves the distance to the inner border's known radius. Of the inner border only
    the points clear of the lit tube wall (:func:`vision.border.clear_of_wall`, by the inner
    border's own pose) are fitted: beside the wall the refinement may follow the wall's far edge
    instead. The fit must hold both borders' points (RMS below the recipe's residual), put the
    outer border within :data:`FAINT_RADIUS_REL` of its radius (the inner border taken for the
    outer is 10 % off), and its axis must agree within :data:`OUTER_AGREEMENT_RAD` with the outer
    border's own closed-form pose and within :data:`INNER_AGREEMENT_RAD` with the inner border's
    (a gross check only: the lit wall biases the inner border's shape).
    """
    ratio = recipe.radius_ratio
    outer_r = recipe.core_outer_diameter / 2.0
    def own_pose(ref: Refined, border: str) -> tuple[CirclePose | None, str | None]:
        if border == found[0]:
            return found[1], None
        return _refined_pose(ref, camera, recipe, hint, image_f)[:2]

    start, why = own_pose(ref_i, "inner")
    if start is None:
        return None, f"inner border: {why}"
    start = CirclePose(start.center * ratio, start.normal)
    clear = clear_of_wall(ref_i.points_ideal, camera.K, start)
    if clear.sum() < MIN_CLEAR_POINTS:
        return None, "too little of the inner border is clear of the lit tube wall"
    fit = fit_concentric([(ref_o.points_ideal, outer_r), (ref_i.points_ideal[clear], ratio * outer_r)], camera.K,
                         start, free=0)
    if fit is None or fit.rms_px > recipe.max_residual_px:
        return None, "the borders do not fit one circle pose"
    off = fit.radii[0] / outer_r - 1.0
    if abs(off) > FAINT_RADIUS_REL:
        return fit, f"the outer border fits a radius {off:+.1%} off the core's (limit {FAINT_RADIUS_REL:.0%})"
    own, why = own_pose(ref_o, "outer")
    if own is None:
        return fit, f"outer border: {why}"
    why = (_agreement_reason("outer", own.normal, fit.pose.normal, OUTER_AGREEMENT_RAD)
           or _agreement_reason("inner", start.normal, fit.pose.normal, INNER_AGREEMENT_RAD))
    return fit, why or ""


def _agreement_reason(border: str, own_axis: np.ndarray, fit_axis: np.ndarray, limit: float) -> str | None:
    """Why a border's own closed-form axis (3,) is more than ``limit`` rad off the two borders' fit's
    axis (3,), or None."""
    ang = float(np.arccos(np.clip(own_axis @ fit_axis, -1.0, 1.0)))
    if ang > limit:
        return (f"the {border} border's own axis is {np.rad2deg(ang):.1f} deg off the two borders' "
                f"(limit {np.rad2deg(limit):.1f} deg)")
    return None


def detect_core(image: np.ndarray, recipe: Recipe, camera: CameraModel, axis_hint: np.ndarray | None = None
                ) -> Detection:
    """Find the one reel core in ``image`` and its pose (see the module docstring).

    Parameters
    ----------
    image : ndarray (H, W) uint8
        The camera image, of the camera model's size.
    recipe : Recipe
    camera : CameraModel
    axis_hint : ndarray (3,) or None
        Approximate insertion direction in the camera frame (into the reel).

    Raises
    ------
    InputError
        Only when ``image`` is not an image (or not of the camera model's size).
    """
    t0 = time.perf_counter()
    img = _as_mono8(image)
    if img.shape != (camera.height, camera.width):
        raise InputError(f"detect_core: image is {img.shape[1]}x{img.shape[0]} but the camera model is "
                         f"{camera.width}x{camera.height}")
    hint = None
    if axis_hint is not None:
        hint = np.asarray(axis_hint, dtype=float).reshape(3)
        if not np.all(np.isfinite(hint)) or np.linalg.norm(hint) < 1e-9:
            raise InputError("detect_core: axis_hint must be a finite non-zero 3-vector")
        hint = hint / np.linalg.norm(hint)
    work = WorkImage.of(img)
    reasons = []
    seen: list[np.ndarray] = []  # centres of every core seen (candidates with a known border), m
    for method in recipe.methods:
        candidates = METHODS[method](work, recipe)[:MAX_CANDIDATES]
        if not candidates:
            reasons.append(f"{method}: no candidate")
            continue
        image_f = work.full_float
        accepted, why = [], []
        for cand in candidates:
            try:
                a, reason = evaluate_candidate(cand, method, image_f, camera, recipe, hint, seen)
            except (np.linalg.LinAlgError, ValueError, FloatingPointError) as exc:  # degenerate geometry
                a, reason = None, f"numerical failure ({exc})"
            (accepted.append(a) if a is not None else why.append(reason))
        best, reason = select_one(accepted)
        if best is not None and any(np.linalg.norm(c - best.reel2cam.translation) > OTHER_CORE_M for c in seen):
            return Detection(False, f"{method}: another core is in view (one that did not pass the checks)",
                             None, None, None, None, time.perf_counter() - t0)
        if best is not None:
            return Detection(True, None, method, best.border, best.ellipse, best.reel2cam,
                             time.perf_counter() - t0)
        if len(accepted) > 1:  # several cores: doubt, and no other method can remove it
            return Detection(False, f"{method}: {reason}", None, None, None, None, time.perf_counter() - t0)
        if any(w.startswith(AMBIGUOUS) for w in why):  # the core is there, its pose undecidable for any method
            return Detection(False, f"{method}: {next(w for w in why if w.startswith(AMBIGUOUS))}", None, None,
                             None, None, time.perf_counter() - t0)
        reasons.append(f"{method}: {why[0] if why else reason}")
    return Detection(False, "; ".join(reasons), None, None, None, None, time.perf_counter() - t0)
