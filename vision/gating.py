"""Acceptance of core candidates: a detection that is not clearly right is "not found".

After the reactor paper's checks: each candidate must lie inside the recipe (major axis of the
outer border, aspect ratio, rotation), fit its edge points well (RMS residual, support round the
part of the perimeter in the image), give a pose that the fit's uncertainty moves by little and that
does not rest on scattered edge points off the border's arcs, and have its axis within a few degrees
of the hint; of the candidates that pass, exactly one core may remain (duplicates of the same core,
found from both borders or by several fragments, count once). Each check gives a reason when it fails.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from vision.circle_pose import PoseSpread
from vision.ellipse import Ellipse
from vision.recipes import Recipe
from vision.refine import NORMALS, windows_inside

SAME_CORE_LATERAL_M = 0.003      # two accepted poses this close across the viewing ray, this close along it and
SAME_CORE_ALONG_M = 0.010        # with axes within SAME_CORE_RAD are one core. One core's poses over 539 pairs in
SAME_CORE_RAD = np.deg2rad(2.0)  # 13 benchmark sets: within 0.28 mm across, 5.3 mm along, 1.2 deg; a border taken
                                 # for the other moves the pose along the ray by 1/radius_ratio - 1 of the range
                                 # (>= 17.7 mm tags, 36 mm paper and envelope at the nearest 0.35 m); a second core
                                 # in a wagon is >= 150 mm off
AGREE_ALONG_M = 0.005            # one core's poses farther apart along the view than the benchmark's axial success
                                 # tolerance cannot both be right: a doubt (the 539 pairs: all but 2 within 2.3 mm,
                                 # envelope 18/47 3.0 mm, 2026/35 5.3 mm)
ROTATION_MIN_ELONGATION = 0.03  # rotation is only checked when 1 - aspect exceeds this


@dataclass(frozen=True)
class Accepted:
    """A candidate that passed the per-candidate checks."""

    method: str
    border: str
    ellipse: Ellipse        # image (distorted) px
    reel2cam: pin.SE3
    spread: PoseSpread      # of the pose (accepted poses have one: spread_reason refuses an unknown one)
    far_rim: np.ndarray | None = field(default=None, compare=False)  # (N, 2) ideal px: the tube's far rim
                                                                      # points that pinned the pose, if any
    provisional: bool = field(default=False, compare=False)  # weaker evidence the far end confirmed only in
                                                             # part (vision.detect.FIXED_POINT_FAR_END_SHARE)
    partly_confirmed: bool = field(default=False, compare=False)  # a settled faint pose the far end confirmed on
                                                                  # under vision.detect.UNSETTLED_FAR_END_SHARE


def shape_reason(outer_equivalent: Ellipse, recipe: Recipe) -> str | None:
    """Why an ellipse (scaled to the outer border) is outside the recipe's ranges, or None."""
    major = outer_equivalent.axes_px[0]
    if not recipe.min_major_axis_px <= major <= recipe.max_major_axis_px:
        return (f"major axis {major:.0f} px outside {recipe.min_major_axis_px:.0f}.."
                f"{recipe.max_major_axis_px:.0f} px")
    aspect = outer_equivalent.aspect
    if not recipe.min_aspect_ratio <= aspect <= recipe.max_aspect_ratio:
        return f"aspect ratio {aspect:.2f} outside {recipe.min_aspect_ratio:.2f}..{recipe.max_aspect_ratio:.2f}"
    if recipe.rotation_deg is not None and 1.0 - aspect > ROTATION_MIN_ELONGATION:
        diff = abs((outer_equivalent.angle_deg - recipe.rotation_deg + 90.0) % 180.0 - 90.0)
        if diff > recipe.rotation_span_deg:
            return (f"rotation {outer_equivalent.angle_deg:.0f} deg outside {recipe.rotation_deg:.0f} "
                    f"+- {recipe.rotation_span_deg:.0f} deg")
    return None


def border_shape_reason(candidate: Ellipse, recipe: Recipe) -> str | None:
    """Why an ellipse fits the recipe's ranges neither as the outer border nor as the inner one, or
    None; the reason is the outer border's."""
    as_outer = shape_reason(candidate, recipe)
    if as_outer is None:
        return None
    return as_outer if shape_reason(candidate.axes_scaled(1.0 / recipe.radius_ratio), recipe) else None


MIN_IN_IMAGE = 0.5  # share of a border's normals in the image for its support to count over that part alone
                    # (a shorter arc leaves the ellipse's shape loose)
