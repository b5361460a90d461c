"""The far end of the core's tube, where the pose puts it: an axis check and measurement with a lever arm.

Looking into the core obliquely, one sees through the hole the tube's inner wall, lit by the ring
light, down to the tube's far end (the reel's back face, a reel thickness deep), beyond which it
is dark. The far end's rim is the inner circle moved along the axis by the thickness, so where it
shows in the image depends on the axis through that lever arm: an axis 1 deg off moves it by
about ``thickness * tan(1 deg)`` (some 9 px at 0.6 m for a 100 mm reel), while the front borders
barely change. Along the visible part of the predicted far rim (seen through the front hole, on
the wall's side that faces the camera) the image must step from the dark far end up to the lit
wall close to the curve. Where the far end shows clearly, its rim's step points are found too
(:func:`far_rim_points`), for the pose fit to take the axis from them. The tube's fixed length also
tells which core border a found ellipse is (:func:`border_by_far_rim`): read as the inner border, the
ellipse puts the face nearer, but not the far rim by as much.
"""

from __future__ import annotations

import cv2
import numpy as np

from calibration.camera_info import CameraModel
from vision.circle_pose import CirclePose, circle_distances, plane_basis
from vision.ellipse import unit_circle
from vision.fits import median, percentile
from vision.refine import normal_profiles, subpixel_offsets, windows_inside

POINTS = 240
HALF_WIDTH_PX = 30.0
BLUR_PX = 1.5         # the profiles' smoothing along the normal
MIN_VISIBLE = 20      # far-rim points in view, for the check to tell


def _rims(poses: list[CirclePose], inner_radius: float, thickness: float) -> np.ndarray:
    """Per pose: its far rim's points and, last, the rim's centre (P, :data:`POINTS` + 1, 3), m in the
    camera frame."""
    centre = np.array([p.center for p in poses])
    n = np.array([p.normal for p in poses])
    far = centre + thickness * n
    basis = [plane_basis(m) for m in n]  # as ring_points takes them
    x, y = np.array([b[0] for b in basis]), np.array([b[1] for b in basis])
    cos_t, sin_t = unit_circle(POINTS)
    ring = cos_t[None, :, None] * x[:, None, :] + sin_t[None, :, None] * y[:, None, :]
    return np.concatenate([far[:, None, :] + inner_radius * ring, far[:, None, :]], axis=1)


def _visible(poses: list[CirclePose], rims: np.ndarray, inner_radius: float) -> np.ndarray:
    """Which of each pose's far rim points ``rims`` (P, :data:`POINTS` + 1, 3) m (:func:`_rims`) show,
    (P, :data:`POINTS`) bool."""
    centre = np.array([p.center for p in poses])
    n = np.array([p.normal for p in poses])
    rim, far = rims[:, :POINTS], rims[:, POINTS]
    # seen through the front hole: the ray to the rim point crosses the front face inside the inner circle
    depth = np.einsum("pj,pj->p", centre, n)[:, None] / np.einsum("pij,pj->pi", rim, n)
    through = np.linalg.norm(rim * depth[..., None] - centre[:, None, :], axis=2) < inner_radius
    # on the wall's side facing the camera: the ray meets the wall there from inside the tube
    facing = np.einsum("pij,pij->pi", rim, rim - far[:, None, :]) > 0
    return through & facing


