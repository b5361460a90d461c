"""vision.opening: the disc opening made of rectangles is OpenCV's elliptic-disc opening, pixel for pixel."""

import cv2
import numpy as np
import pytest

from vision.opening import disc_bands, disc_opening


def _reference(binary: np.ndarray, radius: int) -> np.ndarray:
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    return cv2.morphologyEx(binary, cv2.MORPH_OPEN, disc)


@pytest.mark.parametrize("radius", [1, 2, 3, 5, 8, 9, 12, 19, 25, 40])
def test_disc_opening_is_opencvs(radius):
    rng = np.random.default_rng(radius)
    h, w = 386, 516
    # blobs, strips and speckle, touching the image's border (where OpenCV ignores the outside)
    smooth = cv2.GaussianBlur(rng.random((h, w)).astype(np.float32), (0, 0), 6.0)
    binary = np.where(smooth > np.median(smooth), 255, 0).astype(np.uint8)
    binary[rng.random((h, w)) < 0.02] ^= 255
    cv2.circle(binary, (40, 50), 60, 255, -1)
    cv2.line(binary, (0, 200), (515, 240), 255, 2 * radius - 1 if radius > 1 else 1)
    assert np.array_equal(disc_opening(binary, radius), _reference(binary, radius))


def test_disc_bands_cover_the_disc():
    radius = 19
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    union = np.zeros_like(disc)
    for w, h in disc_bands(radius):
        union[radius - h:radius + h + 1, radius - w:radius + w + 1] = 1
    assert np.array_equal(union, disc)
