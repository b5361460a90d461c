"""Renders the true scene as the eye-in-hand camera sees it: 2064x1544 mono8 frames.

Honest by construction: the geometry comes only from :mod:`fakes.scene` (the truth) and the true
camera pose and model given by the caller. Every pixel's ray is the undistorted direction of that
pixel under the given (distorted, plumb-bob) model, cached once per model; the rays are cast
against analytic primitives inside each primitive's projected bounding window:

* each pile's front reel: the wound front face (paper with faint rings, tag reels with printed
  labels, envelope film with streaky anisotropic highlights), the cardboard core annulus with a
  dark rim at its outer border, the tube's inner wall (shaded, darker deeper) and its dark far end,
  and the reel's outer cylinder;
* the rest of each pile as one cylinder with seams between reels;
* the wagon's posts, inclined shelves, rails, front lips and back panel (boxes);
* the calibration chessboard (``scene.board``) with its white margin;
* the tool on the flange when given (:class:`Tool`: gripper body, stop plate, fingers as the
  capped coaxial cylinders of :class:`fakes.contact.GripperGeometry`), nearest of all;
* the hall behind everything (floor joints, wall panels, ceiling lights).

Primitives are shaded near to far in bands of rows on two threads and composited front to back
(coverage-weighted at anti-aliased edges); a band's columns that are already opaque and nearer
than a primitive are skipped.

Then occluders, defocus and motion blur, vignetting, exposure and gain (saturating at 255) and
Gaussian read plus shot noise (random windows of a fixed bank of normal samples). Radiance is relative: 1.0 is a white surface lit head-on at 0.45 m,
which reads :data:`WHITE_DN` at :data:`REF_EXPOSURE` and 0 dB.

Pixel coordinates follow OpenCV: the centre of pixel (col, row) is at (col, row).
"""

from __future__ import annotations

import math
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Sequence

import cv2
import numpy as np
import pinocchio as pin

from calibration.camera_info import CameraModel
from fakes.contact import GripperGeometry, gripper_samples  # the contact model's own samples of the tool
from fakes.scene import Board, Pile, Reel, Scene

REF_EXPOSURE = 0.008  # s
WHITE_DN = 215.0  # DN of radiance 1.0 at REF_EXPOSURE, 0 dB
READ_NOISE_DN = 0.9  # read noise at 0 dB, DN (scaled by ``noise``)
SHOT_NOISE_DN = 0.06  # shot-noise variance per DN of signal at 0 dB
HEADLIGHT_DISTANCE = 0.45  # m at which the ring light gives illuminance 1

# Lighting: an ambient term and a ring light at the camera (falls off with distance squared).
AMBIENT = 0.45
HEADLIGHT = 0.55


@dataclass(frozen=True)
class Occluder:
    """Something close to the lens crossing the view (a bar, a cable): a filled polygon.

    Attributes
    ----------
    polygon_px : ndarray, shape (N, 2)
        Vertices in image pixels (distorted image), drawn anti-aliased.
    radiance : float
        Relative radiance of the occluder (0.0 black, 1.0 white).
    """

    polygon_px: np.ndarray
    radiance: float = 0.05


def bar_occluder(start_px: Sequence[float], end_px: Sequence[float], width_px: float,
                 radiance: float = 0.05) -> Occluder:
    """A straight bar of ``width_px`` from ``start_px`` to ``end_px`` (x, y), px."""
    a, b = np.asarray(start_px, float), np.asarray(end_px, float)
    d = (b - a) / max(np.linalg.norm(b - a), 1e-9)
    n = np.array([-d[1], d[0]]) * width_px / 2.0
    return Occluder(np.array([a + n, b + n, b - n, a - n]), radiance)


def cable_occluder(rng: np.random.Generator, width: int, height: int, width_px: float = 30.0,
                   radiance: float = 0.08) -> Occluder:
    """A random sagging cable crossing a ``width`` x ``height`` image from one side to the other."""
    y0, y1 = rng.uniform(0.1, 0.9, 2) * height
    sag = rng.uniform(-0.3, 0.3) * height
    xs = np.linspace(-0.05 * width, 1.05 * width, 40)
    u = (xs - xs[0]) / (xs[-1] - xs[0])
    ys = y0 + (y1 - y0) * u + sag * 4.0 * u * (1.0 - u)
    centre = np.column_stack([xs, ys])
    tangent = np.gradient(centre, axis=0)
    normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
    normal *= (width_px / 2.0) / np.linalg.norm(normal, axis=1, keepdims=True)
    return Occluder(np.vstack([centre + normal, (centre - normal)[::-1]]), radiance)


@dataclass(frozen=True)
class Tool:
    """The gripper as the camera sees it: the solid of :class:`fakes.contact.GripperGeometry`
    (the one the fake arm finds contacts with) and its TCP frame in the camera frame.

    Attributes
    ----------
    geometry : GripperGeometry
        Fingers, stop plate and body, m.
    tcp2cam : pin.SE3
        Pose of the TCP frame (at the finger tips, z along the fingers) in the camera optical frame.
    """

    geometry: GripperGeometry
    tcp2cam: pin.SE3

    @classmethod
    def mounted(cls, geometry: GripperGeometry, tcp2flange: pin.SE3, cam2flange: pin.SE3) -> "Tool":
        """The tool rigid on the flange seen by a camera rigid on the flange:
        ``tcp2cam = cam2flange^-1 * tcp2flange`` (give the TRUE ``cam2flange``)."""
        return cls(geometry, cam2flange.inverse() * tcp2flange)


# ----------------------------------------------------------------------------------------------
# Pixel rays, cached per camera model

CHUNK = 1 << 17  # pixels shaded per step (keeps temporaries in cache and off the page-fault path)


@dataclass(frozen=True)
class _Rays:
    width: int
    height: int
    xn: np.ndarray  # (H*W,) float32, undistorted normalised x of each pixel's ray (z = 1)
    yn: np.ndarray  # (H*W,) float32
    inv_norm: np.ndarray  # (H*W,) float32, 1 / |(xn, yn, 1)|
    vignette: np.ndarray  # (H, W) float32, relative illuminance falloff
    bounds: tuple[float, float, float, float]  # (xn min, xn max, yn min, yn max) over all pixels


_RAY_CACHE: dict[tuple, _Rays] = {}
_RAY_CACHE_SIZE = 4
_CACHE_LOCK = threading.Lock()


def _model_key(model: CameraModel) -> tuple:
    return (int(model.width), int(model.height), np.asarray(model.K, float).tobytes(),
            np.asarray(model.dist, float).tobytes())


