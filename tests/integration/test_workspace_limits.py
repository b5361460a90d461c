"""The cell's workspace limits on the simulated cell: the pick cycle and the hand-eye routine keep to them."""

import numpy as np
import pytest

from calibration.board_pose import board_pose
from calibration.chessboard import Pattern
from calibration.poses import generate_poses
from cell.errors import CalibrationError
from cell.pick_cycle import PickCycle
from fakes.camera import NOMINAL_CAM2FLANGE
from fakes.cell import open_sim_cell, sim_config
from motion.joint_path import joint_move_samples
from motion.workspace import Workspace

pytestmark = pytest.mark.integration

BOARD = Pattern(10, 7, 0.025)  # the board open_sim_cell(board=True) places


def test_a_pick_the_limits_forbid_is_refused_before_the_arm_moves():
    """A floor at -0.10 m: the low pile's framing view needs the wrist below it."""
    config = sim_config()
    motion = config.motion.model_copy(update={"workspace_min_m": (-0.9, -0.9, -0.10)})
    config = config.model_copy(update={"motion": motion})
    cell = open_sim_cell(config, seed=0)
    try:
        start = cell.arm.true_joints().copy()
        cycle = PickCycle(cell.devices, config)
        record = cycle.pick("tags", 2)
        assert record.outcome == "failed"
        assert "would leave the cell's workspace (z " in record.reason and "below -0.100 m" in record.reason
        assert cycle.needs_reset
        assert cell.arm.motion_count == 0
        np.testing.assert_allclose(cell.arm.true_joints(), start)
    finally:
        cell.close()


@pytest.fixture(scope="module")
def board_view():
    cell = open_sim_cell(seed=3, board=True)
    d = cell.devices
    q = np.array(cell.board_view_joints)
    d.arm.move_joints(q, 1.0, 1.0, timeout=60.0)
    view, why = board_pose(d.camera.grab(2.0).image, BOARD, d.camera_model)
    assert view is not None, why
    yield d.kinematics, q, view.target2cam, d.camera_model
    cell.close()


def test_hand_eye_poses_keep_every_joint_move_inside_the_workspace(board_view):
    kin, q0, target2cam, model = board_view
    free = generate_poses(kin, q0, target2cam, NOMINAL_CAM2FLANGE, BOARD, model, 16, seed=3)
    top = np.median([kin.flange2base(q).translation[2] for q in free])  # half the free poses rise above it
    box = Workspace(np.array([-2.0, -2.0, -2.0]), np.array([2.0, 2.0, top + 0.2]))
    assert any(box.path_violation(kin, joint_move_samples(a, b)) for a, b in zip([q0] + free, free)), \
        "test setup: the box must cut some of the free poses' moves"
    kept = generate_poses(kin, q0, target2cam, NOMINAL_CAM2FLANGE, BOARD, model, 16, seed=3, workspace=box)
    assert len(kept) == 16
    for a, b in zip([q0] + kept, kept):
        assert box.path_violation(kin, joint_move_samples(a, b)) is None


def test_hand_eye_poses_refused_by_name_when_the_limits_leave_no_room(board_view):
    kin, q0, target2cam, model = board_view
    z0 = kin.flange2base(q0).translation[2]
    box = Workspace(np.array([-2.0, -2.0, -2.0]), np.array([2.0, 2.0, z0 + 0.01]))
    with pytest.raises(CalibrationError, match="inside the workspace"):
        generate_poses(kin, q0, target2cam, NOMINAL_CAM2FLANGE, BOARD, model, 16, seed=3, workspace=box)