SEEN_MARGIN_PX = 2.0  # a normal shows the border when this much of it either side lies in the image


def seen_support(ellipse: Ellipse, support: float, shape: tuple[int, int]) -> float:
    """Edge ``support`` (share of all :data:`vision.refine.NORMALS` normals) of the refined border
    ``ellipse`` (image px) counted over the normals inside an image of ``shape`` (h, w), when at least
    :data:`MIN_IN_IMAGE` of them are there (else ``support`` as it is): a normal outside the image
    cannot show the border, so a core partly out of frame shows its in-frame part as one in frame does."""
    inside = float(np.mean(windows_inside(*ellipse.points(NORMALS), -SEEN_MARGIN_PX, SEEN_MARGIN_PX, shape)))
    return min(support / inside, 1.0) if inside >= MIN_IN_IMAGE else support


def fit_reason(residual_px: float, support: float, recipe: Recipe, shortfall: float = 0.0) -> str | None:
    """Why a refined fit is not good enough, or None; ``shortfall``: how far (a share of the normals) the
    support may lie below the recipe's limit (for a candidate whose pose must then be confirmed otherwise)."""
    if residual_px > recipe.max_residual_px:
        return f"fit residual {residual_px:.2f} px above {recipe.max_residual_px:.2f} px"
    if support < recipe.min_support - shortfall:
        return f"edge support {support:.0%} below {recipe.min_support - shortfall:.0%}"
    return None


ARC_BINS = 36                # angular bins of a border's edge points round the core's centre (10 deg: 10 normals)
MIN_ARC_POINTS = 4           # a bin with fewer points holds scattered ones, not an arc of the border
MAX_SCATTER_MOVE = 10.0      # how many times its spread the axis may move when the scattered points are left out