def _rays(model: CameraModel) -> _Rays:
    key = _model_key(model)
    with _CACHE_LOCK:
        hit = _RAY_CACHE.get(key)
    if hit is not None:
        return hit
    cols, rows = np.meshgrid(np.arange(model.width, dtype=np.float64),
                             np.arange(model.height, dtype=np.float64))
    px = np.column_stack([cols.ravel(), rows.ravel()])
    ideal = model.undistort_pixels(px) if np.any(np.asarray(model.dist) != 0.0) else px
    K = np.asarray(model.K, float)
    yn = (ideal[:, 1] - K[1, 2]) / K[1, 1]
    xn = (ideal[:, 0] - K[0, 2] - K[0, 1] * yn) / K[0, 0]
    q = 1.0 + xn * xn + yn * yn
    # Natural vignetting (cos^4 of the field angle), softened: the lens is not a pinhole.
    vignette = (0.35 + 0.65 / (q * q)).reshape(model.height, model.width).astype(np.float32)
    rays = _Rays(int(model.width), int(model.height), xn.astype(np.float32), yn.astype(np.float32),
                 (1.0 / np.sqrt(q)).astype(np.float32), vignette,
                 (float(xn.min()), float(xn.max()), float(yn.min()), float(yn.max())))
    with _CACHE_LOCK:
        if len(_RAY_CACHE) >= _RAY_CACHE_SIZE:
            _RAY_CACHE.pop(next(iter(_RAY_CACHE)))
        _RAY_CACHE[key] = rays
    return rays


_NOISE_BANK: dict[int, np.ndarray] = {}


def _noise_bank(n: int) -> np.ndarray:
    """A fixed bank of ``n + 2**16`` standard normal samples; frames take random windows of it."""
    with _CACHE_LOCK:
        bank = _NOISE_BANK.get(n)
    if bank is None:
        bank = np.random.default_rng(0x5EED).standard_normal(n + (1 << 16), dtype=np.float32)
        with _CACHE_LOCK:
            if len(_NOISE_BANK) >= 3:
                _NOISE_BANK.pop(next(iter(_NOISE_BANK)))
            _NOISE_BANK[n] = bank
    return bank


_POOL: ThreadPoolExecutor | None = None


def _forget_pool() -> None:
    """A forked child has none of the parent's threads: it must start its own pool."""
    global _POOL
    _POOL = None


os.register_at_fork(after_in_child=_forget_pool)


def _pool() -> ThreadPoolExecutor:
    global _POOL
    with _CACHE_LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(max_workers=max(1, min(2, os.cpu_count() or 1)),
                                       thread_name_prefix="render")
        return _POOL


# ----------------------------------------------------------------------------------------------
# Analytic projection of a circle (for tests and for the vision team's checks)


def conic_to_ellipse(Q: np.ndarray) -> tuple[np.ndarray, tuple[float, float], float]:
    """Centre (2,), full axis lengths (major, minor) and major-axis angle in degrees [0, 180) of the
    ellipse ``[x y 1] Q [x y 1]^T = 0`` (Q (3, 3) symmetric)."""
    Q = 0.5 * (Q + Q.T)
    M, b = Q[:2, :2], Q[:2, 2]
    centre = np.linalg.solve(M, -b)
    f0 = float(centre @ M @ centre + 2.0 * b @ centre + Q[2, 2])
    lam, vec = np.linalg.eigh(M)
    semi = np.sqrt(-f0 / lam)
    if not np.all(np.isfinite(semi)):
        raise ValueError("conic is not a real ellipse")
    major = int(np.argmax(semi))
    v = vec[:, major]
    angle = math.degrees(math.atan2(v[1], v[0])) % 180.0
    return centre, (2.0 * float(semi[major]), 2.0 * float(semi[1 - major])), angle


def core_border_ellipse(reel2cam: pin.SE3, diameter: float, model: CameraModel
                        ) -> tuple[np.ndarray, tuple[float, float], float]:
    """Pinhole projection (no distortion) of the circle of ``diameter`` m in the reel's front face.

    Returns the ellipse centre ``(2,)`` px, full axis lengths ``(major, minor)`` px and the
    major axis angle from image +x towards +y, degrees in [0, 180).
    """
    R, t = reel2cam.rotation, reel2cam.translation
    H = np.asarray(model.K, float) @ np.column_stack([R[:, 0], R[:, 1], t])
    Hinv = np.linalg.inv(H)
    C = np.diag([1.0, 1.0, -(diameter / 2.0) ** 2])
    return conic_to_ellipse(Hinv.T @ C @ Hinv)


# ----------------------------------------------------------------------------------------------
# Windows: where on the image a primitive can appear


def _window(model: CameraModel, pts_cam: np.ndarray, margin: int = 6) -> tuple[int, int, int, int, float] | None:
    """Pixel rectangle ``(row0, row1, col0, col1)`` that can hold the projection of the convex hull
    of ``pts_cam`` (N, 3), and the least depth of those points; None when out of view."""
    z = pts_cam[:, 2]
    if np.all(z <= 1e-3):
        return None
    zmin = float(max(z.min(), 0.0))
    if np.any(z <= 1e-3):
        return 0, model.height, 0, model.width, zmin
    return _px_window(model, model.project(pts_cam), zmin, margin)


def _px_window(model: CameraModel, px: np.ndarray, zmin: float, margin: int) -> tuple[int, int, int, int, float] | None:
    """The pixel rectangle ``(row0, row1, col0, col1, zmin)`` holding the points ``px`` (N, 2) with a
    ``margin``, cut to the image; None when it misses the image."""
    x0, y0 = np.floor(px.min(axis=0)).astype(int) - margin
    x1, y1 = np.ceil(px.max(axis=0)).astype(int) + margin + 1
    x0, y0 = max(int(x0), 0), max(int(y0), 0)
    x1, y1 = min(int(x1), model.width), min(int(y1), model.height)
    if x0 >= x1 or y0 >= y1:
        return None
    return y0, y1, x0, x1, zmin


def _box_points(lo: np.ndarray, hi: np.ndarray, n: int = 3) -> np.ndarray:
    """Points on the box [lo, hi] (a grid of n per edge), shape (M, 3)."""
    g = [np.linspace(lo[i], hi[i], n) for i in range(3)]
    X, Y, Z = np.meshgrid(*g, indexing="ij")
    return np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])


# ----------------------------------------------------------------------------------------------
# Frame buffer: front-to-back compositing with a depth per pixel


class _Buffer:
    """Accumulated radiance, remaining transmittance and nearest depth (camera z, m) per pixel."""

    def __init__(self, rays: _Rays):
        self.rays = rays
        n = rays.width * rays.height
        self.radiance = np.zeros(n, np.float32)
        self.trans = np.ones(n, np.float32)
        self.depth = np.full(n, np.inf, np.float32)

    def view(self, rows: slice, cols: slice):
        """(radiance, transmittance, depth) views of a rectangle of the image."""
        W = self.rays.width
        return (self.radiance.reshape(-1, W)[rows, cols], self.trans.reshape(-1, W)[rows, cols],
                self.depth.reshape(-1, W)[rows, cols])


