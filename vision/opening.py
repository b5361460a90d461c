"""Binary opening by OpenCV's elliptic disc, made of the disc's rectangles: the same image at a
fraction of the cost.

``cv2.morphologyEx`` with a kernel that is not a rectangle takes the minimum (maximum) over every
kernel pixel in turn, its cost growing with the disc's area (some 5 ms for a radius of 19 px on a
516 x 386 image). A digital disc is the union of the centred rectangles ``[-w, w] x [-h, h]``, one
per distinct half-width ``w`` of its rows (``h`` the farthest row at least that wide), and the
erosion (dilation) by a union of kernels is the minimum (maximum) of the erosions (dilations) by
each. A rectangle's is its rows' then its columns', and the rows' by the wider rectangles follow
from the narrower ones' (an erosion by a segment, then by another, is the erosion by their sum).
Pixels outside the image count as OpenCV's morphology counts them: not at all.
"""

from __future__ import annotations

from typing import Callable

import cv2
import numpy as np


def disc_opening(binary: np.ndarray, radius: int) -> np.ndarray:
    """``cv2.morphologyEx(binary, cv2.MORPH_OPEN, disc)`` of the uint8 image ``binary`` (H, W) with
    ``disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 radius + 1, 2 radius + 1))``: (H, W) uint8."""
    bands = disc_bands(radius)
    eroded = _by_bands(binary, bands, cv2.erode, np.minimum)
    return _by_bands(eroded, bands, cv2.dilate, np.maximum)


def disc_bands(radius: int) -> list[tuple[int, int]]:
    """The rectangles whose union is OpenCV's elliptic disc of ``radius`` px: ``(w, h)`` for each
    distinct half-width ``w`` of its rows, ascending, ``h`` the largest row offset at least that wide, px."""
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    farthest: dict[int, int] = {}  # row half-width -> largest row offset of it
    for dy, row in enumerate(disc, -radius):
        w = (int(np.count_nonzero(row)) - 1) // 2  # each row is centred and contiguous
        farthest[w] = max(farthest.get(w, 0), abs(dy))
    return [(w, max(h for v, h in farthest.items() if v >= w)) for w in sorted(farthest)]


def _by_bands(image: np.ndarray, bands: list[tuple[int, int]], op: Callable, combine: np.ufunc) -> np.ndarray:
    """``combine`` (minimum or maximum) over the ``bands`` of ``op`` (``cv2.erode`` or ``cv2.dilate``)
    of ``image`` by each band's rectangle."""
    out, rows, done = None, image, 0
    for w, h in bands:
        rows = op(rows, np.ones((1, 2 * (w - done) + 1), np.uint8))  # by the segment [-w, w]
        done = w
        part = op(rows, np.ones((2 * h + 1, 1), np.uint8))
        out = part if out is None else combine(out, part, out=out)
    return out
