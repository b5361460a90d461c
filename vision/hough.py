"""Randomized Hough transform for ellipses: two points as the major axis, the minor axis voted.

After the reel paper (its references 24, 25) in the three-point form of the flange paper: a pair
of edge points is tried as the ends of the major axis, which fixes the centre, semi-major axis and
angle; every other edge point within the semi-major axis of the centre then votes for the one
semi-minor axis that puts it on the ellipse, and a peak holding enough of the perimeter is an
ellipse. Pairs are restricted by the expected size, and by the tangents: at the ends of the major
axis both tangents are parallel and perpendicular to the axis. The vote runs coarse to fine: every
pair is voted by a quarter of the voters, and only its best pairs again by all of them. Found
ellipses' points are removed (flagged) before the next search. Sampling is seeded, so the result
is reproducible.
"""

from __future__ import annotations

import numpy as np

from vision.edges import WorkImage
from vision.ellipse import Ellipse, perimeter
from vision.gating import border_shape_reason
from vision.recipes import Recipe

MAX_POINTS = 2500          # edge points kept for pairing (random subsample), working-copy px
VOTE_POINTS = 1200         # of them, the voters
SEEDS = 300                # first points tried per search
PARTNERS = 3               # partners kept per seed
PAIR_TANGENT = np.deg2rad(8.0)   # tangents of the two ends within this of each other and of the axis normal
SIN_PAIR_TANGENT = np.sin(PAIR_TANGENT) + 1e-9  # a pair whose |sine| to the normal is above this is out of it
MIN_VOTE_RATE = 0.35       # of the perimeter's points (at the voters' point density)
MIN_VOTE_RATE_FAINT = 0.28  # for reels whose both borders must refine (the outer envelope): its inner
                            # border shows on little more than half its perimeter beside the lit tube
                            # wall, and a candidate must pass the both-borders checks
BIN_PX = 1.0
COARSE_SHARE = 4           # the coarse vote uses one voter in this many ...
FINE_PAIRS = 40            # ... and at least this many of its best pairs (or 5 %) are voted again by all
MAX_ELLIPSES = 2
BLOCK = 32768              # pairs, or pair-voter votes, computed at once (cache-sized temporaries)
STRIP_MARGIN_PX = 1e-6     # the voters measured for a pair reach this beyond its semi-major axis along u and v
                           # (far above the rounding of a voter's distance from the centre, px)


def _angle_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Difference of line angles modulo pi, in [0, pi/2]."""
    x = a - b
    if np.all(np.abs(x) <= 2.0 * np.pi):  # np.remainder's value by exact shifts, at a fraction of its cost
        x = np.where(x >= np.pi, x - np.pi, np.where(x <= -np.pi, x + np.pi, x))
        d = np.where(x < 0, x + np.pi, x)
    else:
        d = np.remainder(x, np.pi)
    return np.minimum(d, np.pi - d)


def _pairs(pts: np.ndarray, tangent: np.ndarray, a_range: tuple[float, float], rng: np.random.Generator
           ) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i, j) that may be the ends of a major axis: right distance, parallel tangents,
    both perpendicular to the axis; up to :data:`PARTNERS` per random seed point.

    A seed's partners by tangent are one run of the points sorted by tangent angle (modulo pi, the
    sorted angles repeated one period either side for the wrap), so only those are measured.
    """
    n = len(pts)
    s = rng.choice(n, size=min(SEEDS, n), replace=False)
    t = np.remainder(tangent, np.pi)
    order = np.argsort(t, kind="stable")
    ts = t[order]
    wrapped = np.concatenate([ts - np.pi, ts, ts + np.pi])
    lo = np.searchsorted(wrapped, t[s] - PAIR_TANGENT, side="left")
    hi = np.searchsorted(wrapped, t[s] + PAIR_TANGENT, side="right")
    counts = hi - lo
    ring = np.tile(order, 3)
    # the points' coordinates in the ring's order (contiguous: gathers from 1-D arrays are the cheap ones),
    # so a partner's are one gather and its index only the near ones'
    x, y = np.tile(pts[order, 0], 3), np.tile(pts[order, 1], 3)
    xs, ys, normal = pts[s, 0], pts[s, 1], tangent[s] + np.pi / 2  # the seeds' own, repeated per partner below
    cos_n, sin_n = np.cos(normal), np.sin(normal)
    # seeds in blocks of about BLOCK partners (cache-sized temporaries), in order
    runs = (np.cumsum(counts) - counts) // BLOCK
    bounds = np.concatenate([[0], np.flatnonzero(np.diff(runs)) + 1, [len(s)]])
    kept, near = [], 0
    for a0, a1 in zip(bounds[:-1], bounds[1:]):
        c = counts[a0:a1]
        at = np.repeat(lo[a0:a1] - (np.cumsum(c) - c), c) + np.arange(c.sum())  # ring positions of the partners
        dx, dy = x[at], y[at]
        dx -= np.repeat(xs[a0:a1], c)
        dy -= np.repeat(ys[a0:a1], c)
        dist2 = dx * dx
        dist2 += dy * dy
        ok = np.flatnonzero((dist2 >= (2 * a_range[0]) ** 2) & (dist2 <= (2 * a_range[1]) ** 2))
        bi, pj, dx, dy = np.repeat(np.arange(a0, a1), c)[ok], ring[at[ok]], dx[ok], dy[ok]
        near += bi.size
        # the angle test proper only where the sine of the angle to the normal does not refuse the pair
        # already (with a margin far above its rounding)
        maybe = np.flatnonzero(np.abs(dx * sin_n[bi] - dy * cos_n[bi]) <= SIN_PAIR_TANGENT * np.sqrt(dist2[ok]))
        bi, pj = bi[maybe], pj[maybe]
        keep = _angle_diff(np.arctan2(dy[maybe], dx[maybe]), normal[bi]) <= PAIR_TANGENT
        kept.append((bi[keep], pj[keep]))
    if near == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    bi, pj = np.concatenate([b for b, _ in kept]), np.concatenate([p for _, p in kept])
    # seed by seed, partners by index: the order the sampling below sees (bi is in order already and
    # each (seed, partner) is one key, so one sort of the keys is the two-key sort)
    first = np.argsort(bi * n + pj)
    bi, pj = bi[first], pj[first]
    # at most PARTNERS per seed, chosen at random
    order = rng.permutation(bi.size)
    bi, pj = bi[order], pj[order]
    srt = np.argsort(bi, kind="stable")
    rank = np.empty(bi.size, dtype=np.int64)
    grouped = bi[srt]
    start = np.flatnonzero(np.concatenate([[True], grouped[1:] != grouped[:-1]]))
    counts = np.diff(np.append(start, bi.size))
    rank[srt] = np.arange(bi.size) - np.repeat(start, counts)
    sel = rank < PARTNERS
    return s[bi[sel]], pj[sel]