BAND = 48  # rows per shading step


def _draw(buf: _Buffer, win, shade) -> None:
    """Shade ``win`` band by band (on two threads) and composite front to back.

    Only pixels not yet opaque or farther than the primitive's least depth are shaded: the band's
    span of such columns, or just those pixels when they are few. ``shade(xn, yn, inv_norm) ->
    (depth, value, alpha)``, all 1-D float32 of the pixels given; a miss has alpha 0.
    """
    if win is None:
        return
    r0, r1, c0, c1, zmin = win
    rays = buf.rays
    W = rays.width
    cols = slice(c0, c1)
    zmin32 = np.float32(zmin)

    def composite(R, T, Z, depth, value, alpha):
        av = alpha * value
        R_new = np.where(depth < Z, av + (1.0 - alpha) * R, R + T * av)
        return R_new, T * (1.0 - alpha), np.minimum(Z, depth)

    def work(row: int) -> None:
        rows = slice(row, min(row + BAND, r1))
        _, T, Z = buf.view(rows, cols)
        open_ = (T > 2e-3) | (Z > zmin32)
        open_cols = np.flatnonzero(np.any(open_, axis=0))
        if open_cols.size == 0:
            return
        lo, hi = int(open_cols[0]), int(open_cols[-1]) + 1
        span = open_[:, lo:hi]
        n_open = int(np.count_nonzero(span))
        if n_open < 0.5 * span.size:  # few: shade just those pixels
            ii, jj = np.nonzero(span)
            idx = (ii + row) * W + (jj + c0 + lo)
            R, T, Z = buf.radiance[idx], buf.trans[idx], buf.depth[idx]
            depth, value, alpha = shade(rays.xn[idx], rays.yn[idx], rays.inv_norm[idx])
            buf.radiance[idx], buf.trans[idx], buf.depth[idx] = composite(R, T, Z, depth, value, alpha)
            return
        band_cols = slice(c0 + lo, c0 + hi)
        R, T, Z = buf.view(rows, band_cols)
        pick = lambda a: a.reshape(-1, W)[rows, band_cols].ravel()  # noqa: E731
        depth, value, alpha = shade(pick(rays.xn), pick(rays.yn), pick(rays.inv_norm))
        shape = R.shape
        R[...], T[...], Z[...] = composite(R, T, Z, depth.reshape(shape), value.reshape(shape),
                                           alpha.reshape(shape))

    starts = range(r0, r1, BAND)
    if len(starts) == 1:
        work(r0)
    else:
        list(_pool().map(work, starts))


def _rotate(obj2cam: pin.SE3):
    """Ray origin (3 floats) and the rotation (3 x 3 floats) taking camera directions to the object frame."""
    Rt = obj2cam.rotation.T
    o = [float(v) for v in -Rt @ obj2cam.translation]
    return o, [[float(v) for v in row] for row in Rt]


def _dirs(Rt, xn, yn):
    return [np.float32(Rt[i][0]) * xn + np.float32(Rt[i][1]) * yn + np.float32(Rt[i][2]) for i in range(3)]


