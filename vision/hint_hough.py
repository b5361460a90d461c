"""Centre vote for the core's borders as circles of the plane the axis hint gives.

A circle seen by a camera whose optical axis is the circle's normal images as a circle: a plane
parallel to the image plane is imaged by a similarity. So the working copy's edge points,
undistorted and mapped by the homography ``H = K_v R K^-1`` of the camera turned onto the axis
hint (``R``'s rows: the hint's plane basis and the hint), make both core borders circles about one
centre, whatever their tilt and their place in the image (their normal is within a few degrees of
the hint, which leaves them circles to a fraction of a px). Each point votes along its mapped
gradient, both ways, for centres at the radii the recipe's size range allows; each of the best
centre peaks gets the radius (within the size range at that centre: a border's radius there is
about its image's semi-major axis over the cosine of its ray's angle to the hint) whose circle
its radially facing points cover most, and then the best covered inside that one (the winding's
outer edge round a dark reel may cover its circle better than the hole's border); each circle
covered enough gets fitted (least squares) to the points on it, for faint borders those clear of
the lit tube wall (beside the wall the dark inside's outline is the wall's far edge, inside the
border), and becomes the image ellipse (distorted px) of that circle, for faint borders followed by
its concentric partner as the outer border. The vote needs no particular part of a border, so a
border hidden on half its perimeter (the envelope's inner border beside the lit tube wall) still has
its centre. A circle partly out of the camera's frame is covered over its part in the frame, as a
refined border's edge support is (:func:`vision.gating.seen_support`): no point can show the rest.
Where no circle covered enough for a core in full view gives a candidate, less covered ones do (a
core hidden in part by an occluder or the frame's edge); not beside such a candidate,
where the less covered circle is the tube's far rim inside the inner border. The hint only shapes
the start: the candidate is refined on the image like any other.

Strong borders (paper, tags: the view's steepest steps) vote with fewer points, the vote being their
last proposal, made on views every other method missed or that hold no core; a strong candidate may
be either border (the partners' edges tell which, and its refinement reaches the other one), so no
partner start follows it (over the paper and tag views of 13 benchmark sets no partner start was
accepted, and leaving them out halves the vote's refinements on empty views).
"""

from __future__ import annotations

import cv2
import numpy as np

from calibration.camera_info import CameraModel
from vision.border import clear_of_wall, partner_ellipse
from vision.circle_pose import CirclePose, plane_basis
from vision.edges import WorkImage
from vision.ellipse import Ellipse
from vision.gating import MIN_IN_IMAGE, border_shape_reason
from vision.recipes import Recipe

MAX_POINTS = 3000        # edge points voting (random subsample), working-copy px
VOTERS = 1500            # of them, the ones voting for centres (all measure the circles' coverage)
MAX_POINTS_STRONG, VOTERS_STRONG = 1000, 500  # the same for strong borders (paper, tags), the view's steepest
                                              # steps: enough for the tag cores the vote finds (seed 8 empty
                                              # views: 9 ms a tag view, 22 ms with the faint borders' budget)
VOTE_STEP = 2            # px between the radii a point votes at (each line of votes still crosses the centre's bin)
PEAKS = 3                # centre peaks examined, best first
RADIAL_COS = np.cos(np.deg2rad(12.0))  # a point counts for a circle when its normal is this close to radial
MIN_COVERAGE = 0.3       # share of a circle's perimeter its points must cover (of its part in the frame, when
                         # at least gating.MIN_IN_IMAGE of it is there: a core partly out of frame shows only that)
MIN_COVERAGE_HIDDEN = 0.2  # ... when no circle of the view gives a candidate so: a core hidden in part (by an
                           # occluder or the frame's edge). The core's inner border in the 1300 envelope views
                           # of 13 sets: 8 circles below MIN_COVERAGE, 6 of them at 0.2 or more (the others
                           # 0.134, 0.199). Taken where a better covered circle gave candidates, it lets in
                           # the tube's far rim inside the inner border (0.22-0.25), whose candidates' poses
                           # differ from the border's by more than one core's spread (11/293, 20/125)
