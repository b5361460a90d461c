"""Reel core detection: the selection policy from an image to the core's pose in the camera frame.

The recipe's methods are tried in order (paper and tag reels: contour, RBrown, Hough; the outer
envelope: Hough, RBrown), the edge methods sharing one edge extraction of the 480p copy; when the
Hough's pairs give no candidate or all theirs are refused, a centre vote for borders shaped by the axis
hint does (:mod:`vision.hint_hough`: borders shown on half their perimeter; for faint borders, the
envelope's, before RBrown, for strong ones, paper and tags, the last proposal: a core a post or the
frame's edge hides in large part), and the pose from such a candidate must be confirmed by the tube's
far end (for faint borders, or pinned by its rim); such a candidate is not grown outwards. Every
candidate of a method is refined at full resolution (undistorted sub-pixel edge points), its border
(outer or inner) identified by its concentric partner (for strong borders the tube's far rim must not
tell the other one, and tells it where the partners' edges are too weak to, the pose then confirmed by
the far rim's steps), the other border refined too, the circle pose solved (closed form, then fitted to
both borders at once, a strong outer border alone where its inner partner does not fit it; for strong
borders both refined the axis then by the outer border's shape alone, the inner one's tilted by the
tube's inside; a faint outer border, as the envelope's, refined by :mod:`vision.faint` and fitted with
its radius free, the inner one only where it is clear of the lit tube wall, beside the dim wall at the
face's step onto the wall's ramp (:mod:`vision.wall_ramp`), or, where the tube's far end shows clearly,
with the far rim's points instead of the outer border's, the tube's length pinning the axis; seen nearly
frontally, where only the far rim's search clear of the front border finds it, on the axis it pins) and
gated: recipe ranges (for a faint outer border those of the outer border the pose puts in the image),
fit (the edge support counted over the part of a border in the image; for strong borders a support just
under the limit passes where the tube's far end then confirms the pose), pose uncertainty, axis against
the hint, the dark hole inside the inner border (for strong borders whose hole a post covers on its deep
side: the winding and a tight fit instead), an evenly lit annulus (strictly for faint outer borders),
the winding's look and, for faint outer borders, the tube's far end (:mod:`vision.far_end`; unless its
rim pinned the pose); for strong borders also their polarity (brighter outside) and the pose's footing:
it must not rest on scattered edge points off the borders' arcs, and the outer border's own axis must
agree with the two borders' (more loosely where that axis, the pose's, is precise). A faint border's
candidate that does not settle under the refinement is refined as the faint partner is
(:mod:`vision.faint`), and then its pose must be confirmed by the far end, not only not contradicted
(where the far end confirms a faint border's pose from weaker evidence only in part, a further pass from
that pose must confirm it, and the pose is provisional: the view's only where no confirmed one is; where
it confirms a settled faint pose only in part, a further pass from it that passes every check must agree
with it, and the one the view pins better is taken);
one refused after its two borders' fit gets further passes, each from where the last fit puts the inner
border, in a narrow window; the faint outer partner the inner border predicts is settled
(:mod:`vision.faint`), and when that candidate and its passes are all refused, they are made again with
the partner refined by one narrowed pass; a faint outer partner refused so (in a dark view, seen only on
the film's bright streaks) is refined with each sign of step, and then the pose must be confirmed by the
far end. Which of the two pose solutions is real is told by the axis hint and by the inside of the
core's tube (:mod:`vision.tube`), which must not contradict each other. When no candidate of the contour
method passes, its contours merged with an occluder are looked at too (a neighbour's face may have been
the only proper contour). When no candidate of a method passes, those that reached no core (a dark
contour cut short by the lit tube wall, an inner border that does not refine) are grown to the outermost
strong border within a few annulus widths outside them and evaluated from there (strong borders only:
the paper's and tags' outer border is the strongest step). Of a method's accepted candidates, one whose
pose puts the tube's far rim off where another candidate of the same core found it (that rim pinned the
other's pose) is refused. The first method that leaves exactly one core, with no other core seen, wins (one
whose pose is provisional only where no later method or proposal leaves a confirmed one or a doubt; a faint
core's pose beside cores seen only of another reel type, by their winding, once a further pass confirms it).
When none does, a faint core's candidates whose border the partners' edges could not tell are, as a last
resort, evaluated as the outer and as the inner border through every later check: each counts only where
exactly one reading passes, the tube's far end confirms its pose and so does a further pass from it, and
they must leave one core, with no other core seen. Any doubt gives ``found=False`` with the reason. """

from __future__ import annotations

import time
from dataclasses import astuple, dataclass, replace

import numpy as np
import pinocchio as pin

from calibration.camera_info import CameraModel
from cell.errors import InputError
from motion.pose import frame_with_z
from vision.border import (ANNULUS_MAX_OFF, ANNULUS_MAX_OFF_STRONG, COVERED, COVERED_STRONG, annulus_reason,
                           border_evidence, hole_reason, partner_ellipse, winding_look)
from vision.circle_pose import (CirclePose, ConcentricFit, PoseSpread, choose_by_hint, circle_distances,
                                circle_poses, fit_concentric, mean_pose, on_plane, pose_spread, separation)
from vision.contour import contour_candidates, merged_candidates
from vision.edges import WorkImage
from vision.ellipse import Ellipse
from vision.faint import refine_faint
from vision.far_end import (RIM_MAX_RMS_PX, border_by_far_rim, far_end_check, far_end_reason, far_rim_miss_px,
                            far_rim_points)
from vision.gating import (SAME_CORE_LATERAL_M, Accepted, axis_reason, border_shape_reason,
                           centres_across_and_along, fit_reason, on_arcs, scatter_reason, seen_support, select_one,
                           shape_reason, spread_reason)
from vision.hint_hough import hinted_candidates
from vision.hough import hough_candidates
from vision.image_io import to_mono8
from vision.rbrown import rbrown_candidates
from vision.recipes import Recipe
from vision.refine import Refined, ellipse_change, outermost_ellipse, refine
from vision.tube import tube_choice
from vision.wall_ramp import inner_points_clear_of_wall

__all__ = ["Ellipse", "Detection", "detect_core"]

METHODS = {"contour": contour_candidates, "rbrown": rbrown_candidates, "hough": hough_candidates}
# a method's further candidates, evaluated when none of its first ones passes: the contours merged with
# an occluder, when a proper contour (a neighbour's face) kept the contour method from looking at them
SECOND_LOOK = {"contour": merged_candidates}
MAX_CANDIDATES = 4        # per method, in the method's order of preference
# Two solutions this close (a near-frontal view) are averaged: the bisector is off by the true tilt,
# which noise can only make look larger than it is, so the bisector is within ~1.5 deg of the truth.
FRONTAL_SEPARATION = np.deg2rad(3.0)
TUBE_MIN_CONTRAST = 6.0  # grey levels between the lit wall and the deep inside, for the tube to tell
AMBIGUOUS = "two pose solutions"  # reasons starting so: the view itself cannot tell them apart
OTHER_CORE_M = 0.015     # a core seen this far from the accepted one is another core: doubt (unless another
                         # reel type's, and the faint accepted pose held to a further pass: _other_cores_reason)
FAR_RIM_MISS_PX = 10.0   # RMS: a pose puts the far rim another accepted candidate of its core found within this
                         # (accurate poses <= 5.8 px over the 11 benchmark sets, one 2.3 deg off 16.1 px)
FAR_TOLD_MISS_PX = RIM_MAX_RMS_PX  # RMS: a pose whose border the far rim told puts the rim's steps within the far
                                   # rim search's own hold (accurate tag poses: 99 % <= 1.22 px, at most 1.61 px,
                                   # of 1212 over 13 sets; ellipses between the borders 2.3 deg off: 3.0, 3.2 px)
PARTNER_SUPPORT = 0.3   # the other border counts when this share of it refines
OUTER_AGREEMENT_RAD = np.deg2rad(1.2)  # the outer border's own axis and the two borders' (faint and strong)
PRECISE_OUTER_SPREAD_RAD = np.deg2rad(0.3)     # strong borders: an outer border's own axis this precise
PRECISE_OUTER_AGREEMENT_RAD = np.deg2rad(1.9)  # may lie this far off the two borders' (the pose is on it).
# Over the paper and tag views of 13 sets the candidates 1.2-1.9 deg off had spreads 0.21, 0.16, 0.06 deg and
# own axes 0.67, 0.73, 0.11 deg off the truth (their fits 0.57, 2.15, 1.77 deg); the only other one over 1.2 deg,
# 2.19 deg off, had 0.43 deg and its own axis 1.42 deg off (seed 12's paper view 75). Not for faint borders,
# whose pose is the two borders' fit: over 1.2 deg off, the envelope's accurate fits' outer borders had spreads
# of 0.10-0.47 deg, the inaccurate and wrong ones' 0.11-0.82 deg (a biased shape, not noise, tilts them).
FAINT_RADIUS_REL = 0.03  # a faint outer border's fitted radius within this of the core's (the inner
                         # border taken for the outer one is 10 % off)
