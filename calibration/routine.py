"""The hand-eye capture routine: visit poses around the taught board view, capture, record the flange.

At each pose: joint move, settle, read ``flange2base`` from the arm, grab, find the board and its
pose (``solvePnP``). A progress bar runs on stderr. The arm ends where it started: after the last
view it goes back through the taught view to the start joints, also when the routine ends early
on a calibration problem (for example no board at the taught view). A device error, an
interrupt or anything unforeseen stops everything at once: the arm is told to stop and is not
moved again (after a fault, no motion until an explicit reset).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from tqdm import tqdm

from calibration.board_pose import BoardView
from calibration.camera_info import CameraModel
from calibration.chessboard import Pattern
from calibration.handeye_views import observe
from calibration.poses import generate_poses
from cell.devices import Arm, Camera
from cell.errors import CalibrationError, DeviceError, InputError
from motion.kinematics import Kinematics
from motion.workspace import Workspace


@dataclass(frozen=True)
class RoutineSettings:
    """Motion settings of the routine: joint speed rad/s, acceleration rad/s^2, settle time s, move
    timeout s, grab timeout s, and the cell's workspace limits (None: none set)."""

    speed: float = 0.5
    acceleration: float = 0.8
    settle_s: float = 0.5
    move_timeout_s: float = 60.0
    grab_timeout_s: float = 2.0
    workspace: Workspace | None = None


@dataclass
class Capture:
    """What the routine captured: per view its name, image, ``flange2base`` and board view (or None and why)."""

    names: list[str]
    images: list[np.ndarray]
    flange2base: list[pin.SE3]
    views: list[BoardView | None]
    reasons: list[str | None]


def run_routine(arm: Arm, camera: Camera, kinematics: Kinematics, camera_model: CameraModel, pattern: Pattern,
                view_joints: np.ndarray, planning_cam2flange: pin.SE3, n_poses: int = 20, *, seed: int = 0,
                settings: RoutineSettings = RoutineSettings(), sleep: Callable[[float], None] = time.sleep,
                progress: bool = True) -> Capture:
    """Run the capture routine and return the views; the arm is back at its start joints afterwards.

    Parameters
    ----------
    view_joints : ndarray, shape (6,)
        The taught view of the board, rad.
    planning_cam2flange : pin.SE3
        Guess of the camera mounting for planning the poses (not used by the solve).

    Raises
    ------
    CalibrationError
        No board at the taught view, or not enough reachable poses.
    DeviceError
        Any device fault; the arm was stopped where it was.
    """
    q_start = arm.joints()
    q_view = np.asarray(view_joints, dtype=float).reshape(6)
    capture = Capture([], [], [], [], [])
    s = settings
    try:
        arm.move_joints(q_view, s.speed, s.acceleration, s.move_timeout_s)
        sleep(s.settle_s)
        first = camera.grab(s.grab_timeout_s).image
        taught, why = observe("taught view", first, pattern, camera_model)
        if taught is None:
            raise CalibrationError(f"taught view: {why}; move the arm so the camera sees the whole board")
        joints = generate_poses(kinematics, q_view, taught.target2cam, planning_cam2flange, pattern,
                                camera_model, n_poses, seed, s.workspace)
        bar = tqdm(joints, desc="hand-eye views", unit="view", disable=not progress, leave=True)
        found = 0
        for i, q in enumerate(bar):
            arm.move_joints(q, s.speed, s.acceleration, s.move_timeout_s)
            sleep(s.settle_s)
            flange2base = arm.flange_pose()
            image = camera.grab(s.grab_timeout_s).image
            name = f"view_{i:02d}.png"
            view, reason = observe(name, image, pattern, camera_model)
            found += view is not None
            capture.names.append(name)
            capture.images.append(image)
            capture.flange2base.append(flange2base)
            capture.views.append(view)
            capture.reasons.append(reason)
            bar.set_postfix(board=f"{found}/{i + 1}")
        bar.close()
    except (CalibrationError, InputError):
        _return(arm, q_view, q_start, s)  # a problem of the data, the arm is fine
        raise
    except BaseException:  # a device fault, an interrupt, anything unforeseen: no further motion
        try:
            arm.stop()
        except DeviceError:
            pass  # the original error is the one to report
        raise
    _return(arm, q_view, q_start, s)
    return capture


def _return(arm: Arm, q_view: np.ndarray, q_start: np.ndarray, s: RoutineSettings) -> None:
    """Back through the taught view to the start joints (the way the arm came)."""
    arm.move_joints(q_view, s.speed, s.acceleration, s.move_timeout_s)
    arm.move_joints(q_start, s.speed, s.acceleration, s.move_timeout_s)
