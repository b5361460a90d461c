"""Which border of the core annulus a refined ellipse is: the outer (core_outer) or the inner one.

Taking the inner border for the outer one puts the pose some 10% too far, so this must never be
guessed. A border's concentric partner on the other side of the annulus lies in the same plane,
radius ratio ``r = core_inner / core_outer`` inside (if the ellipse is the outer border) or
``1 / r`` outside (if it is the inner one). Both partners are projected from the circle pose
through the camera model and the image is checked for an edge there: the annulus's other border
shows a step along the normals, close to the predicted curve, all round. The border is decided
only when exactly one partner shows such an edge and the other clearly does not; otherwise it is
undecided (the detection is then "not found").

Also here: the checks of what lies round a border once its pose is known (the dark hole inside
the inner border, the evenly lit annulus, the winding's look) and which inner-border points are
clear of the lit tube wall.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from calibration.camera_info import CameraModel
from vision.circle_pose import CirclePose, on_plane, ring_points
from vision.ellipse import Ellipse, ellipse_from_conic
from vision.fits import fit_direct, median, percentile
from vision.refine import Refined, edge_profiles
from vision.tube import FACE_BAND, WINDING_RADIUS, face_seen, wall_depth, winding_clear

PARTNER_POINTS = 180
TOLERANCE_PX = 1.5   # an edge within this of the predicted partner counts
PRESENT = 0.06       # partner edge strength over the found border's, for the partner to be there
ABSENT_RATIO = 0.25  # the other partner's strength at most this share of the present one


@dataclass(frozen=True)
class BorderEvidence:
    """Edge evidence for both hypotheses: each partner's edge strength over the found border's, and
    the partners' curves (image px)."""

    inner_partner: float  # evidence that the ellipse is the OUTER border (its inner partner exists)
    outer_partner: float  # evidence that the ellipse is the INNER border
    inner_curve: Ellipse
    outer_curve: Ellipse

    def decide(self) -> str | None:
        """``outer``, ``inner`` or None when undecided.

        One partner must show an edge of at least :data:`PRESENT` of the found border's strength, and
        the other at most :data:`ABSENT_RATIO` of that partner's.
        """
        hi, lo = max(self.inner_partner, self.outer_partner), min(self.inner_partner, self.outer_partner)
        if hi < PRESENT or lo > ABSENT_RATIO * hi:
            return None
        return "outer" if self.inner_partner > self.outer_partner else "inner"

    def leans_to(self, border: str) -> bool:
        """Whether the edges, too weak to decide, lean towards ``border`` (``outer`` or ``inner``): its
        partner's edge at least as strong as the other's."""
        mine, other = ((self.inner_partner, self.outer_partner) if border == "outer" else
                       (self.outer_partner, self.inner_partner))
        return mine >= other


def partner_ellipse(pose: CirclePose, radius: float, ratio: float, camera: CameraModel) -> Ellipse | None:
    """Image (distorted px) of the circle concentric with ``pose``, in its plane, of ``ratio * radius``."""
    pts = ring_points(pose, np.array([ratio * radius]), 72)
    if np.any(pts[:, 2] <= 0):
        return None
    coeffs = fit_direct(camera.project(pts))
    return None if coeffs is None else ellipse_from_conic(coeffs)


def edge_strength(image: np.ndarray, curve: Ellipse, half_width: float, n: int = PARTNER_POINTS
                  ) -> float | None:
    """How much edge there is along ``curve``: the mean absolute derivative across its normals at the
    curve (best within :data:`TOLERANCE_PX`) above its median away from the curve, grey levels/px.

    Averaging over the normals makes a weak but continuous border stand out of noise and texture; a
    step and a thin line (a dark rim) both count. None when too little of the curve is in the image.
    """
    base, _, offsets, deriv = edge_profiles(image, curve, half_width, n)
    if len(base) < n // 4:
        return None
    mean_abs = np.abs(deriv).mean(axis=0)
    near = np.abs(offsets) <= TOLERANCE_PX
    far = np.abs(offsets) >= TOLERANCE_PX + 1.0
    return float(mean_abs[near].max() - median(mean_abs[far]))