FAINT_WINDOW = 0.4       # of the gap to the inner border: half-width of the faint outer border's search
INNER_AGREEMENT_RAD = np.deg2rad(4.0)  # the inner border's own axis and the two borders' (both_borders): a
                                       # gross check, the lit tube wall biases the former by up to ~3.5 deg
UNSETTLED_FAR_END_SHARE = 0.3  # a candidate that only the faint refinement settles needs its far end to
                               # confirm the pose on this share of the rim (an unconfirmed one was 3.2 deg off) ...
FIXED_POINT_FAR_END_SHARE = 0.15  # ... or, a faint border's, on this share, and then a further pass must confirm
                                  # the pose (:func:`_fixed_point`). Over the envelope views of 13 benchmark sets
                                  # 98 such poses had their far end confirm them on under 30 % (none in an empty
                                  # view): 92 accurate, on 6-29 %, and 6 inaccurate (1.3-2.1 deg off, one 9.7 mm
                                  # along the view), on 4-24 %. Of these the further pass refused two (7/71, 19/62)
                                  # and settled two accurately (8/47, 8/203); this share refuses the two it kept
                                  # (2026/110 on 4 %, 20/8 on 14 %)
SCANT_SUPPORT_SHORTFALL = 0.05  # a strong border's edge support this far below the recipe's limit (tags 35-40 %,
SCANT_FAR_END_SHARE = 0.5       # paper 45-50 %) passes when the far end confirms the pose on this share of its rim.
# The support limit alone refused, over the paper and tag views of 13 benchmark sets, every candidate with
# support from 20 % to it that reached a pose: 2 accurate ones (tags 17/208 and 20/163, 39 %) whose far end
# showed on 100 % of its rim, and 11 wrong ones on 15-21 % or where the far end did not show: 5-29 deg off (the
# hint refused them too), and tags 17/100 (39 %, its border taken for the inner one: 2.0 deg, 8.1 mm off), which
# passed every other check
OUTERMOST_WINDOW = 0.75  # of the gap between the borders: half-width of the outside-in refinement's search
                         # (from between the borders it reaches the outer one, not the texture 1 gap beyond)
MORE_PASSES = 4           # further passes of a faint candidate, each from the last two-border fit's inner border ...
MORE_PASS_WINDOW_PX = 3.0  # ... refined within this of it
SAME_START_PX = 0.1       # a further pass from within this of one already made is that one again
MIN_CLEAR_POINTS = 40    # inner-border points clear of the lit tube wall, for the two borders' fit
MIN_ARC_POINTS_FIT = 40  # strong borders' points on arcs, for the fit without the scattered ones
GROW_REACH = 3.0         # of the gap between the borders: how far out of a coreless candidate the outer
                         # border is sought (from a dark contour cut short by the lit wall it is ~2 gaps out)
GROW_MIN_MOVE = 0.25     # of the gap: a grown start closer than this to one already evaluated is that one again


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


@dataclass(frozen=True)
class Undecided:
    """A faint core's candidate whose border its partners' edges cannot tell, as :func:`_evaluate` was
    given it (``settle``: a list was), to be evaluated again as either border (:func:`_either_border`)."""

    candidate: Ellipse
    method: str
    window_px: float | None
    confirm: bool
    outside_in: bool
    settle: bool


@dataclass(frozen=True)
class SeenCore:
    """A core in view (:func:`evaluate_candidate`): a candidate that reached a known border, a pose inside the
    recipe and an axis along the hint, whether or not it passed the later checks.

    Attributes
    ----------
    center : ndarray (3,)
        The pose's centre, m, camera frame.
    other_type : bool
        Refused for its winding (:func:`vision.border.winding_look`), having passed every check before it: a
        core of another reel type (a neighbouring pile's).
    """

    center: np.ndarray
    other_type: bool = False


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
    if _hint_decides(sep, hint, recipe):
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


def _hint_decides(sep: float, hint: np.ndarray | None, recipe: Recipe) -> bool:
    """Whether the axis hint picks between two solutions ``sep`` rad apart (:func:`choose_pose`)."""
    return hint is not None and sep > 2.0 * np.deg2rad(recipe.hint_error_deg)


def hint_settled_pose(poses: tuple[CirclePose, CirclePose], hint: np.ndarray | None, recipe: Recipe
                      ) -> CirclePose | None:
    """The solution :func:`choose_pose` takes whatever the tube's inside says, or None when the tube's
    reading may change the pick.

    Solutions more than :data:`FRONTAL_SEPARATION` and twice ``hint_error_deg`` apart are picked by
    the hint; the tube can then only refuse that pick (by confirming the other solution), so it need
    be read only for a candidate that gets past the checks which do not depend on it.
    """
    sep = separation(poses)
    if sep <= FRONTAL_SEPARATION or not _hint_decides(sep, hint, recipe):
        return None
    return choose_by_hint(poses, hint)[0]


def _tube_pick(poses: tuple[CirclePose, CirclePose], camera: CameraModel, recipe: Recipe, image_f: np.ndarray
               ) -> int | None:
    """The solution of a border taken as the OUTER border that the tube's inside confirms
    (:func:`vision.tube.tube_choice`), or None."""
    outer_r = recipe.core_outer_diameter / 2.0
    return tube_choice(image_f, camera, poses, recipe.radius_ratio * outer_r, recipe.thickness, TUBE_MIN_CONTRAST,
                       None if recipe.both_borders else outer_r)


def _refined_pose(ref: Refined, camera: CameraModel, recipe: Recipe, hint: np.ndarray | None,
                  image_f: np.ndarray) -> tuple[CirclePose | None, str | None, bool]:
    """The chosen circle pose of a refined border taken as the OUTER border (scale it for the inner)."""
    poses = circle_poses(ref.ideal, camera.K, recipe.core_outer_diameter / 2.0)
    if poses is None:
        return None, "degenerate ellipse", False
    return choose_pose(poses, hint, recipe, _tube_pick(poses, camera, recipe, image_f))


