"""The simulated cell: a taught cell config and every fake device wired to one true scene.

:func:`sim_config` is the cell as an integrator would teach it on the NOMINAL wagon pose: a UR5e
with a 0.20 m TCP, for each pile a framing configuration whose camera sees the core of the front
reel wherever it is along the pile (it moves back up to 0.36 m as reels are taken; see FRAMING),
the pile axis and the box where core centres can be.

:func:`open_sim_cell` builds a random scene and the fakes over it: :class:`fakes.arm.FakeArm`,
:class:`fakes.base.FakeBase`, :class:`fakes.camera.FakeCamera` rendering from the arm's true
flange pose and the true camera mounting (with the gripper the fake arm collides with in view), and the real Robotiq driver talking to
:class:`fakes.robotiq_server.FakeRobotiqServer` on loopback, whose fingers stop where
:func:`fakes.contact.inside_grip_stop_width` says they meet a bore. The simulated cell stands for a
calibrated cell: ``devices.camera_model`` and ``devices.cam2flange`` are the true ones, and the
cycle's kinematics is the arm's (nominal DH, as a factory-calibrated arm would read its own).

Held reel: the arm attaches the reel the fingers are in at the first motion after the gripper
truly stopped on its bore (that motion is the extraction), and lets it go at the first motion
after the fingers moved again (the next pick closes them): the reel has then been delivered.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from calibration.camera_info import CameraModel
from cell.config import (ArmConfig, CellConfig, FingerConfig, GripperConfig, MotionConfig, PileConfig,
                         PoseConfig)
from cell.devices import CellDevices, Frame
from cell.errors import CameraTimeout
from fakes.arm import FakeArm
from fakes.base import FakeBase
from fakes.camera import NOMINAL_CAM2FLANGE, FakeCamera, true_cam2flange, true_camera_model
from fakes.contact import inside_grip_stop_width
from fakes.faults import FAULT_NAMES, FaultLog
from fakes.render import Tool
from fakes.robotiq_server import FakeRobotiqServer
from fakes.scene import (NOMINAL_WAGON2BASE, PILE_FRONTS, PILE_KINDS, PILE_LENGTH, Board, Scene, pile_frame,
                         random_pile, random_scene)
from motion.kinematics import Kinematics
from motion.pose import frame_with_z, se3_from_rt
from motion.robotiq import RobotiqGripper

ARM_MODEL = "UR5e"
TCP_LENGTH = 0.20  # m, flange to finger tips
# Short fingers (shorter than the 30 mm tags reel, so a grip never reaches into the reel behind) and a
# stop face wider than the 166 mm tags core, so it seats on every core of Table 1.
SIM_FINGERS = FingerConfig(length_m=0.025, envelope_diameter_m=0.066, stop_face_diameter_m=0.18, grip_width_m=0.09)
# Framing view per reel type: (distance, aim, tilt). The camera looks at the core centre of the reel
# place ``aim`` m down the pile, tilted by ``tilt`` rad from the pile axis, from ``distance`` m in front
# of the first place along the axis. The tilt keeps the view of every core clearly oblique: seen
# nearly head-on a circle has two pose solutions only twice the view angle apart, too close for the
# axis hint to tell apart (vision.detect refuses 3..5 deg); the docking error turns the wagon by
# up to 2 deg, so the view angle is kept at 8..10 deg. Distance, aim and tilt keep every core ring of
# every place a front reel can take (0..0.36 m down the pile) whole in the 2064 x 1544 image with
# the docking error, within the recipes' working range (0.35..0.9 m).
FRAMING = {"paper": (0.40, 0.18, np.deg2rad(10.0)), "envelope": (0.40, 0.18, np.deg2rad(10.0)),
           "tags": (0.42, 0.10, np.deg2rad(8.0))}
VOLUME_MARGIN = 0.05  # m around the nominal core-centre segment of a pile (docking error, reel play)
SCAN_STEP = 0.15  # m, scan view moved forward along the pile when the framing view finds nothing
# Joint seeds of the taught configurations: one elbow branch (q3 < 0) for all piles, so no joint move
# flips the elbow next to the wagon, on the shoulder branch where the insertion lines of the whole
# pile stay clear of the wrist singularity (|sin q5| >= 0.75) and the straight line from the close
# view or the pre-insertion pose back to the framing pose (the cycle's way out) can be followed;
# the camera roll puts the camera towards the middle of the wagon (paper/envelope piles 1, 2:
# camera x down, 3, 4: up); for the wide tags cores the camera x lies across the pile so that the
# 2064 px side of the image takes the sideways shifts (tilt and docking error). The lower piles lie 0.3 m below the arm base with the wagon front only
# 0.42 m away, so their configurations point the upper arm downwards.
_DOWN, _UP, _LEFT = np.array([0.0, 0.0, -1.0]), np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])
_FRAMING_SEEDS = {
    (1, "narrow"): (np.array([-1.459, -2.478, -2.685, 2.372, 2.837, 1.906]), _DOWN),
    (2, "narrow"): (np.array([-1.459, 2.808 - 2 * np.pi, -1.887, 2.571, 2.837, 1.906]), _DOWN),
    (3, "narrow"): (np.array([-1.682, 0.381, -2.818, 2.086, 2.837, 1.235]), _UP),
    (4, "narrow"): (np.array([-1.682, 2.335, -2.444, -0.241, 2.837, 1.235]), _UP),
    (1, "tags"): (np.array([-1.491, -2.64, -2.398, 2.343, 2.899, -2.693]), _LEFT),
    (2, "tags"): (np.array([-1.491, 2.748 - 2 * np.pi, -1.557, 2.396, 2.899, -2.693]), _LEFT),
    (3, "tags"): (np.array([-1.572, 1.128, -2.465, -2.439, -2.966, -0.642]), -_LEFT),
    (4, "tags"): (np.array([-1.572, 1.849, -1.967, 2.625, -2.966, -0.642]), -_LEFT),
}
# Carry: TCP at about (0.13, -0.17, 0.45) m, fingers towards the wagon, on the same elbow and wrist branch as
# every framing configuration, so that the joint moves between carry, framing and pre-insertion sweep clear
# of the reels (checked against the true geometry by tests/integration/test_sim_cell.py).
CARRY_JOINTS = (-1.752, -1.142, -2.6, 0.072, -2.933, 1.052)
BOARD_VIEW_JOINTS = (-1.752 - np.pi / 2, -1.142, -2.6, 0.072, -2.933, 1.052)  # carry turned away from the wagon
BOARD_DISTANCE = 0.55  # m, camera to board: far enough that the whole board is clear of the stop plate in the image corner
GRIP_FAULT_CODE = 0x0E  # Robotiq FLT: overcurrent
# The cell's limits (base frame), as safety planes: the floor 0.40 m below the arm's base, the
# aisle 0.90 m to either side and behind, a wall 1.20 m in front (beyond the wagon's back).
WORKSPACE_MIN = (-0.90, -0.90, -0.40)
WORKSPACE_MAX = (1.20, 0.90, 1.00)


def sim_kinematics() -> Kinematics:
    """The simulated arm: nominal UR5e with the 0.20 m TCP along the flange z axis."""
    return Kinematics.nominal(ARM_MODEL, pin.SE3(np.eye(3), np.array([0.0, 0.0, TCP_LENGTH])))


def framing_cam2base(pile_id: int, kind: str, wagon2base: pin.SE3 = NOMINAL_WAGON2BASE) -> pin.SE3:
    """The framing camera pose of a pile of ``kind`` reels (see FRAMING): aimed at the core centre of the
    reel place ``aim`` m down the pile, from the wagon's middle side at ``tilt`` to the pile axis, the
    first place ``distance`` m away along the axis."""
    distance, aim, tilt = FRAMING[kind]
    pile2base = wagon2base * pile_frame(PILE_FRONTS[pile_id])
    axis, side = pile2base.rotation[:, 2], pile2base.rotation[:, 1]
    outward = -side if PILE_FRONTS[pile_id][1] < 0 else side  # pile y is base y: away from the wagon's middle
    view = np.cos(tilt) * axis + np.sin(tilt) * outward
    target = pile2base.translation + aim * axis
    return frame_with_z(view, target - (distance + aim) * view, _framing_seed(pile_id, kind)[1])


def _framing_seed(pile_id: int, kind: str) -> tuple[np.ndarray, np.ndarray]:
    return _FRAMING_SEEDS[(pile_id, "tags" if kind == "tags" else "narrow")]


def _pile_config(kin: Kinematics, pile_id: int, kind: str) -> PileConfig:
    pile2base = NOMINAL_WAGON2BASE * pile_frame(PILE_FRONTS[pile_id])
    axis = pile2base.rotation[:, 2]
    flange2base = framing_cam2base(pile_id, kind) * NOMINAL_CAM2FLANGE.inverse()
    q = kin.ik(flange2base, _framing_seed(pile_id, kind)[0], frame="flange")
    ends = np.array([pile2base.translation, pile2base.translation + PILE_LENGTH * axis])
    return PileConfig(
        id=pile_id, reels=[kind], framing_joints=tuple(float(v) for v in q),
        scan_offsets_m=[tuple(float(v) for v in SCAN_STEP * axis)],
        axis=tuple(float(v) for v in axis),
        volume_min_m=tuple(float(v) for v in ends.min(axis=0) - VOLUME_MARGIN),
        volume_max_m=tuple(float(v) for v in ends.max(axis=0) + VOLUME_MARGIN))


def sim_config(kinds: dict[int, str] | None = None) -> CellConfig:
    """The taught simulated cell for piles of ``kinds`` (pile id -> reel type; default PILE_KINDS)."""
    kinds = PILE_KINDS if kinds is None else kinds
    kin = sim_kinematics()
    return CellConfig(
        arm=ArmConfig(driver="sim", model=ARM_MODEL, tcp=PoseConfig(translation_m=(0.0, 0.0, TCP_LENGTH))),
        gripper=GripperConfig(driver="sim"),
        fingers=SIM_FINGERS,
        motion=MotionConfig(carry_joints=CARRY_JOINTS, workspace_min_m=WORKSPACE_MIN, workspace_max_m=WORKSPACE_MAX),
        piles=[_pile_config(kin, pid, kind) for pid, kind in sorted(kinds.items())])


class _RecordingCamera:
    """The fake camera as the cycle sees it: records an injected timeout in the fault log when it fires."""

    def __init__(self, camera: FakeCamera, faults: FaultLog) -> None:
        self._camera = camera
        self._faults = faults
        self.armed = False

    def grab(self, timeout: float = 2.0) -> Frame:
        try:
            return self._camera.grab(timeout)
        except CameraTimeout:
            if self.armed:
                self.armed = False
                self._faults.fault("camera-timeout")
            raise

    def camera_model(self):
        return self._camera.camera_model()

    def set_exposure(self, exposure: float) -> None:
        self._camera.set_exposure(exposure)

    def exposure(self) -> float:
        return self._camera.exposure()

    def set_gain(self, gain: float) -> None:
        self._camera.set_gain(gain)

    def close(self) -> None:
        self._camera.close()


class _GripTruth:
    """Ground truth of the fingers: where an opening grip meets a bore, and whether a reel is held."""

    def __init__(self, scene: Scene, fingers: FingerConfig, faults: FaultLog) -> None:
        self.scene, self.fingers, self.faults = scene, fingers, faults
        self.arm: FakeArm | None = None
        self.server: FakeRobotiqServer | None = None
        self.fault_armed = False
        self._lock = threading.Lock()
        self._held_width: float | None = None

    def obstacle(self, direction: str) -> float | None:
        """FakeRobotiqServer callback: the finger span where opening fingers meet a bore wall."""
        if self.fault_armed and direction == "opening":
            self.fault_armed = False
            self.faults.fault("gripper-fault")
            self.server.inject_fault(GRIP_FAULT_CODE)
            return None
        if direction != "opening":
            return None
        with self._lock:
            if self._held_width is not None:
                return self._held_width  # fingers already in the held reel's bore
        return inside_grip_stop_width(self.scene, self.arm.true_tcp2base(), self.fingers)

    def holding(self) -> bool:
        """FakeArm callback: the fingers truly rest on a bore wall (the grip holds a reel)."""
        width = self.server.width()
        with self._lock:
            if self._held_width is not None:
                if abs(width - self._held_width) <= 1e-3:
                    return True
                self._held_width = None
                return False
            stop = inside_grip_stop_width(self.scene, self.arm.true_tcp2base(), self.fingers)
            if stop is not None and abs(width - stop) <= 1e-3:
                self._held_width = stop
                return True
            return False


@dataclass
class SimCell:
    """The simulated cell: devices for the cycle, truth for scoring."""

    devices: CellDevices
    config: CellConfig
    scene: Scene
    arm: FakeArm
    camera: FakeCamera
    base: FakeBase
    gripper_server: FakeRobotiqServer
    true_cam2flange: pin.SE3
    faults: FaultLog
    seed: int
    board_view_joints: np.ndarray | None = None
    _grip: _GripTruth | None = None
    _recording_camera: _RecordingCamera | None = None
    _rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))

    def true_cam2base(self) -> pin.SE3:
        return self.arm.true_flange2base() * self.true_cam2flange

    def inject(self, name: str, after: int = 4, pile: int | None = None) -> None:
        """Arrange fault ``name`` (FAULT_NAMES); it is recorded in :attr:`faults` when it takes effect.

        camera-timeout: the next grab times out. protective-stop: the ``after``-th motion command
        from now stops halfway. connection-lost: the arm link drops at the ``after``-th arm call from
        now. gripper-fault: the next opening (grip) of the fingers faults. empty-pile: pile ``pile``
        (every pile when None) is emptied; not recorded here, because the cycle itself concludes it
        (a simulation records it with ``faults.fault('empty-pile')`` when the pick ends).
        """
        if name not in FAULT_NAMES:
            raise ValueError(f"unknown fault {name!r}; expected one of {FAULT_NAMES}")
        if name == "camera-timeout":
            self._recording_camera.armed = True
            self.camera.fail_next(1, "timeout")
        elif name == "protective-stop":
            self.arm.inject_protective_stop(at_motion=self.arm.motion_count + after)
        elif name == "connection-lost":
            self.arm.inject_connection_lost(at_call=self.arm.call_count + after)
        elif name == "gripper-fault":
            self._grip.fault_armed = True
        else:
            for p in self.scene.piles:
                if pile is None or p.id == pile:
                    p.reels.clear()

    def restock(self) -> list[int]:
        """Refill every empty pile with a full one of its kind; returns the refilled pile ids."""
        refilled = []
        for i, p in enumerate(self.scene.piles):
            if not p.reels:
                self.scene.piles[i].reels[:] = random_pile(self._rng, p.id, p.kind, taken=0).reels
                refilled.append(p.id)
        return refilled

    def close(self) -> None:
        """Close the gripper connection and stop the loopback server."""
        self.devices.close()
        self.gripper_server.stop()


def _place_board(kin: Kinematics, q: np.ndarray, cam2flange: pin.SE3, cols: int, rows: int,
                 square: float) -> Board:
    """A board BOARD_DISTANCE in front of the camera at joints ``q``, centred and turned 10 deg."""
    cam2base = kin.flange2base(q) * cam2flange
    centre = np.array([(cols - 1) * square / 2, (rows - 1) * square / 2, 0.0])
    board2cam = se3_from_rt(np.deg2rad([10.0, -8.0, 0.0]), np.array([0.0, 0.0, BOARD_DISTANCE])) * \
        pin.SE3(np.eye(3), -centre)
    return Board(cols, rows, square, cam2base * board2cam)


# How far a good calibration leaves the cell from the truth (1 sigma), about twice what `reelpick calibrate`
# reaches in simulation: hand-eye 0.02-0.2 mm, 0.003-0.015 deg; intrinsics from the 20 hand-eye board views
# (`reelpick calibrate intrinsics` on `--dataset-out` images, seed 1): focal length 0.005 %, principal point 0.15 px.
CALIBRATION_SIGMA_M = 0.0003
CALIBRATION_SIGMA_RAD = float(np.deg2rad(0.03))
FOCAL_SIGMA = 0.0001  # relative
PRINCIPAL_POINT_SIGMA_PX = 0.2


def calibrated(cam2flange: pin.SE3, model: CameraModel, seed: int) -> tuple[pin.SE3, CameraModel]:
    """What the cell believes after calibration: ``cam2flange`` and ``model`` off the truth by calibration error.

    The sim stands for a calibrated cell, not a perfect one: the pick cycle gets these, the fake camera
    renders with the truth.
    """
    rng = np.random.default_rng([seed, 0xCA1])
    error = se3_from_rt(rng.normal(0.0, CALIBRATION_SIGMA_RAD, 3), rng.normal(0.0, CALIBRATION_SIGMA_M, 3))
    K = model.K.copy()
    K[0, 0] *= 1.0 + rng.normal(0.0, FOCAL_SIGMA)
    K[1, 1] *= 1.0 + rng.normal(0.0, FOCAL_SIGMA)
    K[:2, 2] += rng.normal(0.0, PRINCIPAL_POINT_SIGMA_PX, 2)
    return cam2flange * error, CameraModel(model.width, model.height, K, model.dist.copy())


def open_sim_cell(config: CellConfig | None = None, seed: int = 0, *, faults: FaultLog | None = None,
                  time_scale: float = 0.0, board: bool = False) -> SimCell:
    """Build the simulated cell for ``seed``: a random scene (piles of the config's reel types) and its fakes.

    The arm starts in the carry configuration; the wagon is docked with a random error (the fake
    base draws a new one at every dock). ``time_scale`` > 0 makes arm and gripper moves take
    that fraction of their real duration. ``board`` places a 10 x 7 chessboard (25 mm squares) in
    view of :attr:`SimCell.board_view_joints`.
    """
    config = sim_config() if config is None else config
    kinds = {p.id: p.reels[0] for p in config.piles}
    faults = FaultLog() if faults is None else faults
    scene = random_scene(seed, kinds)
    tcp = config.arm.tcp
    kin = Kinematics.nominal(config.arm.model, se3_from_rt(np.array(tcp.rotation_vector), np.array(tcp.translation_m)))
    grip = _GripTruth(scene, config.fingers, faults)
    arm = FakeArm(kin, scene, config.fingers, np.array(config.motion.carry_joints), faults=faults,
                  time_scale=time_scale, holding=grip.holding)
    grip.arm = arm
    g = config.gripper
    server = FakeRobotiqServer(obstacle=grip.obstacle, closed_width_m=g.closed_width_m, open_width_m=g.open_width_m,
                               time_scale=time_scale).start()
    grip.server = server
    cam2flange = true_cam2flange(seed)
    model = true_camera_model()
    board_q = None
    if board:
        board_q = np.array(BOARD_VIEW_JOINTS)
        scene.board = _place_board(kin, board_q, cam2flange, 10, 7, 0.025)
    camera = FakeCamera(scene, lambda: arm.true_flange2base() * cam2flange, model, seed=seed,
                        exposure=config.camera.exposure_s, gain=config.camera.gain_db,
                        tool=Tool.mounted(arm.gripper, kin.tcp2flange, cam2flange))
    recording = _RecordingCamera(camera, faults)
    base = FakeBase(scene, seed=seed)
    try:
        gripper = RobotiqGripper("127.0.0.1", server.port, timeout=g.timeout_s,
                                 closed_width_m=g.closed_width_m, open_width_m=g.open_width_m)
    except BaseException:
        server.stop()
        raise
    believed_cam2flange, believed_model = calibrated(cam2flange, model, seed)
    devices = CellDevices(arm=arm, gripper=gripper, camera=recording, base=base, kinematics=kin,
                          cam2flange=believed_cam2flange, camera_model=believed_model)
    return SimCell(devices, config, scene, arm, camera, base, server, cam2flange, faults, seed,
                   board_q, grip, recording, np.random.default_rng([seed, 0x5E11]))
