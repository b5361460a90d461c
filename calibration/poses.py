"""Robot poses for the hand-eye routine, generated around a taught view of the board.

The camera orbits the board centre: its viewing direction is tilted away from the taught one by
:data:`TILT_RANGE` in evenly spread directions (so the flange rotates about two axes) and it is
rolled about its optical axis by up to :data:`MAX_ROLL` (a third axis), always aimed at the board
centre. The distance starts near the taught one and grows until the whole board, with its outer
squares and a margin, projects into the image. Each camera pose becomes a flange pose through a
PLANNING guess of ``cam2flange`` (the nominal mounting or an earlier calibration; the solve does
not depend on it, only how well centred the board stays). Every pose must be reachable by IK
within the joint limits on the branch of the taught view, and, when the cell sets workspace
limits, the joint move to it from the pose before must keep the arm inside them.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from calibration.camera_info import CameraModel
from calibration.chessboard import Pattern
from cell.errors import CalibrationError, Unreachable
from motion.joint_path import joint_move_samples
from motion.kinematics import Kinematics
from motion.pose import look_at
from motion.workspace import Workspace

TILT_RANGE = (np.deg2rad(10.0), np.deg2rad(20.0))  # from the taught view: 20 to 40 deg of spread
MAX_ROLL = np.deg2rad(20.0)
DISTANCE_RANGE = (0.95, 1.15)  # random distance, times the taught one ...
MAX_DISTANCE_FACTOR = 1.8  # ... pushed back up to this to fit the board
IMAGE_MARGIN = 0.04  # fraction of the image size kept free on every side (covers the planning guess)
MAX_JOINT_CHANGE = 1.2  # rad; farther from the taught view is another branch or a sweeping move
ATTEMPTS_PER_POSE = 15


def board_outline(pattern: Pattern, samples: int = 5) -> np.ndarray:
    """Points (M, 3) in the board frame along the outer edge of the outer squares (one square beyond the corners)."""
    sq = pattern.square
    lo, hi = np.array([-sq, -sq]), np.array([pattern.cols * sq, pattern.rows * sq])
    s = np.linspace(0.0, 1.0, samples)
    edges = [np.column_stack([lo[0] + s * (hi[0] - lo[0]), np.full(samples, y)]) for y in (lo[1], hi[1])]
    edges += [np.column_stack([np.full(samples, x), lo[1] + s * (hi[1] - lo[1])]) for x in (lo[0], hi[0])]
    pts = np.vstack(edges)
    return np.column_stack([pts, np.zeros(len(pts))])


def board_in_view(target2cam: pin.SE3, pattern: Pattern, camera: CameraModel, margin: float = IMAGE_MARGIN) -> bool:
    """Whether the whole board (outer squares included) projects inside the image with ``margin``."""
    pts = board_outline(pattern) @ target2cam.rotation.T + target2cam.translation
    if np.any(pts[:, 2] <= 0.05):
        return False
    if float(target2cam.rotation[:, 2] @ target2cam.translation) <= 0.0:
        return False  # seen from behind (the printed face looks along the board's -z)
    px = camera.project(pts)
    mx, my = margin * camera.width, margin * camera.height
    return bool(np.all((px[:, 0] >= mx) & (px[:, 0] <= camera.width - 1 - mx)
                       & (px[:, 1] >= my) & (px[:, 1] <= camera.height - 1 - my)))


def generate_poses(kinematics: Kinematics, view_joints: np.ndarray, target2cam: pin.SE3,
                   planning_cam2flange: pin.SE3, pattern: Pattern, camera: CameraModel, n: int = 20,
                   seed: int = 0, workspace: Workspace | None = None) -> list[np.ndarray]:
    """Joint configurations (each (6,) rad) of ``n`` views around the taught one, in visiting order.

    Parameters
    ----------
    kinematics : Kinematics
        The arm (its flange frame is used).
    view_joints : ndarray, shape (6,)
        The taught view of the board, rad.
    target2cam : pin.SE3
        The board as seen at ``view_joints``.
    planning_cam2flange : pin.SE3
        A guess of the camera mounting, for planning only.
    workspace : Workspace, optional
        The cell's limits; every joint move between the poses (from the taught view on) stays inside.

    Raises
    ------
    CalibrationError
        Not ``n`` poses could be found (the message says how many).
    """
    if n < 1:
        raise CalibrationError(f"--poses must be at least 1, got {n}")
    rng = np.random.default_rng(seed)
    q0 = np.asarray(view_joints, dtype=float).reshape(6)
    cam0 = kinematics.flange2base(q0) * planning_cam2flange
    centre_board = np.array([(pattern.cols - 1) * pattern.square / 2, (pattern.rows - 1) * pattern.square / 2, 0.0])
    board2base = cam0 * target2cam
    centre = board2base.rotation @ centre_board + board2base.translation
    back = cam0.translation - centre  # from the board centre to the taught camera
    d0 = float(np.linalg.norm(back))
    back /= d0
    up = -cam0.rotation[:, 1]  # image up of the taught view
    x_cam, y_cam = cam0.rotation[:, 0], cam0.rotation[:, 1]
    found: list[np.ndarray] = []
    q_prev = q0
    for k in range(n):
        for _ in range(ATTEMPTS_PER_POSE):
            phi = 2.0 * np.pi * (k + rng.uniform(-0.3, 0.3)) / n
            tilt = rng.uniform(*TILT_RANGE)
            axis = np.cos(phi) * x_cam + np.sin(phi) * y_cam
            direction = pin.exp3(axis * tilt) @ back
            roll = rng.uniform(-MAX_ROLL, MAX_ROLL)
            q = _reach(kinematics, centre, direction, d0 * rng.uniform(*DISTANCE_RANGE), d0, up, roll,
                       board2base, planning_cam2flange, pattern, camera, q_prev, q0)
            if q is not None and workspace is not None \
                    and workspace.path_violation(kinematics, joint_move_samples(q_prev, q)) is not None:
                q = None
            if q is not None:
                found.append(q)
                q_prev = q  # neighbours in visiting order: IK from the last pose keeps moves short
                break
        else:
            raise CalibrationError(
                f"no reachable calibration pose with the whole board in view in direction {k + 1} of {n} "
                f"around the taught view ({len(found)} found before){'' if workspace is None else ' inside the workspace'}; "
                "teach a view with more room around it")
    return found


def _reach(kinematics: Kinematics, centre: np.ndarray, direction: np.ndarray, distance: float, d0: float,
           up: np.ndarray, roll: float, board2base: pin.SE3, planning_cam2flange: pin.SE3, pattern: Pattern,
           camera: CameraModel, q_prev: np.ndarray, q0: np.ndarray) -> np.ndarray | None:
    """Joints of the nearest distance from ``distance`` on along ``direction`` with the board in view, or None."""
    while True:
        cam2base = look_at(centre + direction * distance, centre, up=up, roll=roll)
        if board_in_view(cam2base.inverse() * board2base, pattern, camera):
            break
        distance *= 1.05
        if distance > MAX_DISTANCE_FACTOR * d0:
            return None
    flange2base = cam2base * planning_cam2flange.inverse()
    try:
        q = kinematics.ik(flange2base, q_prev, frame="flange")
    except Unreachable:
        return None
    if not kinematics.within_limits(q) or np.max(np.abs(q - q0)) > MAX_JOINT_CHANGE:
        return None
    return q