def evaluate_candidate(candidate: Ellipse, method: str, image_f: np.ndarray, camera: CameraModel,
                       recipe: Recipe, hint: np.ndarray | None, seen: list | None = None, shaped: bool = False,
                       grown: bool = False, passes: list | None = None, undecided: list | None = None
                       ) -> tuple[Accepted | None, str]:
    """Refine, identify the border, solve and gate one candidate; the accepted one or the reason.

    A candidate that does not refine where it is may lie between the two borders (a coarse
    contour of a blurred or dim annulus): unless both borders are wanted, it is refined again with
    a window as wide as the annulus from outside in (:func:`vision.refine.refine` with
    ``outermost``), which settles on the outer border; not a ``grown`` one, which lies on the
    outermost steps already (:func:`_grown`).

    The border is told by its concentric partner's edge (:meth:`vision.border.BorderEvidence.decide`);
    for strong borders also by the tube's far rim (:func:`vision.far_end.border_by_far_rim`: the two
    readings of the ellipse put it apart by the tube's fixed length, some 12-22 px for a tag core). One
    the two tell differently is refused before it counts as a core in view (an ellipse between the
    borders, its edges misled, is no other core); where the edges are too weak to tell (an annulus as
    dark as the lit tube wall inside it) and lean its way, the far rim tells it, and the pose is then
    weaker evidence: it must put the far rim's steps within :data:`FAR_TOLD_MISS_PX` RMS
    (:func:`_far_told_reason`).

    A strong border (paper, tags) must be brighter outside than inside, as both of a core's are (the
    dark hole inside the annulus, the annulus inside the brighter winding): the wound face's own
    outer edge against a dark background has the core's shape but not its polarity. That is checked
    once the pose's solution is chosen (a pose the view cannot decide says so, for any method), before
    the partners' edges and the far rim are looked at: over the tag views of seeds 2026 and 7 the 46
    such edges (some twice the core, no partner edge, no far rim) took 6 ms each, some 9.5 before.
    Where the axis hint picks the solution (:func:`hint_settled_pose`), the tube's inside, which can
    then only refuse the pick, is read once the border is told.

    Once the candidate's border is known, its concentric partner (the annulus's other border) is
    refined too where it shows, and the pose is fitted to both borders' points at once (two
    concentric coplanar circles of known radii). For strong borders, where the candidate is the outer
    border and its refined inner partner does not fit it (the two borders' fit above the recipe's
    residual: the partner refined partly on the lit tube wall's far edge, a step a few px inside the
    inner border), the pose is the outer border's alone, as where the partner does not refine, and
    must pass the same checks (over the paper and tag views of 13 benchmark sets 9 candidates took
    it: the 6 that passed were 0.52 deg, 0.19 mm across and 3.6 mm along the view off at most; the
    hint refused two 13.8 and 16.6 deg off, the far rim one). The reported ellipse is the outer
    border's when it refined, else the inner one's. A candidate that got as far as a known border,
    a pose inside the recipe and an axis along the hint is a core in view: it is appended to ``seen``
    (:class:`SeenCore`, marked another reel type's where its winding refuses it) whether or not it passes
    the remaining checks (one of scant support only once it has passed them, below).

    For faint borders (``recipe.both_borders``) a candidate refused after its two borders' fit,
    with that fit's axis within the hint's tolerance, gets another pass from where the fit puts
    the inner border, refined in a narrow window (:data:`MORE_PASS_WINDOW_PX`), and so on, up to
    :data:`MORE_PASSES` times: a candidate a few px off lets the first refinement's window reach
    the lit tube wall's edge beside the inner border and take it for the border, and each fit
    (which uses only the border's part clear of the wall) starts the next one closer. Each pass
    must pass every check itself; when none does, the first pass's reason stands. One refused for
    its winding (the reel type) gets none: a pass on the same core cannot change that. ``passes``
    (a view's further passes' starts, whether ``shaped`` and settled, appended to) ends the passes
    at a start within :data:`SAME_START_PX` of one already made alike: other candidates' passes
    often meet on one border.

    A faint outer border predicted by the inner border's pose is settled
    (:func:`vision.faint.refine_faint`: the wall-biased inner pose predicts it several px off on one
    side, and one narrowed pass stops half way to it), except for weaker evidence (``shaped``, or
    a candidate only the faint refinement settles). When the candidate and its further passes are
    all refused so, they are made again with the partner refined by one narrowed pass, as before
    settling: settled, the two borders' fit may leave the outer border's own shape, biased
    elsewhere, beyond the agreement check, or its support below the partner's share.

    A faint outer partner refused as its dominant sign of step refines it is refined as brighter
    and as darker outside (:func:`_either_sign`), and the candidate is then weaker evidence, as one
    only the faint refinement settles.

    A faint border's pose from weaker evidence whose far end shows where the pose puts it on less than
    :data:`UNSETTLED_FAR_END_SHARE` of its rim, but on at least :data:`FIXED_POINT_FAR_END_SHARE`, and
    does not contradict it, is provisional (:attr:`vision.gating.Accepted.provisional`): a further pass
    from where it puts the inner border must pass too and give the same core (:func:`_fixed_point`), and
    a confirmed pose of the view goes before it (:func:`vision.gating.select_one`, :func:`detect_core`).
    A settled one's (not weaker evidence) confirmed so on less than :data:`UNSETTLED_FAR_END_SHARE` (or where too
    little of the far end shows) is partly confirmed (:attr:`vision.gating.Accepted.partly_confirmed`): the
    further pass is made too, and where it passes every check it must give the same core and the pose the view
    pins better is taken (:func:`_fixed_point`, not ``required``); where it is refused the pose stands.

    The recipe's ranges (:func:`vision.gating.shape_reason`) are those of the outer border: the strong
    one's refined ellipse, or the faint one's as the pose puts it in the image (the circle of the core's
    radius projected). A faint outer border's own ellipse is loose where it shows on a short arc only (a
    core partly out of frame, a dark view): its points lie on the border, and the two borders' fit holds
    them with the radius free, but the conic through them was 241 px long for a border 371 px long (seed
    13's view 131, out of frame) and 128 px for one 394 px (seed 15's view 281, dark) where the fits'
    poses were 0.04-0.31 deg off. Over the envelope views of the 13 benchmark sets every other
    candidate the two verdicts were made on got the same one (three other cores in view, 273-298 px,
    refused by both).

    A ``shaped`` candidate (its shape from the axis hint, not from the image:
    :func:`vision.hint_hough.hinted_candidates`) is weaker evidence, as one only the faint
    refinement settles: a faint border's pose from it must be confirmed by the far end, and so must a
    strong border's (:func:`vision.far_end.far_end_reason` on :data:`UNSETTLED_FAR_END_SHARE` of the rim:
    over the tag views of 13 benchmark sets the four strong poses from the vote it confirmed, 58-84 %,
    were 0.31 deg off the axis at most; it refused one 0.01 deg off on 25 %, set 18's view 157, and, with
    the vote on other budgets or with the faint borders' wall test, two 1.0 and 2.2 deg off on 21 and 23 %).

    A strong border whose edge support lies just under the recipe's limit (within
    :data:`SCANT_SUPPORT_SHORTFALL`: a core close up, partly out of frame) is weaker evidence too: its
    pose must be confirmed by the far end on :data:`SCANT_FAR_END_SHARE` of the rim (a border so scant
    told wrongly by its partners' edges passed every other check 2.0 deg off). Until it is, it is no core
    in view (not appended to ``seen``): refused, it is a coreless candidate, as where the limit refused it.
    """
    settled: list = []
    accepted, why = _with_passes(candidate, method, image_f, camera, recipe, hint, seen, shaped, grown, passes, settled,
                                 undecided)
    if accepted is None and settled:  # its settled faint partner refused: as the single narrowed pass refines it
        accepted, why_single = _with_passes(candidate, method, image_f, camera, recipe, hint, seen, shaped, grown,
                                            passes, None, undecided)
        why = why_single if accepted is not None else why
    return accepted, why


def _with_passes(candidate: Ellipse, method: str, image_f: np.ndarray, camera: CameraModel, recipe: Recipe,
                 hint: np.ndarray | None, seen: list | None, shaped: bool, grown: bool, passes: list | None,
                 settle: list | None, undecided: list | None = None) -> tuple[Accepted | None, str]:
    """The first pass of :func:`evaluate_candidate` and its further passes, the faint partner settled
    (``settle`` a list, appended to when that was done; :func:`_evaluate`) or refined by one narrowed
    pass (None); ``passes`` holds the starts made alike (``shaped``, settled or not), ``undecided`` (a
    list) the passes whose border the partners' edges could not tell (:class:`Undecided`)."""
    accepted, why, fit = _evaluate(candidate, method, image_f, camera, recipe, hint, seen, confirm=shaped,
                                   outside_in=not grown, settle=settle, undecided=undecided)
    alike = (shaped, settle is not None)
    for _ in range(MORE_PASSES if recipe.both_borders else 0):
        if accepted is not None or fit is None or axis_reason(fit.pose.normal, hint, recipe) is not None:
            break
        start = partner_ellipse(fit.pose, recipe.core_outer_diameter / 2.0, recipe.radius_ratio, camera)
        if start is None or (passes is not None and any(c == alike and _same_start(start, p) for p, c in passes)):
            break
        if passes is not None:
            passes.append((start, alike))
        again, why_again, fit = _evaluate(start, method, image_f, camera, recipe, hint, seen, MORE_PASS_WINDOW_PX,
                                          shaped, settle=settle, undecided=undecided)
        if again is not None:
            accepted, why = again, why_again
            break
    if accepted is not None and (accepted.provisional or accepted.partly_confirmed):
        return _fixed_point(accepted, method, image_f, camera, recipe, hint, seen, shaped, settle,
                            required=accepted.provisional)
    return accepted, why