def border_evidence(image: np.ndarray, camera: CameraModel, found: Refined, pose_as_outer: CirclePose,
                    outer_radius: float, ratio: float) -> BorderEvidence | None:
    """Edge evidence of both partners of ``found``.

    ``pose_as_outer`` is the chosen circle pose of ``found.ideal`` with the OUTER radius (the partner
    curves of the two solutions differ by several px on large ellipses). Since scaling
    the circle about the camera centre leaves its image unchanged, the inner-border hypothesis's
    partner is the same pose's circle of radius ``outer_radius / ratio``.
    """
    inner = partner_ellipse(pose_as_outer, outer_radius, ratio, camera)
    outer = partner_ellipse(pose_as_outer, outer_radius, 1.0 / ratio, camera)
    if inner is None or outer is None:
        return None
    gap = abs(inner.axes_px[1] - found.image.axes_px[1]) / 2.0
    half = float(np.clip(0.45 * gap, TOLERANCE_PX + 2.5, 15.0))
    ref = edge_strength(image, found.image, half)
    s_in = edge_strength(image, inner, half)
    s_out = edge_strength(image, outer, half)
    if ref is None or s_in is None or s_out is None or ref <= 0:
        return None
    return BorderEvidence(max(s_in, 0.0) / ref, max(s_out, 0.0) / ref, inner, outer)


HOLE_RATIO = 0.3      # a hole sample is dark when below this share of the annulus at the same angle
MIN_DARK_SHARE = 0.12  # of the deep-looking hole samples (in the image) that are dark
DEEP_M = 0.012         # a ray meeting the tube wall deeper than this (m) sees it dark
MIN_DEEP_SAMPLES = 60
UNSEEN_HOLE_WINDING_MIN = 1.2  # winding over annulus where the hole's deep side is out of the image: a border
                               # taken 4-12 mm out gives <= 1.03 (1337 paper and tag views), the true one passes
                               # on 90 % of the tag views
COVERED_HOLE_MAX_RESIDUAL_PX = 0.15  # the main (outer) border's RMS residual where an occluder covers the hole's
                                     # deep side: the true border's <= 0.121 px there (6 views of 13 benchmark
                                     # sets), a blurred arc's wrong pose 0.376 px; every wrong pose that reached
                                     # the hole check >= 0.187 px (9 of 1793 paper and tag candidates)


def _ring_samples(image: np.ndarray, pose: CirclePose, radii: np.ndarray, camera: CameraModel,
                  n: int = 180) -> np.ndarray:
    """Image values (bilinear), shape (len(radii), n), on circles of ``radii`` (m) concentric with
    ``pose`` at ``n`` angles; NaN outside the image."""
    px = camera.project(ring_points(pose, radii, n)).astype(np.float32)
    h, w = image.shape
    ok = (px[:, 0] >= 0) & (px[:, 0] <= w - 1) & (px[:, 1] >= 0) & (px[:, 1] <= h - 1)
    vals = cv2.remap(image, px[:, 0].reshape(1, -1), px[:, 1].reshape(1, -1), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE).ravel().astype(np.float64)
    vals[~ok] = np.nan
    return vals.reshape(len(radii), n)


def median_of_three(rows: np.ndarray) -> np.ndarray:
    """``numpy.median(rows, axis=0)`` of ``rows`` (3, n): each column's middle value, NaN where any of its
    three is NaN (a ring sample outside the image), by four element-wise minima and maxima (a fraction of
    numpy.median's cost on a few hundred columns)."""
    a, b, c = rows
    return np.maximum(np.minimum(a, b), np.minimum(np.maximum(a, b), c))