def _vote(centre: np.ndarray, a: np.ndarray, th: np.ndarray, voters: np.ndarray, vdens: float,
          aspect_range: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Vote rate (share of the perimeter's points) and semi-minor axis, px, of the best peak of each
    candidate major axis (centre (P, 2), semi-major ``a`` (P,), angle ``th`` (P,)), by ``voters`` (V, 2)
    at ``vdens`` points per px of edge.

    A voter farther than ``a`` from a pair's centre casts no vote for it, so only the voters within
    ``a`` of the centre along u (one run of the voters sorted by u) and then along v (both
    :data:`STRIP_MARGIN_PX` wider) are measured, pair by pair, in blocks of about :data:`BLOCK`
    pair-voter entries of the run; each pair's vote is its own (a count of its voters: the order
    they are measured in does not matter).
    """
    order = np.argsort(voters[:, 0], kind="stable")
    vu, vv = voters[order, 0], voters[order, 1]
    first = np.searchsorted(vu, centre[:, 0] - a - STRIP_MARGIN_PX, side="left")
    counts = np.searchsorted(vu, centre[:, 0] + a + STRIP_MARGIN_PX, side="right") - first
    c, sn, a2 = np.cos(th), np.sin(th), a * a
    lo, hi = aspect_range[0] * a, aspect_range[1] * a + BIN_PX
    nb = int(np.ceil((1.0 - aspect_range[0]) * a.max() / BIN_PX)) + 3 if len(a) else 3
    acc = np.zeros(len(a) * nb, dtype=np.int64)
    runs = (np.cumsum(counts) - counts) // BLOCK
    bounds = np.concatenate([[0], np.flatnonzero(np.diff(runs)) + 1, [len(a)]])
    for p0, p1 in zip(bounds[:-1], bounds[1:]):
        k = counts[p0:p1]
        total = int(k.sum())
        if total == 0:
            continue
        pair = np.repeat(np.arange(p1 - p0), k)  # each entry's pair, in the block
        j = first[p0:p1][pair] + np.arange(total) - (np.cumsum(k) - k)[pair]
        qy = vv[j]
        qy -= centre[p0:p1, 1][pair]
        # of the strip, only the voters within a of the centre along v too (the others are farther than a)
        near = np.flatnonzero(np.abs(qy) <= (a[p0:p1] + STRIP_MARGIN_PX)[pair])
        pair, qy = pair[near], qy[near]

        def per_entry(v: np.ndarray) -> np.ndarray:
            return v[p0:p1][pair]
        # temporaries reused in place where a value is done with (the same arithmetic, less memory traffic)
        qx = vu[j[near]]
        qx -= per_entry(centre[:, 0])
        ce, se = per_entry(c), per_entry(sn)
        x = ce * qx
        x += se * qy
        y = ce * qy
        y -= se * qx
        u2 = x / per_entry(a)
        u2 *= u2
        valid = u2 < 0.9
        x *= x
        y *= y
        x += y  # squared distance from the centre
        valid &= x <= per_entry(a2)
        np.subtract(1.0, u2, out=u2)
        np.maximum(u2, 1e-9, out=u2)
        b = np.divide(y, u2, out=y)
        np.sqrt(b, out=b)
        valid &= b <= per_entry(hi)
        idx = np.subtract(b, per_entry(lo), out=qx)
        idx /= BIN_PX
        np.floor(idx, out=idx)  # the bin, integer-valued
        valid &= (idx >= 0) & (idx < nb - 1)
        pair = pair[valid]
        acc[p0 * nb:p1 * nb] = np.bincount(pair * nb + idx[valid].astype(np.int64), minlength=(p1 - p0) * nb)
    acc = acc.reshape(len(a), nb).astype(float)
    acc = acc[:, :-1] + acc[:, 1:]  # two-bin window: a peak split between bins
    k = np.argmax(acc, axis=1)
    votes = acc[np.arange(len(a)), k]
    bb = lo + (k + 1.0) * BIN_PX
    # the voting region |x| < sqrt(0.9) a covers about 80% of the perimeter
    return votes / (0.8 * vdens * perimeter(a, bb)), bb


def hough_search(pts: np.ndarray, tangent: np.ndarray, a_range: tuple[float, float],
                 aspect_range: tuple[float, float], rng: np.random.Generator, density: float = 1.0,
                 min_rate: float = MIN_VOTE_RATE) -> tuple[Ellipse, float, np.ndarray] | None:
    """The best ellipse of one search: (ellipse, vote rate, inlier mask of ``pts``) or None.

    Parameters
    ----------
    pts : ndarray (N, 2), tangent : ndarray (N,)
        Edge points (px) and their tangent angles (rad).
    a_range : (lo, hi)
        Semi-major axis range, px.
    aspect_range : (lo, hi)
        Minor over major range.
    density : float
        Edge points per px of edge length (below 1 after subsampling).
    min_rate : float
        Smallest vote rate (share of the perimeter's points) of an ellipse.
    """
    n = len(pts)
    if n < 20:
        return None
    i, j = _pairs(pts, tangent, a_range, rng)
    if i.size == 0:
        return None
    voters = pts if n <= VOTE_POINTS else pts[rng.choice(n, size=VOTE_POINTS, replace=False)]
    centre = (pts[i] + pts[j]) / 2.0
    dd = pts[j] - pts[i]
    a = np.hypot(dd[:, 0], dd[:, 1]) / 2.0
    th = np.arctan2(dd[:, 1], dd[:, 0])
    # coarse to fine: every pair voted by a quarter of the voters, the best ones again by all
    few = voters[::COARSE_SHARE]
    rate, _ = _vote(centre, a, th, few, density * len(few) / n, aspect_range)
    top = np.argsort(-rate, kind="stable")[:max(FINE_PAIRS, len(rate) // 20)]
    centre, a, th = centre[top], a[top], th[top]
    rate, bb = _vote(centre, a, th, voters, density * len(voters) / n, aspect_range)
    best = int(np.argmax(rate))
    if rate[best] < min_rate:
        return None
    ctr, a, b, th = centre[best], a[best], bb[best], th[best]
    if b > a:
        a, b, th = b, a, th + np.pi / 2
    e = Ellipse((float(ctr[0]), float(ctr[1])), (float(2 * a), float(2 * b)), float(np.rad2deg(th) % 180.0))
    # inliers: points within 1.5 px of the ellipse (first-order distance)
    c, sn = np.cos(th), np.sin(th)
    q = pts - ctr
    x, y = c * q[:, 0] + sn * q[:, 1], -sn * q[:, 0] + c * q[:, 1]
    r = np.hypot(x / a, y / b)
    inl = np.abs(r - 1.0) * b <= 1.5
    return e, float(rate[best]), inl


def hough_candidates(work: WorkImage, recipe: Recipe) -> list[Ellipse]:
    """Up to :data:`MAX_ELLIPSES` ellipses, full-resolution px, best votes first."""
    f = work.scale
    edges = work.edges(recipe)
    rng = np.random.default_rng(0)
    pts, tan = edges.points, edges.tangent
    density = min(1.0, MAX_POINTS / max(len(pts), 1))
    if len(pts) > MAX_POINTS:
        keep = rng.choice(len(pts), size=MAX_POINTS, replace=False)
        pts, tan = pts[keep], tan[keep]
    # the inner border of the smallest core up to the outer border of the largest
    a_range = (recipe.min_major_axis_px * recipe.radius_ratio * f / 2.0, recipe.max_major_axis_px * f / 2.0)
    aspect_range = (recipe.min_aspect_ratio, recipe.max_aspect_ratio)
    min_rate = MIN_VOTE_RATE_FAINT if recipe.both_borders else MIN_VOTE_RATE
    out = []
    for _ in range(MAX_ELLIPSES):
        found = hough_search(pts, tan, a_range, aspect_range, rng, density, min_rate)
        if found is None:
            break
        e, _, inl = found
        full = e.scaled(1.0 / f)
        if border_shape_reason(full, recipe) is None:
            out.append(full)
        pts, tan = pts[~inl], tan[~inl]
    return out