def _fixed_point(first: Accepted, method: str, image_f: np.ndarray, camera: CameraModel, recipe: Recipe,
                 hint: np.ndarray | None, seen: list | None, shaped: bool, settle: list | None,
                 border_as: str | None = None, required: bool = True) -> tuple[Accepted | None, str]:
    """A faint pose of weaker evidence (``first``: provisional, :attr:`vision.gating.Accepted.provisional`,
    or of a border only the later checks told, :func:`_either_border`) or partly confirmed (not ``required``,
    below) held to a further pass from where it puts the inner border, refined within
    :data:`MORE_PASS_WINDOW_PX` (``border_as``: the border taken to be the inner one, not told by the
    partners' edges): that pass must pass every check and give the same
    core within :data:`vision.gating.AGREE_ALONG_M` along the view (:func:`vision.gating.select_one` of the
    two, whose pick is returned: a confirmed one before a provisional one); else the reason. The
    refinement of a border a few px off may follow the lit tube wall's edge, and its pose, weakly
    confirmed, is then not where its own result leads.

    Not ``required`` (a settled pose the far end confirms only in part,
    :attr:`vision.gating.Accepted.partly_confirmed`), a further pass that is refused leaves ``first`` as it
    is; one that passes must still agree, and the pick is returned. Over the envelope views of 13 benchmark
    sets 178 poses were partly confirmed (none in an empty view): 170 accurate, 8 inaccurate (1.1-1.8 deg off
    the axis). Their further pass was refused for 10 (9 accurate ones, mostly by the outer border's own axis
    1.3-1.7 deg off the two borders': required, it lost set 11's view 146), agreed with the other 168, and was
    picked for 139; the 132 accurate ones it was picked for moved 0.03 deg nearer the truth on average (0.34
    deg away at most), and the views' 5 inaccurate poses became 3 accurate (14/188, 16/179, 17/245) and one
    1.77 -> 1.23 deg off (20/8)."""
    pose = CirclePose(first.reel2cam.translation, first.reel2cam.rotation[:, 2])
    start = partner_ellipse(pose, recipe.core_outer_diameter / 2.0, recipe.radius_ratio, camera)
    if start is None:
        return None, "the pose puts the inner border behind the camera"
    again, why, _ = _evaluate(start, method, image_f, camera, recipe, hint, seen, MORE_PASS_WINDOW_PX, shaped,
                              settle=settle, border_as=border_as)
    if again is None:
        return (None, f"a pose of weaker evidence is refused on a further pass: {why}") if required else (first, "")
    best, why = select_one([first, again])
    if best is None:
        return None, f"a pose of weaker evidence and its further pass disagree: {why}"
    return best, ""


def _same_start(a: Ellipse, b: Ellipse) -> bool:
    """Whether two starts lie within :data:`SAME_START_PX` of each other (centre, semi-axes and the
    turn of the axes as far as it moves the curve)."""
    turn = np.deg2rad(abs((a.angle_deg - b.angle_deg + 90.0) % 180.0 - 90.0))
    return (ellipse_change(a, b) <= SAME_START_PX
            and (a.axes_px[0] - a.axes_px[1]) / 2.0 * np.sin(turn) <= SAME_START_PX)


def _evaluate(candidate: Ellipse, method: str, image_f: np.ndarray, camera: CameraModel, recipe: Recipe,
              hint: np.ndarray | None, seen: list | None, window_px: float | None = None, confirm: bool = False,
              outside_in: bool = True, settle: list | None = None, undecided: list | None = None,
              border_as: str | None = None) -> tuple[Accepted | None, str, ConcentricFit | None]:
    """One pass of :func:`evaluate_candidate`: the accepted candidate or the reason, and the faint
    borders' two-border fit when one was made (also when a later check refuses).

    ``window_px`` is the candidate's refinement window (half-width, px); None: from the annulus's
    width. ``confirm``: a faint border's pose must be confirmed by the far end (as an unsettled
    candidate's). ``outside_in``: a strong candidate that does not refine is refined from outside in.
    ``settle`` (a list): a faint outer border predicted by the inner one's pose is settled
    (:func:`vision.faint.refine_faint`), and True appended, unless the candidate is weaker evidence
    (``confirm`` or unsettled); None: refined by one narrowed pass. ``undecided`` (a list): a faint core's
    candidate whose border the partners' edges cannot tell is appended to it (:class:`Undecided`), and
    refused; ``border_as`` (``outer`` or ``inner``): the border is taken to be that one instead
    (:func:`_either_border`).
    """
    ratio = recipe.radius_ratio
    outer_r = recipe.core_outer_diameter / 2.0
    why = border_shape_reason(candidate, recipe)  # a candidate may be either border
    if why:
        return None, why, None
    gap = candidate.annulus_px(ratio)
    window = float(np.clip(0.4 * gap, 2.0, 15.0)) if window_px is None else window_px
    ref = refine(image_f, camera, candidate, window)
    if ref is None and outside_in and not recipe.both_borders:  # it may lie between the borders: the outer one
        ref = refine(image_f, camera, candidate, float(np.clip(OUTERMOST_WINDOW * gap, 2.0, 30.0)), outermost=True)
    unsettled = ref is None and recipe.both_borders
    if unsettled:  # a faint, patchy border that does not settle on its own: weaker evidence
        ref = refine_faint(image_f, camera, candidate, window)
    if ref is None:
        return None, "no ellipse on the full-resolution edges", None
    support = seen_support(ref.image, ref.support, image_f.shape)
    why = fit_reason(ref.residual_px, support, recipe, 0.0 if recipe.both_borders else SCANT_SUPPORT_SHORTFALL)
    if why:
        return None, why, None
    scant = support < recipe.min_support  # a strong border's scant support: the far end must confirm the pose
    # the choice between the two solutions does not depend on the radius (it only scales the centre)
    poses = circle_poses(ref.ideal, camera.K, outer_r)
    if poses is None:
        return None, "degenerate ellipse", None
    pose, bisector = hint_settled_pose(poses, hint, recipe), False  # then the tube is read once the border is told
    tube_read = pose is None
    if tube_read:
        pose, why, bisector = choose_pose(poses, hint, recipe, _tube_pick(poses, camera, recipe, image_f))
        if pose is None:
            return None, why, None
    if not recipe.both_borders and ref.contrast < 0:  # strong: hole darker than annulus, annulus than winding
        return None, "the refined border is darker outside than inside (no core border is: a winding's edge)", None
    evidence = border_evidence(image_f, camera, ref, pose, outer_r, ratio)
    border = None if evidence is None else border_as or evidence.decide()
    if border is None and evidence is not None and recipe.both_borders and undecided is not None:
        undecided.append(Undecided(candidate, method, window_px, confirm, outside_in, settle is not None))
    as_outer, far_told = pose, False  # the far rim tells strong borders (a faint core's one-border axis is wall-biased)
    if border is None and evidence is not None and not recipe.both_borders:  # the edges too weak to tell
        by_far = border_by_far_rim(image_f, camera, as_outer, ratio * outer_r, recipe.thickness, ratio)
        far_told = by_far is not None and evidence.leans_to(by_far)
        border = by_far if far_told else None
    if border is None:
        ev = "" if evidence is None else (f" (inner partner {evidence.inner_partner:.2f}, "
                                          f"outer partner {evidence.outer_partner:.2f})")
        return None, "cannot tell which core border was found" + ev, None
    if not tube_read:  # the hint's pick: the tube must not confirm the other solution
        _, why, _ = choose_pose(poses, hint, recipe, _tube_pick(poses, camera, recipe, image_f))
        if why:
            return None, why, None
    # the other border: its concentric partner, refined too when it is there
    partner = evidence.inner_curve if border == "outer" else evidence.outer_curve
    gap_p = abs(partner.axes_px[1] - ref.image.axes_px[1]) / 2.0
    if recipe.both_borders and border == "inner":  # the faint outer border, near where the inner one puts it
        settling = settle is not None and not (unsettled or confirm)
        if settling:
            settle.append(True)
        window = float(np.clip(FAINT_WINDOW * gap_p, 2.0, 12.0))
        other = _usable(refine_faint(image_f, camera, partner, window, settling), recipe, image_f.shape)
        if other is None:  # the film's contrast not the sign most normals' strongest steps have
            other, unsettled = _either_sign(image_f, camera, partner, window, settling, recipe), True
    else:
        other = _usable(refine(image_f, camera, partner, float(np.clip(0.3 * gap_p, 2.0, 8.0))), recipe,
                        image_f.shape)
    ref_o, ref_i = (ref, other) if border == "outer" else (other, ref)
    faint_fit, rim = None, None
    if recipe.both_borders:
        if other is None:
            return None, "only one core border refines (the recipe wants both)", None
        faint_fit, why, rim = _faint_outer_fit(ref_o, ref_i, camera, recipe, hint, image_f, (border, pose))
        if why:
            return None, why, faint_fit
    if border == "inner":
        pose = CirclePose(pose.center * ratio, pose.normal)
    main, main_border = (ref_o, "outer") if ref_o is not None else (ref_i, "inner")
    own_outer = pose if border == "outer" else None  # the outer border's own closed-form pose
    strong_fit = None  # the strong borders' points and their fit
    if bisector:  # near-frontal: the closed-form bisector of the candidate's border
        rim = None  # (a far rim pinned the two borders' pose, not this one)
        spread = pose_spread(ref.ideal, ref.cov, camera.K, recipe.border_diameter(border) / 2.0, pose, True)
    elif recipe.both_borders:
        pose, spread = faint_fit.pose, faint_fit.spread
    else:
        borders = [(r.points_ideal, recipe.border_diameter(b) / 2.0)
                   for r, b in ((ref_o, "outer"), (ref_i, "inner")) if r is not None]
        fit = fit_concentric(borders, camera.K, pose)
        if (fit is None or fit.rms_px > recipe.max_residual_px) and border == "outer" and ref_i is not None:
            ref_i, borders = None, borders[:1]  # the inner partner on the lit wall: the outer border alone
            fit = fit_concentric(borders, camera.K, pose)
        if fit is None or fit.rms_px > recipe.max_residual_px:
            return None, "the borders do not fit one circle pose", None
        if ref_o is not None and ref_i is not None and own_outer is None:
            own_outer, _, own_bisector = _refined_pose(ref_o, camera, recipe, hint, image_f)
            own_outer = None if own_bisector else own_outer
        strong_fit = (borders, fit)
        pose, spread = fit.pose, fit.spread
        if ref_o is not None and ref_i is not None and own_outer is not None:
            pose, spread = _on_outer_axis(borders, fit, own_outer.normal, camera.K)
    outer_eq = (partner_ellipse(pose, outer_r, 1.0, camera) if recipe.both_borders else  # (see the docstring)
                main.image if main_border == "outer" else main.image.axes_scaled(1.0 / ratio))
    if outer_eq is None:
        return None, "the pose puts the outer border behind the camera", faint_fit
    why = shape_reason(outer_eq, recipe) or axis_reason(pose.normal, hint, recipe)
    if why:
        return None, why, faint_fit
    if not (far_told or recipe.both_borders):  # the border the edges told: the far rim must not tell the other
        by_far = border_by_far_rim(image_f, camera, as_outer, ratio * outer_r, recipe.thickness, ratio)
        if by_far not in (None, border):
            return None, f"the partners' edges tell the {border} border, the tube's far rim the {by_far} one", None
    if seen is not None and not scant:  # a scant one is a core in view once confirmed (refused, it reached none:
        seen.append(SeenCore(pose.center))  # a coreless candidate, grown outwards as before its support passed)
    if strong_fit is not None:
        outer_own = None if ref_i is None or own_outer is None else (ref_o, own_outer)
        why = _strong_fit_reason(*strong_fit, camera.K, outer_own)
        if why:
            return None, why, None
    why = hole_reason(image_f, camera, pose, outer_r, ratio, recipe.thickness, not recipe.both_borders,
                      main.residual_px)
    if not why:  # a faint outer border merges with the inner one where the annulus is thin
        max_off, covered = ((ANNULUS_MAX_OFF, COVERED) if recipe.both_borders else
                            (ANNULUS_MAX_OFF_STRONG, COVERED_STRONG))
        why = annulus_reason(image_f, camera, pose, outer_r, ratio, max_off, covered)
    if why:
        return None, why, faint_fit
    why, streaky = winding_look(image_f, camera, pose, outer_r, ratio, recipe.winding_ratio_min,
                                recipe.winding_ratio_max, one_occluder=True)
    if why:  # the reel type, by the winding round the core: a further pass on the same core cannot change it
        if seen is not None and not scant:  # the core in view (appended above) is another reel type's
            seen[-1] = replace(seen[-1], other_type=True)
        return None, why, None
    # a faint border's pose the far end confirms only in part: provisional from weaker evidence, else partly confirmed
    provisional = partly = False
    if recipe.both_borders and rim is None:  # the faint border's pose, checked through the tube's length
        weaker = unsettled or confirm
        why, share = far_end_check(image_f, camera, pose, ratio * outer_r, recipe.thickness,
                                   FIXED_POINT_FAR_END_SHARE if weaker else None)
        in_part = not why and (share is None or share < UNSETTLED_FAR_END_SHARE)
        provisional, partly = in_part and weaker, in_part and not weaker
    elif far_told:  # a strong border only the far rim told, weaker evidence: the pose must put it on its steps
        why = _far_told_reason(image_f, camera, pose, ratio * outer_r, recipe.thickness)
    if not why and (confirm or scant) and not recipe.both_borders:  # strong, weaker evidence: the far end confirms
        why = far_end_reason(image_f, camera, pose, ratio * outer_r, recipe.thickness,  # (scant: the larger share)
                             SCANT_FAR_END_SHARE if scant else UNSETTLED_FAR_END_SHARE)
    if why:
        return None, why, faint_fit
    why = spread_reason(spread, recipe, streaky)
    if why:
        return None, why, faint_fit
    if seen is not None and scant:
        seen.append(SeenCore(pose.center))
    reel2cam = frame_with_z(pose.normal, pose.center)
    return (Accepted(method, main_border, main.image, reel2cam, spread, rim, provisional, partly), "",
            faint_fit)


