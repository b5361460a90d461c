"""Which of the two circle-pose solutions is real, from the inside of the core's tube.

Looking into the core obliquely one sees, just inside the inner border on one side, the tube's
inner wall close to the front (lit), and elsewhere deep into the tube (dark). Where that crescent
lies depends on which way the core's axis tilts, which is exactly what the two solutions of the
circle pose disagree on: each solution predicts, for points of the front face just inside the
inner border, how deep their ray meets the wall. The real solution's "shallow wall" points are
bright and its "deep" points dark; the mirror solution predicts the crescent on the other side.
This works near-frontal too (the crescent is ``thickness * tan(tilt)`` wide) and without any hint.
An occluder across the core (a shelf, a post) covers hole and face alike: the angles where the
face just outside the inner border does not look like the face (:func:`face_seen`), or, for a
strong core (its winding far brighter than its face), where the winding beside it does not look
like the winding (an occluder as bright as the face), are left out when enough others remain.
"""

from __future__ import annotations

import cv2
import numpy as np

from calibration.camera_info import CameraModel
from vision.circle_pose import CirclePose, ring_points
from vision.fits import median, row_dots

RADII = np.linspace(0.80, 0.985, 8)  # of the inner radius, front-face sample rings
ANGLES = 120
SHALLOW = 0.35   # of the thickness: a ray meeting the wall this shallow sees the lit wall
MIN_SAMPLES = 12  # of each kind, for a score
FACE_RADIUS = 1.02  # of the inner radius: the ring of the core's face (annulus) beside the hole
FACE_BAND = 0.2     # a face sample off the face's median by more than this share is not the face
WINDING_RADIUS = 1.1  # of the outer radius: the ring of a strong core's winding beside it (inside its labels)


def face_seen(face: np.ndarray) -> np.ndarray:
    """Which per-angle samples of the core's face ``face`` (n,) (NaN outside the image) show the face:
    within :data:`FACE_BAND` of their median (an occluder across the core is not the evenly lit face).

    Returns
    -------
    ndarray (n,) bool
    """
    ok = np.isfinite(face)
    if not ok.any():
        return ok
    mid = median(face[ok])
    return ok & (np.abs(np.where(ok, face, mid) - mid) <= FACE_BAND * mid)


def winding_clear(winding: np.ndarray) -> np.ndarray:
    """Which per-angle samples of a strong core's winding ring ``winding`` (n,) (NaN outside the image)
    show no occluder over the winding: those that look like the winding (:func:`face_seen`) and those
    outside the image, where nothing tells of an occluder (a core partly out of frame, the face beside
    it in view: the face's own samples tell there).

    Returns
    -------
    ndarray (n,) bool
    """
    return face_seen(winding) | ~np.isfinite(winding)


def wall_depth(pose: CirclePose, inner_radius: float, pts: np.ndarray) -> np.ndarray:
    """Depth (m, along the axis) at which the camera ray through front-face points ``pts`` (N, 3)
    meets the tube wall of ``inner_radius``; inf when it does not (it leaves the tube's side)."""
    n = pose.normal
    d = pts / np.sqrt(row_dots(pts, pts))[:, None]
    q = pts - pose.center
    qr = q - np.outer(q @ n, n)
    dn = d @ n
    dr = d - np.outer(dn, n)
    a = row_dots(dr, dr)
    b = 2.0 * row_dots(qr, dr)
    c = row_dots(qr, qr) - inner_radius ** 2
    disc = b * b - 4 * a * c
    s = (-b + np.sqrt(np.maximum(disc, 0.0))) / np.maximum(2 * a, 1e-15)
    z = s * dn
    return np.where((disc > 0) & (a > 1e-15) & (z > 0), z, np.inf)


def tube_score(image: np.ndarray, camera: CameraModel, pose: CirclePose, inner_radius: float,
               thickness: float, outer_radius: float | None = None) -> float | None:
    """Median brightness of the points the pose says see the wall near the front, minus that of
    the points it says look deep (grey levels), at the angles where the face beside the hole is
    seen (all angles when too few are); None when too few of either are in the image.

    With ``outer_radius`` (a strong core: its winding far brighter than its face) the angles where
    the winding beside the core (:data:`WINDING_RADIUS`) does not look like the winding are left
    out too: an occluder as bright as the face covers the winding.
    """
    radii = np.append(RADII * inner_radius, FACE_RADIUS * inner_radius)
    if outer_radius is not None:
        radii = np.append(radii, WINDING_RADIUS * outer_radius)
    pts = ring_points(pose, radii, ANGLES)
    z = wall_depth(pose, inner_radius, pts[:len(RADII) * ANGLES])
    px = camera.project(pts).astype(np.float32)
    h, w = image.shape
    ok = (px[:, 0] >= 1) & (px[:, 0] <= w - 2) & (px[:, 1] >= 1) & (px[:, 1] <= h - 2)
    vals = cv2.remap(image, px[:, 0].reshape(1, -1), px[:, 1].reshape(1, -1), cv2.INTER_LINEAR).ravel()
    around = np.where(ok[len(RADII) * ANGLES:], vals[len(RADII) * ANGLES:], np.nan).reshape(-1, ANGLES)
    ok, vals = ok[:len(RADII) * ANGLES], vals[:len(RADII) * ANGLES]
    shallow = ok & (z < SHALLOW * thickness)
    deep = ok & (z > thickness)
    seen = np.tile(np.logical_and.reduce([face_seen(ring) for ring in around]), len(RADII))
    if (shallow & seen).sum() >= MIN_SAMPLES and (deep & seen).sum() >= MIN_SAMPLES:
        shallow, deep = shallow & seen, deep & seen  # else a smoothly shaded face: all angles
    if shallow.sum() < MIN_SAMPLES or deep.sum() < MIN_SAMPLES:
        return None
    return float(np.median(vals[shallow]) - np.median(vals[deep]))


def tube_choice(image: np.ndarray, camera: CameraModel, poses: tuple[CirclePose, CirclePose],
                inner_radius: float, thickness: float, min_contrast: float, outer_radius: float | None = None
                ) -> int | None:
    """Index of the solution the tube's inside confirms, or None when it does not tell.

    The chosen one must score at least ``min_contrast`` grey levels plus three times the other's
    score if that is positive (the mirror solution of a real crescent scores below zero; two
    positive scores mean something else, an occluder or a near-frontal view, is in the hole).
    """
    scores = [tube_score(image, camera, p, inner_radius, thickness, outer_radius) for p in poses]
    if any(s is None for s in scores):
        return None
    i = int(np.argmax(scores))
    if scores[i] >= min_contrast + 3.0 * max(scores[1 - i], 0.0):
        return i
    return None
