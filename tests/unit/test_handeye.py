"""Hand-eye solve on synthetic views: accuracy, outlier rejection and the degenerate cases."""

import cv2
import numpy as np
import pinocchio as pin
import pytest

from calibration.board_pose import board_pose_from_corners
from calibration.camera_info import CameraModel
from calibration.chessboard import Pattern
from calibration.handeye import MIN_VIEWS, solve_hand_eye
from calibration.handeye_views import solve_views
from cell.errors import CalibrationError
from motion.pose import look_at, pose_error, se3_from_rt

PATTERN = Pattern(9, 6, 0.020)
CAMERA = CameraModel(2064, 1544, np.array([[3480.0, 0, 1032.0], [0, 3480.0, 772.0], [0, 0, 1]]),
                     np.array([-0.08, 0.12, 0.0005, -0.0003, 0.0]))
TRUE_CAM2FLANGE = se3_from_rt(np.array([0.02, -0.03, 1.55]), np.array([0.062, -0.031, 0.047]))
BOARD2BASE = se3_from_rt(np.array([np.pi, 0.0, 0.0]), np.array([-0.05, 0.55, 0.0]))


def apply(M: pin.SE3, points: np.ndarray) -> np.ndarray:
    """Points (N, 3) mapped by ``M``."""
    return points @ M.rotation.T + M.translation


def board_centre() -> np.ndarray:
    return apply(BOARD2BASE, PATTERN.object_points().mean(axis=0, keepdims=True))[0]


def camera_poses(rng, n, axes=("x", "y", "z"), tilt_deg=(10.0, 20.0)):
    """Camera poses (cam2base) around the board centre, 0.6 m above it, tilted about the given axes."""
    c = board_centre()
    poses = []
    for k in range(n):
        phi = 2 * np.pi * k / n + rng.uniform(-0.2, 0.2)
        tilt = np.deg2rad(rng.uniform(*tilt_deg))
        axis = np.array([np.cos(phi), np.sin(phi), 0.0]) if "y" in axes else np.array([1.0, 0.0, 0.0])
        if axes == ("x",):
            tilt *= 1 if k % 2 else -1
        R = pin.exp3(axis * tilt) if axes != ("z",) else np.eye(3)
        pos = c + R @ np.array([0.0, 0.0, 0.6 * rng.uniform(0.9, 1.1)])
        roll = np.deg2rad(rng.uniform(-20, 20)) if "z" in axes else 0.0
        if axes == ("z",):
            roll = np.deg2rad(-40 + 80 * k / max(1, n - 1))
        poses.append(look_at(pos, c, up=np.array([1.0, 0.0, 0.0]), roll=roll))
    return poses


def synthetic_board_views(seed, n=18, noise_px=0.2, axes=("x", "y", "z"), tilt_deg=(10.0, 20.0)):
    """Names, flange2base and board views (noisy projected corners through solvePnP)."""
    rng = np.random.default_rng(seed)
    flanges, views = [], []
    for cam2base in camera_poses(rng, n, axes, tilt_deg):
        target2cam = cam2base.inverse() * BOARD2BASE
        px = CAMERA.project(apply(target2cam, PATTERN.object_points()))
        px += rng.normal(0.0, noise_px, px.shape)
        views.append(board_pose_from_corners(px, PATTERN, CAMERA))
        flanges.append(cam2base * TRUE_CAM2FLANGE.inverse())
    return [f"view{i:02d}" for i in range(n)], flanges, views


def synthetic_views(seed, **kwargs):
    """Names, flange2base and target2cam."""
    names, flanges, views = synthetic_board_views(seed, **kwargs)
    return names, flanges, [v.target2cam for v in views]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_recovers_cam2flange(seed):
    names, F, T = synthetic_views(seed)
    result = solve_hand_eye(names, F, T)
    dt, dr = pose_error(result.cam2flange, TRUE_CAM2FLANGE)
    assert dt < 1.0e-3 and np.rad2deg(dr) < 0.1  # closed form alone, 0.2 px corner noise
    assert result.method == "park" and result.rejected == []
    q = result.to_dict()
    assert q["views_used"] == len(names)
    assert q["target2base_scatter"]["translation_mm"] < 1.0
    assert q["methods_disagreement"]["rotation_deg"] < 0.05
    dt_b, _ = pose_error(result.target2base, BOARD2BASE)
    assert dt_b < 1e-3