def finite_median_of_three(rows: np.ndarray) -> np.ndarray:
    """``numpy.nanmedian(rows, axis=0)`` of ``rows`` (3, n): each column's median of its finite values (the
    middle one, the mean of two, or the one), NaN where none is, to the last bit, from one sort of the
    columns (NaN sorts last; numpy.nanmedian's masked median costs some 0.45 ms on 180 columns, this 0.03 ms)."""
    srt = np.sort(rows, axis=0)
    finite = np.isfinite(srt).sum(axis=0)
    return np.where(finite == 3, srt[1], np.where(finite == 2, (srt[0] + srt[1]) / 2, srt[0]))


def dark_hole_share(image: np.ndarray, camera: CameraModel, pose: CirclePose, outer_radius: float,
                    ratio: float, thickness: float, strong: bool = False) -> tuple[float | None, bool]:
    """Share of the hole samples looking deep into the tube that are dark (see :func:`hole_reason`; None:
    too few in the image), and whether an occluder covers too many of them to leave out (the share is
    then over all of them)."""
    ri = ratio * outer_radius
    gap = outer_radius - ri
    hole_radii = ri - gap * np.array([0.3, 0.4, 0.5, 0.6, 0.7])
    annulus = _ring_samples(image, pose, ri + gap * np.array([0.4, 0.5, 0.6]), camera)
    winding = _ring_samples(image, pose, np.array([WINDING_RADIUS * outer_radius]), camera)[0] if strong else None
    hole = _ring_samples(image, pose, hole_radii, camera)
    n = hole.shape[1]
    pts = ring_points(pose, hole_radii, n)
    deep = (wall_depth(pose, ri, pts) > min(DEEP_M, thickness)).reshape(hole.shape)
    a = median_of_three(annulus)  # per angle (NaN outside the image)
    ok = np.isfinite(a)
    if ok.sum() < n // 4:
        return None, False
    a_all = median(a[ok])
    sample = deep & np.isfinite(hole) & ok[None, :]
    if sample.sum() < MIN_DEEP_SAMPLES:
        return None, False
    seen = sample & (face_seen(a) & (True if winding is None else winding_clear(winding)))[None, :]
    covered = seen.sum() < MIN_DEEP_SAMPLES
    if not covered:  # leave out the angles an occluder covers (else a shaded face or a covered hole: all)
        sample = seen
    aa = np.broadcast_to(a, hole.shape)
    # dark against the annulus beside it (an occluder darkens both) and against the annulus as a
    # whole (a highlight on a winding taken for the annulus is not the cardboard)
    dark = (hole < HOLE_RATIO * aa) & (hole < HOLE_RATIO * a_all)
    return float(dark[sample].mean()), covered


