"""The randomized Hough transform's pair search and coarse-to-fine vote on drawn ellipses."""

import numpy as np
import pytest

from vision import hough
from vision.ellipse import Ellipse


def _edge_points(e: Ellipse, n: int, rng, noise: float = 0.2):
    """Points (n, 2) on ``e`` with their tangent angles (n,), rad, and some noise."""
    t = rng.uniform(0.0, 2 * np.pi, n)
    a, b = e.axes_px[0] / 2, e.axes_px[1] / 2
    th = np.deg2rad(e.angle_deg)
    c, s = np.cos(th), np.sin(th)
    x, y = a * np.cos(t), b * np.sin(t)
    pts = np.column_stack([e.center_px[0] + c * x - s * y, e.center_px[1] + s * x + c * y])
    dx, dy = -a * np.sin(t), b * np.cos(t)
    tangent = np.arctan2(s * dx + c * dy, c * dx - s * dy)
    return pts + rng.normal(0.0, noise, pts.shape), tangent + rng.normal(0.0, 0.01, n)


def _brute_force_pairs(pts, tangent, seeds, a_range):
    out = set()
    for i in seeds:
        d = pts - pts[i]
        dist = np.hypot(d[:, 0], d[:, 1])
        axis = np.arctan2(d[:, 1], d[:, 0])
        ok = (dist >= 2 * a_range[0]) & (dist <= 2 * a_range[1])
        ok &= hough._angle_diff(tangent, tangent[i]) <= hough.PAIR_TANGENT
        ok &= hough._angle_diff(axis, tangent[i] + np.pi / 2) <= hough.PAIR_TANGENT
        out |= {(int(i), int(j)) for j in np.nonzero(ok)[0]}
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pairs_are_exactly_the_brute_force_ones(seed, monkeypatch):
    """With no cap on partners per seed, the tangent-sorted search finds every pair the definition allows."""
    rng = np.random.default_rng(seed)
    pts, tangent = _edge_points(Ellipse((200.0, 150.0), (160.0, 110.0), 30.0), 600, rng)
    clutter = rng.uniform(0, 400, (300, 2))
    pts, tangent = np.vstack([pts, clutter]), np.concatenate([tangent, rng.uniform(-np.pi, np.pi, 300)])
    monkeypatch.setattr(hough, "PARTNERS", 10**6)
    i, j = hough._pairs(pts, tangent, (50.0, 100.0), np.random.default_rng(seed))
    seeds = np.random.default_rng(seed).choice(len(pts), size=min(hough.SEEDS, len(pts)), replace=False)
    assert len(i) > 0
    assert set(zip(i.tolist(), j.tolist())) == _brute_force_pairs(pts, tangent, seeds, (50.0, 100.0))


@pytest.mark.parametrize("seed", [3, 4])
def test_search_finds_the_ellipse_among_clutter(seed):
    rng = np.random.default_rng(seed)
    truth = Ellipse((210.0, 160.0), (170.0, 120.0), 25.0)
    pts, tangent = _edge_points(truth, 900, rng)
    pts = np.vstack([pts, rng.uniform(0, 420, (900, 2))])
    tangent = np.concatenate([tangent, rng.uniform(-np.pi, np.pi, 900)])
    found = hough.hough_search(pts, tangent, (60.0, 110.0), (0.5, 1.0), np.random.default_rng(seed))
    assert found is not None
    e, rate, inliers = found
    assert np.hypot(*np.subtract(e.center_px, truth.center_px)) < 2.0
    assert abs(e.axes_px[0] - truth.axes_px[0]) < 3.0 and abs(e.axes_px[1] - truth.axes_px[1]) < 3.0
    assert rate >= hough.MIN_VOTE_RATE and inliers[:900].mean() > 0.8 and inliers[900:].mean() < 0.1