FRAME_SAMPLES = 36       # points round a circle for the share of it in the frame: steps of 0.03, a tenth of
                         # MIN_COVERAGE (72 gave the same outcomes over the 3900 views of 13 sets, two empty
                         # views' reasons aside, at 1.5x the cost: 2.5 against 1.7 ms an envelope view's vote)
NESTED = 2               # circles kept about one centre peak, each inside the last
CENTRE_SEARCH_PX = 4    # a peak's circle centred within this of it (px of the turned view)
INLIER_PX = 1.5         # a circle's points (its least-squares fit's) within this of it, px of the turned view
MIN_FIT_POINTS = 20     # points of a circle's least-squares fit
OBLIQUE_MARGIN = 0.8     # of the recipe's smallest aspect ratio: the most oblique ray (cosine to the hint) kept
RADIUS_MARGIN = 0.9      # the size range widened by this factor (the mapped radius vs the image's semi-axes)


def hinted_view(camera: CameraModel, hint: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """The camera turned onto ``hint`` (3,): rotation ``R`` (3, 3) camera to turned frame, and the
    homography (3, 3) from ideal full-resolution px to the turned view's px (``scale`` times the
    camera's focal length fx, square pixels, the same principal point)."""
    x, y = plane_basis(hint)
    R = np.vstack([x, y, hint])
    K = camera.K
    Kv = np.array([[scale * K[0, 0], 0.0, scale * K[0, 2]], [0.0, scale * K[0, 0], scale * K[1, 2]], [0.0, 0.0, 1.0]])
    return R, Kv @ R @ np.linalg.inv(K)


def _map(H: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Points (N, 2) px through the homography ``H`` (3, 3)."""
    p = pts @ H[:, :2].T + H[:, 2]
    return p[:, :2] / p[:, 2:]


def _ray(p: np.ndarray, fv: float, pp: np.ndarray) -> np.ndarray:
    """The turned camera's ray (3,) through its px ``p`` (2,) (focal length ``fv``, principal point
    ``pp`` (2,), px), at depth 1."""
    return np.array([(p[0] - pp[0]) / fv, (p[1] - pp[1]) / fv, 1.0])


def centre_votes(pts: np.ndarray, normal: np.ndarray, radii: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Accumulator (h, w) float32 of the centres that points ``pts`` (N, 2) px, voting both ways along
    their unit ``normal`` (N, 2) at each of ``radii`` (R,) px, put in 1 px bins of ``[0, w) x [0, h)``."""
    h, w = shape
    px, py = pts[:, 0, None].astype(np.float32), pts[:, 1, None].astype(np.float32)
    sx = (normal[:, 0, None] * radii[None, :]).astype(np.float32)
    sy = (normal[:, 1, None] * radii[None, :]).astype(np.float32)
    bins = []
    for sign in (1.0, -1.0):
        ix, iy = np.floor(px + sign * sx).astype(np.int32), np.floor(py + sign * sy).astype(np.int32)
        ok = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
        bins.append(iy[ok] * w + ix[ok])
    return np.bincount(np.concatenate(bins), minlength=h * w).reshape(h, w).astype(np.float32)  # counts: exact


def best_circle(pts: np.ndarray, normal: np.ndarray, centre: np.ndarray, radii: np.ndarray, density: float,
                shown: np.ndarray | None = None) -> tuple[np.ndarray, float, float]:
    """The circle that the radially facing points of ``pts`` (N, 2) px (unit ``normal`` (N, 2)) cover
    most, its centre within :data:`CENTRE_SEARCH_PX` of ``centre`` (2,) on a 2 px grid (the fit that
    follows settles it) and its radius one of ``radii`` (R,) px, 1 px apart: centre (2,), radius and
    the share of its perimeter covered (at ``density`` points per px of edge, +- 1 px); of the part of
    it in the camera's frame, ``shown`` (R,) (:func:`frame_shares` about ``centre``; None: all), where
    that is at least :data:`vision.gating.MIN_IN_IMAGE` (as the refined border's support is counted)."""
    g = np.arange(-CENTRE_SEARCH_PX, CENTRE_SEARCH_PX + 1.0, 2.0)
    offsets = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    near = np.hypot(*(pts - centre).T) <= radii[-1] + CENTRE_SEARCH_PX + 2.0
    pts, normal = pts[near], normal[near]
    d = pts[None, :, :] - (centre + offsets)[:, None, :]  # (C, N, 2)
    dist = np.hypot(d[..., 0], d[..., 1])
    radial = np.abs((d * normal[None]).sum(axis=2)) >= RADIAL_COS * np.maximum(dist, 1e-9)
    idx = np.floor(dist - radii[0] + 0.5).astype(np.int64)
    ok = radial & (idx >= 0) & (idx < len(radii))
    rows = np.broadcast_to(np.arange(len(offsets))[:, None], idx.shape)
    nr = len(radii)
    hist = np.bincount(rows[ok] * nr + idx[ok], minlength=len(offsets) * nr).reshape(len(offsets), nr).astype(float)
    window = hist.copy()
    window[:, 1:] += hist[:, :-1]
    window[:, :-1] += hist[:, 1:]
    in_frame = np.ones(len(radii)) if shown is None else np.where(shown >= MIN_IN_IMAGE, shown, 1.0)
    coverage = window / (2.0 * np.pi * radii * density * in_frame)
    c, k = np.unravel_index(int(np.argmax(coverage)), coverage.shape)
    return centre + offsets[c], float(radii[k]), float(coverage[c, k])


def frame_shares(centre: np.ndarray, radii: np.ndarray, H: np.ndarray, camera: CameraModel) -> np.ndarray:
    """The share (R,) of each circle about ``centre`` (2,) of ``radii`` (R,), px of the turned view
    (``H`` (3, 3): the homography to it from ideal full-resolution px, :func:`hinted_view`), whose image
    lies in the camera's frame (distorted px; :data:`FRAME_SAMPLES` points round each)."""
    t = np.linspace(0.0, 2.0 * np.pi, FRAME_SAMPLES, endpoint=False)
    ring = (centre + radii[:, None, None] * np.stack([np.cos(t), np.sin(t)], axis=-1)).reshape(-1, 2)  # (R S, 2)
    to_camera = np.linalg.inv(camera.K) @ np.linalg.inv(H)  # turned-view px to the camera's rays
    rays = np.column_stack([ring, np.ones(len(ring))]) @ to_camera.T
    ahead = rays[:, 2] > 0  # a turned-view point whose ray points behind the camera is no image point
    px = camera.project(np.where(ahead[:, None], rays, 1.0))
    inside = ahead & (px[:, 0] >= 0) & (px[:, 0] <= camera.width - 1) & (px[:, 1] >= 0)
    inside &= px[:, 1] <= camera.height - 1
    return inside.reshape(len(radii), FRAME_SAMPLES).mean(axis=1)


def fit_circle(pts: np.ndarray, centre: np.ndarray, radius: float, iterations: int = 5
               ) -> tuple[np.ndarray, float] | None:
    """Geometric least-squares circle through ``pts`` (N, 2) px from ``centre`` (2,), ``radius`` px by
    Gauss-Newton on the distances ``|p - c| - r``: centre (2,) and radius, or None (degenerate)."""
    c, r = np.asarray(centre, dtype=float).copy(), float(radius)
    for _ in range(iterations):
        d = pts - c
        dist = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)
        J = np.column_stack([-d / dist[:, None], -np.ones(len(pts))])
        try:
            step = np.linalg.lstsq(J, -(dist - r), rcond=None)[0]
        except np.linalg.LinAlgError:
            return None
        c, r = c + step[:2], r + step[2]
        if np.hypot(*step[:2]) < 1e-3 and abs(step[2]) < 1e-3:
            break
    return (c, r) if np.all(np.isfinite(c)) and r > 0 else None