def test_method_is_really_passed():
    names, F, T = synthetic_views(4, noise_px=0.3)
    park = solve_hand_eye(names, F, T, method="park")
    tsai = solve_hand_eye(names, F, T, method="tsai")
    assert tsai.method == "tsai"
    assert not np.allclose(park.cam2flange.translation, tsai.cam2flange.translation, atol=1e-9)


def test_outlier_view_rejected():
    names, F, T = synthetic_views(5)
    F[7] = F[7] * se3_from_rt(np.array([0.0, 0.05, 0.0]), np.zeros(3))  # 2.9 deg wrong flange reading
    F[11] = F[11] * se3_from_rt(np.zeros(3), np.array([0.0, 0.0, 0.015]))  # 15 mm wrong
    result = solve_hand_eye(names, F, T)
    assert sorted(r.view for r in result.rejected) == ["view07", "view11"]
    dt, dr = pose_error(result.cam2flange, TRUE_CAM2FLANGE)
    assert dt < 1.0e-3 and np.rad2deg(dr) < 0.1


def test_noisy_robot_poses_solve_with_warnings_that_name_the_figures():
    """Robot readings off by 0.5 deg / 5 mm: noisy, not wrong data; solved, each doubt named."""
    names, F, T = synthetic_views(14)
    rng = np.random.default_rng(14)
    F = [P * se3_from_rt(rng.normal(0.0, np.deg2rad(0.5), 3), rng.normal(0.0, 0.005, 3)) for P in F]
    result = solve_hand_eye(names, F, T)
    assert len(result.views_used) == len(names)
    assert len(result.warnings) == 2
    assert "match the robot motions only to" in result.warnings[0]
    assert "one board pose only to target2base scatter" in result.warnings[1]
    assert result.to_dict()["warnings"] == result.warnings


def test_too_few_views():
    names, F, T = synthetic_views(6, n=MIN_VIEWS - 1)
    with pytest.raises(CalibrationError, match="at least"):
        solve_hand_eye(names, F, T)


def test_inconsistent_counts():
    names, F, T = synthetic_views(6)
    with pytest.raises(CalibrationError, match="inconsistent"):
        solve_hand_eye(names, F[:-1], T)


def test_pure_translation_is_degenerate():
    rng = np.random.default_rng(9)
    names, F, T = synthetic_views(7)
    F0 = F[0]
    cams = [F0 * TRUE_CAM2FLANGE * se3_from_rt(np.zeros(3), rng.uniform(-0.05, 0.05, 3)) for _ in names]
    F = [C * TRUE_CAM2FLANGE.inverse() for C in cams]
    T = [C.inverse() * BOARD2BASE for C in cams]
    with pytest.raises(CalibrationError, match="pure translation"):
        solve_hand_eye(names, F, T)


@pytest.mark.parametrize("axes", [("x",), ("z",)])
def test_one_axis_is_degenerate(axes):
    names, F, T = synthetic_views(8, axes=axes)
    with pytest.raises(CalibrationError, match="one axis"):
        solve_hand_eye(names, F, T)


def test_inverted_poses_named():
    names, F, T = synthetic_views(10)
    with pytest.raises(CalibrationError, match="inverted"):
        solve_hand_eye(names, [P.inverse() for P in F], T)


def test_shuffled_images_refused():
    names, F, T = synthetic_views(11)
    rng = np.random.default_rng(11)
    T = [T[i] for i in rng.permutation(len(T))]
    with pytest.raises(CalibrationError, match="do not match"):
        solve_hand_eye(names, F, T)


@pytest.mark.parametrize("factor", [1.25, 1.06, 0.9])
def test_wrong_square_size_warns_with_the_implied_size_and_keeps_the_rotation(factor):
    names, F, T = synthetic_views(12)
    T = [pin.SE3(P.rotation, P.translation / factor) for P in T]  # board printed `factor` larger than told
    result = solve_hand_eye(names, F, T, square=0.020)
    assert len(result.warnings) == 1 and f"squares of {20 * factor:.1f} mm, not 20.0 mm" in result.warnings[0]
    assert result.quality()["warnings"] == result.warnings
    assert len(result.views_used) == len(names)  # the scale is allowed for: no view taken for an outlier
    _, dr = pose_error(result.cam2flange, TRUE_CAM2FLANGE)
    assert np.rad2deg(dr) < 0.1