def _either_border(u: Undecided, image_f: np.ndarray, camera: CameraModel, recipe: Recipe, hint: np.ndarray | None
                   ) -> tuple[Accepted | None, str]:
    """A faint core's candidate whose border the partners' edges could not tell (``u``), evaluated as the
    outer and as the inner border through every later check (:func:`_evaluate` with ``border_as``): the
    accepted one when exactly one passes, the tube's far end confirms its pose (its far rim pinned it, or it
    shows where the pose puts it on :data:`UNSETTLED_FAR_END_SHARE` of the rim: the pose is neither
    provisional nor partly confirmed) and a further pass from it does too (:func:`_fixed_point`), else None;
    and why not.

    The later checks tell the border again: the other border must refine, the two borders' fit hold both
    with the outer radius within :data:`FAINT_RADIUS_REL`, the dark hole lie inside the inner border and
    the annulus be evenly lit. Forced to the border the edges did NOT tell, none of the 2015 envelope
    candidates of 13 benchmark sets that the edges did tell passed them. Of their 107 undecided ones, 28
    passed as exactly one border, each the true one, but two 7.5 and 12 mm off along the view (13/290,
    20/278): the further pass refuses both (5.3 mm apart; refused) and confirms the 26 accurate ones.
    """
    accepted, why = [], []
    for border in ("outer", "inner"):
        a, reason, _ = _evaluate(u.candidate, u.method, image_f, camera, recipe, hint, None, u.window_px, u.confirm,
                                 u.outside_in, [] if u.settle else None, border_as=border)
        (accepted.append(a) if a is not None else why.append(f"as the {border} border, {reason}"))
    if len(accepted) != 1:
        return None, "it passes as either border" if accepted else "; ".join(why)
    a = accepted[0]
    if a.provisional or a.partly_confirmed:  # its far end, checked in _evaluate, shows on under the share wanted
        return None, f"the tube's far end confirms the pose on less than {UNSETTLED_FAR_END_SHARE:.0%} of it"
    return _fixed_point(a, u.method, image_f, camera, recipe, hint, None, u.confirm, [] if u.settle else None,
                        border_as="inner")


def _either_border_outcome(undecided: list[Undecided], image_f: np.ndarray, camera: CameraModel, recipe: Recipe,
                           hint: np.ndarray | None, seen: list) -> tuple[Detection | None, str | None]:
    """The last resort of a faint core: the one core that the ``undecided`` candidates leave as either
    border (:func:`_either_border`; :func:`vision.gating.select_one` of the accepted ones), no other core
    ``seen``; else None and why (None when none passed). ``elapsed_s`` of the detection is left 0."""
    accepted = [a for a in (_either_border(u, image_f, camera, recipe, hint)[0] for u in undecided) if a is not None]
    if not accepted:
        return None, None
    best, reason = select_one(accepted)
    if best is not None and _other_cores(seen, best):
        return None, "as either border: another core is in view (one that did not pass the checks)"
    if best is None:
        return None, f"as either border: {reason}"
    return Detection(True, None, best.method, best.border, best.ellipse, best.reel2cam, 0.0), None


