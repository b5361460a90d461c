"""The working copies and the one edge extraction the edge methods (RBrown, Hough) share.

The full image's float copy (what the refinement and the checks sample) is made in a background
thread (:func:`_background`, one worker per process; NumPy's cast releases the GIL) while the caller
makes the working copies and the candidates.

The edge methods work on a copy of the image resized to 480 rows (the paper's 480p). Canny's
thresholds are tuned until at least ``min_feat`` solid edges of ``min_edge_size_px`` appear, then
close-by edges are joined by a binary closing and thinned by skeletonisation (scikit-image); the
skeleton is cut at its junctions into fragments. Coordinates are (u, v) px of the working copy.
"""

from __future__ import annotations

import os
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field

import cv2
import numpy as np
from skimage.morphology import skeletonize

from vision.fits import percentile
from vision.recipes import Recipe

WORK_ROWS = 480
# Canny high thresholds tried, as percentiles of the gradient magnitude, from strict to lenient.
_PERCENTILES = (97.0, 94.0, 90.0, 85.0, 78.0)
_MAX_FRAGMENTS = 400
_BACKGROUND: dict[int, ThreadPoolExecutor] = {}  # process id -> its background thread


def _background() -> ThreadPoolExecutor:
    """This process's background thread (a forked child gets its own: the parent's is not in it)."""
    pid = os.getpid()
    if pid not in _BACKGROUND:
        _BACKGROUND.clear()
        _BACKGROUND[pid] = ThreadPoolExecutor(max_workers=1, thread_name_prefix="work-image")
    return _BACKGROUND[pid]


@dataclass(frozen=True)
class EdgeMap:
    """Edges of the working copy.

    Attributes
    ----------
    skeleton : ndarray, shape (h, w), bool
        One-pixel-wide edges after closing and thinning.
    fragments : list of ndarray, each (N_i, 2)
        Junction-free pieces of the skeleton at least the minimum length long, (u, v) px.
    points : ndarray, shape (M, 2)
        The fragments' pixels, (u, v) px (solid edges only: noise specks are left out).
    tangent : ndarray, shape (M,)
        Edge tangent angle of each point from the image gradient, rad in (-pi/2, pi/2].
    """

    skeleton: np.ndarray
    fragments: list[np.ndarray]
    points: np.ndarray
    tangent: np.ndarray