def test_right_square_size_gives_no_warning():
    names, F, T = synthetic_views(12)
    assert solve_hand_eye(names, F, T, square=0.020).warnings == []


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_views_pipeline_reports_pixel_residuals(seed):
    names, F, views = synthetic_board_views(seed, noise_px=0.15)
    result = solve_views(names, F, views, [None] * len(views), PATTERN, CAMERA)
    dt, dr = pose_error(result.cam2flange, TRUE_CAM2FLANGE)
    assert dt < 1.0e-3 and np.rad2deg(dr) < 0.1
    q = result.to_dict()
    assert q["method"] == "park"
    # the corners' own noise is the floor; a wrong cam2flange would add its projection error on top
    assert 0.15 * np.sqrt(2) * 0.9 < q["reprojection_rms_px"] < 1.0
    assert set(q["view_residuals"][names[0]]) == {"rotation_deg", "translation_mm", "reprojection_px"}


def test_views_without_board_are_named():
    names, F, views = synthetic_board_views(13)
    reasons = [None] * len(views)
    for i in (3, 9):
        views[i], reasons[i] = None, "no 9x6 chessboard found"
    result = solve_views(names, F, views, reasons, PATTERN, CAMERA)
    assert [r.view for r in result.rejected] == ["view03", "view09"]
    assert len(result.views_used) == len(names) - 2
    few = [v if i < MIN_VIEWS - 1 else None for i, v in enumerate(views)]
    why = [None if v is not None else "no 9x6 chessboard found" for v in few]
    with pytest.raises(CalibrationError, match="without the board"):
        solve_views(names, F, few, why, PATTERN, CAMERA)


def test_generated_poses_cover_two_axes_and_keep_the_board_in_view():
    from calibration.poses import board_in_view, generate_poses
    from motion.kinematics import Kinematics

    kin = Kinematics.nominal("UR5e")
    q0 = np.array([0.3, -1.9, 1.6, -1.3, -1.57, 0.2])
    cam0 = kin.flange2base(q0) * TRUE_CAM2FLANGE
    centre = PATTERN.object_points().mean(axis=0)
    target2cam = se3_from_rt(np.deg2rad([8.0, -6.0, 3.0]), np.array([0.0, 0.0, 0.55])) * \
        pin.SE3(np.eye(3), -centre)
    board2base = cam0 * target2cam
    planning = TRUE_CAM2FLANGE * se3_from_rt(np.deg2rad([0.5, -0.3, 0.2]), np.array([0.004, -0.003, 0.002]))
    qs = generate_poses(kin, q0, target2cam, planning, PATTERN, CAMERA, n=20, seed=1)
    assert len(qs) == 20
    rotvecs, angles = [], []
    for q in qs:
        assert kin.within_limits(q) and np.max(np.abs(q - q0)) <= 1.2
        cam2base = kin.flange2base(q) * TRUE_CAM2FLANGE  # where the camera truly is
        assert board_in_view(cam2base.inverse() * board2base, PATTERN, CAMERA, margin=0.0)
        R = cam0.rotation.T @ cam2base.rotation
        rotvecs.append(pin.log3(R))
    rotvecs = np.array(rotvecs)
    pair = [np.rad2deg(pose_error(pin.SE3(pin.exp3(a), np.zeros(3)), pin.SE3(pin.exp3(b), np.zeros(3)))[1])
            for a in rotvecs for b in rotvecs]
    assert 20.0 <= max(pair) <= 60.0  # spread of the viewing directions (with the roll)
    spread = np.linalg.svd(rotvecs - rotvecs.mean(axis=0), compute_uv=False)
    assert spread[1] > 0.3 * spread[0]  # at least two axes


def test_unreachable_board_view_is_reported():
    from calibration.poses import generate_poses
    from motion.kinematics import Kinematics

    kin = Kinematics.nominal("UR5e")
    q0 = np.array([0.3, -1.9, 1.6, -1.3, -1.57, 0.2])
    far = se3_from_rt(np.zeros(3), np.array([0.0, 0.0, 2.5]))  # a board 2.5 m away: orbiting it leaves the reach
    with pytest.raises(CalibrationError, match="reachable"):
        generate_poses(kin, q0, far, TRUE_CAM2FLANGE, PATTERN, CAMERA, n=20, seed=1)
