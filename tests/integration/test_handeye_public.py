"""Hand-eye on real public data: ViSP's eye-in-hand sample (Franka Panda + RealSense, 9x6 chessboard).

The reference is ViSP's own published result for this dataset (``visp-compute-eye-in-hand-calibration``
output printed in the ViSP eye-in-hand tutorial), i.e. another tool's solve, not a physical ground
truth; see ``tests/data/handeye-visp-panda/README.md``. Target of issue 6: agreement within 1 mm and
0.1 degrees.
"""

import json
from pathlib import Path

import cv2
import numpy as np
import pinocchio as pin
import pytest

from calibration.board_pose import board_pose
from calibration.camera_info import load_camera_info
from calibration.chessboard import parse_pattern
from calibration.dataset import load_image, read_dataset
from calibration.handeye_file import load_hand_eye
from cell.cli import main
from motion.pose import pose_error

pytestmark = pytest.mark.integration

DATASET = Path(__file__).resolve().parents[1] / "data" / "handeye-visp-panda"
PATTERN, SQUARE_MM = "9x6", 23.6

# ViSP tutorial-calibration-extrinsic-eye-in-hand, "Estimated eMc transformation", pose vector
# [tx ty tz tux tuy tuz] in m and rad (theta-u is a rotation vector): cam2flange.
VISP_CAM2FLANGE = pin.SE3(pin.exp3(np.array([0.001783530191, 0.009173747947, 1.581782359])),
                          np.array([0.05771519632, -0.03392488515, -0.04227690244]))
TOLERANCE_M = 1e-3
TOLERANCE_RAD = np.deg2rad(0.1)

def detected_views():
    """(names, flange2base, target2cam) of the dataset views whose board pose is clearly found."""
    camera = load_camera_info(DATASET / "camera.yaml")
    pattern = parse_pattern(PATTERN, SQUARE_MM)
    names, flange2base, target2cam = [], [], []
    for view in read_dataset(DATASET):
        found, reason = board_pose(load_image(DATASET, view), pattern, camera)
        assert found is not None, f"{view.image}: {reason}"
        names.append(view.image)
        flange2base.append(view.flange2base)
        target2cam.append(found.target2cam)
    return names, flange2base, target2cam


def assert_agrees(cam2flange: pin.SE3) -> None:
    dt, dr = pose_error(cam2flange, VISP_CAM2FLANGE)
    assert dt < TOLERANCE_M and dr < TOLERANCE_RAD, f"{dt * 1e3:.3f} mm, {np.rad2deg(dr):.4f} deg from ViSP"


def test_our_board_poses_with_opencv_park_reproduce_the_visp_solver_result():
    """Data, conventions and board detection: our corners and ``target2cam`` give ViSP's eMc via OpenCV Park.

    Fails if the poses needed inverting, the corner order flipped between views, or the square size or
    intrinsics were converted wrongly.
    """
    names, flange2base, target2cam = detected_views()
    assert len(names) == 8
    R, t = cv2.calibrateHandEye(
        R_gripper2base=[F.rotation for F in flange2base], t_gripper2base=[F.translation for F in flange2base],
        R_target2cam=[T.rotation for T in target2cam], t_target2cam=[T.translation for T in target2cam],
        method=cv2.CALIB_HAND_EYE_PARK)
    assert_agrees(pin.SE3(R, t.reshape(3)))


def test_offline_solve_agrees_with_the_published_result_and_warns_of_the_board_scale(tmp_path, capsys):
    """``reelpick calibrate hand-eye --dataset`` at the published 23.6 mm: ViSP's eMc within 1 mm / 0.1 deg.

    The robot motions and the camera motions disagree in scale by 14 % (ViSP itself reports a 5.4 mm /
    0.46 deg residual on these views, see docs/handeye-public-data.md): the solve says so in one warning
    line naming the implied square size, in the JSON and in the file, and still solves.
    """
    out = tmp_path / "handeye.yaml"
    status = main(["calibrate", "hand-eye", "--dataset", str(DATASET), "--camera", str(DATASET / "camera.yaml"),
                   "--pattern", PATTERN, "--square-mm", str(SQUARE_MM), "--output", str(out), "--json"])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    doc = json.loads(captured.out)
    assert doc["method"] == "park" and doc["views_used"] == 8 and doc["views_rejected"] == []
    assert_agrees(pin.SE3(pin.exp3(np.array(doc["cam2flange"]["rotation_vector"])),
                          np.array(doc["cam2flange"]["translation_m"])))
    assert len(doc["warnings"]) == 1 and "squares of 27.0 mm, not 23.6 mm" in doc["warnings"][0]
    assert captured.err.strip().splitlines() == [f"reelpick calibrate: warning: {doc['warnings'][0]}"]
    assert load_hand_eye(out) is not None and "27.0 mm" in out.read_text()


def test_with_the_implied_board_size_the_rotation_agrees_with_visp(tmp_path, capsys):
    """The rotation does not depend on the board's scale: at the implied 27.0 mm it matches ViSP's within 0.1 deg."""
    out = tmp_path / "handeye.yaml"
    status = main(["calibrate", "hand-eye", "--dataset", str(DATASET), "--camera", str(DATASET / "camera.yaml"),
                   "--pattern", PATTERN, "--square-mm", "27.0", "--output", str(out), "--json"])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    doc = json.loads(captured.out)
    assert doc["method"] == "park" and doc["views_used"] == 8 and doc["views_rejected"] == []
    R = pin.exp3(np.array(doc["cam2flange"]["rotation_vector"]))
    dr = np.rad2deg(np.arccos(np.clip((np.trace(R.T @ VISP_CAM2FLANGE.rotation) - 1) / 2, -1, 1)))
    assert dr < 0.1
    assert out.exists()
