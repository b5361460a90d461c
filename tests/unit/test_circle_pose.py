"""Closed-form circle pose against ground truth: both solutions, the hint choice, near-frontal views."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from motion.pose import frame_with_z
from vision.circle_pose import CirclePose, choose_by_hint, circle_poses, fit_concentric, mean_pose, separation
from vision.ellipse import ellipse_from_conic
from vision.fits import fit_direct

K = np.array([[3486.4, 0.0, 1036.1], [0.0, 3483.1, 768.3], [0.0, 0.0, 1.0]])
R = 0.0425


def _view(centre, normal):
    F = frame_with_z(normal, centre)
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    P = (F.rotation @ np.vstack([R * np.cos(t), R * np.sin(t), 0 * t])).T + centre
    px = (K @ P.T).T
    return ellipse_from_conic(fit_direct(px[:, :2] / px[:, 2:]))


def _normal(tilt_deg, azimuth):
    th = np.deg2rad(tilt_deg)
    return np.array([np.sin(th) * np.cos(azimuth), np.sin(th) * np.sin(azimuth), np.cos(th)])


views = st.tuples(st.floats(-0.15, 0.15), st.floats(-0.1, 0.1), st.floats(0.3, 1.0),
                  st.floats(3.0, 50.0), st.floats(-np.pi, np.pi))


@settings(max_examples=80, deadline=None, derandomize=True)
@given(views)
def test_one_of_the_two_solutions_is_the_truth(v):
    x, y, z, tilt, az = v
    c = np.array([x, y, z])
    n = _normal(tilt, az)
    poses = circle_poses(_view(c, n), K, R)
    errs = [(np.linalg.norm(p.center - c), np.arccos(np.clip(p.normal @ n, -1, 1))) for p in poses]
    best = min(errs)
    assert best[0] < 1e-6 * z + 1e-7 and best[1] < 1e-5
    # both solutions face away from the camera and lie in front of it
    for p in poses:
        assert p.center[2] > 0 and p.normal @ p.center > 0


@settings(max_examples=60, deadline=None, derandomize=True)
@given(views, st.floats(0, 2.0), st.floats(-np.pi, np.pi))
def test_the_hint_picks_the_true_solution(v, hint_err_deg, hint_az):
    x, y, z, tilt, az = v
    c = np.array([x, y, z])
    n = _normal(tilt, az)
    poses = circle_poses(_view(c, n), K, R)
    hint = frame_with_z(n, np.zeros(3)).rotation @ _normal(hint_err_deg, hint_az)
    if separation(poses) > 2 * np.deg2rad(hint_err_deg) + 1e-6:
        chosen, ang, other = choose_by_hint(poses, hint)
        assert np.linalg.norm(chosen.center - c) < 1e-6
        assert ang <= other


def test_the_projected_centre_is_not_the_ellipse_centre():
    c = np.array([0.08, 0.05, 0.4])
    n = _normal(45.0, 0.3)
    e = _view(c, n)
    proj = (K @ c)[:2] / c[2]
    assert np.hypot(*(np.asarray(e.center_px) - proj)) > 1.0
    chosen, _, _ = choose_by_hint(circle_poses(e, K, R), n)
    assert np.hypot(*((K @ chosen.center)[:2] / chosen.center[2] - proj)) < 1e-6


def test_near_frontal_solutions_are_close_and_their_mean_is_within_the_tilt():
    c = np.array([0.0, 0.0, 0.5])
    n = _normal(0.8, 1.0)
    poses = circle_poses(_view(c, n), K, R)
    assert separation(poses) < np.deg2rad(2.5)
    m = mean_pose(poses)
    assert np.arccos(np.clip(m.normal @ n, -1, 1)) <= np.deg2rad(1.0)
    assert np.linalg.norm(m.center - c) < 1e-3


def _border_points(centre, normal, radius, n=300):
    F = frame_with_z(normal, centre)
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    P = (F.rotation @ np.vstack([radius * np.cos(t), radius * np.sin(t), 0 * t])).T + centre
    px = (K @ P.T).T
    return px[:, :2] / px[:, 2:]


def test_concentric_fit_with_a_free_radius_takes_the_distance_from_the_known_border():
    centre, normal = np.array([0.03, -0.02, 0.6]), _normal(25.0, 0.7)
    rng = np.random.default_rng(3)
    ratio = 0.077 / 0.085
    outer = _border_points(centre, normal, R * 0.99) + rng.normal(0, 0.2, (300, 2))  # the rim edge sits 1 % in
    inner = _border_points(centre, normal, ratio * R) + rng.normal(0, 0.2, (300, 2))
    start = CirclePose(centre + np.array([0.002, 0.001, 0.01]), _normal(23.0, 0.75))
    fixed = fit_concentric([(outer, R), (inner, ratio * R)], K, start)
    free = fit_concentric([(outer, R), (inner, ratio * R)], K, start, free=0)
    assert free.radii[0] / R == pytest.approx(0.99, abs=0.002)
    assert free.radii[1] == ratio * R
    assert np.linalg.norm(free.pose.center - centre) < 0.4 * np.linalg.norm(fixed.pose.center - centre)
    assert np.linalg.norm(free.pose.center - centre) < 0.0015
    assert np.rad2deg(np.arccos(min(1.0, free.pose.normal @ normal))) < 0.3


def test_a_circle_down_the_axis_pins_the_normal_a_half_arc_leaves_loose():
    """Half an arc of the front circle leaves the normal loose; the same circle a tube length down
    the axis (the far rim, ``depths``) pins it by its lever arm."""
    centre, normal = np.array([0.02, 0.01, 0.6]), _normal(20.0, 0.4)
    rng = np.random.default_rng(11)
    r, depth = 0.0385, 0.1
    half = _border_points(centre, normal, r)[:150] + rng.normal(0, 0.3, (150, 2))
    far = _border_points(centre + depth * normal, normal, r)[150:] + rng.normal(0, 0.3, (150, 2))
    start = CirclePose(centre + np.array([0.001, -0.001, 0.005]), _normal(22.0, 0.45))
    alone = fit_concentric([(half, r)], K, start)
    pinned = fit_concentric([(half, r), (far, r)], K, start, depths=[0.0, depth])
    err = lambda f: np.rad2deg(np.arccos(min(1.0, f.pose.normal @ normal)))  # noqa: E731
    assert err(pinned) < 0.1
    assert err(pinned) < 0.3 * err(alone)
    assert pinned.spread.axis < 0.3 * alone.spread.axis
    assert np.linalg.norm(pinned.pose.center - centre) < 0.001
    assert pinned.rms_px < 0.5