def hole_reason(image: np.ndarray, camera: CameraModel, pose: CirclePose, outer_radius: float, ratio: float,
                thickness: float, strong: bool = False, residual_px: float | None = None) -> str | None:
    """Why the core's hole is not where ``pose`` (of the OUTER border) puts it, or None.

    Through the hole one sees the tube's inner wall and, deeper, its dark inside; the annulus is
    the lit cardboard face. So the points of a band just inside the inner border whose rays, by
    the pose, look deep into the tube (meet its wall deeper than :data:`DEEP_M`, or not at all)
    must be far darker than the annulus beside them and than the annulus's median (below
    :data:`HOLE_RATIO` of both, for :data:`MIN_DARK_SHARE` of them). A border taken one ring too
    far out (a texture ring of the winding taken for the outer border) puts the lit annulus where
    the hole should be and fails; an occluder covers hole and annulus alike, so the angles where
    the annulus does not look like the face (:func:`vision.tube.face_seen`) are left out when
    enough others remain; for a ``strong`` core (its winding far brighter than its face) so are the
    angles where the winding beside it, in the image, does not look like the winding (an occluder as
    bright as the face; :func:`vision.tube.winding_clear`: where the core is partly out of frame, the
    winding ring beside the face in view may lie outside the image, which tells of no occluder, and
    the hole's dark side may show only there: a bright close-up's lit tube wall reaches deeper than
    :data:`DEEP_M` elsewhere, one tag view of 13 benchmark sets).

    Where too little of the hole's deep side is in the image (a close-up with the core partly out
    of frame shows only the lit wall near the front), a ``strong`` core's border is told by the
    winding instead: it must be at least :data:`UNSEEN_HOLE_WINDING_MIN` times as bright as the
    annulus (:func:`winding_reason`), and a border taken one ring too far out puts the winding
    itself where the annulus should be.

    Where an occluder (a post across the core) covers so much of the hole's deep side that too few
    of its samples are left when the covered angles are left out, and the hole does not show dark
    over all of them, a ``strong`` core's border is told by the winding as well (its angles covered
    by an occluder left out too: ``winding_seen``) if the rest of the evidence is stronger: the
    main border's RMS residual ``residual_px`` (px) at most :data:`COVERED_HOLE_MAX_RESIDUAL_PX`
    (a blurred arc of a dark view, not the border, fits far worse).
    """
    share, covered = dark_hole_share(image, camera, pose, outer_radius, ratio, thickness, strong)
    if share is None and strong and winding_reason(image, camera, pose, outer_radius, ratio,
                                                   UNSEEN_HOLE_WINDING_MIN, None) is None:
        return None  # the hole's deep side is out of the image; the winding tells the border instead
    if share is None:
        return "too little of the core in the image to see its hole"
    if share >= MIN_DARK_SHARE:
        return None
    tight = residual_px is not None and residual_px <= COVERED_HOLE_MAX_RESIDUAL_PX
    if covered and strong and tight and winding_reason(image, camera, pose, outer_radius, ratio,
                                                       UNSEEN_HOLE_WINDING_MIN, None, winding_seen=True) is None:
        return None  # the hole's deep side lies under an occluder; the winding and a tight fit tell the border
    return f"no dark hole inside the inner border (dark at {share:.0%} of the angles)"


def winding_reason(image: np.ndarray, camera: CameraModel, pose: CirclePose, outer_radius: float, ratio: float,
                   lo: float | None, hi: float | None, winding_seen: bool = False,
                   one_occluder: bool = False) -> str | None:
    """Why the winding round the core does not look like this reel type's, or None (:func:`winding_look`)."""
    return winding_look(image, camera, pose, outer_radius, ratio, lo, hi, winding_seen, one_occluder)[0]