def _on_outer_axis(borders: list[tuple[np.ndarray, float]], fit: ConcentricFit, outer_axis: np.ndarray,
                   K: np.ndarray) -> tuple[CirclePose, PoseSpread]:
    """The pose of strong borders (paper, tags) both refined: on the outer border's own axis, the centre
    both borders' known radii give; and its spread, each part the larger of this fit's and ``fit``'s.

    ``borders`` are the outer and the inner border's (ideal px points, radius m), ``fit`` their fit,
    ``outer_axis`` (3,) the outer border's own closed-form axis. The inner border's arc is the face
    against the tube's inside, lit wall and far edge, and its shape tilts the two borders' fit: over the
    718 paper poses accepted on seeds 2026/7/8/11/14/16/19/20 the fit's axis was 0.87 deg off the truth
    at the 99th percentile (1.09 at most, three inaccurate), the outer border's own 0.30 (0.63). The
    outer border alone puts the face twice as far off along the view (mean 0.58 -> 1.03 mm on seed
    11's), so the centre is both borders' fit on that axis. The gate sees no less spread than the two
    borders' fit's (this fit's axis spread is 0). ``fit`` when this fit fails.
    """
    placed = _on_axis(borders, K, CirclePose(fit.pose.center, outer_axis), fit.spread)
    return (fit.pose, fit.spread) if placed is None else (placed.pose, placed.spread)


def _on_axis(borders: list[tuple[np.ndarray, float]], K: np.ndarray, start: CirclePose, axis_spread: PoseSpread,
             free: int | None = None) -> ConcentricFit | None:
    """``borders`` fitted on the axis of ``start`` held (:func:`vision.circle_pose.fit_concentric` with
    ``fit_normal=False``: the centre, and the ``free`` border's radius), its spread each part the larger of
    this fit's and ``axis_spread`` (that of the fit that gave the axis: a pose fitted with its axis held,
    spread 0 there, is no surer than it); None when the fit fails."""
    placed = fit_concentric(borders, K, start, free=free, fit_normal=False)
    if placed is None:
        return None
    return replace(placed, spread=PoseSpread(*map(max, astuple(placed.spread), astuple(axis_spread))))


def _far_told_reason(image_f: np.ndarray, camera: CameraModel, pose: CirclePose, inner_radius: float,
                     thickness: float) -> str | None:
    """Why a pose whose border only the tube's far rim told (:func:`vision.far_end.border_by_far_rim`) is
    not confirmed by it, or None: its far rim must show and lie within :data:`FAR_TOLD_MISS_PX` RMS of the
    rim's step points (:func:`vision.far_end.far_rim_miss_px`). An ellipse between the two borders, which
    neither partner's edge shows, passes the far rim's border test by its scale but tilts the axis."""
    miss = far_rim_miss_px(image_f, camera, pose, inner_radius, thickness)
    if miss is None:
        return "too little of the tube's far end shows to confirm the border it told"
    if miss > FAR_TOLD_MISS_PX:
        return (f"the pose puts the tube's far rim {miss:.1f} px RMS off its steps (limit {FAR_TOLD_MISS_PX:.1f} px "
                f"where the far rim told the border)")
    return None


def _usable(ref: Refined | None, recipe: Recipe, shape: tuple[int, int]) -> Refined | None:
    """``ref`` when it counts as the candidate's other border (its fit residual within the recipe's and
    :data:`PARTNER_SUPPORT` of the part of it in the image refined), else None."""
    if ref is None or ref.residual_px > recipe.max_residual_px or seen_support(ref.image, ref.support,
                                                                                shape) < PARTNER_SUPPORT:
        return None
    return ref


def _either_sign(image_f: np.ndarray, camera: CameraModel, predicted: Ellipse, window: float, settle: bool,
                 recipe: Recipe) -> Refined | None:
    """The faint outer border near ``predicted`` refined as brighter and as darker outside
    (:func:`vision.faint.refine_faint`), the usable one (:func:`_usable`) of larger support, or None.

    In a dark view the film is a little darker than the face at most angles, too little for a
    normal to count, while its bright streaks step up from the face: each normal's strongest step,
    noise there, is more often of the sign that does not show the border.
    """
    refs = [_usable(refine_faint(image_f, camera, predicted, window, settle, p), recipe, image_f.shape)
            for p in (1.0, -1.0)]
    refs = [r for r in refs if r is not None]
    return max(refs, key=lambda r: r.support) if refs else None


def _strong_fit_reason(borders: list[tuple[np.ndarray, float]], fit: ConcentricFit, K: np.ndarray,
                       outer_own: tuple[Refined, CirclePose] | None) -> str | None:
    """Why the fit of strong borders (paper, tags) is doubtful although it holds its points, or None.

    ``borders`` are the fit's (ideal px points, radius m; the outer border's first), ``outer_own`` the
    refined outer border and its own closed-form pose when both borders were fitted (else None). Left
    out, the points off the borders' arcs must not move the axis by more than the fit's spread allows
    (:func:`vision.gating.scatter_reason`), and the outer border's own axis must agree with the two
    borders' within :data:`OUTER_AGREEMENT_RAD` (a biased arc of the inner border tilts the fit), or,
    where that axis is precise (its spread under the outer border's fit uncertainty,
    :func:`vision.circle_pose.pose_spread`, within :data:`PRECISE_OUTER_SPREAD_RAD`: a long clean arc),
    within :data:`PRECISE_OUTER_AGREEMENT_RAD`: the pose lies on that axis (:func:`_on_outer_axis`), and
    the inner border's arc tilts the two borders' fit by up to some 2 deg.
    """
    c = K @ fit.pose.center
    arcs = [(pts[on_arcs(pts, c[:2] / c[2])], r) for pts, r in borders]
    arcs = [(pts, r) for pts, r in arcs if len(pts)]
    moved, kept = 0.0, sum(len(p) for p, _ in arcs)
    if kept < sum(len(p) for p, _ in borders):
        alone = fit_concentric(arcs, K, fit.pose) if kept >= MIN_ARC_POINTS_FIT else None
        moved = None if alone is None else float(np.arccos(np.clip(alone.pose.normal @ fit.pose.normal, -1, 1)))
    why = scatter_reason(moved, fit.spread)
    if why or outer_own is None:
        return why
    ref_o, own = outer_own
    why = _agreement_reason("outer", own.normal, fit.pose.normal, OUTER_AGREEMENT_RAD)
    if why is None:
        return None
    spread = pose_spread(ref_o.ideal, ref_o.cov, K, borders[0][1], own)  # only here: some 5 ms CPU
    if spread is None or spread.axis > PRECISE_OUTER_SPREAD_RAD:
        return why
    return _agreement_reason("outer", own.normal, fit.pose.normal, PRECISE_OUTER_AGREEMENT_RAD)