def _illumination(cos_inc: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Ambient plus ring light at the camera: cos of incidence and depth m -> illuminance."""
    fall = np.minimum(np.float32(HEADLIGHT_DISTANCE ** 2) / np.maximum(depth * depth, np.float32(0.0025)),
                      np.float32(2.5))
    return np.float32(AMBIENT) + np.float32(HEADLIGHT) * cos_inc * fall


def _coverage(r: np.ndarray, edge: float, inv_width: float) -> np.ndarray:
    """Fraction of a pixel (footprint 1 / inv_width m) lying inside radius ``edge`` (m)."""
    return np.clip(np.float32(0.5) + (np.float32(edge) - r) * np.float32(inv_width), 0.0, 1.0)


def _footprint(obj2cam: pin.SE3, point: np.ndarray, normal: np.ndarray, fx: float) -> float:
    """Size, m, of one pixel on a surface through ``point`` with ``normal`` (object frame)."""
    p = obj2cam.act(point)
    n = obj2cam.rotation @ normal
    dist = float(np.linalg.norm(p))
    cos = abs(float(n @ p)) / max(dist, 1e-9)
    return dist / (fx * max(cos, 0.25))


# ----------------------------------------------------------------------------------------------
# How each reel looks (deterministic per scene seed and reel)

LUT_STEP = 2e-5  # m per entry of the radial texture tables


@dataclass(frozen=True)
class _ReelLook:
    winding: np.ndarray  # radial albedo table of the wound face (rings, splice lines)
    core: np.ndarray  # radial albedo table of the cardboard core (with the dark rim)
    wall: float  # albedo of the tube's inner wall
    labels: tuple[tuple[float, float, float, float, float, int], ...]  # (cx, cy, half_w, half_h, angle, lines)
    film: bool  # reflective envelope film
    sheen: float  # strength of the film's highlights
    streaks: np.ndarray  # angular modulation table of the highlights (1024 entries over 2 pi)
    side: float  # albedo of the outer wound surface


def _reel_look(scene: Scene, pile: Pile, reel: Reel, index: int) -> _ReelLook:
    """The appearance of ``reel`` (the ``index``-th from the back of ``pile``): the same reel looks
    the same in every frame of a scene, batches differ in shade and texture."""
    rng = np.random.default_rng([int(scene.seed) & 0xFFFFFFFF, int(pile.id), int(index)])
    spec = reel.spec
    ro, big = spec.core_outer_diameter / 2.0, spec.outer_diameter / 2.0
    film = spec.kind == "envelope"
    r = np.arange(0.0, big + 0.01, LUT_STEP)
    # Wound material: faint concentric rings of several wavelengths, a few darker splice lines.
    tex = np.ones_like(r)
    for wl in (0.0011, 0.0027, 0.0068, 0.019):
        tex += rng.uniform(0.005, 0.02) * np.sin(2 * np.pi * r / wl + rng.uniform(0, 2 * np.pi))
    if not film:
        for _ in range(int(rng.integers(1, 5))):
            tex -= rng.uniform(0.05, 0.2) * np.exp(-((r - rng.uniform(ro + 0.004, big - 0.002)) / 0.00015) ** 2)
    # Cardboard: fibrous radial noise, and the dark rim where the core meets the winding.
    card = 1.0 + 0.03 * np.interp(r, np.linspace(0, big + 0.01, 400), rng.standard_normal(400))
    rim_w = 0.00035
    rim = (rng.uniform(0.15, 0.3) if film else rng.uniform(0.55, 0.8)) * np.clip((r - (ro - rim_w)) / (0.25 * rim_w) + 1.0, 0.0, 1.0)
    if film:
        winding = rng.uniform(0.24, 0.32) * tex
        core = rng.uniform(0.30, 0.38) * card * (1.0 - rim)
    else:
        winding = rng.uniform(0.72, 0.92) * tex
        core = rng.uniform(0.34, 0.46) * card * (1.0 - rim)
    labels = []
    n_labels = int(rng.integers(1, 4)) if spec.kind == "tags" else int(rng.random() < 0.4) * (not film)
    for _ in range(n_labels):
        hw, hh = rng.uniform(0.012, 0.025), rng.uniform(0.006, 0.014)
        hw = min(hw, (big - ro - 0.024) / 2.0)  # the label lies across the winding, clear of the core
        if hw < 0.006:
            continue
        rc = rng.uniform(ro + 0.012 + hw, big - 0.010 - hw)
        phi = rng.uniform(-np.pi, np.pi)
        labels.append((float(rc * np.cos(phi)), float(rc * np.sin(phi)), float(hw), float(hh),
                       float(phi + rng.uniform(-0.3, 0.3)), int(rng.integers(3, 7))))
    theta = np.linspace(0.0, 2 * np.pi, 1024, endpoint=False)  # as cv2.phase gives it
    streaks = np.ones_like(theta)
    if film:
        # Uneven winding tension: the highlights break into streaks of random width and strength.
        k = np.arange(1, 40)
        coef = rng.standard_normal((2, k.size)) / k ** 0.8
        s = (coef[0][:, None] * np.cos(k[:, None] * theta) + coef[1][:, None] * np.sin(k[:, None] * theta)).sum(0)
        streaks = np.clip(0.6 + 0.5 * s / s.std(), 0.1, 1.6)
    f32 = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
    return _ReelLook(winding=f32(winding), core=f32(core), wall=float(rng.uniform(0.32, 0.42)),
                     labels=tuple(labels), film=film, sheen=float(rng.uniform(0.5, 0.9)) if film else 0.0,
                     streaks=f32(streaks), side=float(winding.mean() * 0.92))


def _lut(table: np.ndarray, x: np.ndarray, scale: float) -> np.ndarray:
    """``table`` at ``x * scale`` (nearest entry, clamped; NaN reads entry 0)."""
    i = np.fmax(np.fmin(x * np.float32(scale), np.float32(table.size - 1)), np.float32(0.0))
    return table[i.astype(np.int32)]


# ----------------------------------------------------------------------------------------------
# Primitives


def _reel_shader(reel: Reel, reel2cam: pin.SE3, look: _ReelLook, up_reel: np.ndarray, fx_px: float):
    """Shader of one reel: the front face (winding, core annulus, hole with its wall and dark far
    end) and the outer cylinder."""
    spec = reel.spec
    ri, ro = spec.core_inner_diameter / 2.0, spec.core_outer_diameter / 2.0
    big, T = spec.outer_diameter / 2.0, spec.thickness
    o, Rt = _rotate(reel2cam)
    ox, oy, oz = o
    inv_w = 1.0 / _footprint(reel2cam, np.zeros(3), np.array([0.0, 0.0, 1.0]), fx_px)
    c_big = ox * ox + oy * oy - big * big
    c_ri = ox * ox + oy * oy - ri * ri
    inv_step = 1.0 / LUT_STEP
    upx, upy = float(up_reel[0]), float(up_reel[1])
    view_dir = np.asarray([ox, oy, oz]) / max(math.sqrt(ox * ox + oy * oy + oz * oz), 1e-9)  # centre to camera
    view_up = float(view_dir @ up_reel)
    f = np.float32

    def shade(xn, yn, inv_norm):
        Dx, Dy, Dz = _dirs(Rt, xn, yn)
        n = xn.size
        depth = np.full(n, np.inf, np.float32)
        value = np.zeros(n, np.float32)
        alpha = np.zeros(n, np.float32)
        a_big = None
        if oz < 0.0:
            valid = Dz > f(1e-6)
            s = f(-oz) / np.maximum(Dz, f(1e-6))
            fx_, fy_ = f(ox) + s * Dx, f(oy) + s * Dy
            r = np.sqrt(fx_ * fx_ + fy_ * fy_)
            a_big = _coverage(r, big, inv_w)
            a_big *= valid
            on = a_big > 0.0
            light = _illumination(Dz * inv_norm, s)
            val = _lut(look.winding, r, inv_step) * light
            if look.labels:  # labels lie in a ring of the face; test each on that ring only
                reach = [(math.hypot(cx, cy), math.hypot(hw, hh)) for cx, cy, hw, hh, _, _ in look.labels]
                lo, hi = min(a - b for a, b in reach), max(a + b for a, b in reach)
                band = np.flatnonzero((r > f(lo)) & (r < f(hi)))
                bx, by = fx_[band], fy_[band]
            for cx, cy, hw, hh, ang, lines in look.labels:
                ex, ey = bx - f(cx), by - f(cy)
                near = band[ex * ex + ey * ey < f(hw * hw + hh * hh)]
                if near.size == 0:
                    continue
                ca, sa = math.cos(ang), math.sin(ang)
                px, py = fx_[near] - f(cx), fy_[near] - f(cy)
                u, v = px * f(ca) + py * f(sa), py * f(ca) - px * f(sa)
                inside = (np.abs(u) < hw) & (np.abs(v) < hh)
                row = np.floor((v + f(hh)) * f((2 * lines + 1) / (2 * hh)))
                text = (row % 2 == 1) & (np.abs(u) < f(0.8 * hw)) & (np.sin(u * f(900.0)) > -0.2)
                lab = np.where(text, f(0.15), f(0.95)) * light[near]
                val[near] = np.where(inside, lab, val[near])
            if look.film:
                val += f(look.sheen) * _film_highlights(fx_, fy_, r, Dx, Dy, inv_norm, (upx, upy), view_up, look)
            # Core annulus and hole, only where they can be.
            cs = np.flatnonzero(r < f(ro + 2.0 / inv_w))
            if cs.size:
                rc = r[cs]
                a_ro = _coverage(rc, ro, inv_w)
                a_ri = _coverage(rc, ri, inv_w)
                core = _lut(look.core, rc, inv_step) * light[cs]
                hole = np.full(cs.size, 0.012, np.float32)
                hs = np.flatnonzero(a_ri > 0.0)
                if hs.size:
                    k = cs[hs]
                    dx, dy, dz = Dx[k], Dy[k], Dz[k]
                    a = dx * dx + dy * dy
                    bq = f(ox) * dx + f(oy) * dy
                    sw = (-bq + np.sqrt(np.maximum(bq * bq - a * f(c_ri), 0.0))) / np.maximum(a, f(1e-12))
                    zw = f(oz) + sw * dz
                    wx, wy = f(ox) + sw * dx, f(oy) + sw * dy
                    cos_w = np.abs(wx * dx + wy * dy) * inv_norm[k] * f(1.0 / ri)
                    zc = np.clip(zw, 0.0, T)
                    deep = np.exp(zc * f(-1 / 0.12))  # the ring light reaches in, ambient light less
                    ambient = deep * deep
                    ambient *= ambient
                    wall = f(look.wall) * (f(AMBIENT) * ambient + f(HEADLIGHT) * cos_w * deep)
                    # The spiral seam of a wound core: a helix of 40 rad per metre.
                    helix = zc * f(40.0)
                    seam = np.where((wx * np.cos(helix) + wy * np.sin(helix)) > f(0.996 * ri), f(0.65), f(1.0))
                    hole[hs] = np.where((zw > 0.0) & (zw < T), wall * seam, f(0.012))
                val[cs] = hole * a_ri + core * (a_ro - a_ri) + val[cs] * (1.0 - a_ro)
            value = np.where(on, val, value)
            alpha = a_big
            depth = np.where(on, s, depth)
        if c_big > 0.0:
            # Outer cylinder where the face does not (fully) cover the pixel.
            ks = np.flatnonzero(a_big < 1.0) if a_big is not None else np.arange(n)
            if ks.size:
                dx, dy, dz = Dx[ks], Dy[ks], Dz[ks]
                a = dx * dx + dy * dy
                bq = f(ox) * dx + f(oy) * dy
                disc = bq * bq - a * f(c_big)
                ss = (-bq - np.sqrt(np.maximum(disc, 0.0))) / np.maximum(a, f(1e-12))
                zs = f(oz) + ss * dz
                hit = (disc > 0.0) & (ss > 0.0) & (zs >= 0.0) & (zs <= T)
                if np.any(hit):
                    sx, sy = f(ox) + ss * dx, f(oy) + ss * dy
                    cos_s = np.abs(sx * dx + sy * dy) * inv_norm[ks] * f(1.0 / big)
                    edge = f(1.0) - f(0.5) * np.exp(-((zs - f(T)) * f(1 / 0.0015)) ** 2)
                    sv = f(look.side) * edge * _illumination(cos_s, ss)
                    ab = alpha[ks]
                    value[ks] = np.where(hit, ab * value[ks] + (1.0 - ab) * sv, value[ks])
                    alpha[ks] = np.where(hit, f(1.0), ab)
                    depth[ks] = np.where(hit, np.minimum(depth[ks], ss), depth[ks])
        return depth, value, alpha

    return shade


def _film_highlights(fx, fy, r, Dx, Dy, inv_norm, up, view_up: float, look: _ReelLook) -> np.ndarray:
    """Anisotropic (Kajiya-Kay) highlights of wound film: bright radial streaks.

    The film's tangent T is circumferential; the ring light at the camera lights it where T is
    perpendicular to the view V, a ceiling light (direction ``up`` in the reel frame) where T is
    perpendicular to the half vector of V and ``up``; ``view_up`` is V . up at the reel centre.
    """
    f = np.float32
    inv_r = f(1.0) / np.maximum(r, f(1e-6))
    tv = (fy * Dx - fx * Dy) * (inv_norm * inv_r)  # T . V
    tl = (fx * f(up[1]) - fy * f(up[0])) * inv_r  # T . up
    th = (tv + tl) * f(1.0 / math.sqrt(max(2.0 + 2.0 * view_up, 1e-6)))  # T . H
    out = None
    for t, gain in ((tv, 0.6), (th, 0.4)):
        s = np.maximum(f(1.0) - t * t, f(0.0))
        for _ in range(5):  # s ** 32
            s *= s
        s *= f(gain)
        out = s if out is None else out + s
    theta = cv2.phase(fx, fy).ravel()  # [0, 2 pi)
    out *= _lut(look.streaks, theta, look.streaks.size / (2 * np.pi))
    return out


def _pile_body_shader(pile2cam: pin.SE3, look: _ReelLook, z0: float, z1: float, big: float, T: float):
    """Shader of the reels behind the front one: one cylinder along the pile axis, seams between reels."""
    o, Rt = _rotate(pile2cam)
    ox, oy, oz = o
    c = ox * ox + oy * oy - big * big
    f = np.float32

    def shade(xn, yn, inv_norm):
        Dx, Dy, Dz = _dirs(Rt, xn, yn)
        a = Dx * Dx + Dy * Dy
        bq = f(ox) * Dx + f(oy) * Dy
        disc = bq * bq - a * f(c)
        s = (-bq - np.sqrt(np.maximum(disc, 0.0))) / np.maximum(a, f(1e-12))
        z = f(oz) + s * Dz
        hit = (disc > 0.0) & (s > 0.0) & (z >= z0) & (z <= z1)
        sx, sy = f(ox) + s * Dx, f(oy) + s * Dy
        cos_inc = np.abs(sx * Dx + sy * Dy) * inv_norm * f(1.0 / big)
        dz = np.mod(z - f(z0), f(T))
        seam = f(1.0) - f(0.6) * np.exp(-(np.minimum(dz, f(T) - dz) * f(1 / 0.0015)) ** 2)
        val = f(look.side) * seam * _illumination(cos_inc, s)
        return np.where(hit, s, f(np.inf)), val, hit.astype(np.float32)

    return shade


@dataclass(frozen=True)
class _Box:
    box2base: pin.SE3  # centre and axes of the box
    half: np.ndarray  # (3,) half extents, m
    albedo: float


def _box_shader(box: _Box, box2cam: pin.SE3):
    """Slab test against the box; on each axis where the camera is outside the slab only the near
    plane can be entered and only the far one left."""
    o, Rt = _rotate(box2cam)
    f = np.float32
    half = [float(h) for h in box.half]

    def shade(xn, yn, inv_norm):
        D = _dirs(Rt, xn, yn)
        t_near = np.zeros(xn.size, np.float32)  # rays start at the camera
        t_far = np.full(xn.size, np.inf, np.float32)
        cos = np.zeros(xn.size, np.float32)
        with np.errstate(divide="ignore", invalid="ignore"):
            for k in range(3):
                inv = f(1.0) / D[k]
                if abs(o[k]) > half[k]:
                    side = math.copysign(half[k], o[k])
                    enter = f(side - o[k]) * inv
                    leave = f(-side - o[k]) * inv
                    cos = np.where(enter > t_near, np.abs(D[k]), cos)
                    np.maximum(t_near, enter, out=t_near)
                else:
                    leave = f(half[k]) * np.abs(inv) - f(o[k]) * inv
                np.fmin(t_far, leave, out=t_far)
        hit = (t_near < t_far) & (cos > 0.0)
        val = f(box.albedo) * _illumination(cos * inv_norm, t_near)
        return np.where(hit, t_near, f(np.inf)), val, hit.astype(np.float32)

    return shade


def _board_shader(board: Board, board2cam: pin.SE3, fx_px: float):
    """The chessboard: squares in the board's xy plane, dark where (i + j) is even (the square
    before the first inner corner is dark), with one square of white margin all round."""
    sq = board.square
    lo = (-2.0 * sq, -2.0 * sq)
    hi = ((board.cols + 1) * sq, (board.rows + 1) * sq)
    o, Rt = _rotate(board2cam)
    centre = np.array([(board.cols - 1) * sq / 2, (board.rows - 1) * sq / 2, 0.0])
    inv_w = 1.0 / _footprint(board2cam, centre, np.array([0.0, 0.0, 1.0]), fx_px)
    k = np.pi / sq
    f = np.float32

    def shade(xn, yn, inv_norm):
        Dx, Dy, Dz = _dirs(Rt, xn, yn)
        s = f(-o[2]) / np.where(np.abs(Dz) > f(1e-9), Dz, f(1e-9))
        u, v = f(o[0]) + s * Dx, f(o[1]) + s * Dy
        hit = (s > 0.0) & (u >= lo[0]) & (u <= hi[0]) & (v >= lo[1]) & (v <= hi[1])
        # Soft square waves: +-1 away from the grid lines, linear across one pixel footprint.
        # At the pattern's outer edge the squares keep their colour up to the margin (in_u, in_v
        # blend them into it): clamp the coordinates away from that last grid line.
        g = f(2.0 * inv_w / k)
        pad = 2.0 / inv_w
        uc = np.clip(u, f(-sq + pad), f(board.cols * sq - pad))
        vc = np.clip(v, f(-sq + pad), f(board.rows * sq - pad))
        fu = np.clip(np.sin(uc * f(k)) * g, -1.0, 1.0)
        fv = np.clip(np.sin(vc * f(k)) * g, -1.0, 1.0)
        in_u = np.clip(f(0.5) + np.minimum(u + f(sq), f(board.cols * sq) - u) * f(inv_w), 0.0, 1.0)
        in_v = np.clip(f(0.5) + np.minimum(v + f(sq), f(board.rows * sq) - v) * f(inv_w), 0.0, 1.0)
        dark = in_u * in_v * f(0.5) * (f(1.0) + fu * fv)
        albedo = f(0.92) - f(0.92 - 0.05) * dark
        val = albedo * _illumination(np.abs(Dz) * inv_norm, s)
        return np.where(hit, s, f(np.inf)), val, hit.astype(np.float32)

    return shade


TOOL_NEAR = 0.01  # m: tool parts nearer the projection centre than this are inside the lens housing
# Albedo per part of GripperGeometry.cylinders: fingers (steel), stop plate (bare aluminium), body (dark anodised).
TOOL_ALBEDO = {1: 0.50, 2: 0.40, 3: 0.15}


def _clip_polygon(poly: np.ndarray, lo: Sequence[float], hi: Sequence[float]) -> np.ndarray:
    """The convex polygon ``poly`` (N, 2) cut to the rectangle ``[lo, hi]`` (Sutherland-Hodgman)."""
    for axis in (0, 1):
        for bound, sign in ((lo[axis], 1.0), (hi[axis], -1.0)):
            if len(poly) == 0:
                return poly
            d = sign * (poly[:, axis] - bound)  # >= 0 inside
            out = []
            for p, q, dp, dq in zip(poly, np.roll(poly, -1, axis=0), d, np.roll(d, -1)):
                if dp >= 0.0:
                    out.append(p)
                if (dp >= 0.0) != (dq >= 0.0):
                    out.append(p + (q - p) * (dp / (dp - dq)))
            poly = np.array(out, float).reshape(-1, 2)
    return poly


def _convex_window(model: CameraModel, rays: _Rays, pts_cam: np.ndarray, margin: int = 8
                   ) -> tuple[int, int, int, int, float] | None:
    """Like :func:`_window` for a convex solid sampled by ``pts_cam`` (N, 3) that may reach behind the
    lens: its part beyond TOOL_NEAR is projected (pinhole), cut to the field of view, then distorted,
    so a solid seen only in a corner gets a corner window, not the whole image."""
    front = pts_cam[pts_cam[:, 2] > TOOL_NEAR]
    if not len(front):
        return None
    uv = (front[:, :2] / front[:, 2:3]).astype(np.float32)
    hull = cv2.convexHull(uv).reshape(-1, 2).astype(float)
    x0, x1, y0, y1 = rays.bounds
    poly = _clip_polygon(hull, (x0, y0), (x1, y1))
    if len(poly) < 3:
        return None
    t = np.linspace(0.0, 1.0, 16, endpoint=False)[:, None, None]
    edges = (poly + t * (np.roll(poly, -1, axis=0) - poly)).reshape(-1, 2)  # distortion bends the edges
    px = model.project(np.column_stack([edges, np.ones(len(edges))]))
    return _px_window(model, px, float(front[:, 2].min()), margin)


def _cylinder_shader(cyl2cam: pin.SE3, radius: float, z0: float, z1: float, albedo: float):
    """A capped cylinder ``rho <= radius, z0 <= z <= z1`` (its own frame) seen from outside: the ray
    enters through the side or a cap, whichever it crosses last (slab test on z, quadratic on rho)."""
    o, Rt = _rotate(cyl2cam)
    ox, oy, oz = o
    c = ox * ox + oy * oy - radius * radius
    f = np.float32

    def shade(xn, yn, inv_norm):
        Dx, Dy, Dz = _dirs(Rt, xn, yn)
        a = np.maximum(Dx * Dx + Dy * Dy, f(1e-12))
        b = f(ox) * Dx + f(oy) * Dy
        disc = b * b - a * f(c)
        root = np.sqrt(np.maximum(disc, f(0.0)))
        s_in, s_out = (-b - root) / a, (-b + root) / a
        dz = np.where(np.abs(Dz) < f(1e-9), f(1e-9), Dz)
        t0, t1 = (f(z0 - oz)) / dz, (f(z1 - oz)) / dz
        cap_in, cap_out = np.minimum(t0, t1), np.maximum(t0, t1)
        side = s_in > cap_in
        t_near = np.maximum(s_in, cap_in)
        hit = (disc > 0.0) & (t_near < np.minimum(s_out, cap_out)) & (t_near > 0.0)
        px_, py_ = f(ox) + t_near * Dx, f(oy) + t_near * Dy
        cos = np.where(side, np.abs(px_ * Dx + py_ * Dy) * f(1.0 / radius), np.abs(Dz)) * inv_norm
        val = f(albedo) * _illumination(cos, t_near)
        return np.where(hit, t_near, f(np.inf)), val, hit.astype(np.float32)

    return shade


def _wagon_boxes(scene: Scene) -> list[_Box]:
    """The wagon's structure in the base frame: posts, shelves, back panel, rails and front lips."""
    W = scene.wagon2base
    boxes: list[_Box] = []

    def add(centre, half, albedo, frame=None):
        fr = W if frame is None else frame
        boxes.append(_Box(fr * pin.SE3(np.eye(3), np.asarray(centre, float)), np.asarray(half, float), albedo))

    for x in (-0.03, 0.46):
        for y in (-0.41, 0.0, 0.41):
            add((x, y, 0.36), (0.015, 0.015, 0.42), 0.22)
    add((0.50, 0.0, 0.36), (0.006, 0.43, 0.42), 0.10)  # back panel
    for p in scene.piles:
        P = W * p.pile2wagon
        big = max((r.spec.outer_diameter for r in p.reels), default=0.30) / 2.0
        # Each pile has its own inclined shelf (pile x points down) in the 2 cm between the rows,
        # rails under the reels along the pile, and a low lip at the front.
        add((0.178, 0.0, 0.20), (0.003, 0.19, 0.23), 0.28, P)
        for side in (-1.0, 1.0):
            y = side * 0.07
            xr = math.sqrt(max(big * big - y * y, 0.0)) + 0.008
            add((xr, y, 0.21), (0.008, 0.008, 0.23), 0.35, P)
        add((big - 0.008, 0.0, -0.012), (0.018, 0.06, 0.004), 0.40, P)
    return boxes


