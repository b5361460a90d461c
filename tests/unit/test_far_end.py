"""The tube's far end tells an axis a few degrees off, and its rim's points are found from one."""

import cv2
import numpy as np

from vision.circle_pose import CirclePose, ring_points
from vision.far_end import (POINTS, _rim_normals, _rims, border_by_far_rim, far_end_check, far_end_reason,
                            far_rim_points, front_gaps_px, near_shares, tilted)

from test_vision_methods import MODEL, _view

RI, T = 0.0385, 0.1


def _tube_view(truth, rng, ri=RI, thickness=T, levels=(100, 60, 5)):
    """A core face with its hole (radius ``ri``): the lit tube wall inside, dark beyond the tube's far end
    (``thickness`` deep); ``levels`` the face's, the wall's and beyond the far end's grey levels."""
    pose = CirclePose(truth.translation, truth.rotation[:, 2])
    face, wall, beyond = levels
    img = np.full((MODEL.height, MODEL.width), face, np.uint8)
    front = np.zeros_like(img)
    far = np.zeros_like(img)
    cv2.fillPoly(front, [np.round(MODEL.project(ring_points(pose, np.array([ri]), 360))).astype(np.int32)], 255)
    far_pose = CirclePose(pose.center + thickness * pose.normal, pose.normal)
    cv2.fillPoly(far, [np.round(MODEL.project(ring_points(far_pose, np.array([ri]), 360))).astype(np.int32)], 255)
    img[front > 0] = wall                    # the lit wall seen through the hole
    img[(front > 0) & (far > 0)] = beyond    # beyond the far end
    img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), 1.0) + rng.normal(0, 2.0, img.shape).astype(np.float32)
    return pose, img


def test_the_far_end_is_where_the_true_axis_puts_it():
    pose, img = _tube_view(_view(0.6, 20.0, 0.5), np.random.default_rng(5))
    assert near_shares(img, MODEL, [pose], RI, T)[0] > 0.8
    assert far_end_reason(img, MODEL, pose, RI, T) is None


def test_an_axis_three_degrees_off_is_refused():
    pose, img = _tube_view(_view(0.6, 20.0, 0.5), np.random.default_rng(6))
    off = tilted(pose, np.deg2rad(3.0), 1.0)
    assert near_shares(img, MODEL, [off], RI, T)[0] < 0.3
    assert "far end" in far_end_reason(img, MODEL, off, RI, T)


def test_a_tilt_keeps_the_centre_and_turns_the_normal():
    pose = CirclePose(np.array([0.01, 0.0, 0.5]), np.array([0.0, 0.0, 1.0]))
    t = tilted(pose, np.deg2rad(2.0), 0.3)
    assert np.allclose(t.center, pose.center)
    assert np.isclose(np.degrees(np.arccos(t.normal @ pose.normal)), 2.0)


def test_a_pose_from_weaker_evidence_needs_the_far_end_to_confirm_it():
    """With ``min_share`` the far end must show where the pose puts it, not merely not contradict it."""
    truth = _view(0.6, 20.0, 0.5)
    pose, img = _tube_view(truth, np.random.default_rng(7))
    assert far_end_reason(img, MODEL, pose, RI, T, min_share=0.3) is None  # the right axis is confirmed
    off = tilted(pose, np.deg2rad(1.5), 2.0)  # too close for the veto's 2-5 deg tilts to beat clearly
    share = near_shares(img, MODEL, [off], RI, T)[0]
    assert share < 0.3
    assert "confirms the pose on" in far_end_reason(img, MODEL, off, RI, T, min_share=0.3)
    assert far_end_check(img, MODEL, off, RI, T, min_share=0.3)[1] == share  # the reason and that share
    # confirmed on a lower share, the axis is still refused: the far end is where a tilted one puts it
    assert "deg off puts it" in far_end_check(img, MODEL, off, RI, T, min_share=share / 2)[0]
    blank = np.full_like(img, 100.0)  # no tube inside: nothing to confirm with
    assert far_end_reason(blank, MODEL, pose, RI, T, min_share=0.3) is not None


def test_the_far_rim_is_found_from_an_axis_two_degrees_off():
    pose, img = _tube_view(_view(0.6, 20.0, 0.5), np.random.default_rng(8))
    pts = far_rim_points(img, MODEL, tilted(pose, np.deg2rad(2.0), 1.0), RI, T)
    assert pts is not None and len(pts) >= 40
    far = CirclePose(pose.center + T * pose.normal, pose.normal)
    rim = MODEL.project(ring_points(far, np.array([RI]), 7200))
    gap = np.min(np.linalg.norm(pts[:, None, :] - rim[None], axis=2), axis=1)
    assert np.median(gap) < 0.5 and gap.max() < 2.0  # on the true rim (its blurred step)