def on_arcs(points: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Which edge points ``points`` (N, 2) px lie on arcs: in an angular bin round ``centre`` (2,) px
    (:data:`ARC_BINS` of them) holding at least :data:`MIN_ARC_POINTS` points. Returns (N,) bool."""
    d = points - centre
    bins = ((np.arctan2(d[:, 1], d[:, 0]) + np.pi) * (ARC_BINS / (2.0 * np.pi))).astype(int) % ARC_BINS
    return np.bincount(bins, minlength=ARC_BINS)[bins] >= MIN_ARC_POINTS


def scatter_reason(moved: float | None, spread) -> str | None:
    """Why a pose rests on scattered edge points, or None.

    ``moved`` is how far (rad) the axis moves when the fit leaves out the points off the borders'
    arcs (:func:`on_arcs`; None: no fit holds the arcs alone), ``spread`` the full fit's
    :class:`vision.circle_pose.PoseSpread`. The spread assumes every point is on the border; when
    the border shows on a short arc only (an occluder across the rest), a few stray points far
    round the ellipse (an occluder's edge, the other border) pin the fit and make its spread small.
    Left out, they move the axis by far more than the spread (more than :data:`MAX_SCATTER_MOVE` of it).
    """
    if moved is None:
        return "the pose rests on scattered edge points (no fit holds the border's arcs alone)"
    if spread is not None and moved > MAX_SCATTER_MOVE * spread.axis:
        return (f"the pose rests on scattered edge points (the axis moves {np.rad2deg(moved):.2f} deg without "
                f"them, {moved / max(spread.axis, 1e-12):.0f} times its spread)")
    return None


STREAKY_MAX_AXIS_SPREAD_RAD = np.deg2rad(1.0 / 3.0)  # a pose whose winding tells the reel type only by its
    # streaks (weaker evidence: vision.border.winding_look) must hold the 1 deg success tolerance at 3 sigma. Such
    # envelope candidates over 13 benchmark sets: accurate ones at 0.01-0.30 deg and one at 0.42 (seed 18's view
    # 215, whose 0.30 deg candidate is picked), the one 1.1 deg off at 0.41 (seed 17's view 263, dark and blurred);
    # accurate accepted poses otherwise: 99 % within 0.27 deg


def spread_reason(spread, recipe: Recipe, streaky: bool = False) -> str | None:
    """Why the pose is too uncertain (a :class:`vision.circle_pose.PoseSpread` or None), or None; with
    ``streaky`` (its winding tells the reel type only by a film's streaks) its axis must be within
    :data:`STREAKY_MAX_AXIS_SPREAD_RAD` too."""
    if spread is None:
        return "pose uncertainty unknown"
    if spread.axis > np.deg2rad(recipe.max_axis_spread_deg):
        return f"axis uncertain by {np.rad2deg(spread.axis):.2f} deg (limit {recipe.max_axis_spread_deg:.2f})"
    if streaky and spread.axis > STREAKY_MAX_AXIS_SPREAD_RAD:
        limit = np.rad2deg(STREAKY_MAX_AXIS_SPREAD_RAD)
        return (f"axis uncertain by {np.rad2deg(spread.axis):.2f} deg (limit {limit:.2f} where only its streaks "
                f"tell the winding this reel type's)")
    if spread.lateral > recipe.max_lateral_spread_m:
        return f"position uncertain by {spread.lateral * 1e3:.2f} mm across the view"
    if spread.axial > recipe.max_axial_spread_m:
        return f"distance uncertain by {spread.axial * 1e3:.2f} mm"
    return None


def axis_reason(axis: np.ndarray, hint: np.ndarray | None, recipe: Recipe) -> str | None:
    """Why an axis (3,) is too far from the hint (3,), or None (always None without a hint)."""
    if hint is None:
        return None
    h = np.asarray(hint, dtype=float)
    ang = float(np.rad2deg(np.arccos(np.clip(axis @ h / np.linalg.norm(h), -1.0, 1.0))))
    if ang > recipe.axis_tolerance_deg:
        return f"axis {ang:.1f} deg from the hint (limit {recipe.axis_tolerance_deg:.1f} deg)"
    return None


def across_and_along(a: pin.SE3, b: pin.SE3) -> tuple[float, float]:
    """Distance (m) between the centres of poses ``a`` and ``b``: across and along the viewing ray of their
    midpoint (the camera at the origin). A pose's distance along the view is its least certain part (the
    ellipse's size), so one core's poses differ mostly along it."""
    return centres_across_and_along(a.translation, b.translation)


def centres_across_and_along(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Distance (m) between two centres (3,) m in the camera frame, across and along the viewing ray of
    their midpoint (:func:`across_and_along`)."""
    d = b - a
    ray = (a + b) / np.linalg.norm(a + b)
    along = float(d @ ray)
    return float(np.linalg.norm(d - along * ray)), abs(along)


def distinct_cores(accepted: list[Accepted]) -> list[list[Accepted]]:
    """Group accepted candidates that are the same core: their poses within :data:`SAME_CORE_LATERAL_M`
    across the view and :data:`SAME_CORE_ALONG_M` along it (:func:`across_and_along`), their axes within
    :data:`SAME_CORE_RAD`, of the group's first member."""
    groups: list[list[Accepted]] = []
    for a in accepted:
        for g in groups:
            ref = g[0].reel2cam
            across, along = across_and_along(ref, a.reel2cam)
            if (across <= SAME_CORE_LATERAL_M and along <= SAME_CORE_ALONG_M
                    and float(ref.rotation[:, 2] @ a.reel2cam.rotation[:, 2]) >= np.cos(SAME_CORE_RAD)):
                g.append(a)
                break
        else:
            groups.append([a])
    return groups


def select_one(accepted: list[Accepted]) -> tuple[Accepted | None, str | None]:
    """The one core among the accepted candidates (its member whose axis the fit's uncertainty moves
    least, ``spread.axis``), or None and the reason.

    The two borders of one core give the same pose and so fall into one group; a border taken for
    the other gives a pose some 10% off and so a second group, which refuses the detection. Members
    of one group farther apart along the view than :data:`AGREE_ALONG_M` refuse it too: one core's
    distance in doubt. The smallest axis spread picks the member whose pose the view pins best (the
    residual only says how well its edge points fit an ellipse: on benchmark envelope 18/47 two
    members 3.0 mm apart along the view tie at 0.885 px, and the lower spread is the right one), of the
    members that are not ``provisional`` when there are any.
    """
    if not accepted:
        return None, "no candidate passed the checks"
    groups = distinct_cores(accepted)
    if len(groups) > 1:
        return None, f"{len(groups)} different cores passed the checks"
    core = groups[0]
    apart = max(across_and_along(a.reel2cam, b.reel2cam)[1] for a in core for b in core)
    if apart > AGREE_ALONG_M:
        return None, f"the core's accepted poses are {apart * 1e3:.1f} mm apart along the view"
    return min(core, key=lambda a: (a.provisional, a.spread.axis)), None