# ----------------------------------------------------------------------------------------------
# The renderer


def render(scene: Scene, cam2base: pin.SE3, model: CameraModel, rng: np.random.Generator, *,
           exposure: float = REF_EXPOSURE, gain_db: float = 0.0, blur_px: float = 0.8,
           motion_blur_px: float = 0.0, noise: float = 1.0, occluders: Sequence[Occluder] = (),
           tool: Tool | None = None) -> np.ndarray:
    """Render the true ``scene`` from the true ``cam2base`` through ``model`` (distorted).

    Parameters
    ----------
    scene : Scene
        Ground truth.
    cam2base : pin.SE3
        True pose of the camera optical frame (x right, y down, z forward) in the base frame.
    model : CameraModel
        True intrinsics and plumb-bob distortion; the image is ``model.height x model.width``.
    rng : numpy.random.Generator
        Source of the noise and of the motion-blur direction; the same state gives the same image.
    exposure : float
        Exposure time, s; intensity scales linearly with it and saturates at 255.
    gain_db : float
        Analogue gain, dB (amplifies signal and noise).
    blur_px : float
        Defocus blur, Gaussian sigma in px (0 for none).
    motion_blur_px : float
        Length of the linear motion blur, px, in a random direction (0 for none).
    noise : float
        Scale of the Gaussian read noise and shot noise (0 for a noiseless image).
    occluders : sequence of Occluder
        Things in front of everything (bars, cables), drawn anti-aliased.
    tool : Tool, optional
        The gripper on the flange, drawn where it truly is in front of the camera (parts nearer
        than TOOL_NEAR are not drawn).

    Returns
    -------
    ndarray, shape (height, width), uint8
    """
    rays = _rays(model)
    fx_px = float(model.K[0, 0])
    buf = _Buffer(rays)
    base2cam = cam2base.inverse()
    up_base = np.array([0.0, 0.0, 1.0])

    jobs: list[tuple[float, tuple, object]] = []  # (least depth, window, shader)

    def add(pts_obj: np.ndarray, obj2cam: pin.SE3, make) -> None:
        win = _window(model, pts_obj @ obj2cam.rotation.T + obj2cam.translation)
        if win is not None:
            jobs.append((win[4], win, make))

    for box in _wagon_boxes(scene):
        box2cam = base2cam * box.box2base
        add(_box_points(-box.half, box.half, 2), box2cam, lambda b=box, m=box2cam: _box_shader(b, m))
    for pile in scene.piles:
        if not pile.reels:
            continue
        front = pile.reels[0]
        spec = front.spec
        big, T = spec.outer_diameter / 2.0, spec.thickness
        look = _reel_look(scene, pile, front, len(pile.reels))
        reel2base = scene.reel2base(front)
        reel2cam = base2cam * reel2base
        up_reel = reel2base.rotation.T @ up_base
        add(_box_points(np.array([-big, -big, 0.0]), np.array([big, big, T])), reel2cam,
            lambda r=front, m=reel2cam, lk=look, up=up_reel: _reel_shader(r, m, lk, up, fx_px))
        if len(pile.reels) > 1:
            pile2cam = base2cam * scene.wagon2base * pile.pile2wagon
            axis = pile.pile2wagon.rotation[:, 2]
            z0 = float((front.reel2wagon.translation - pile.pile2wagon.translation) @ axis) + T
            z1 = z0 + (len(pile.reels) - 1) * T
            add(_box_points(np.array([-big, -big, z0]), np.array([big, big, z1])), pile2cam,
                lambda m=pile2cam, lk=look, a=z0, b=z1, R=big, t=T: _pile_body_shader(m, lk, a, b, R, t))
    if scene.board is not None:
        board = scene.board
        board2cam = base2cam * board.board2base
        if board2cam.translation @ board2cam.rotation[:, 2] > 0.0:  # printed face (-z) towards us
            sq = board.square
            lo = np.array([-2.0 * sq, -2.0 * sq, 0.0])
            hi = np.array([(board.cols + 1) * sq, (board.rows + 1) * sq, 0.0])
            add(_box_points(lo, hi), board2cam, lambda b=board, m=board2cam: _board_shader(b, m, fx_px))

    if tool is not None:
        pts, part_of = gripper_samples(tool.geometry)
        pts_cam = pts @ tool.tcp2cam.rotation.T + tool.tcp2cam.translation
        for part, radius, z0, z1 in tool.geometry.cylinders():
            win = _convex_window(model, rays, pts_cam[part_of == part])
            if win is not None:
                jobs.append((win[4], win, lambda r=radius, a=z0, b=z1, al=TOOL_ALBEDO[part]:
                             _cylinder_shader(tool.tcp2cam, r, a, b, al)))

    for _, win, make in sorted(jobs, key=lambda j: j[0]):  # near to far
        _draw(buf, win, make())

    _background(buf, cam2base)
    return _expose(buf.radiance.reshape(rays.height, rays.width), rays.vignette, rng, exposure=exposure,
                   gain_db=gain_db, blur_px=blur_px, motion_blur_px=motion_blur_px, noise=noise,
                   occluders=occluders)


