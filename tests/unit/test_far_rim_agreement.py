"""Two accepted poses of one core: the far rim one of them found refuses the other's axis, not a close one."""

import numpy as np

from fakes.camera import true_camera_model
from motion.pose import frame_with_z
from vision.circle_pose import CirclePose, PoseSpread, circle_distances, ring_points
from vision.detect import FAR_RIM_MISS_PX, _agree_with_far_rims
from vision.ellipse import Ellipse
from vision.gating import Accepted
from vision.recipes import builtin_recipe

ENVELOPE = builtin_recipe("envelope")
MODEL = true_camera_model()
INNER_R = ENVELOPE.radius_ratio * ENVELOPE.core_outer_diameter / 2.0
CENTRE = np.array([-0.045, -0.008, 0.65])
AXIS = np.array([0.14, -0.07, 1.0]) / np.linalg.norm([0.14, -0.07, 1.0])


def _tilted(deg: float) -> np.ndarray:
    side = np.cross(AXIS, [1.0, 0.0, 0.0])
    n = AXIS + np.tan(np.deg2rad(deg)) * side / np.linalg.norm(side)
    return n / np.linalg.norm(n)


def _far_rim(axis: np.ndarray) -> np.ndarray:
    """The far rim's image, ideal px (the visible side does not matter to the check)."""
    pts = ring_points(CirclePose(CENTRE + ENVELOPE.thickness * axis, axis), np.array([INNER_R]), 120)
    uv = pts @ MODEL.K.T
    return uv[:, :2] / uv[:, 2:]


def _accepted(axis: np.ndarray, rim: np.ndarray | None, centre: np.ndarray = CENTRE) -> Accepted:
    return Accepted("hough", "outer", Ellipse((800.0, 720.0), (450.0, 440.0), 0.0), frame_with_z(axis, centre),
                    PoseSpread(1e-3, 1e-4, 1e-3), rim)


def test_circle_distances_are_zero_on_the_circle_and_the_offset_off_it():
    rim = _far_rim(AXIS)
    pose = CirclePose(CENTRE, AXIS)
    assert np.abs(circle_distances(rim, MODEL.K, pose, INNER_R, ENVELOPE.thickness)).max() < 1e-6
    f = MODEL.K[0, 0]
    bigger = circle_distances(rim, MODEL.K, pose, INNER_R * 1.01, ENVELOPE.thickness)  # ~0.01 r f / z px inside
    expected = 0.01 * INNER_R * f / (CENTRE[2] + ENVELOPE.thickness)
    assert np.allclose(np.abs(bigger), expected, rtol=0.3)


def test_a_pose_2_deg_off_the_far_rim_its_partner_found_is_refused():
    # benchmark set 17, view 101: the unpinned candidate 2.3 deg off, 16.1 px RMS from the pinned one's far rim
    pinned = _accepted(AXIS, _far_rim(AXIS))
    off = _accepted(_tilted(2.3), None, CENTRE + [0.0, 0.0, 0.002])
    assert _agree_with_far_rims([off, pinned], MODEL, ENVELOPE) == [pinned]


def test_a_pose_close_to_the_far_rim_stays_and_another_core_is_not_judged_by_it():
    pinned = _accepted(AXIS, _far_rim(AXIS))
    close = _accepted(_tilted(0.3), None)  # the accurate poses reach 5.8 px: 0.7 deg off
    neighbour = _accepted(_tilted(3.0), None, CENTRE + [0.12, 0.0, 0.0])  # another pile's core: its own rim
    assert _agree_with_far_rims([close, pinned, neighbour], MODEL, ENVELOPE) == [close, pinned, neighbour]
    rms = np.sqrt(np.mean(circle_distances(pinned.far_rim, MODEL.K, CirclePose(CENTRE, _tilted(0.3)), INNER_R,
                                           ENVELOPE.thickness) ** 2))
    assert rms < FAR_RIM_MISS_PX / 2