def winding_look(image: np.ndarray, camera: CameraModel, pose: CirclePose, outer_radius: float, ratio: float,
                 lo: float | None, hi: float | None, winding_seen: bool = False,
                 one_occluder: bool = False) -> tuple[str | None, bool]:
    """Why the winding round the core does not look like this reel type's, or None, and whether it
    passes ``hi`` only as a streaky winding (see below: weaker evidence of the reel type).

    The darker fifth of a band of winding just outside the core (1.15 to 1.35 outer radii) over
    the annulus's median brightness must lie in ``[lo, hi]`` (either may be None). Angles where the
    annulus itself is dark (below :data:`COVERED` of its median: a strap or a post across the
    core) are left out of both: what lies over the core there is not the winding. A darker fifth
    clipped at the image's white (:data:`SATURATED`) only bounds the ratio from below: while the
    annulus is not clipped the winding is at least that much brighter than the annulus, so ``lo``
    holds, but ``hi`` cannot be shown to hold (an over-exposed paper winding over an envelope's
    limit measures as low as 1.18). With ``winding_seen`` the angles where the band does not look
    like the winding (:func:`vision.tube.face_seen` of its per-angle median: an occluder as bright
    as the face, or a dark one over the winding alone) are left out of both too. With
    ``one_occluder``, where ``lo`` fails only because one dark occluder lies over the band alone (a
    post, a strap or its shadow beside the core: :func:`winding_occluder`), ``lo`` is checked on the
    angles clear of it (``hi`` still on all).

    A streaky winding (a film's radial specular streaks: at least :data:`STREAKY_MIN_SHARE` of the
    band's angles brighter than :data:`vision.tube.FACE_BAND` above its median, :func:`bright_angles`)
    passes ``hi`` up to :data:`STREAKY_WINDING_MAX`: its highlights may lift the darker fifth past
    ``hi``, and the paper's evenly lit winding never shows them.
    """
    if lo is None and hi is None:
        return None, False
    ri = ratio * outer_radius
    gap = outer_radius - ri
    annulus = _ring_samples(image, pose, ri + gap * np.array([0.4, 0.5, 0.6]), camera)
    winding = _ring_samples(image, pose, outer_radius * np.array([1.15, 1.25, 1.35]), camera)
    per_angle = finite_median_of_three(annulus)  # NaN where no ring is in the image
    seen = np.isfinite(per_angle)
    clear = seen & (per_angle >= COVERED * (median(per_angle[seen]) if seen.any() else np.inf))
    band = median_of_three(winding)  # per angle (NaN outside the image)
    if winding_seen:
        clear &= face_seen(band)
    r, dark_fifth, face = _winding_ratio(annulus[:, clear], winding[:, clear])
    if r is None:
        return "too little of the winding in the image to tell the reel type", False
    clipped = dark_fifth >= SATURATED
    r_lo = r
    if one_occluder and lo is not None and r < lo:
        occluded = winding_occluder(band, clear)
        if occluded is not None:
            r_clear = _winding_ratio(annulus[:, clear & ~occluded], winding[:, clear & ~occluded])[0]
            r_lo = r if r_clear is None else r_clear
    streaky = False
    if hi is not None and hi < r <= STREAKY_WINDING_MAX and not clipped:
        ok = clear & np.isfinite(band)
        streaky = bool(np.mean(bright_angles(band, ok)[ok]) >= STREAKY_MIN_SHARE)
        if streaky:
            hi = STREAKY_WINDING_MAX  # a film's streaks lift its darker fifth
    if (lo is not None and r_lo < lo and not (clipped and face < SATURATED)) or (hi is not None and (r > hi or clipped)):
        bound = "at least " if clipped else ""
        return f"the winding does not look like this reel type's (brightness ratio {bound}{r:.2f})", False
    return None, streaky


def _winding_ratio(annulus: np.ndarray, winding: np.ndarray) -> tuple[float | None, float, float]:
    """The winding's darker fifth over the annulus's median (None: fewer than 90 samples of either in
    the image), that darker fifth and that median (grey levels), from ``annulus`` and ``winding``
    samples (k, n) (NaN outside the image)."""
    if np.isfinite(annulus).sum() < 90 or np.isfinite(winding).sum() < 90:
        return None, np.nan, np.nan
    dark_fifth, face = float(percentile(winding[np.isfinite(winding)], 20)), median(annulus[np.isfinite(annulus)])
    return dark_fifth / max(face, 1.0), dark_fifth, face


STREAKY_MIN_SHARE = 0.1     # of the winding band's angles bright (:func:`bright_angles`): a streaky film. At the
                            # winding check over 13 benchmark sets (4175 candidates) the true envelope cores over
                            # the envelope's ratio limit (1.25-1.50, 45 of them) had 0.24-0.45 of them, every
                            # paper winding (1247 paper views' true cores, 58 paper neighbours taken in envelope
                            # views) at most 0.017 (3 of 180 angles, seed 13's paper view 252)
STREAKY_WINDING_MAX = 1.6   # the ratio a streaky winding may reach: true envelope cores up to 1.50 (seed 17's
                            # view 287), the paper neighbours taken in envelope views from 1.73