# The hall around the cell, in the base frame: floor, ceiling and walls, m.
ROOM_LO = (-2.5, -3.0, -0.55)
ROOM_HI = (3.0, 3.0, 2.6)


def _hash2(i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """A repeatable pseudo-random value in [0, 1) per integer cell (i, j)."""
    h = np.sin(i * np.float32(12.9898) + j * np.float32(78.233)) * np.float32(43758.5453)
    return h - np.floor(h)


def _room_shader(cam2base: pin.SE3):
    """The hall behind everything: a concrete floor with joints, walls of panels, ceiling lights."""
    c = [float(v) for v in cam2base.translation]
    R = [[float(v) for v in row] for row in cam2base.rotation]
    f = np.float32

    def shade(xn, yn, inv_norm):
        D = _dirs(R, xn, yn)  # directions in base (not normalised; the room is far, no falloff)
        t_exit = np.full(xn.size, np.inf, np.float32)
        axis = np.zeros(xn.size, np.int8)
        for k in range(3):
            d = np.where(np.abs(D[k]) < f(1e-9), f(1e-9), D[k])
            bound = np.where(d > 0.0, f(ROOM_HI[k]), f(ROOM_LO[k]))
            t = (bound - f(c[k])) / d
            closer = t < t_exit
            axis = np.where(closer, np.int8(k), axis)
            t_exit = np.minimum(t_exit, t)
        p = [f(c[k]) + t_exit * D[k] for k in range(3)]
        # Surface coordinates: the two axes other than the one hit.
        u = np.where(axis == 0, p[1], p[0])
        v = np.where(axis == 2, p[1], p[2])
        floor = (axis == 2) & (D[2] < 0.0)
        ceiling = (axis == 2) & (D[2] > 0.0)
        size = np.where(floor, f(0.6), f(1.0))
        iu, iv = np.floor(u / size), np.floor(v / size)
        fu, fv = u / size - iu, v / size - iv
        joint = (np.minimum(fu, 1.0 - fu) < 0.01) | (np.minimum(fv, 1.0 - fv) < 0.01)
        panel = _hash2(iu, iv + axis.astype(np.float32) * f(17.0))
        val = np.where(floor, f(0.20) + f(0.06) * panel, f(0.12) + f(0.10) * panel)
        lamp = ceiling & (np.abs(fu - 0.5) < 0.35) & (np.abs(fv - 0.5) < 0.12) & (panel > 0.4)
        val = np.where(ceiling, np.where(lamp, f(3.0), f(0.35)), val)
        val = np.where(joint, val * f(0.6), val)
        return t_exit, val, np.ones(xn.size, np.float32)

    return shade


def _background(buf: _Buffer, cam2base: pin.SE3) -> None:
    """The hall behind everything, where the scene left the pixels (partly) uncovered."""
    idx = np.flatnonzero(buf.trans > 2e-3)
    shade = _room_shader(cam2base)
    rays = buf.rays
    for start in range(0, idx.size, CHUNK):
        sl = idx[start:start + CHUNK]
        _, val, _ = shade(rays.xn[sl], rays.yn[sl], rays.inv_norm[sl])
        buf.radiance[sl] += buf.trans[sl] * val


def _motion_kernel(length_px: float, angle: float) -> np.ndarray:
    """Normalised kernel of a straight motion of ``length_px`` px at ``angle`` rad (bilinear splats)."""
    size = 2 * int(math.ceil(length_px / 2.0)) + 3
    kern = np.zeros((size, size), np.float64)
    c = (size - 1) / 2.0
    t = np.linspace(-length_px / 2.0, length_px / 2.0, max(8, int(length_px * 8)))
    xs, ys = c + t * math.cos(angle), c + t * math.sin(angle)
    x0, y0 = np.floor(xs).astype(int), np.floor(ys).astype(int)
    fx, fy = xs - x0, ys - y0
    for dx, dy, w in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)), (0, 1, (1 - fx) * fy), (1, 1, fx * fy)):
        np.add.at(kern, (y0 + dy, x0 + dx), w)
    return (kern / kern.sum()).astype(np.float32)