@pytest.mark.parametrize("scale", [1.0, 3.0])
def test_angle_diff_is_the_remainder_modulo_pi(scale):
    rng = np.random.default_rng(7)
    a = np.concatenate([rng.uniform(-np.pi, np.pi, 20000) * scale, [np.pi, -np.pi, 0.0, -np.pi]])
    b = np.concatenate([rng.uniform(0.0, np.pi, 20000), [0.0, np.pi, np.pi, np.pi]])
    d = np.abs(np.remainder(a - b, np.pi))
    assert np.array_equal(hough._angle_diff(a, b), np.minimum(d, np.pi - d))


def test_vote_in_blocks_is_the_vote_of_all_pairs_at_once(monkeypatch):
    rng = np.random.default_rng(5)
    t = rng.uniform(0.0, 2.0 * np.pi, 600)
    voters = np.column_stack([200.0 + 90.0 * np.cos(t), 150.0 + 70.0 * np.sin(t)]) + rng.normal(0.0, 0.5, (600, 2))
    centre = np.array([200.0, 150.0]) + rng.normal(0.0, 3.0, (300, 2))
    a, th = rng.uniform(60.0, 120.0, 300), rng.uniform(0.0, np.pi, 300)
    assert len(a) * len(voters) > 4 * hough.BLOCK  # several blocks
    blocks = hough._vote(centre, a, th, voters, 0.8, (0.7, 1.0))
    monkeypatch.setattr(hough, "BLOCK", 10**9)
    whole = hough._vote(centre, a, th, voters, 0.8, (0.7, 1.0))
    assert np.array_equal(blocks[0], whole[0]) and np.array_equal(blocks[1], whole[1])
    assert blocks[0].max() > 0.5  # the true ellipse's pairs do collect votes


def _plain_vote(centre, a, th, voters, vdens, aspect_range):
    """The vote as the formulas read, every voter measured for every pair: what the one measuring only the
    voters near each pair's centre, its temporaries reused in place, must give to the last bit."""
    c, sn = np.cos(th)[:, None], np.sin(th)[:, None]
    qx, qy = voters[None, :, 0] - centre[:, 0, None], voters[None, :, 1] - centre[:, 1, None]
    x, y = c * qx + sn * qy, -sn * qx + c * qy
    u2 = (x / a[:, None]) ** 2
    valid = (u2 < 0.9) & (x * x + y * y <= (a * a)[:, None])
    b = np.sqrt(y * y / np.maximum(1.0 - u2, 1e-9))
    lo = aspect_range[0] * a
    nb = int(np.ceil((1.0 - aspect_range[0]) * a.max() / hough.BIN_PX)) + 3
    idx = np.floor((b - lo[:, None]) / hough.BIN_PX).astype(np.int64)
    valid &= (idx >= 0) & (b <= aspect_range[1] * a[:, None] + hough.BIN_PX) & (idx < nb - 1)
    rows = np.broadcast_to(np.arange(len(a))[:, None], idx.shape)
    acc = np.bincount(rows[valid] * nb + idx[valid], minlength=len(a) * nb).reshape(len(a), nb).astype(float)
    acc = acc[:, :-1] + acc[:, 1:]
    k = np.argmax(acc, axis=1)
    bb = lo + (k + 1.0) * hough.BIN_PX
    return acc[np.arange(len(a)), k] / (0.8 * vdens * hough.perimeter(a, bb)), bb


def test_vote_is_the_plain_formulas_to_the_last_bit():
    rng = np.random.default_rng(6)
    t = rng.uniform(0.0, 2.0 * np.pi, 400)
    voters = np.column_stack([200.0 + 90.0 * np.cos(t), 150.0 + 70.0 * np.sin(t)]) + rng.normal(0.0, 0.5, (400, 2))
    voters = np.vstack([voters, rng.uniform(0.0, 400.0, (200, 2))])
    centre = np.array([200.0, 150.0]) + rng.normal(0.0, 3.0, (50, 2))
    a, th = rng.uniform(60.0, 120.0, 50), rng.uniform(0.0, np.pi, 50)
    got, want = hough._vote(centre, a, th, voters, 0.8, (0.7, 1.0)), _plain_vote(centre, a, th, voters, 0.8, (0.7, 1.0))
    assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1]) and got[0].max() > 0.1