def test_clear_of_the_front_border_the_far_rim_is_found_to_the_ends_of_its_arc():
    # nearly frontal, a bright face: the far rim's visible arc ends under the front inner border, whose step
    # (face over wall) is stronger than the far rim's (wall over the dark beyond it)
    pose, img = _tube_view(_view(0.6, 6.0, 0.5), np.random.default_rng(11), levels=(220, 40, 10))
    far = CirclePose(pose.center + T * pose.normal, pose.normal)
    rim = MODEL.project(ring_points(far, np.array([RI]), 7200))
    start = tilted(pose, np.deg2rad(1.5), 1.0)

    def gaps(pts):
        return np.min(np.linalg.norm(pts[:, None, :] - rim[None], axis=2), axis=1)

    clear = far_rim_points(img, MODEL, start, RI, T, clear_of_front=True)
    assert clear is not None and len(clear) >= 40 and gaps(clear).max() < 1.0
    whole = far_rim_points(img, MODEL, start, RI, T)
    assert whole is not None and gaps(whole).max() > 1.5  # the arc's ends on the front border's step


def test_no_far_rim_where_the_far_end_does_not_show():
    pose, img = _tube_view(_view(0.6, 20.0, 0.5), np.random.default_rng(9))
    rng = np.random.default_rng(10)
    flat = np.full_like(img, 60.0) + rng.normal(0, 2.0, img.shape).astype(np.float32)  # lit wall, no far end
    assert far_rim_points(flat, MODEL, pose, RI, T) is None


def test_the_far_rim_tells_which_border_an_ellipse_is():
    """The same ellipse read as the outer border or as the inner one (the face ``ratio`` as far): the tube's
    fixed length puts the two readings' far rims some 12-15 px apart (a tag core at 0.8 m), and only the
    right one puts it on the image's step."""
    ratio, ri, t = 0.158 / 0.166, 0.079, 0.03
    for tilt, seed in ((10.0, 8), (30.0, 9)):
        pose, img = _tube_view(_view(0.8, tilt, 0.5), np.random.default_rng(seed), ri, t)
        # the tube's front circle found: read as the outer border its pose is 1 / ratio as far
        assert border_by_far_rim(img, MODEL, CirclePose(pose.center / ratio, pose.normal), ri, t, ratio) == "inner"
        # the outer border of a core whose inner border is the tube's front circle: the pose itself
        assert border_by_far_rim(img, MODEL, pose, ri, t, ratio) == "outer"
    blank = np.full_like(img, 100.0)  # no far end in view: it does not tell
    assert border_by_far_rim(blank, MODEL, pose, ri, t, ratio) is None


def test_the_far_rim_does_not_tell_the_borders_of_a_long_tube_apart():
    """A paper core's tube (100 mm, inner radius 38.5 mm) puts the two readings' far rims a few px apart
    at 0.6 m: both on the step, so the far rim does not tell (it leaves the border to the edges)."""
    pose, img = _tube_view(_view(0.6, 20.0, 0.5), np.random.default_rng(10))
    assert border_by_far_rim(img, MODEL, pose, RI, T, 0.077 / 0.085) is None


def test_shares_with_a_floor_are_the_plain_shares_at_or_above_it():
    """Sampled in stages with a floor, the shares at or above it are the plain ones to the last bit, and
    the others None: what the far-end check's tilted sweep takes from them is unchanged."""
    pose, img = _tube_view(_view(0.6, 20.0, 0.5), np.random.default_rng(6))
    off = tilted(pose, np.deg2rad(3.0), 1.0)
    poses = [pose, off] + [tilted(off, np.deg2rad(t), a) for t in (2.0, 3.0, 4.0) for a in np.arange(16) * np.pi / 8]
    plain = near_shares(img, MODEL, poses, RI, T)
    floored = near_shares(img, MODEL, poses, RI, T, 0.6)
    assert any(s >= 0.6 for s in plain) and any(s < 0.6 for s in plain)  # both kinds in the test
    assert floored == [s if s >= 0.6 else None for s in plain]


def test_the_search_s_first_pose_looked_at_alone_is_as_looked_at_with_its_tilts():
    """``far_rim_points`` looks at its untilted pose's rim alone (directions, visibility, windows, gaps to the
    front border) and takes only the points of the tilted ones: the same values, to the last bit, as when
    every pose's are made at once."""
    rng = np.random.default_rng(12)
    partly = 0
    for _ in range(20):
        pose = tilted(CirclePose(np.array([*rng.uniform(-0.1, 0.1, 2), rng.uniform(0.4, 0.9)]),
                                 np.array([0.0, 0.0, 1.0])), np.deg2rad(rng.uniform(2.0, 40.0)), rng.uniform(0, 6.3))
        poses = [pose] + [tilted(pose, np.deg2rad(0.2), a) for a in (0.0, np.pi / 2)]
        every = _rim_normals(MODEL, poses, RI, T, 8.0, (MODEL.height, MODEL.width))
        first = _rim_normals(MODEL, poses, RI, T, 8.0, (MODEL.height, MODEL.width), 1)
        assert np.array_equal(every[0], first[0]) and np.array_equal(every[4], first[4])  # every pose's points
        for e, f in zip(every[1:4], first[1:4]):
            assert len(f) == 1 and np.array_equal(e[:1], f)
        partly += every[2][0].any() and not every[2][0].all()
        gaps = front_gaps_px(MODEL, pose, first[4][0, :POINTS], first[0][0], RI)
        rim = _rims([pose], RI, T)[0, :POINTS]  # the pose's rim made and projected on its own
        assert np.array_equal(gaps, front_gaps_px(MODEL, pose, rim, MODEL.project(rim), RI))
    assert partly >= 10  # most of the poses show part of their far rim
