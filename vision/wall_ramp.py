"""The inner border beside the dim tube wall, located by a model of the face's step onto the wall's ramp.

Where the camera ray past the inner border heads outwards at a small slope (0 to
:data:`vision.border.WALL_SLOPE_MAX`), it meets the tube wall right behind the border, seen grazing:
lit by ambient light, the wall fades into the dark over a few px inside the border. Across such
a normal the image is the face's level, a step down onto the wall's ramp and the ramp fading
inwards, all blurred; the steepest point lies inside the border (on the benchmark's far views 0.5
to 3 px, all on one side of the hole, which tilts the pose by 1 to 2 deg). Here each such
normal's profile is fitted by that model (floor, step and exponential ramp by least squares, the
step's place and the ramp's length on a grid), blurred as the normals clear of the wall are (a
plain step there), the ramp brightening towards the border and no brighter than the face there;
the border is the model's step (within 0.5 px of the true border on those views).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.special import ndtr

from calibration.camera_info import CameraModel
from vision.border import WALL_SLOPE_MAX, wall_slope
from vision.circle_pose import CirclePose, on_plane
from vision.ellipse import Ellipse
from vision.fits import median
from vision.refine import NORMALS, Refined, STEP_PX, windows_inside

OFFSETS = np.arange(-8.0, 6.0 + 1e-9, STEP_PX)  # px along the outward normal: the ramp inside, the face outside
STEPS = np.arange(-4.0, 4.0 + 1e-9, 0.25)       # px: where the model's step may lie (grid)
RAMPS = np.array([1.0, 2.0, 4.0, 8.0, 16.0, 32.0])  # px: the ramp's decay lengths tried
BLURS = np.arange(1.0, 4.0 + 1e-9, 0.25)            # px: Gaussian blur sigmas tried
RAMP_GAIN = 1.5  # a ramp counts on a normal when it fits this many times better than a plain step (else the step's)
MIN_RISE_SHARE = 0.5  # a wall-side normal's face over its darkest, at least this share of the clear normals' step
MIN_CLEAR_NORMALS = 20  # clear normals needed to measure the blur
BLUR_NORMALS = 32  # the blur's median is taken over this many of the clear normals (evenly spaced)
RAMP_SHIFT_PX = 0.8  # the model's points replace the refinement's beside the wall when this far outside them
                     # (median): on most views the steepest step is at the border there to 0.2 px, as
                     # close as the model (sets 12 and 15: 15 of 111 views shift more)


def _blurred_ramp(x: np.ndarray, blur: float, length: float) -> np.ndarray:
    """The ramp ``exp(x / L)`` for ``x < 0`` (0 beyond) blurred by a Gaussian of sigma ``blur``, at ``x`` px:
    ``exp(x / L + b^2 / 2L^2) Phi(-x / b - b / L)``."""
    return np.exp(np.minimum(x / length + blur * blur / (2 * length * length), 50.0)) * ndtr(-x / blur - blur / length)


def _designs() -> tuple[np.ndarray, np.ndarray]:
    """Design matrices of the model at every grid point, shape (len(BLURS), len(RAMPS), len(STEPS), M, 3):
    columns floor, blurred step and blurred ramp ending at the step; and their pseudo-inverses, (..., 3, M).
    With the shortest ramp the model is a plain blurred step to the eye of the fit."""
    x = OFFSETS[None, None, None, :] - STEPS[None, None, :, None]
    b = BLURS[:, None, None, None]
    length = RAMPS[None, :, None, None]
    shape = np.broadcast_shapes(x.shape, b.shape, length.shape)
    cols = [np.ones(shape), np.broadcast_to(ndtr(x / b), shape), _blurred_ramp(x, b, length)]
    design = np.stack(cols, axis=-1)
    return design, np.linalg.pinv(design)


DESIGN, PINV = _designs()


@dataclass(frozen=True)
class Models:
    """A grid of the model's designs laid out for :func:`_fit`: its shape (the grid's, without the
    model's M x 3), and the pseudo-inverses and the designs as (M, grid x 3) matrices."""

    shape: tuple[int, ...]
    pinv: np.ndarray
    design: np.ndarray

    @classmethod
    def of(cls, design: np.ndarray, pinv: np.ndarray) -> "Models":
        """The models of ``design`` (..., M, 3) with pseudo-inverses ``pinv`` (..., 3, M)."""
        m = design.shape[-2]
        # as reshape lays them out (a copy where a view cannot be had): einsum's sums follow the layout
        return cls(design.shape[:-2], np.moveaxis(pinv, -1, 0).reshape(m, -1), np.moveaxis(design, -2, 0).reshape(m, -1))


