"""Camera intrinsics as ROS camera_info YAML (``plumb_bob`` or ``rational_polynomial`` distortion).

The file format is the one ``camera_calibration`` in ROS writes and ``reelpick detect --camera``
reads::

    image_width: 2064
    image_height: 1544
    camera_name: reelpick
    camera_matrix: {rows: 3, cols: 3, data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]}
    distortion_model: plumb_bob
    distortion_coefficients: {rows: 1, cols: 5, data: [k1, k2, p1, p2, k3]}
    rectification_matrix: {rows: 3, cols: 3, data: [1, 0, 0, 0, 1, 0, 0, 0, 1]}
    projection_matrix: {rows: 3, cols: 4, data: [...]}

``rational_polynomial`` (as ROS writes for wide lenses) holds the 8 coefficients
``[k1, k2, p1, p2, k3, k4, k5, k6]`` in OpenCV's order.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from cell.errors import ConfigError
from cell.yaml_io import read_yaml, write_yaml_atomic


@dataclass(frozen=True)
class CameraModel:
    """Pinhole camera with plumb-bob (5 coefficients) or rational-polynomial (8) distortion.

    Attributes
    ----------
    width, height : int
        Image size, px.
    K : ndarray, shape (3, 3)
        Camera matrix, px.
    dist : ndarray, shape (5,) or (8,)
        Distortion ``[k1, k2, p1, p2, k3]`` or ``[k1, k2, p1, p2, k3, k4, k5, k6]`` (OpenCV's order).
    """

    width: int
    height: int
    K: np.ndarray
    dist: np.ndarray

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """Project points (N, 3) in the camera frame, m, to distorted pixels (N, 2).

        OpenCV's ``projectPoints`` with no rotation or translation, its operations in its order (the
        same pixels to the last bit) without the Jacobian it always computes; a point at depth 0 is
        taken at depth 1, as there.
        """
        pts = np.asarray(points_cam, dtype=np.float64).reshape(-1, 3)
        z = pts[:, 2]
        inv_z = np.divide(1.0, z, out=np.ones_like(z), where=z != 0)
        x, y = pts[:, 0] * inv_z, pts[:, 1] * inv_z
        coeffs = self.dist.tolist() + [0.0] * (8 - self.dist.size)  # plumb_bob's 5 or rational_polynomial's 8
        k1, k2, p1, p2, k3, k4, k5, k6 = coeffs  # (more: an error)
        r2 = x * x + y * y
        r4 = r2 * r2
        r6 = r4 * r2
        a1 = 2 * x * y
        radial = 1 + k1 * r2 + k2 * r4 + k3 * r6
        xr, yr = x * radial, y * radial
        if k4 or k5 or k6:  # else OpenCV's divisor is exactly 1 (for finite r2: rays within 1e154 of the axis)
            inv_den = 1.0 / (1 + k4 * r2 + k5 * r4 + k6 * r6)
            xr *= inv_den
            yr *= inv_den
        fx, cx, fy, cy = self.K[0, 0].item(), self.K[0, 2].item(), self.K[1, 1].item(), self.K[1, 2].item()
        px = np.empty((len(pts), 2))
        px[:, 0] = (xr + p1 * a1 + p2 * (r2 + 2 * x * x)) * fx + cx
        px[:, 1] = (yr + p1 * (r2 + 2 * y * y) + p2 * a1) * fy + cy
        return px

    def undistort_pixels(self, px: np.ndarray) -> np.ndarray:
        """Distorted pixels (N, 2) to ideal (undistorted) pixels (N, 2) of the same camera matrix."""
        pts = np.asarray(px, dtype=np.float64).reshape(-1, 1, 2)
        out = cv2.undistortPointsIter(pts, self.K, self.dist, None, self.K,
                                      (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-9))
        return out.reshape(-1, 2)

    def scaled(self, factor: float) -> "CameraModel":
        """The same camera with the image resized by ``factor`` (for the 480p working copies)."""
        S = np.diag([factor, factor, 1.0])
        return CameraModel(round(self.width * factor), round(self.height * factor), S @ self.K, self.dist.copy())


DISTORTION_MODELS = {"plumb_bob": 5, "rational_polynomial": 8}  # model -> number of coefficients


def _matrix(doc: dict, key: str, rows: int, cols: int, path: Path) -> np.ndarray:
    node = doc.get(key)
    if not isinstance(node, dict) or "data" not in node:
        raise ConfigError(f"{path}: '{key}' is missing or has no 'data' list")
    try:
        data = np.asarray(node["data"], dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise ConfigError(f"{path}: '{key}.data' must be a list of numbers") from None
    if data.size != rows * cols or not np.all(np.isfinite(data)):
        raise ConfigError(f"{path}: '{key}.data' must hold {rows * cols} finite numbers, got {data.size}")
    return data.reshape(rows, cols)


def load_camera_info(path: str | Path) -> CameraModel:
    """Read a ROS camera_info YAML file; :class:`ConfigError` names the problem."""
    path = Path(path)
    doc = read_yaml(path, "camera file")
    if not isinstance(doc, dict):
        raise ConfigError(f"{path}: camera file must be a YAML mapping")
    for key in ("image_width", "image_height"):
        if not isinstance(doc.get(key), int) or doc[key] <= 0:
            raise ConfigError(f"{path}: '{key}' must be a positive integer")
    model = doc.get("distortion_model", "plumb_bob")
    if model not in DISTORTION_MODELS:
        raise ConfigError(f"{path}: distortion_model '{model}' is not supported (plumb_bob or rational_polynomial)")
    K = _matrix(doc, "camera_matrix", 3, 3, path)
    if K[0, 0] <= 0 or K[1, 1] <= 0 or not np.allclose(K[2], [0, 0, 1]):
        raise ConfigError(f"{path}: 'camera_matrix' is not a valid camera matrix")
    size = DISTORTION_MODELS[model]
    dnode = doc.get("distortion_coefficients", {"data": [0.0] * size})
    n = len(dnode.get("data", [])) if isinstance(dnode, dict) and isinstance(dnode.get("data"), list) else -1
    if n not in ((4, 5) if model == "plumb_bob" else (8,)):
        raise ConfigError(f"{path}: 'distortion_coefficients.data' must hold {size} numbers for {model}, got {n}")
    dist = _matrix(doc, "distortion_coefficients", 1, n, path).ravel()
    dist = np.concatenate([dist, np.zeros(size - dist.size)])
    return CameraModel(int(doc["image_width"]), int(doc["image_height"]), K, dist)


def camera_info_dict(model: CameraModel, name: str = "reelpick") -> dict:
    """The ROS camera_info mapping of ``model``."""
    P = np.hstack([model.K, np.zeros((3, 1))])
    return {
        "image_width": int(model.width),
        "image_height": int(model.height),
        "camera_name": name,
        "camera_matrix": {"rows": 3, "cols": 3, "data": [float(v) for v in model.K.ravel()]},
        "distortion_model": "plumb_bob" if model.dist.size == 5 else "rational_polynomial",
        "distortion_coefficients": {"rows": 1, "cols": int(model.dist.size),
                                    "data": [float(v) for v in model.dist.ravel()]},
        "rectification_matrix": {"rows": 3, "cols": 3, "data": [float(v) for v in np.eye(3).ravel()]},
        "projection_matrix": {"rows": 3, "cols": 4, "data": [float(v) for v in P.ravel()]},
    }


def save_camera_info(model: CameraModel, path: str | Path, name: str = "reelpick") -> None:
    """Write ``model`` as ROS camera_info YAML (atomically: a half-written file never replaces a good one)."""
    write_yaml_atomic(camera_info_dict(model, name), path)