def _expose(radiance: np.ndarray, vignette: np.ndarray, rng: np.random.Generator, *, exposure: float,
            gain_db: float, blur_px: float, motion_blur_px: float, noise: float,
            occluders: Sequence[Occluder]) -> np.ndarray:
    """Sensor and optics: occluders, vignetting, exposure/gain, blur, noise, 8-bit quantisation."""
    img = radiance  # (H, W) float32, owned by this call: modified in place
    if occluders:
        mask = np.zeros(img.shape, np.uint8)
        for occ in occluders:
            mask[:] = 0
            pts = np.round(np.asarray(occ.polygon_px, float) * 16).astype(np.int32).reshape(-1, 1, 2)
            cv2.fillPoly(mask, [pts], 255, cv2.LINE_AA, shift=4)
            rows = np.flatnonzero(mask.any(axis=1))
            if rows.size == 0:
                continue
            band = slice(rows[0], rows[-1] + 1)
            a = mask[band].astype(np.float32) * np.float32(1.0 / 255.0)
            img[band] += a * (np.float32(occ.radiance) - img[band])
    gain = 10.0 ** (gain_db / 20.0)
    # Blur is linear and the vignetting smooth: blurring the radiance first is the same picture.
    if blur_px > 0.0:
        img = cv2.GaussianBlur(img, (0, 0), blur_px)
    if motion_blur_px > 0.05:
        img = cv2.filter2D(img, -1, _motion_kernel(motion_blur_px, rng.uniform(0.0, np.pi)))
    out = np.empty(img.shape, np.uint8)
    flat, res, vig = img.reshape(-1), out.reshape(-1), vignette.reshape(-1)
    scale = np.float32(WHITE_DN * (exposure / REF_EXPOSURE) * gain)
    if noise > 0.0:
        bank = _noise_bank(flat.size)
        o1, o2 = (int(v) for v in rng.integers(0, bank.size - flat.size, 2))
        read2 = np.float32((READ_NOISE_DN * gain) ** 2)
        shot = np.float32(SHOT_NOISE_DN * gain)
    for start in range(0, flat.size, CHUNK):
        sl = slice(start, start + CHUNK)
        x = flat[sl] * vig[sl]
        x *= scale
        if noise > 0.0:
            n = bank[o1 + start:o1 + start + x.size] + bank[o2 + start:o2 + start + x.size][::-1]
            x += np.float32(noise * math.sqrt(0.5)) * np.sqrt(read2 + shot * np.maximum(x, 0.0)) * n
        res[sl] = np.clip(x + np.float32(0.5), 0.0, 255.0).astype(np.uint8)
    return out