def bright_angles(band: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Which angles of the winding band ``band`` (n,) (per-angle brightness, NaN outside the image) are
    brighter than :data:`vision.tube.FACE_BAND` above the median of the angles ``ok`` (n,) bool (to judge;
    all False where none is): a film's specular streaks, which an evenly lit paper winding lacks.

    Returns
    -------
    ndarray (n,) bool
    """
    if not ok.any():
        return np.zeros_like(ok)
    return ok & (np.nan_to_num(band, nan=-np.inf) > (1.0 + FACE_BAND) * median(band[ok]))


MAX_OCCLUDED_WINDING = 1 / 3  # of the band's angles one occluder may cover: a post, a strap or a shadow over
                              # the band alone covers 0.22-0.27 of them (paper 2026/0, 11/252, 14/288, 19/276)


def winding_occluder(band: np.ndarray, clear: np.ndarray) -> np.ndarray | None:
    """Which angles one dark occluder covers on an otherwise evenly lit winding, or None when the band
    is not that.

    ``band`` (n,) is the winding band's per-angle brightness (NaN outside the image) and ``clear``
    (n,) the angles to judge (those whose annulus is not covered). Of the clear angles in the image,
    those darker than :data:`vision.tube.FACE_BAND` below their median are the occluder's: they must
    form one run of neighbouring angles (the angles wrap round) over at most
    :data:`MAX_OCCLUDED_WINDING` of them, and no angle may be brighter than that band above the
    median (an even paper winding). An envelope's film is streaky: bright highlights between dark
    sectors, several of each (at their true poses over 13 benchmark sets, every envelope view the
    winding's ratio refuses has at least 14 of 180 angles that bright, but one with seven dark runs).

    Returns
    -------
    ndarray (n,) bool or None
    """
    ok = clear & np.isfinite(band)
    if not ok.any():
        return None
    mid = median(band[ok])
    dark = ok & (band < (1.0 - FACE_BAND) * mid)
    if bright_angles(band, ok).any() or not dark.any() or dark.sum() > MAX_OCCLUDED_WINDING * ok.sum():
        return None
    d = np.roll(dark, -int(np.argmin(dark)))  # starting at an angle off the occluder
    return dark if int(np.sum(d[1:] & ~d[:-1])) == 1 else None  # the runs' starts


COVERED = 0.6  # an angle whose annulus is below this share of the annulus's median is covered (winding check;
               # for the envelope's annulus check, where the winding just outside is that dark too)
SATURATED = 254.0  # grey level of a mono8 image's clipped white


ANNULUS_BAND = FACE_BAND  # an annulus sample off its median by more than this share is not the face
ANNULUS_MAX_OFF = 0.15    # of the angles in the image (a faint outer border)
ANNULUS_MAX_OFF_STRONG = 0.4  # with two strong borders only a grossly misplaced annulus is refused
                              # (shading and occluders alone reach ~30 % there)
OUTSIDE_RINGS = np.array([1.05, 1.1, 1.15])  # of the outer radius: the winding just outside the core
MIN_UNCOVERED = 0.6  # of the annulus's angles in the image, left when the covered ones are left out (the
                     # median's face level bounds the covered ones below half; seen: up to a third)
COVERED_STRONG = 1.0 - ANNULUS_BAND  # the annulus check's covered level for strong cores, whose winding is the
                                     # brighter (the envelope's may be as dark as its face): darker than the
                                     # face's band (a dark view's post at 0.71 of the face, 12/178)


def covered_angles(annulus: np.ndarray, outside: np.ndarray, level: float, share: float = COVERED) -> np.ndarray:
    """Which angles a dark occluder from outside the core covers: the runs of neighbouring angles
    whose ``annulus`` (n,) is below ``share`` of ``level`` in which, at some angle, the winding
    just ``outside`` (n,) is that dark too (NaN: outside the image). The angles wrap round.

    An occluder crossing the core (a post, a strap) darkens the annulus and, where it comes in, the
    winding beside it; along a run it may lie tangent to the annulus, clear of the winding. A border
    merged with the inner one puts the annulus into the dark hole but its outside on the lit face.

    Returns
    -------
    ndarray (n,) bool
    """
    dark = np.isfinite(annulus) & (np.nan_to_num(annulus, nan=np.inf) < share * level)
    if dark.all():
        return dark & bool(np.any(np.nan_to_num(outside, nan=np.inf) < share * level))
    start = int(np.argmin(dark))  # a clear angle: the runs start after it
    d = np.roll(dark, -start)
    o = np.roll(np.nan_to_num(outside, nan=np.inf) < share * level, -start)
    run = np.cumsum(~d)  # one label per run of dark angles (that of the clear angle before it)
    return np.roll(d & np.isin(run, run[d & o]), start)


def annulus_reason(image: np.ndarray, camera: CameraModel, pose: CirclePose, outer_radius: float,
                   ratio: float, max_off: float = ANNULUS_MAX_OFF, covered: float = COVERED) -> str | None:
    """Why the core's annulus is not all round where ``pose`` (of the OUTER border) puts it, or None.

    The annulus is the cardboard face between the two borders, evenly lit, so its middle (0.35 to
    0.65 of the gap) must be about as bright all round: at most ``max_off`` of the angles in the
    image may be off its median by more than :data:`ANNULUS_BAND` of it. An ellipse
    that follows the outer border on one side and the inner one on the other (the borders merged
    where the annulus is thin) puts part of the "annulus" on the tube's lit inner wall or into the
    dark hole, and fails. The angles a dark occluder from outside covers (:func:`covered_angles`,
    darker than ``covered`` of the median) are left out, as long as :data:`MIN_UNCOVERED` of them remain.
    """
    ri = ratio * outer_radius
    gap = outer_radius - ri
    per_angle = median_of_three(_ring_samples(image, pose, ri + gap * np.array([0.35, 0.5, 0.65]), camera))
    outside = median_of_three(_ring_samples(image, pose, OUTSIDE_RINGS * outer_radius, camera))
    seen = np.isfinite(per_angle)
    if seen.sum() < 45:
        return "too little of the core's annulus in the image"
    mid = median(per_angle[seen])
    clear = seen & ~covered_angles(per_angle, outside, mid, covered)
    if clear.sum() < MIN_UNCOVERED * seen.sum():
        return f"the core's annulus is covered at {1 - clear.sum() / seen.sum():.0%} of the angles"
    off = float(np.mean(np.abs(per_angle[clear] - mid) > ANNULUS_BAND * mid))
    if off > max_off:
        return f"the core's annulus is uneven at {off:.0%} of the angles (a border is off)"
    return None


WALL_SLOPE_MAX = 0.09    # tan of the largest outward angle of a ray past the inner border (about 5 deg)
                         # whose view of the tube wall behind it is grazing, hence dark


def wall_slope(points_ideal: np.ndarray, K: np.ndarray, pose: CirclePose) -> np.ndarray:
    """How steeply the camera ray through each inner-border point heads outwards (away from the axis),
    by ``pose`` (of the core's face): the tan of its angle to the axis in the radial direction (< 0:
    inwards), shape (N,) for ``points_ideal`` (N, 2) ideal px."""
    rays = np.column_stack([points_ideal, np.ones(len(points_ideal))]) @ np.linalg.inv(K).T
    radial = on_plane(points_ideal, K, pose) - pose.center
    radial -= np.outer(radial @ pose.normal, pose.normal)
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    return (rays * radial).sum(axis=1) / (rays @ pose.normal)


def clear_of_wall(points_ideal: np.ndarray, K: np.ndarray, pose: CirclePose,
                  max_slope: float = WALL_SLOPE_MAX) -> np.ndarray:
    """Which inner-border points are clear of the lit tube wall, by ``pose`` (of the core's face).

    Looking into the tube, where the camera ray past the inner border heads outwards (away from
    the axis) it meets the tube wall right behind the border, lit by the ring light the more
    squarely the steeper it heads out: there the border is the face against the wall, a weak step
    of either sign, and the wall's far edge (lit wall against the dark deep inside) is a stronger
    one a little inside it, which a refinement may take for the border. Where the ray heads
    inwards, or outwards at a slope below ``max_slope`` (the wall then seen grazing, dark), the
    border is the face against the dark inside: a clean step.

    Parameters
    ----------
    points_ideal : ndarray (N, 2)
        Inner-border points, ideal px.

    Returns
    -------
    ndarray (N,) bool
    """
    return wall_slope(points_ideal, K, pose) < max_slope