def _clear_circle(q: np.ndarray, normal: np.ndarray, ideal: np.ndarray, centre: np.ndarray, rho: float,
                  R: np.ndarray, K: np.ndarray, hint: np.ndarray, fv: float, pp: np.ndarray, faint: bool
                  ) -> tuple[np.ndarray, float] | None:
    """The circle (centre (2,), radius, px of the turned view) fitted, twice, to the points ``q`` (N, 2)
    (ideal px ``ideal`` (N, 2)) within :data:`INLIER_PX` of the circle ``centre``, ``rho`` and facing
    radially, for ``faint`` borders of those only the ones clear of the lit tube wall
    (:func:`vision.border.clear_of_wall`: there the dark inside's outline is the wall's far edge, a little
    inside the border); None when fewer than :data:`MIN_FIT_POINTS` are. A strong core's circle is as
    often its outer border, the view's steepest step, which the wall inside the inner one does not
    touch: where that border shows only on its arc beside the wall (the tag views 52 of set 18 and 19 of
    set 19, hidden elsewhere), the wall's test left none of its 156 and 240 points."""
    for _ in range(2):
        d = q - centre
        dist = np.hypot(d[:, 0], d[:, 1])
        on = (np.abs(dist - rho) <= INLIER_PX) & (np.abs((d * normal).sum(axis=1)) >= RADIAL_COS * dist)
        if faint:
            on[on] = clear_of_wall(ideal[on], K, CirclePose(R.T @ _ray(centre, fv, pp), hint))
        if on.sum() < MIN_FIT_POINTS:
            return None
        circle = fit_circle(q[on], centre, rho)
        if circle is None:
            return None
        centre, rho = circle
    return centre, rho