# laid out once: each view's two fits are products with them (per view the layout cost some 0.7 ms)
STEP_MODELS = Models.of(DESIGN[:, 0], PINV[:, 0])  # every blur's plain step (the shortest ramp)
RAMP_MODELS = tuple(Models.of(DESIGN[b], PINV[b]) for b in range(len(BLURS)))  # per blur, every ramp


def _profiles(image: np.ndarray, base: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Image values (bilinear) at :data:`OFFSETS` along the unit ``normal`` (K, 2) through ``base`` (K, 2): (K, M)."""
    mx = base[:, 0, None] + normal[:, 0, None] * OFFSETS
    my = base[:, 1, None] + normal[:, 1, None] * OFFSETS
    return cv2.remap(image, mx.astype(np.float32), my.astype(np.float32), cv2.INTER_LINEAR).astype(np.float64)


def _fit(prof: np.ndarray, models: Models) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares coefficients (K, ..., 3) and squared residuals (K, ...) of each profile (K, M) in each
    of ``models`` (grid ...)."""
    # einsum, not BLAS: a threaded BLAS's workers spin on after these small products, costing more CPU
    # than the product (measured: 30 ms against 1 ms per view)
    coef = np.einsum("km,mg->kg", prof, models.pinv).reshape((len(prof),) + models.shape + (3,))
    moment = np.einsum("km,mg->kg", prof, models.design).reshape(coef.shape)
    res = (prof * prof).sum(axis=1).reshape((-1,) + (1,) * len(models.shape)) - (coef * moment).sum(axis=-1)
    return coef, res


def _vertex(res: np.ndarray, k: np.ndarray) -> np.ndarray:
    """The step (px) of the least misfit per row of ``res`` (K, len(STEPS)) at interior index ``k``,
    refined by a parabola through its neighbours."""
    rows = np.arange(len(k))
    y0, y1, y2 = res[rows, k - 1], res[rows, k], res[rows, k + 1]
    with np.errstate(invalid="ignore"):  # a neighbour refused (inf): no parabola there
        den = y0 - 2 * y1 + y2
        ok = np.isfinite(den) & (den > 1e-12)
        shift = np.where(ok, 0.5 * (y0 - y2) / np.where(ok, den, 1.0), 0.0)
    return STEPS[k] + np.clip(shift, -0.5, 0.5) * (STEPS[1] - STEPS[0])


def face_edge_beside_wall(image: np.ndarray, camera: CameraModel, border: Ellipse, pose: CirclePose
                          ) -> np.ndarray:
    """Inner-border points (M, 2) ideal px where the ray past ``border`` (the refined inner border, image
    px) heads outwards at a slope in ``[0, WALL_SLOPE_MAX)`` by ``pose`` (of the core's face), each at
    its normal's fitted step from the face onto the wall's ramp.

    The blur is the one that best fits the normals heading inwards as a plain step (the shortest
    ramp; the median over :data:`BLUR_NORMALS` of them). On a wall-side normal the model's ramp must
    brighten towards the border and end at most at the face's level (the wall no brighter than the
    face), and it is taken only where it fits :data:`RAMP_GAIN` times better than a plain step (the
    wall dark right behind the border: the plain step's place). A wall-side normal counts when its
    step lies inside the searched range and its face stands over its darkest by at least
    :data:`MIN_RISE_SHARE` of the clear normals' step (an occluder's normal does not). Empty when
    fewer than :data:`MIN_CLEAR_NORMALS` normals clear of the wall are in the image.
    """
    base, normal = border.points(NORMALS)
    ok = windows_inside(base, normal, OFFSETS[0], OFFSETS[-1], image.shape)
    base, normal = base[ok], normal[ok]
    slope = wall_slope(camera.undistort_pixels(base), camera.K, pose)
    clear, beside = slope < 0.0, (slope >= 0.0) & (slope < WALL_SLOPE_MAX)
    if clear.sum() < MIN_CLEAR_NORMALS or not beside.any():
        return np.zeros((0, 2))
    n_clear = int(clear.sum())
    sample = np.flatnonzero(clear)[np.linspace(0, n_clear - 1, min(BLUR_NORMALS, n_clear)).round().astype(int)]
    prof = _profiles(image, base[sample], normal[sample])
    coef, res = _fit(prof, STEP_MODELS)  # (K, blurs, steps): the shortest ramp, a step
    blur = int(median(np.argmin(res.min(axis=2), axis=1)))
    rise = median(prof[:, -4:].mean(axis=1) - prof[:, :4].mean(axis=1))
    prof = _profiles(image, base[beside], normal[beside])
    coef, res = _fit(prof, RAMP_MODELS[blur])  # (K, ramps, steps)
    res[(coef[..., 2] < 0) | (coef[..., 1] < coef[..., 2])] = np.inf
    ramp = res[:, 1:].min(axis=1)
    res = np.where((ramp.min(axis=1) * RAMP_GAIN < res[:, 0].min(axis=1))[:, None], ramp, res[:, 0])
    k = np.argmin(res, axis=1)
    floor = prof[:, -4:].mean(axis=1) - prof.min(axis=1)
    good = (k > 0) & (k < len(STEPS) - 1) & np.isfinite(res.min(axis=1)) & (floor >= MIN_RISE_SHARE * rise)
    if not good.any():
        return np.zeros((0, 2))
    s = _vertex(res[good], k[good])
    return camera.undistort_pixels(base[beside][good] + normal[beside][good] * s[:, None])


def inner_points_clear_of_wall(image: np.ndarray, camera: CameraModel, inner: Refined, pose: CirclePose
                               ) -> np.ndarray:
    """The ``inner`` border's points (N, 2) ideal px to fit the pose by, ``pose`` its own (of the core's face).

    Where the ray past the border heads inwards, its refined points; where it heads outwards below
    :data:`vision.border.WALL_SLOPE_MAX`, those of :func:`face_edge_beside_wall` when they lie more
    than :data:`RAMP_SHIFT_PX` outside the refined ones there (median radius on the pose's plane: the
    wall's ramp shows), else the refined ones; none beside the lit wall (steeper).
    """
    pts = inner.points_ideal
    slope = wall_slope(pts, camera.K, pose)
    beside = (slope >= 0.0) & (slope < WALL_SLOPE_MAX)
    model = face_edge_beside_wall(image, camera, inner.image, pose)
    if len(model) and beside.any() and (_median_radius_px(model, camera, pose)
                                        - _median_radius_px(pts[beside], camera, pose) > RAMP_SHIFT_PX):
        return np.vstack([pts[slope < 0.0], model])
    return pts[slope < WALL_SLOPE_MAX]


def _median_radius_px(points_ideal: np.ndarray, camera: CameraModel, pose: CirclePose) -> float:
    """Median radius (px at the face's distance) of ``points_ideal`` (N, 2) on the plane of ``pose``."""
    r = np.linalg.norm(on_plane(points_ideal, camera.K, pose) - pose.center, axis=1)
    return median(r) * camera.K[0, 0] / pose.center[2]