@dataclass
class WorkImage:
    """A full-resolution image, its float copy, its 480p working copy, a coarse copy and (lazily)
    the edges.

    The 480p copy (area-averaged, :data:`WORK_ROWS` rows) is what the edge methods work on; the
    coarse copy (area-averaged by an integer factor, at most :data:`WORK_ROWS` rows) is the
    contour method's, about five times cheaper to make (OpenCV's area resize is fast for integer
    factors only). Both are made on first use; the float copy is started in the background by
    :meth:`of`.
    """

    full: np.ndarray
    _copies: dict = field(default_factory=dict)
    _edges: dict = field(default_factory=dict)
    _float: Future | None = None

    @classmethod
    def of(cls, image: np.ndarray) -> "WorkImage":
        """The work image of ``image`` (H, W) uint8, its float copy started in the background."""
        return cls(image, _float=_background().submit(image.astype, np.float32))

    @property
    def full_float(self) -> np.ndarray:
        """The full image as float32 (H, W) (waits for the background copy)."""
        if "float" not in self._copies:
            self._copies["float"] = self._float.result() if self._float is not None else self.full.astype(np.float32)
        return self._copies["float"]

    @property
    def scale(self) -> float:
        """Working-copy px per full-resolution px."""
        h = self.full.shape[0]
        return WORK_ROWS / h if h > WORK_ROWS else 1.0

    @property
    def small(self) -> np.ndarray:
        """The 480p working copy, uint8."""
        if "small" not in self._copies:
            h, w = self.full.shape
            self._copies["small"] = self.full if self.scale == 1.0 else area_resized(
                self.full_float, (round(w * self.scale), WORK_ROWS))
        return self._copies["small"]

    @property
    def coarse_factor(self) -> int:
        """Full-resolution px per coarse-copy px (an integer)."""
        return max(1, int(np.ceil(self.full.shape[0] / WORK_ROWS)))

    @property
    def coarse(self) -> np.ndarray:
        """The full image area-averaged over ``coarse_factor`` squared px blocks (the last partial
        row and column of blocks left out), uint8; coarse px (u, v) covers full px
        ``[k u, k u + k)``."""
        if "coarse" not in self._copies:
            k = self.coarse_factor
            h, w = self.full.shape
            if k == 1:
                self._copies["coarse"] = self.full
            elif k % 2 or k == 2:
                self._copies["coarse"] = cv2.resize(self.full[: h - h % k, : w - w % k], (w // k, h // k),
                                                    interpolation=cv2.INTER_AREA)
            else:
                self._copies["coarse"] = block_mean_halved(self.full_float[: h - h % k, : w - w % k], k)
        return self._copies["coarse"]

    def cached(self, key: tuple, make):
        """``make()``'s result for this image, made once per ``key`` (a method's per-view work that
        two steps of the detection ask for)."""
        if key not in self._copies:
            self._copies[key] = make()
        return self._copies[key]

    def edges(self, recipe: Recipe) -> EdgeMap:
        """The shared edge map (computed once per image and recipe settings)."""
        key = (recipe.sigma0, recipe.min_edge_size_px, recipe.min_feat)
        if key not in self._edges:
            self._edges[key] = extract_edges(self.small, recipe.sigma0 * self.scale,
                                             recipe.min_edge_size_px * self.scale, recipe.min_feat)
        return self._edges[key]


def area_resized(image_f: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """``image_f`` (h, w) float32 of integer grey levels area-averaged to ``size`` (w', h') px, uint8.

    The image ``cv2.resize`` with ``INTER_AREA`` gives of the uint8 image, made as two one-axis
    resizes of the float copy (columns, then rows), rounded half to even as OpenCV's saturation is:
    at a fractional scale OpenCV's one pass over both axes costs some 1.5 times as much (measured,
    OpenCV 4.14; every pixel the same over 661 rendered views).
    """
    return _area_in_two(image_f, (size[0], image_f.shape[0]), size)


def block_mean_halved(image_f: np.ndarray, k: int) -> np.ndarray:
    """``image_f`` (h, w) float32 of integer grey levels, both sides multiples of the even ``k`` (> 2),
    area-averaged over ``k`` x ``k`` blocks, uint8: the image ``cv2.resize`` with ``INTER_AREA`` gives of
    the uint8 image, made as a halving (OpenCV's vectorised 2 x 2 path) and a ``k / 2`` block mean of the
    float copy. The sums of quarter grey levels are exact, and the mean is rounded half to even as
    OpenCV's uint8 block mean is (for ``k`` > 2; at ``k`` = 2 its vectorised path rounds half up). At
    ``k`` = 4 OpenCV's uint8 block mean costs some 2.5 times as much (measured, OpenCV 4.14; every pixel
    the same over 390 rendered views and random images for k = 4, 6, 8).
    """
    h, w = image_f.shape
    return _area_in_two(image_f, (w // 2, h // 2), (w // k, h // k))


def _area_in_two(image_f: np.ndarray, first: tuple[int, int], size: tuple[int, int]) -> np.ndarray:
    """``image_f`` (h, w) float32 area-averaged (``cv2.INTER_AREA``) to ``first`` (w', h') px, then to
    ``size``, rounded half to even to uint8 (as OpenCV's saturation of a uint8 result is)."""
    out = cv2.resize(cv2.resize(image_f, first, interpolation=cv2.INTER_AREA), size, interpolation=cv2.INTER_AREA)
    return np.rint(out, out=out).astype(np.uint8)


def extract_edges(small: np.ndarray, sigma: float, min_length: float, min_feat: int) -> EdgeMap:
    """Tuned Canny, closing, skeleton and fragments of a working copy (see the module docstring).

    Parameters
    ----------
    small : ndarray (h, w) uint8
    sigma : float
        Gaussian blur before Canny, px of ``small``.
    min_length : float
        Shortest solid edge, px of ``small``.
    min_feat : int
        Fewest solid edges wanted; thresholds are lowered until reached (or the last is used).
    """
    blur = cv2.GaussianBlur(small, (0, 0), max(sigma, 0.5))
    gx = cv2.Sobel(blur, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(blur, cv2.CV_32F, 0, 1, ksize=3)
    # Sobel of uint8 is integer-valued, so the squares sum exactly and the square root is np.hypot's,
    # at a fraction of its cost
    mag = np.sqrt(gx * gx + gy * gy)
    kernel = np.ones((3, 3), np.uint8)
    gx16, gy16 = gx.astype(np.int16), gy.astype(np.int16)
    best = None
    for pct in _PERCENTILES:
        high = float(percentile(mag, pct))
        if high <= 1.0:
            continue
        canny = cv2.Canny(gx16, gy16, _canny_l2_threshold(0.4 * high), _canny_l2_threshold(high), L2gradient=True)
        closed = cv2.morphologyEx(canny, cv2.MORPH_CLOSE, kernel)
        skel = skeletonize(closed > 0)
        frags = _fragments(skel, min_length)
        best = (skel, frags)
        if len(frags) >= min_feat:
            break
    if best is None:
        skel = np.zeros(small.shape, bool)
        best = (skel, [])
    skel, frags = best
    pts = np.concatenate(frags) if frags else np.zeros((0, 2))
    u, v = pts[:, 0].astype(np.intp), pts[:, 1].astype(np.intp)
    tangent = np.arctan2(gy[v, u], gx[v, u]) + np.pi / 2  # gradient is normal to the edge
    tangent = (tangent + np.pi / 2) % np.pi - np.pi / 2
    return EdgeMap(skel, frags, pts, tangent)


def _canny_l2_threshold(t: float) -> float:
    """``t`` as OpenCV's L2 Canny takes it whatever its thread count: ``sqrt(floor(t**2) + 0.5)``.

    With a fractional ``t`` its one-thread path gave other edges (and other detections) than its
    parallel path, whose edges are those at ``sqrt(floor(t**2))`` (measured, OpenCV 4.14). Given so,
    both paths give the parallel path's edges, on any machine.
    """
    return float(np.sqrt(np.floor(t * t) + 0.5))


def _fragments(skel: np.ndarray, min_length: float) -> list[np.ndarray]:
    """Cut the skeleton at junction pixels (more than two neighbours); pieces of >= ``min_length`` px."""
    s = skel.astype(np.uint8)
    neighbours = cv2.boxFilter(s, -1, (3, 3), normalize=False, borderType=cv2.BORDER_CONSTANT) - s
    cut = ((s > 0) & (neighbours <= 2)).astype(np.uint8)
    _, labels = cv2.connectedComponents(cut, connectivity=8)
    found = cv2.findNonZero(cut)  # the labelled pixels, (u, v) in row-major order
    if found is None:
        return []
    u, v = found[:, 0, 0], found[:, 0, 1]
    lab = labels[v, u]
    area = np.bincount(lab)
    keep = 1 + np.flatnonzero(area[1:] >= min_length)
    keep = keep[np.argsort(-area[keep], kind="stable")][:_MAX_FRAGMENTS]
    if not keep.size:
        return []
    order = np.argsort(lab, kind="stable")
    u, v, lab = u[order], v[order], lab[order]
    starts = np.searchsorted(lab, keep)
    ends = np.searchsorted(lab, keep, side="right")
    return [np.column_stack([u[a:b], v[a:b]]).astype(np.float64) for a, b in zip(starts, ends)]