def hinted_candidates(work: WorkImage, recipe: Recipe, camera: CameraModel, hint: np.ndarray) -> list[Ellipse]:
    """Ellipses (full-resolution, distorted px) of the circles of the hint's plane that the edge
    points' centre vote finds (see the module docstring), most covered first, for faint borders each
    followed by its concentric partner as the outer border (a start on the other border, refined its
    own way); those
    covered on :data:`MIN_COVERAGE_HIDDEN` only when none covered on :data:`MIN_COVERAGE` gives one."""
    f = work.scale
    edges = work.edges(recipe)
    pts, tan = edges.points, edges.tangent
    if len(pts) < 20:
        return []
    max_points, voters = (MAX_POINTS, VOTERS) if recipe.both_borders else (MAX_POINTS_STRONG, VOTERS_STRONG)
    rng = np.random.default_rng(0)
    density = min(1.0, max_points / len(pts))
    if len(pts) > max_points:
        keep = rng.choice(len(pts), size=max_points, replace=False)
        pts, tan = pts[keep], tan[keep]
    full = (pts + 0.5) / f - 0.5
    step = np.column_stack([np.cos(tan), np.sin(tan)])
    R, H = hinted_view(camera, hint, f)
    ideal = camera.undistort_pixels(full)
    # a border's image is about as elongated as the cosine of its ray's angle to its normal: points
    # seen much more obliquely than the recipe's aspect ratios allow are on no core
    rays = np.column_stack([ideal, np.ones(len(ideal))]) @ np.linalg.inv(camera.K).T
    seen = rays @ hint >= OBLIQUE_MARGIN * recipe.min_aspect_ratio * np.linalg.norm(rays, axis=1)
    if seen.sum() < 20:
        return []
    full, step, ideal = full[seen], step[seen], ideal[seen]
    q = _map(H, ideal)
    t = _map(H, camera.undistort_pixels(full + step)) - q
    normal = np.column_stack([-t[:, 1], t[:, 0]]) / np.maximum(np.hypot(t[:, 0], t[:, 1]), 1e-12)[:, None]
    # a border's radius in the turned view is about its image's semi-major axis over the cosine of
    # the angle between its centre's ray and the hint (the ray's length at depth 1 in the turned view)
    fv, pp = f * camera.K[0, 0], f * camera.K[:2, 2]
    r_lo = RADIUS_MARGIN * recipe.radius_ratio * recipe.min_major_axis_px * f / 2.0
    r_hi_axis = recipe.max_major_axis_px * f / 2.0 / RADIUS_MARGIN
    longest = float(np.max(np.hypot((q[:, 0] - pp[0]) / fv, (q[:, 1] - pp[1]) / fv)))
    radii = np.arange(np.floor(r_lo), np.ceil(r_hi_axis * np.sqrt(1.0 + longest ** 2)) + 1.0)
    origin = np.floor(q.min(axis=0))
    span = np.ceil(q.max(axis=0) - origin).astype(int) + 1
    voting = slice(None, None, max(1, len(q) // voters))
    acc = cv2.GaussianBlur(centre_votes(q[voting] - origin, normal[voting], radii[::VOTE_STEP], (span[1], span[0])),
                           (0, 0), 1.0)
    found = []
    for _ in range(PEAKS):
        iy, ix = np.unravel_index(int(np.argmax(acc)), acc.shape)
        if acc[iy, ix] <= 0:
            break
        cv2.circle(acc, (int(ix), int(iy)), int(r_lo / 2), 0.0, -1)  # the next peak is another centre
        peak = np.array([ix + 0.5, iy + 0.5]) + origin
        stretch = np.linalg.norm(_ray(peak, fv, pp))  # 1 / cos of its ray's angle to the hint
        sizes = radii[(radii >= r_lo * stretch) & (radii <= r_hi_axis * stretch)]
        circles = _nested_circles(q, normal, peak, sizes, density, recipe.radius_ratio, MIN_COVERAGE_HIDDEN,
                                  frame_shares(peak, sizes, H, camera))
        for k, (centre, rho, coverage) in enumerate(circles):
            full_view = all(c[2] >= MIN_COVERAGE for c in circles[:k + 1])  # as the nesting at MIN_COVERAGE finds it
            circle = _clear_circle(q, normal, ideal, centre, rho, R, camera.K, hint, fv, pp, recipe.both_borders)
            if circle is None:
                continue
            centre, rho = circle
            # the circle in the turned view at depth 1 (its centre's ray and radius there), and for faint
            # borders its concentric partner taken as the outer border (the dark hole's border is the one
            # that shows)
            face = CirclePose(R.T @ _ray(centre, fv, pp), hint)
            for rank, ratio in enumerate((1.0, 1.0 / recipe.radius_ratio) if recipe.both_borders else (1.0,)):
                e = partner_ellipse(face, rho / fv, ratio, camera)
                if e is not None and border_shape_reason(e, recipe) is None:
                    found.append((-coverage, rank, e, full_view))
    found = [c for c in found if c[3]] or found  # the hidden core's circles only when no other gives a candidate
    found.sort(key=lambda c: c[:2])
    return [c[2] for c in found]


def _nested_circles(pts: np.ndarray, normal: np.ndarray, peak: np.ndarray, sizes: np.ndarray, density: float,
                    ratio: float, min_coverage: float = MIN_COVERAGE, shown: np.ndarray | None = None
                    ) -> list[tuple[np.ndarray, float, float]]:
    """The circles about a centre ``peak`` (2,) px covered by at least ``min_coverage`` of their
    perimeter (:func:`best_circle` of ``pts`` (N, 2) px, unit ``normal`` (N, 2), radii ``sizes`` (R,)
    px, ``density``, the share ``shown`` (R,) of each in the frame or None), coverage counted over the part
    in the frame: the best covered, then the best covered of the radii inside ``ratio`` (the
    core's inner to outer radius) times it, up to :data:`NESTED` circles, each (centre (2,), radius,
    coverage). A circle concentric with the core and outside it (the winding's outer edge, whole
    round a dark reel) may be covered better than the dark hole's border, which lies inside."""
    circles = []
    while len(sizes) >= 3 and len(circles) < NESTED:
        centre, rho, coverage = best_circle(pts, normal, peak, sizes, density, shown)
        if coverage < min_coverage:
            break
        circles.append((centre, rho, coverage))
        inside = sizes < ratio * rho
        sizes, shown = sizes[inside], None if shown is None else shown[inside]
    return circles
