"""Pose converters, camera_info round trip and config validation: the shared contracts."""

import cv2
import numpy as np
import pinocchio as pin
import pytest

from calibration.camera_info import CameraModel, load_camera_info, save_camera_info
from cell.config import parse_config
from cell.errors import ConfigError
from motion.pose import frame_with_z, pose_error, se3_from_ur, ur_from_se3


def test_ur_pose_vector_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(100):
        axis = rng.normal(size=3)
        angle = rng.uniform(0.0, np.pi - 1e-3)
        M = pin.SE3(pin.exp3(axis / np.linalg.norm(axis) * angle), rng.uniform(-1, 1, 3))
        back = se3_from_ur(ur_from_se3(M))
        dt, dr = pose_error(M, back)
        assert dt < 1e-12 and dr < 1e-7
    v = [0.1, -0.2, 0.3, *rng.normal(size=3)]
    np.testing.assert_allclose(se3_from_ur(v).translation, v[:3])


def test_frame_with_z_is_orthonormal_and_keeps_axis():
    z = np.array([0.3, -0.2, 0.9])
    M = frame_with_z(z, [1, 2, 3])
    np.testing.assert_allclose(M.rotation.T @ M.rotation, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(M.rotation[:, 2], z / np.linalg.norm(z), atol=1e-12)
    assert np.linalg.det(M.rotation) == pytest.approx(1.0)


def test_camera_info_round_trip(tmp_path):
    K = np.array([[2400.0, 0, 1032.0], [0, 2400.0, 772.0], [0, 0, 1]])
    model = CameraModel(2064, 1544, K, np.array([-0.1, 0.05, 0.001, -0.001, 0.0]))
    save_camera_info(model, tmp_path / "cam.yaml")
    back = load_camera_info(tmp_path / "cam.yaml")
    np.testing.assert_allclose(back.K, K)
    np.testing.assert_allclose(back.dist, model.dist)
    assert (back.width, back.height) == (2064, 1544)


def test_rational_polynomial_camera_info_keeps_all_eight_coefficients(tmp_path):
    K = np.array([[2400.0, 0, 1032.0], [0, 2400.0, 772.0], [0, 0, 1]])
    dist = np.array([0.3, -0.1, 0.001, -0.001, 0.02, 0.6, -0.05, 0.04])
    save_camera_info(CameraModel(2064, 1544, K, dist), tmp_path / "cam.yaml")
    assert "rational_polynomial" in (tmp_path / "cam.yaml").read_text()
    back = load_camera_info(tmp_path / "cam.yaml")
    np.testing.assert_allclose(back.dist, dist)
    pts = np.array([[0.2, 0.15, 0.5]])
    plumb = CameraModel(2064, 1544, K, dist[:5])
    assert np.linalg.norm(back.project(pts) - plumb.project(pts)) > 1.0  # k4..k6 are used, not dropped


def test_plumb_bob_with_eight_coefficients_is_refused_by_name(tmp_path):
    p = tmp_path / "cam.yaml"
    p.write_text("image_width: 10\nimage_height: 10\ncamera_matrix: {rows: 3, cols: 3, data: [5, 0, 5, 0, 5, 5, 0, 0, 1]}\n"
                 "distortion_model: plumb_bob\ndistortion_coefficients: {rows: 1, cols: 8, data: [0, 0, 0, 0, 0, 0, 0, 0]}\n")
    with pytest.raises(ConfigError, match="5 numbers for plumb_bob, got 8"):
        load_camera_info(p)


def test_undistort_inverts_project():
    K = np.array([[2400.0, 0, 1032.0], [0, 2400.0, 772.0], [0, 0, 1]])
    model = CameraModel(2064, 1544, K, np.array([-0.2, 0.1, 0.001, -0.001, 0.0]))
    pts = np.array([[0.1, 0.05, 0.5], [-0.12, 0.08, 0.45]])
    ideal = (K @ (pts / pts[:, 2:]).T).T[:, :2]
    np.testing.assert_allclose(model.undistort_pixels(model.project(pts)), ideal, atol=1e-6)


@pytest.mark.parametrize("dist", [[-0.2, 0.1, 0.001, -0.001, 0.02], [-0.2, 0.1, 0.001, -0.001, 0.02, 0.05, -0.03, 0.01]])
def test_project_is_opencvs_projection_to_the_last_bit(dist):
    K = np.array([[2400.0, 0, 1032.0], [0, 2410.0, 772.0], [0, 0, 1]])
    model = CameraModel(2064, 1544, K, np.array(dist))
    rng = np.random.default_rng(5)
    pts = np.column_stack([rng.uniform(-0.4, 0.4, 5000), rng.uniform(-0.3, 0.3, 5000), rng.uniform(0.2, 1.5, 5000)])
    pts[:3, 2] = [0.0, -0.5, 1e-9]  # depth 0 (taken as 1 by OpenCV), behind the camera, nearly 0
    ref, _ = cv2.projectPoints(pts.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, model.dist)
    np.testing.assert_array_equal(model.project(pts), ref.reshape(-1, 2))


@pytest.mark.parametrize("text, field", [
    ("image_width: 10\nimage_height: 10\n", "camera_matrix"),
    ("image_width: -1\n", "image_width"),
    ("[1, 2", "YAML"),
])
def test_camera_info_errors_name_the_problem(tmp_path, text, field):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=field):
        load_camera_info(p)


def test_config_rejects_unknown_and_missing_fields():
    with pytest.raises(ConfigError, match="arm.speed"):
        parse_config({"arm": {"speed": 3}})
    with pytest.raises(ConfigError, match="arm.host is required"):
        parse_config({"arm": {"driver": "ur"}})
    assert parse_config({}).arm.driver == "sim"


def test_look_at_points_the_optical_axis_at_the_target_with_image_up_along_up():
    from motion.pose import look_at

    rng = np.random.default_rng(3)
    for _ in range(20):
        position, target = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3) + np.array([0, 0, 3.0])
        cam2base = look_at(position, target)
        z = cam2base.rotation[:, 2]
        assert np.allclose(z, (target - position) / np.linalg.norm(target - position))
        # image y points down: its component along world up is negative, and x is horizontal
        assert cam2base.rotation[:, 1] @ np.array([0, 0, 1.0]) < 0
        assert abs(cam2base.rotation[:, 0] @ np.array([0, 0, 1.0])) < 1e-12
        assert np.allclose(cam2base.translation, position)


def test_yaml_reader_names_the_file_and_the_problem(tmp_path):
    from cell.yaml_io import read_yaml, write_yaml_atomic

    with pytest.raises(ConfigError, match=r"missing\.yaml: cannot read recipe file"):
        read_yaml(tmp_path / "missing.yaml", "recipe file")
    (tmp_path / "bad.yaml").write_text("a: [1, 2\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: not valid YAML"):
        read_yaml(tmp_path / "bad.yaml", "config")
    (tmp_path / "binary.yaml").write_bytes(b"\xff\xfe\x00\x80")
    with pytest.raises(ConfigError, match=r"binary\.yaml: config is not a text file"):
        read_yaml(tmp_path / "binary.yaml", "config")
    write_yaml_atomic({"a": [1, 2]}, tmp_path / "out.yaml")
    assert read_yaml(tmp_path / "out.yaml", "config") == {"a": [1, 2]}
    assert [p.name for p in tmp_path.iterdir() if p.suffix == ".tmp"] == []