def _faint_outer_fit(ref_o: Refined, ref_i: Refined, camera: CameraModel, recipe: Recipe,
                     hint: np.ndarray | None, image_f: np.ndarray, found: tuple[str, CirclePose]
                     ) -> tuple[ConcentricFit | None, str, np.ndarray | None]:
    """Both borders fitted to one circle pose with the faint outer border's radius free, why it is
    refused ('' when it is not), and the tube's far rim points (N, 2) ideal px when they pinned it (see
    below; else None); the fit is None when none holds the points.

    ``found`` is the candidate's border (``outer`` or ``inner``) and its chosen pose taken as the
    outer border (:func:`_refined_pose`), which is not solved again here.

    A faint outer border's edge sits a little off its true radius, so it gives the axis by its
    shape and leaves the distance to the inner border's known radius. Of the inner border only
    the points clear of the lit tube wall are fitted (by the inner border's own pose,
    :func:`vision.border.wall_slope`): those where the ray past the border heads inwards, and where
    it heads outwards below :data:`vision.border.WALL_SLOPE_MAX` (the wall behind seen grazing, dim)
    the face's step onto the wall's ramp (:func:`vision.wall_ramp.face_edge_beside_wall`; the
    steepest step lies inside the border there, all on one side of the hole); beside the lit wall
    the refinement may follow the wall's far edge instead. The fit must hold both borders' points
    (RMS below the recipe's residual), put the outer border within :data:`FAINT_RADIUS_REL` of its
    radius (the inner border taken for the outer is 10 % off), and its axis must agree within
    :data:`OUTER_AGREEMENT_RAD` with the outer border's own closed-form pose and within
    :data:`INNER_AGREEMENT_RAD` with the inner border's (a gross check only: the lit wall biases
    the inner border's shape).

    Where the tube's far end shows clearly (:func:`_pinned_by_far_rim`, searched from the fit's
    axis, else the hint's), the pose is instead the inner border's clear points and the far rim's
    fitted at once (the far rim a reel thickness down the axis): the tube's length pins the axis
    that the faint outer border's shape gives only loosely, and the agreement checks, which guard
    that shape, give way to the fit holding both (RMS below the recipe's residual). So does the
    two borders' fit itself when it does not hold (the far rim then searched from the inner
    border's own axis, else the hint's): the outer border must then still lie at the core's radius
    (within :data:`FAINT_RADIUS_REL`, its points' median on the pose's plane).

    Where the far end does not show clearly so (seen nearly frontally, its visible arc's ends run under
    the front inner border, whose step the search takes there) but the two borders' fit passes its
    agreement checks, the far rim is searched again clear of the front border
    (:func:`vision.far_end.far_rim_points` with ``clear_of_front``). Near-frontal, the borders' shapes
    give the axis only loosely (some 0.2 px of shape per degree at 7 deg from frontal), and the film's
    streaks and the lit wall bias them by more. Where the far rim shows so, its fit with the inner
    border's points gives the axis, and the centre is the two borders' fit on that axis, which must hold
    their points (RMS below the recipe's residual; else the far rim and the borders disagree: refused):
    the far rim's arc, shorter, places the face less well along the view than the borders do (a
    candidate's depth 3.1 mm off where the borders' was 1.4 mm). A part of the rim only, it does not
    count as the far rim pinning the pose (no points are returned): the far end's check still applies,
    and a candidate of weaker evidence must still have its pose confirmed by it (one pinned so, not
    confirmed, was 9.7 mm off along the view, its inner border's points inside the border).
    """
    ratio = recipe.radius_ratio
    outer_r = recipe.core_outer_diameter / 2.0
    def own_pose(ref: Refined, border: str) -> tuple[CirclePose | None, str | None]:
        if border == found[0]:
            return found[1], None
        return _refined_pose(ref, camera, recipe, hint, image_f)[:2]

    start, why = own_pose(ref_i, "inner")
    if start is None:
        return None, f"inner border: {why}", None
    start = CirclePose(start.center * ratio, start.normal)
    inner_pts = inner_points_clear_of_wall(image_f, camera, ref_i, start)
    if len(inner_pts) < MIN_CLEAR_POINTS:
        return None, "too little of the inner border is clear of the lit tube wall", None
    fit = fit_concentric([(ref_o.points_ideal, outer_r), (inner_pts, ratio * outer_r)], camera.K, start, free=0)
    holds = fit is not None and fit.rms_px <= recipe.max_residual_px
    if holds:
        off = fit.radii[0] / outer_r - 1.0
        if abs(off) > FAINT_RADIUS_REL:
            return fit, (f"the outer border fits a radius {off:+.1%} off the core's "
                         f"(limit {FAINT_RADIUS_REL:.0%})"), None
    base = fit.pose if holds else start
    pinned, rim = _pinned_by_far_rim(inner_pts, camera, recipe, image_f, base.center,
                                     (base.normal, hint))
    if pinned is not None:
        if not holds:  # the outer border's shape is off; it must still lie at the core's radius
            on_face = on_plane(ref_o.points_ideal, camera.K, pinned.pose)
            r = float(np.median(np.linalg.norm(on_face - pinned.pose.center, axis=1)))
            off = r / outer_r - 1.0
            if abs(off) > FAINT_RADIUS_REL:
                return pinned, (f"the outer border lies at a radius {off:+.1%} off the core's "
                                f"(limit {FAINT_RADIUS_REL:.0%})"), rim
        return pinned, "", rim
    if not holds:
        return None, "the borders do not fit one circle pose", None
    own, why = own_pose(ref_o, "outer")
    if own is None:
        return fit, f"outer border: {why}", None
    why = (_agreement_reason("outer", own.normal, fit.pose.normal, OUTER_AGREEMENT_RAD)
           or _agreement_reason("inner", start.normal, fit.pose.normal, INNER_AGREEMENT_RAD))
    if why:
        return fit, why, None
    pinned, _ = _pinned_by_far_rim(inner_pts, camera, recipe, image_f, fit.pose.center, (fit.pose.normal, hint),
                                   clear_of_front=True)
    if pinned is None:
        return fit, "", None
    borders = [(ref_o.points_ideal, outer_r), (inner_pts, ratio * outer_r)]
    placed = _on_axis(borders, camera.K, CirclePose(fit.pose.center, pinned.pose.normal), pinned.spread, free=0)
    if placed is None or placed.rms_px > recipe.max_residual_px:
        return fit, "the two borders do not fit the axis the tube's far rim pins", None
    return placed, "", None


def _pinned_by_far_rim(inner_pts: np.ndarray, camera: CameraModel, recipe: Recipe, image_f: np.ndarray,
                       centre: np.ndarray, axes: tuple[np.ndarray | None, ...], clear_of_front: bool = False
                       ) -> tuple[ConcentricFit | None, np.ndarray | None]:
    """The pose of the inner border's points ``inner_pts`` (N, 2) ideal px and the tube's far rim fitted
    at once, the far rim searched (:func:`vision.far_end.far_rim_points`, ``clear_of_front`` passed on)
    about ``centre`` (3,) m from each of ``axes`` in turn (unit (3,), None skipped), and the far rim's
    points (M, 2) ideal px; both None when it does not show clearly or the fit does not hold both (RMS
    above the recipe's residual)."""
    inner_r = recipe.radius_ratio * recipe.core_outer_diameter / 2.0
    for axis in axes:
        far = None if axis is None else far_rim_points(image_f, camera, CirclePose(centre, axis), inner_r,
                                                        recipe.thickness, clear_of_front)
        if far is None:
            continue
        far = camera.undistort_pixels(far)
        pinned = fit_concentric([(inner_pts, inner_r), (far, inner_r)], camera.K, CirclePose(centre, axis),
                                depths=[0.0, recipe.thickness])
        if pinned is not None and pinned.rms_px <= recipe.max_residual_px:
            return pinned, far
    return None, None


def _agreement_reason(border: str, own_axis: np.ndarray, fit_axis: np.ndarray, limit: float) -> str | None:
    """Why a border's own closed-form axis (3,) is more than ``limit`` rad off the two borders' fit's
    axis (3,), or None."""
    ang = float(np.arccos(np.clip(own_axis @ fit_axis, -1.0, 1.0)))
    if ang > limit:
        return (f"the {border} border's own axis is {np.rad2deg(ang):.1f} deg off the two borders' "
                f"(limit {np.rad2deg(limit):.1f} deg)")
    return None


@dataclass(frozen=True)
class _Provisional:
    """A method's detection from a provisional pose (:attr:`vision.gating.Accepted.provisional`): the
    view's only when no later method or proposal finds a pose, or a doubt."""

    detection: Detection


def _candidates_outcome(candidates: list[Ellipse], method: str, shaped: bool, work: WorkImage,
                        camera: CameraModel, recipe: Recipe, hint: np.ndarray | None, seen: list,
                        tried: list[Ellipse], passes: list[tuple[Ellipse, bool]], undecided: list[Undecided]
                        ) -> Detection | _Provisional | str:
    """The detection one method's candidates settle (found, or a doubt no other method can remove:
    another core in view, several cores, an undecidable pose), or why none of them was accepted.

    When none passes, the method's further candidates (:data:`SECOND_LOOK`) are evaluated and, for
    strong borders, the coreless ones grown outwards (:func:`_grown`), not the ``shaped`` ones (a vote's
    circle grown so gave a pose 23 mm off along the view, 1.9 deg off the axis, that its far end confirmed:
    set 17's tag view 289, the vote on 1500 points with the faint borders' wall test); ``tried`` (every start
    evaluated), ``passes`` (every further pass's start, :func:`evaluate_candidate`) and ``undecided``
    (:class:`Undecided`) are appended to. ``elapsed_s`` of the detection is left 0 for the caller.
    """
    image_f = work.full_float
    accepted, why, coreless = _evaluate_all(candidates, method, shaped, image_f, camera, recipe, hint, seen, passes,
                                            undecided=undecided)
    tried += candidates
    if not accepted and method in SECOND_LOOK:
        more = _untried(SECOND_LOOK[method](work, recipe), recipe, tried)[:MAX_CANDIDATES]
        accepted, why_more, coreless_more = _evaluate_all(more, method, shaped, image_f, camera, recipe, hint, seen,
                                                          passes, undecided=undecided)
        why, coreless = why + why_more, coreless + coreless_more
    if not accepted and not recipe.both_borders and not shaped:  # strong: the outer ones the coreless lie inside
        grown = _grown(coreless, image_f, recipe, tried)
        accepted = _evaluate_all(grown, method, shaped, image_f, camera, recipe, hint, seen, passes, True)[0]
    agreeing = _agree_with_far_rims(accepted, camera, recipe)
    best, reason = (select_one(agreeing) if agreeing or not accepted else
                    (None, "the accepted poses put the tube's far rim off where the others found it"))
    others = [] if best is None else _other_cores(seen, best)
    if others:  # another core in view: a doubt, unless of another reel type and the pose passes a further pass
        best, why_other = _past_other_cores(best, others, method, shaped, image_f, camera, recipe, hint)
        if best is None:
            return Detection(False, f"{method}: {why_other}", None, None, None, None, 0.0)
    if best is not None:
        found = Detection(True, None, method, best.border, best.ellipse, best.reel2cam, 0.0)
        return _Provisional(found) if best.provisional else found
    if len(accepted) > 1:  # several cores: doubt, and no other method can remove it
        return Detection(False, f"{method}: {reason}", None, None, None, None, 0.0)
    if any(w.startswith(AMBIGUOUS) for w in why):  # the core is there, its pose undecidable for any method
        return Detection(False, f"{method}: {next(w for w in why if w.startswith(AMBIGUOUS))}", None, None,
                         None, None, 0.0)
    return why[0] if why else reason


