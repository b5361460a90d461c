"""The far end of the core's tube, where the pose puts it: an axis check with a lever arm.

Looking into the core obliquely, one sees through the hole the tube's inner wall, lit by the ring
light, down to the tube's far end (the reel's back face, a reel thickness deep), beyond which it
is dark. The far end's rim is the inner circle moved along the axis by the thickness, so where it
shows in the image depends on the axis through that lever arm: an axis 1 deg off moves it by
about ``thickness * tan(1 deg)`` (some 9 px at 0.6 m for a 100 mm reel), while the front borders
barely change. Along the visible part of the predicted far rim (seen through the front hole, on
the wall's side that faces the camera) the image must step from the dark far end up to the lit
wall close to the curve.
"""

from __future__ import annotations

import cv2
import numpy as np

from calibration.camera_info import CameraModel
from vision.circle_pose import CirclePose, ring_points

POINTS = 240
HALF_WIDTH_PX = 30.0
STEP_PX = 0.5
MIN_VISIBLE = 20      # far-rim points in view, for the check to tell


def far_rim_offsets(image: np.ndarray, camera: CameraModel, pose: CirclePose, inner_radius: float,
                    thickness: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Offsets (px, > 0 towards the wall) of the strongest dark-to-lit step from the predicted far rim
    along its visible part, and those steps' strength (grey levels per px); None when too little of
    the far rim shows.
    """
    far = CirclePose(pose.center + thickness * pose.normal, pose.normal)
    rim = ring_points(far, np.array([inner_radius]), POINTS)
    # seen through the front hole: the ray to the rim point crosses the front face inside the inner circle
    n = pose.normal
    t = (pose.center @ n) / (rim @ n)
    front = rim * t[:, None]
    through = np.linalg.norm(front - pose.center, axis=1) < inner_radius
    # on the wall's side facing the camera: the ray meets the wall there from inside the tube
    radial = rim - far.center
    facing = np.einsum("ij,ij->i", rim, radial) > 0
    vis = through & facing
    if vis.sum() < MIN_VISIBLE:
        return None
    px = camera.project(rim)
    # the image direction towards the wall: from the far rim's projected centre outwards
    centre = camera.project(far.center[None, :])[0]
    out = px - centre
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    px, out = px[vis], out[vis]
    offsets = np.arange(-HALF_WIDTH_PX, HALF_WIDTH_PX + 1e-9, STEP_PX)
    xy = px[:, None, :] + out[:, None, :] * offsets[None, :, None]
    h, w = image.shape
    ok = np.all((xy[..., 0] >= 1) & (xy[..., 0] <= w - 2) & (xy[..., 1] >= 1) & (xy[..., 1] <= h - 2), axis=1)
    if ok.sum() < MIN_VISIBLE:
        return None
    xy = xy[ok]
    prof = cv2.remap(image, xy[..., 0].astype(np.float32), xy[..., 1].astype(np.float32), cv2.INTER_LINEAR)
    prof = cv2.GaussianBlur(prof, (0, 0), sigmaX=1.5 / STEP_PX, sigmaY=1e-3).astype(np.float64)
    d = np.gradient(prof, STEP_PX, axis=1)
    k = np.argmax(d, axis=1)
    return offsets[k], d[np.arange(len(d)), k]


NEAR_PX = 6.0


def near_share(image: np.ndarray, camera: CameraModel, pose: CirclePose, inner_radius: float,
               thickness: float) -> float | None:
    """Share of the visible far rim's normals whose strongest dark-to-lit step lies within
    :data:`NEAR_PX` of where ``pose`` puts the rim; None when too little of it shows."""
    r = far_rim_offsets(image, camera, pose, inner_radius, thickness)
    return None if r is None else float(np.mean(np.abs(r[0]) <= NEAR_PX))


def tilted(pose: CirclePose, angle: float, azimuth: float) -> CirclePose:
    """``pose`` with its normal tilted by ``angle`` (rad) towards ``azimuth`` (rad, in the plane)."""
    n = pose.normal
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(n, a)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    m = np.cos(angle) * n + np.sin(angle) * (np.cos(azimuth) * e1 + np.sin(azimuth) * e2)
    return CirclePose(pose.center, m / np.linalg.norm(m))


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
    base = near_share(image, camera, pose, inner_radius, thickness)
    if base is None:
        return None if min_share is None else "too little of the tube's far end shows to confirm the pose"
    if min_share is not None and base < min_share:
        return f"the tube's far end confirms the pose on {base:.0%} of it (at least {min_share:.0%} wanted)"
    best, best_tilt = base, 0.0
    for tilt in TILTS_DEG:
        for az in np.arange(AZIMUTHS) * (2 * np.pi / AZIMUTHS):
            s = near_share(image, camera, tilted(pose, np.deg2rad(tilt), az), inner_radius, thickness)
            if s is not None and s > best:
                best, best_tilt = s, tilt
    if best >= BETTER_SHARE and best - base >= BETTER_BY:
        return (f"the tube's far end is where an axis {best_tilt:.0f} deg off puts it ({best:.0%} of it, "
                f"{base:.0%} where the pose does)")
    return None
