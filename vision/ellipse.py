"""The ellipse type and its conversions between geometric parameters and the algebraic conic.

Pixel coordinates are ``(u, v)`` = (column, row), x to the right and y down. The conic of an
ellipse is the vector ``(A, B, C, D, E, F)`` of ``A u^2 + B u v + C v^2 + D u + E v + F = 0`` or the
symmetric 3x3 matrix ``[[A, B/2, D/2], [B/2, C, E/2], [D/2, E/2, F]]``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from vision import lapack


@dataclass(frozen=True)
class Ellipse:
    """An ellipse in an image.

    Attributes
    ----------
    center_px : tuple (u, v)
        Centre, px.
    axes_px : tuple (major, minor)
        FULL axis lengths (not semi-axes), px, ``major >= minor``.
    angle_deg : float
        Angle of the major axis to the image x axis (towards +y, i.e. clockwise on screen), in [0, 180).
    """

    center_px: tuple[float, float]
    axes_px: tuple[float, float]
    angle_deg: float

    @property
    def aspect(self) -> float:
        """Minor over major (<= 1)."""
        return self.axes_px[1] / self.axes_px[0]

    def scaled(self, factor: float) -> "Ellipse":
        """The same ellipse in an image resized by ``factor`` (pixel centres follow ``u' = f (u + 0.5) - 0.5``)."""
        c = (np.asarray(self.center_px) + 0.5) * factor - 0.5
        return Ellipse((float(c[0]), float(c[1])), (self.axes_px[0] * factor, self.axes_px[1] * factor),
                       self.angle_deg)

    def annulus_px(self, ratio: float) -> float:
        """The gap, px along the minor axis, between this border and its concentric partner of
        ``ratio`` times its radius (the core's annulus width, for the radius ratio)."""
        return (1.0 - ratio) * self.axes_px[1] / 2.0

    def axes_scaled(self, factor: float) -> "Ellipse":
        """The ellipse of the same centre and angle with both axes times ``factor`` (the concentric
        border's, for the radius ratio)."""
        return Ellipse(self.center_px, (self.axes_px[0] * factor, self.axes_px[1] * factor), self.angle_deg)

    def points(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``n`` points on the ellipse and their unit outward normals, each shape (n, 2), px."""
        cos_t, sin_t = unit_circle(n)
        a, b = self.axes_px[0] / 2.0, self.axes_px[1] / 2.0
        th = np.deg2rad(self.angle_deg)
        R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        local = np.column_stack([a * cos_t, b * sin_t])
        nloc = np.column_stack([b * cos_t, a * sin_t])
        nloc /= np.sqrt(nloc[:, 0] * nloc[:, 0] + nloc[:, 1] * nloc[:, 1])[:, None]
        return local @ R.T + np.asarray(self.center_px), nloc @ R.T

    def as_tuple(self) -> tuple[float, float, float, float, float]:
        """``(cx, cy, semi_major, semi_minor, angle_deg)`` as :func:`bench.metrics.ellipse_mismatch` takes it."""
        return (self.center_px[0], self.center_px[1], self.axes_px[0] / 2, self.axes_px[1] / 2, self.angle_deg)


@functools.lru_cache(maxsize=16)
def unit_circle(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Cosines and sines (n,) of ``n`` angles evenly round the circle from 0 (read-only)."""
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    cos_t, sin_t = np.cos(t), np.sin(t)
    cos_t.flags.writeable = sin_t.flags.writeable = False
    return cos_t, sin_t


def perimeter(a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray | float:
    """Ramanujan's approximation of the perimeter of an ellipse of semi-axes ``a``, ``b`` (same units)."""
    return np.pi * (3 * (a + b) - np.sqrt((3 * a + b) * (a + 3 * b)))


def conic_matrix(coeffs: np.ndarray) -> np.ndarray:
    """Symmetric 3x3 matrix of the conic vector ``(A, B, C, D, E, F)``."""
    A, B, C, D, E, F = np.asarray(coeffs, dtype=float)
    return np.array([[A, B / 2, D / 2], [B / 2, C, E / 2], [D / 2, E / 2, F]])


def conic_vector(M: np.ndarray) -> np.ndarray:
    """Inverse of :func:`conic_matrix`."""
    return np.array([M[0, 0], 2 * M[0, 1], M[1, 1], 2 * M[0, 2], 2 * M[1, 2], M[2, 2]])


def conic_from_ellipse(e: Ellipse) -> np.ndarray:
    """Conic vector of ``e``, scaled so that F-part is negative inside (the conic is < 0 inside)."""
    a, b = e.axes_px[0] / 2.0, e.axes_px[1] / 2.0
    th = np.deg2rad(e.angle_deg)
    c, s = np.cos(th), np.sin(th)
    u0, v0 = e.center_px
    A = (c / a) ** 2 + (s / b) ** 2
    C = (s / a) ** 2 + (c / b) ** 2
    B = 2 * c * s * (1 / a ** 2 - 1 / b ** 2)
    D = -2 * A * u0 - B * v0
    E = -B * u0 - 2 * C * v0
    F = A * u0 ** 2 + B * u0 * v0 + C * v0 ** 2 - 1.0
    return np.array([A, B, C, D, E, F])


def ellipse_from_conic(coeffs: np.ndarray) -> Ellipse | None:
    """The ellipse of a conic vector, or None when the conic is not a real, non-degenerate ellipse."""
    c = np.asarray(coeffs, dtype=float)
    if not np.isfinite(c).all():
        return None
    A, B, C, D, E, F = c.tolist()  # Python floats: NumPy's scalar arithmetic, to the last bit, at less cost
    disc = B * B - 4 * A * C
    if disc >= 0:
        return None
    u0 = (2 * C * D - B * E) / disc
    v0 = (2 * A * E - B * D) / disc
    # value of the conic at the centre; the ellipse is {Q(x - x0) = -Fc} with Q the quadratic part
    try:
        Fc = A * u0 ** 2 + B * u0 * v0 + C * v0 ** 2 + D * u0 + E * v0 + F
    except OverflowError:  # a centre beyond 1e154 px: NumPy's infinite (or NaN) Fc gives no ellipse either
        return None
    w, V = lapack.eigh(np.array([[A, B / 2], [B / 2, C]]))
    semi = -Fc / w
    if Fc == 0 or not (semi[0] > 0 and semi[1] > 0):
        return None
    semi = np.sqrt(semi)  # semi-axes along the eigenvectors
    i = 0 if semi[0] >= semi[1] else 1
    angle = np.rad2deg(np.arctan2(V[1, i], V[0, i])) % 180.0
    return Ellipse((float(u0), float(v0)), (float(2 * semi[i]), float(2 * semi[1 - i])), float(angle))


def sampson_distance(coeffs: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """First-order geometric distance (N,) of points (N, 2) to the conic, px."""
    A, B, C, D, E, F = np.asarray(coeffs, dtype=float).tolist()
    u, v = pts[:, 0], pts[:, 1]
    Bu = B * u
    q = A * u * u + Bu * v + C * v * v + D * u + E * v + F
    gu = 2 * A * u + B * v + D
    gv = Bu + 2 * C * v + E
    return np.abs(q) / np.maximum(np.hypot(gu, gv), 1e-12)
