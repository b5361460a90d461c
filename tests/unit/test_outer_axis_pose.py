"""Strong borders' pose: on the outer border's own axis, the centre both borders' radii give."""

import numpy as np

from vision.circle_pose import CirclePose, fit_concentric, ring_points
from vision.detect import _on_outer_axis

K = np.array([[3486.0, 0.0, 1032.0], [0.0, 3486.0, 772.0], [0.0, 0.0, 1.0]])


def _points(pose, radius, n, noise, rng):
    uv = (K @ ring_points(pose, np.array([radius]), n).T).T
    return uv[:, :2] / uv[:, 2:] + rng.normal(0.0, noise, (n, 2))


def _deg(a, b):
    return float(np.degrees(np.arccos(np.clip(a @ b, -1.0, 1.0))))


def test_an_inner_border_of_biased_shape_does_not_tilt_the_pose():
    rng = np.random.default_rng(5)
    n = np.array([0.05, -0.08, 1.0]) / np.linalg.norm([0.05, -0.08, 1.0])
    truth = CirclePose(np.array([0.01, 0.02, 0.8]), n)
    tilted = n + np.array([0.0, 0.05, 0.0])  # the inner arc's shape as of a face 2.9 deg off
    inner_seen = CirclePose(truth.center, tilted / np.linalg.norm(tilted))
    borders = [(_points(truth, 0.0425, 360, 0.3, rng), 0.0425), (_points(inner_seen, 0.0385, 300, 0.3, rng), 0.0385)]
    start = CirclePose(truth.center + 0.001, n)
    fit = fit_concentric(borders, K, start)
    assert _deg(fit.pose.normal, n) > 0.5  # the two borders' fit is tilted by the inner arc
    outer_axis = fit_concentric(borders[:1], K, start).pose.normal  # the outer border's own
    assert _deg(outer_axis, n) < 0.2
    pose, spread = _on_outer_axis(borders, fit, outer_axis, K)
    assert np.allclose(pose.normal, outer_axis, atol=1e-12)
    assert np.linalg.norm(pose.center - truth.center) < 1e-3
    assert spread.axis >= fit.spread.axis and spread.lateral >= fit.spread.lateral
    assert spread.axial >= fit.spread.axial