def _other_cores(seen: list[SeenCore], best: Accepted) -> list[SeenCore]:
    """The cores ``seen`` farther than :data:`OTHER_CORE_M` from the accepted pose ``best``: other cores."""
    return [c for c in seen if np.linalg.norm(c.center - best.reel2cam.translation) > OTHER_CORE_M]


def _past_other_cores(best: Accepted, others: list[SeenCore], method: str, shaped: bool, image_f: np.ndarray,
                      camera: CameraModel, recipe: Recipe, hint: np.ndarray | None) -> tuple[Accepted | None, str]:
    """The accepted faint pose ``best`` of a view in which ``others`` (:func:`_other_cores`, not empty) are
    seen, when they are all of another reel type: each refused for its winding
    (:attr:`SeenCore.other_type`) or on the viewing ray of one that was (within
    :data:`vision.gating.SAME_CORE_LATERAL_M` across it: the same ellipse taken as the other border, its
    centre scaled by the radius ratio, which then fails an earlier check such as the dark hole); and
    ``best``, weaker evidence then (a core in view we could not vet fully), held to a further pass
    (:func:`_fixed_point`; a provisional pose has been already). Else None and why.

    Over the envelope views of 13 benchmark sets six were refused for another core in view: in each it was
    a paper reel of a neighbouring pile (its front within 5 mm of the refused poses refused for their
    winding, and readings as the other border 0.1-0.2 mm across its ray, 10 % nearer). The further pass
    confirmed the five accurate poses (its pick within 0.06 mm across, 1.1 mm along the view, 0.15 deg of
    the truth) and refused the one 5.4 mm off along the view (15/224: the pass's distance uncertain by
    4.7 mm, limit 1.5; that check waived, its pose was 12.7 mm off, 7.3 mm from the first along the view,
    which :func:`vision.gating.select_one` refuses too). Strong borders (paper, tags) keep the doubt: no
    benchmark view has the case, nor data on their further pass.
    """
    doubt = "another core is in view (one that did not pass the checks)"
    vetted = [c.center for c in others if c.other_type]
    if not recipe.both_borders or not all(
            c.other_type or any(centres_across_and_along(c.center, v)[0] <= SAME_CORE_LATERAL_M for v in vetted)
            for c in others):
        return None, doubt
    if best.provisional:
        return best, ""
    confirmed, why = _fixed_point(best, method, image_f, camera, recipe, hint, None, shaped, [])
    return confirmed, "" if confirmed is not None else f"{doubt}, another reel type's; {why}"


def _agree_with_far_rims(accepted: list[Accepted], camera: CameraModel, recipe: Recipe) -> list[Accepted]:
    """The accepted candidates whose pose puts the tube's far rim where every other accepted candidate
    of the same core (within :data:`OTHER_CORE_M`) whose pose that rim pinned found it: within
    :data:`FAR_RIM_MISS_PX` RMS. Two candidates of one core may give two poses; the far rim, a reel
    thickness down the axis, shows the axis of the one that it did not pin wrong by a lever arm (some
    7 px per degree), which the candidate's own checks do not see where its search did not find the rim."""
    inner_r = recipe.border_diameter("inner") / 2.0

    def misses(a: Accepted, b: Accepted) -> bool:
        if b is a or b.far_rim is None or (np.linalg.norm(b.reel2cam.translation - a.reel2cam.translation)
                                           > OTHER_CORE_M):
            return False
        d = circle_distances(b.far_rim, camera.K, CirclePose(a.reel2cam.translation, a.reel2cam.rotation[:, 2]),
                             inner_r, recipe.thickness)
        return float(np.sqrt(np.mean(d * d))) > FAR_RIM_MISS_PX

    return [a for a in accepted if not any(misses(a, b) for b in accepted)]


def _evaluate_all(candidates: list[Ellipse], method: str, shaped: bool, image_f: np.ndarray, camera: CameraModel,
                  recipe: Recipe, hint: np.ndarray | None, seen: list, passes: list[tuple[Ellipse, bool]],
                  grown: bool = False, undecided: list[Undecided] | None = None
                  ) -> tuple[list[Accepted], list[str], list[Ellipse]]:
    """:func:`evaluate_candidate` of each candidate (``shaped``: by the hint; ``grown`` ones or not):
    the accepted ones, the others' reasons and the refused candidates that reached no core (added
    nothing to ``seen``)."""
    accepted, why, coreless = [], [], []
    for cand in candidates:
        before = len(seen)
        try:
            a, reason = evaluate_candidate(cand, method, image_f, camera, recipe, hint, seen, shaped, grown, passes,
                                           undecided)
        except (np.linalg.LinAlgError, ValueError, FloatingPointError) as exc:  # degenerate geometry
            a, reason = None, f"numerical failure ({exc})"
        (accepted.append(a) if a is not None else why.append(reason))
        if a is None and len(seen) == before:
            coreless.append(cand)
    return accepted, why, coreless


def _untried(starts: list[Ellipse], recipe: Recipe, tried: list[Ellipse]) -> list[Ellipse]:
    """The ``starts`` farther than :data:`GROW_MIN_MOVE` gaps from every one already ``tried``
    (appended to as it goes): a start that close refines as that one did."""
    out = []
    for e in starts:
        if all(ellipse_change(e, t) >= GROW_MIN_MOVE * e.annulus_px(recipe.radius_ratio) for t in tried):
            out.append(e)
            tried.append(e)
    return out


def _grown(candidates: list[Ellipse], image_f: np.ndarray, recipe: Recipe, tried: list[Ellipse]) -> list[Ellipse]:
    """Where the outermost strong border within :data:`GROW_REACH` gaps of each candidate lies
    (:func:`vision.refine.outermost_ellipse`), of those not yet ``tried`` (:func:`_untried`)."""
    grown = []
    for cand in candidates:
        g = outermost_ellipse(image_f, cand, GROW_REACH * cand.annulus_px(recipe.radius_ratio))
        grown += [] if g is None else _untried([g], recipe, tried)
    return grown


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
    seen: list[SeenCore] = []  # every core seen (candidates with a known border)
    tried: list[Ellipse] = []  # every start evaluated
    passes: list[tuple[Ellipse, bool]] = []  # every further pass's start, shaped or not
    provisional = None  # the first method's detection from a provisional pose
    undecided: list[Undecided] = []  # faint candidates whose border the partners' edges could not tell
    for method in recipe.methods:
        finders = [(METHODS[method], False)]
        if method == "hough" and hint is not None:  # then the borders shaped by the hint (the strong ones' last)
            finders.append((lambda w, r: hinted_candidates(w, r, camera, hint), True))
        first_why = None
        for find, shaped in finders:
            candidates = find(work, recipe)[:MAX_CANDIDATES]
            if not candidates:
                continue
            outcome = _candidates_outcome(candidates, method, shaped, work, camera, recipe, hint, seen, tried, passes,
                                          undecided)
            if isinstance(outcome, _Provisional):  # weaker evidence: a later proposal's confirmed pose goes first
                provisional = provisional or outcome.detection
                continue
            if isinstance(outcome, Detection):
                return replace(outcome, elapsed_s=time.perf_counter() - t0)
            first_why = first_why or outcome
        reasons.append(f"{method}: {first_why or 'no candidate'}")
    if provisional is not None:
        return replace(provisional, elapsed_s=time.perf_counter() - t0)
    found, why = _either_border_outcome(undecided, work.full_float, camera, recipe, hint, seen)
    if found is not None:
        return replace(found, elapsed_s=time.perf_counter() - t0)
    reasons += [why] if why else []
    return Detection(False, "; ".join(reasons), None, None, None, None, time.perf_counter() - t0)