def _rim_normals(camera: CameraModel, poses: list[CirclePose], inner_radius: float, thickness: float,
                 half_width: float, shape: tuple[int, int], looked_at: int | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per pose: its far rim's points (P, :data:`POINTS`, 2) px; and of the first ``looked_at`` poses
    (None: all; the others' points alone, as a derivative by the axis takes them) their unit image
    directions towards the wall (from the far rim's projected centre outwards, (P', :data:`POINTS`, 2)),
    which of them show (:func:`_visible`) and which have their whole window of ``half_width`` px inside an
    image of ``shape`` ((P', :data:`POINTS`) bool each); last, the rims (:func:`_rims`)."""
    rims = _rims(poses, inner_radius, thickness)
    px = camera.project(rims.reshape(-1, 3)).reshape(len(poses), POINTS + 1, 2)
    rim_px = px[:, :POINTS]
    seen = slice(None) if looked_at is None else slice(looked_at)
    vis = _visible(poses[seen], rims[seen], inner_radius)
    out = rim_px[seen] - px[seen, POINTS:]
    out /= np.linalg.norm(out, axis=2, keepdims=True)
    inside = windows_inside(rim_px[seen].reshape(-1, 2), out.reshape(-1, 2), -half_width, half_width, shape)
    return rim_px, out, vis, inside.reshape(vis.shape), rims


def _sampled_normals(camera: CameraModel, poses: list[CirclePose], inner_radius: float, thickness: float,
                     shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per pose: its far rim's points and their directions towards the wall (:func:`_rim_normals`) and
    which of them are sampled (P, :data:`POINTS`) bool: those that show with their whole window of
    :data:`HALF_WIDTH_PX` inside an image of ``shape``, of the poses whose far rim shows on at least
    :data:`MIN_VISIBLE` of them (none of the others')."""
    rim_px, out, vis, inside, _ = _rim_normals(camera, poses, inner_radius, thickness, HALF_WIDTH_PX, shape)
    shows = vis.sum(axis=1) >= MIN_VISIBLE
    vis &= inside
    vis &= (shows & (vis.sum(axis=1) >= MIN_VISIBLE))[:, None]
    return rim_px, out, vis


NEAR_PX = 6.0


def _near_counts(image: np.ndarray, rim_px: np.ndarray, out: np.ndarray, sel: np.ndarray) -> np.ndarray:
    """Per pose: how many of its normals ``sel`` (P, :data:`POINTS`) bool (of the points ``rim_px`` and
    directions ``out``, (P, :data:`POINTS`, 2) each) have their strongest dark-to-lit step within
    :data:`NEAR_PX` of the rim, (P,) int. Each normal's profile is its own (the image sampled along it
    alone, blurred along it alone): the same whichever others are sampled with it."""
    if not sel.any():
        return np.zeros(len(sel), dtype=np.int64)
    _, _, offsets, d = normal_profiles(image, rim_px[sel], out[sel], HALF_WIDTH_PX, BLUR_PX)
    near = np.abs(offsets[np.argmax(d, axis=1)]) <= NEAR_PX
    return np.bincount(np.nonzero(sel)[0][near], minlength=len(sel))


SWEEP_PARTS = 6  # with a floor, a far rim's normals are sampled in stages, by their index modulo this ...
SWEEP_STAGES = tuple(np.isin(np.arange(POINTS) % SWEEP_PARTS, part) for part in ((0, 2, 4), (1,), (3, 5)))
# ... half of them, then a sixth, then the rest: the far-end check's tilted axes put 0.1 to 0.3 of their far
# rim on its step (seed 2026's views), so most are dropped after the first half and the rest after the second


def near_shares(image: np.ndarray, camera: CameraModel, poses: list[CirclePose], inner_radius: float,
                thickness: float, floor: float | None = None) -> list[float | None]:
    """Per pose: the share of its visible far rim's normals whose strongest dark-to-lit step lies
    within :data:`NEAR_PX` of where the pose puts the rim; None when too little of it shows and, with
    a ``floor``, when the share is below it. All poses are sampled at once.

    With a ``floor`` the normals are sampled in stages (:data:`SWEEP_STAGES`), and a pose is dropped
    once its share could not reach the floor even if every normal of it not yet sampled had its step
    near: the shares at or above the floor are those sampled in full, to the last bit.
    """
    rim_px, out, vis = _sampled_normals(camera, poses, inner_radius, thickness, image.shape)
    total = vis.sum(axis=1)
    near, left, live = np.zeros(len(poses), dtype=np.int64), total.copy(), total > 0
    for stage in (np.ones(POINTS, dtype=bool),) if floor is None else SWEEP_STAGES:
        sel = vis & stage & live[:, None]
        near += _near_counts(image, rim_px, out, sel)
        left -= sel.sum(axis=1)
        if floor is not None:
            live &= (near + left) / np.maximum(total, 1) >= floor  # sampled or not, the most it can be
    return [n / t if ok else None for n, t, ok in zip(near.tolist(), total.tolist(), live.tolist())]


def tilted_normals(normal: np.ndarray, angles: np.ndarray, azimuths: np.ndarray) -> np.ndarray:
    """Unit ``normal`` (3,) tilted by each of ``angles`` (P,) rad towards ``azimuths`` (P,) rad (in the
    plane normal to it); (P, 3)."""
    e1, e2 = plane_basis(normal)
    angles, azimuths = np.asarray(angles, dtype=float)[:, None], np.asarray(azimuths, dtype=float)[:, None]
    m = np.cos(angles) * normal + np.sin(angles) * (np.cos(azimuths) * e1 + np.sin(azimuths) * e2)
    return m / np.linalg.norm(m, axis=1, keepdims=True)


def tilted(pose: CirclePose, angle: float, azimuth: float) -> CirclePose:
    """``pose`` with its normal tilted by ``angle`` (rad) towards ``azimuth`` (rad, in the plane)."""
    return CirclePose(pose.center, tilted_normals(pose.normal, np.array([angle]), np.array([azimuth]))[0])


BORDER_SHARE = 0.5     # a border's pose puts the far rim on its step on at least this share of it ...
BORDER_ABSENT = 0.25   # ... and the other border's on at most this share of that (of 1126 tag candidates on a
                       # border, 13 sets: the true reading's 5th percentile 0.42, the other's 95th 0.2; 1020
                       # told right, none wrong)


def border_by_far_rim(image: np.ndarray, camera: CameraModel, pose_as_outer: CirclePose, inner_radius: float,
                      thickness: float, ratio: float) -> str | None:
    """Which core border (``outer`` or ``inner``) a found ellipse is, by where the tube's far rim lies;
    None when the far rim does not tell.

    ``pose_as_outer`` is the ellipse's circle pose with the OUTER radius; as the inner border the same
    ellipse puts the face ``ratio`` as far (the image of a circle scaled about the camera centre is the
    same). The far rim, the inner circle a reel ``thickness`` down the axis, is not scaled with it: the
    tube's length is fixed. So for a short tube the two readings put the far rim apart by about
    ``1 - ratio`` of its image radius (some 12 to 22 px for a tag core), and the image shows it on one of
    them: that reading must put it on its step (:func:`near_shares`) on at least :data:`BORDER_SHARE` of
    its visible rim, the other on at most :data:`BORDER_ABSENT` of that share. Down a long tube (a paper
    core's) the rim's centre moves with the face's depth too, and its visible arc only a few px: both
    readings put it on the step, and it does not tell.
    """
    as_inner = CirclePose(pose_as_outer.center * ratio, pose_as_outer.normal)
    shares = near_shares(image, camera, [pose_as_outer, as_inner], inner_radius, thickness)
    if any(s is None for s in shares):
        return None
    hi, lo = max(shares), min(shares)
    if hi < BORDER_SHARE or lo > BORDER_ABSENT * hi:
        return None
    return "outer" if shares[0] > shares[1] else "inner"


TILTS_DEG = (2.0, 3.0, 4.0, 5.0)  # an axis within 1 deg of the pose is not told from it
AZIMUTHS = 16
BETTER_SHARE = 0.6   # a tilted axis that puts this share of the far rim on its step ...
BETTER_BY = 0.4      # ... this much more than the pose does contradicts the pose


def far_end_reason(image: np.ndarray, camera: CameraModel, pose: CirclePose, inner_radius: float,
                   thickness: float, min_share: float | None = None) -> str | None:
    """Why the tube's far end says the axis of ``pose`` is off, or None (also when it cannot tell).

    With ``min_share`` the far end must also confirm the pose: show, and lie where the pose puts
    it on at least that share of its visible rim (for a pose from weaker evidence).
    """
    return far_end_check(image, camera, pose, inner_radius, thickness, min_share)[0]


def far_end_check(image: np.ndarray, camera: CameraModel, pose: CirclePose, inner_radius: float,
                  thickness: float, min_share: float | None = None) -> tuple[str | None, float | None]:
    """:func:`far_end_reason` and the share of the far end's visible rim that lies where ``pose`` puts
    it (None: too little of it shows)."""
    base = near_shares(image, camera, [pose], inner_radius, thickness)[0]
    if base is None:
        return (None if min_share is None else "too little of the tube's far end shows to confirm the pose"), None
    if min_share is not None and base < min_share:
        return f"the tube's far end confirms the pose on {base:.0%} of it (at least {min_share:.0%} wanted)", base
    tilts = np.repeat(TILTS_DEG, AZIMUTHS)
    normals = tilted_normals(pose.normal, np.deg2rad(tilts), np.tile(np.arange(AZIMUTHS) * (2 * np.pi / AZIMUTHS),
                                                                      len(TILTS_DEG)))
    # a tilted axis below BETTER_SHARE cannot contradict the pose: its share need not be known
    shares = near_shares(image, camera, [CirclePose(pose.center, m) for m in normals], inner_radius, thickness,
                         BETTER_SHARE)
    best, best_tilt = base, 0.0
    for tilt, s in zip(tilts, shares):
        if s is not None and s > best:
            best, best_tilt = s, float(tilt)
    if best >= BETTER_SHARE and best - base >= BETTER_BY:
        return (f"the tube's far end is where an axis {best_tilt:.0f} deg off puts it ({best:.0%} of it, "
                f"{base:.0%} where the pose does)"), base
    return None, base


SEARCH_WINDOWS_PX = (30.0, 15.0, 8.0, 8.0, 8.0)  # the far rim search's half-widths, pass by pass
TILT_STEP = np.deg2rad(0.2)     # for the far rim's offsets' derivative by the axis
MIN_STRENGTH_REL = 0.3          # of the 80th percentile step: weaker steps do not count
STEP_SPREAD = 3.0               # a step counts within this many MADs (at least STEP_NEAR_PX) of the median
STEP_NEAR_PX = 3.0
RIM_SMOOTH = 4.0                # neighbouring normals (sigma) over which the profiles are averaged along the rim
RIM_MAX_RMS_PX = 1.5            # the found rim: its steps' RMS about the rim the search ends on ...
RIM_MIN_SHARE = 0.7             # ... the share of its visible normals with a step within STEP_NEAR_PX ...
RIM_MIN_POINTS = 40             # ... and their number


def _along_rim(d: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Profiles ``d`` (K, M) of the rim's normals ``index`` (K,) (increasing, of :data:`POINTS`)
    averaged with their neighbours along the rim (Gaussian, :data:`RIM_SMOOTH` normals), across the
    rim's start where the visible part wraps round it."""
    gaps = np.diff(np.concatenate([index, index[:1] + POINTS]))
    first = (int(np.argmax(gaps)) + 1) % len(index)  # the visible arc starts after the widest gap
    order = np.roll(np.arange(len(index)), -first)
    out = np.empty_like(d)
    out[order] = cv2.GaussianBlur(d[order].astype(np.float32), (0, 0), sigmaX=1e-3, sigmaY=RIM_SMOOTH,
                                  borderType=cv2.BORDER_REPLICATE)
    return out


def front_gaps_px(camera: CameraModel, pose: CirclePose, rim: np.ndarray, rim_px: np.ndarray, inner_radius: float
                  ) -> np.ndarray:
    """Per far rim point ``rim`` (:data:`POINTS`, 3) m of ``pose`` (:func:`_rims`), imaged at ``rim_px``
    (:data:`POINTS`, 2) px: how far its image lies from the front inner border's, px, at the front border's
    point on the same radius of the face as where the ray to the rim point crosses the face (0 where the far
    rim passes under the front border, at the ends of its visible arc)."""
    crossing = rim * ((pose.center @ pose.normal) / (rim @ pose.normal))[:, None]
    radial = crossing - pose.center
    front = pose.center + inner_radius * radial / np.linalg.norm(radial, axis=1, keepdims=True)
    return np.linalg.norm(camera.project(front) - rim_px, axis=1)


def far_rim_points(image: np.ndarray, camera: CameraModel, pose: CirclePose, inner_radius: float,
                   thickness: float, clear_of_front: bool = False) -> np.ndarray | None:
    """The far rim's dark-to-lit step points, (N, 2) px, or None when the far end does not show clearly.

    The axis of ``pose`` is tilted (its centre fixed) pass by pass, with a narrowing search window
    (:data:`SEARCH_WINDOWS_PX`), until the predicted far rim lies on the strongest steps along its
    normals (their profiles averaged with their neighbours' along the rim, where the step moves
    little: a dim far end's steps stand out of the noise): each pass fits the two tilt angles to the
    steps' offsets by least squares, through the offsets' derivative by the tilt. The steps are
    taken only when they hold together at the end (:data:`RIM_MAX_RMS_PX`, :data:`RIM_MIN_SHARE`,
    :data:`RIM_MIN_POINTS`): where the far end is too dim the strongest steps are noise, scattered
    over the window. The points are the image's own (the tilt only finds them); fitted with the
    front border they pin the axis by the tube's length.

    ``clear_of_front``: each pass leaves out the normals whose window reaches the front inner border
    (:func:`front_gaps_px` within the window's half-width), for a long tube seen nearly frontally (the
    envelope's): there the far rim's visible arc ends under the front border, whose step, stronger than
    the dim far end's, the window takes instead (on seed 13's view 152, 11 deg from frontal, some 3.5 px
    off the rim at both ends, which holds the steps' RMS above :data:`RIM_MAX_RMS_PX`). A short tube's (a
    tag core's) far rim lies within the first window of the front border all round: not for it.
    """
    n = pose.normal
    for half in SEARCH_WINDOWS_PX:
        e1, e2 = plane_basis(n)
        tilts = tilted_normals(n, np.full(2, TILT_STEP), np.array([0.0, np.pi / 2]))  # towards e1, e2
        poses = [CirclePose(pose.center, m) for m in (n, *tilts)]
        px, out, vis, inside, rims = _rim_normals(camera, poses, inner_radius, thickness, half, image.shape, 1)
        sel = vis[0] & inside[0]  # whole windows inside the image (as normal_profiles keeps them)
        if clear_of_front:
            sel &= front_gaps_px(camera, poses[0], rims[0, :POINTS], px[0], inner_radius) > half
        if sel.sum() < RIM_MIN_POINTS:
            return None
        rim, out = px[0][sel], out[0][sel]
        J = np.stack([np.einsum("ij,ij->i", px[k][sel] - rim, out) for k in (1, 2)], axis=1) / TILT_STEP
        _, _, offsets, d = normal_profiles(image, rim, out, half, BLUR_PX)
        d = _along_rim(d, np.nonzero(sel)[0])
        rows = np.arange(len(d))
        k = np.clip(np.argmax(d, axis=1), 1, d.shape[1] - 2)
        step, strength = subpixel_offsets(d, rows, k, offsets), d[rows, k]
        strong = strength > MIN_STRENGTH_REL * percentile(strength, 80)
        if not strong.any():
            return None
        med = median(step[strong])
        spread = STEP_SPREAD * 1.4826 * median(np.abs(step[strong] - med))
        near = strong & (np.abs(step - med) < max(STEP_NEAR_PX, spread))
        if near.sum() < RIM_MIN_POINTS:
            return None
        tilt = np.linalg.lstsq(J[near], step[near], rcond=None)[0]
        m = n + tilt[0] * e1 + tilt[1] * e2
        n = m / np.linalg.norm(m)
    off = step - J @ tilt  # about the rim the search ends on
    held = np.abs(off) < STEP_NEAR_PX
    if (np.sqrt(np.mean(off[near] ** 2)) > RIM_MAX_RMS_PX or held.mean() < RIM_MIN_SHARE
            or held.sum() < RIM_MIN_POINTS):
        return None
    keep = near & held
    return rim[keep] + step[keep, None] * out[keep]


def far_rim_miss_px(image: np.ndarray, camera: CameraModel, pose: CirclePose, inner_radius: float,
                    thickness: float) -> float | None:
    """How far, RMS px, the far rim's step points (:func:`far_rim_points`, searched from ``pose``) lie from
    where ``pose`` puts the far rim; None when the far end does not show clearly.

    The search tilts the axis until the rim lies on the steps; the points are the image's own, so this
    measures the pose's own axis through the tube's length (a tag core's 30 mm: some 2 px per degree at
    0.8 m) and its scale (a tag core's border ratio, 4.8 %, moves the rim 12-22 px).
    """
    far = far_rim_points(image, camera, pose, inner_radius, thickness)
    if far is None:
        return None
    d = circle_distances(camera.undistort_pixels(far), camera.K, pose, inner_radius, thickness)
    return float(np.sqrt(np.mean(d * d)))
