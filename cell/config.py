"""The cell configuration: one YAML file that says which devices to use and how the cell is taught.

Validated at load with pydantic (``extra="forbid"``, so a misspelt key is an error); every
problem is reported as ``field.path: message``. A cell is never started half-configured. Paths in
the file are relative to the file's folder. Lengths are metres, angles radians, times seconds.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from cell.errors import ConfigError
from cell.yaml_io import read_yaml
from motion.workspace import Workspace


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class PoseConfig(_Strict):
    """A pose: translation in m and rotation vector in rad."""

    translation_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation_vector: tuple[float, float, float] = (0.0, 0.0, 0.0)


class ArmConfig(_Strict):
    driver: Literal["sim", "ur"] = "sim"
    host: str | None = None
    model: Literal["UR3e", "UR5e", "UR10e", "UR16e", "UR20", "UR30"] = "UR5e"
    tcp: PoseConfig = PoseConfig(translation_m=(0.0, 0.0, 0.20))
    payload_kg: float = Field(1.2, ge=0.0)
    payload_cog_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # payload centre of gravity, flange frame
    timeout_s: float = Field(2.0, gt=0.0)
    power_on: bool = False  # power on and release brakes on connect (only on request)

    @model_validator(mode="after")
    def _host_for_real(self):
        if self.driver == "ur" and not self.host:
            raise ValueError("arm.host is required when arm.driver is 'ur'")
        return self


class GripperConfig(_Strict):
    driver: Literal["sim", "robotiq"] = "sim"
    host: str | None = None
    port: int = Field(63352, gt=0, lt=65536)
    model: Literal["2F-85", "2F-140"] = "2F-85"
    timeout_s: float = Field(5.0, gt=0.0)
    # Finger-tip span at POS 255 (closed) and POS 0 (open); custom inside-grip fingers shift the stroke.
    closed_width_m: float = Field(0.060, gt=0.0)
    open_width_m: float = Field(0.200, gt=0.0)

    @model_validator(mode="after")
    def _host_for_real(self):
        if self.driver == "robotiq" and not self.host:
            raise ValueError("gripper.host is required when gripper.driver is 'robotiq'")
        if self.open_width_m <= self.closed_width_m:
            raise ValueError("gripper.open_width_m must exceed gripper.closed_width_m")
        return self


class CameraConfig(_Strict):
    driver: Literal["sim", "basler", "uvc"] = "sim"
    serial: str | None = None  # basler: serial number, or the first camera when absent
    device: int | str = 0  # uvc: index or /dev/videoN
    exposure_s: float = Field(0.008, gt=0.0)
    gain_db: float = Field(0.0, ge=0.0)
    timeout_s: float = Field(2.0, gt=0.0)


class BaseConfig(_Strict):
    driver: Literal["sim", "mir"] = "sim"
    url: str | None = None
    auth: str | None = None  # MiR: the 'Basic ...' authorization value
    station: str = "wagon"
    mission_guid: str | None = None
    timeout_s: float = Field(120.0, gt=0.0)

    @model_validator(mode="after")
    def _url_for_real(self):
        if self.driver == "mir" and not (self.url and self.mission_guid):
            raise ValueError("base.url and base.mission_guid are required when base.driver is 'mir'")
        return self


class FingerConfig(_Strict):
    """Inside-grip finger geometry, in the TCP frame (TCP at the finger tips, z along the fingers)."""

    length_m: float = Field(0.06, gt=0.0)  # tips to the stop face that rests flush on the core front
    envelope_diameter_m: float = Field(0.066, gt=0.0)  # closed fingers fit inside this circle
    stop_face_diameter_m: float = Field(0.12, gt=0.0)
    grip_width_m: float = Field(0.09, gt=0.0)  # commanded opening for an inside grip


class PileConfig(_Strict):
    id: int = Field(ge=1)
    reels: list[Literal["paper", "tags", "envelope"]]
    framing_joints: tuple[float, float, float, float, float, float]
    scan_offsets_m: list[tuple[float, float, float]] = []  # camera moves along the pile, base frame
    axis: tuple[float, float, float]  # taught insertion direction, base frame (unit)
    volume_min_m: tuple[float, float, float]  # expected box of core centres, base frame
    volume_max_m: tuple[float, float, float]


class MotionConfig(_Strict):
    joint_speed: float = Field(1.0, gt=0.0)  # rad/s
    joint_acceleration: float = Field(1.4, gt=0.0)  # rad/s^2
    linear_speed: float = Field(0.25, gt=0.0)  # m/s
    linear_acceleration: float = Field(1.2, gt=0.0)  # m/s^2
    insertion_speed: float = Field(0.03, gt=0.0)  # m/s
    approach_m: float = Field(0.10, gt=0.0)
    contact_tolerance_m: float = Field(0.006, gt=0.0)
    refine_distance_m: float = Field(0.35, gt=0.0)  # camera distance for the close view
    refine_tolerance_m: float = Field(0.004, gt=0.0)
    refine_tolerance_rad: float = Field(0.035, gt=0.0)
    carry_joints: tuple[float, float, float, float, float, float] = (0.0, -1.9, 1.9, -1.57, -1.57, 0.0)
    # The cell's limits, base frame: the elbow, wrist, flange and TCP stay inside this box (both or neither).
    workspace_min_m: tuple[float, float, float] | None = None
    workspace_max_m: tuple[float, float, float] | None = None

    @model_validator(mode="after")
    def _workspace_box(self):
        if (self.workspace_min_m is None) != (self.workspace_max_m is None):
            raise ValueError("motion.workspace_min_m and motion.workspace_max_m go together")
        if self.workspace_min_m is not None and not all(
                lo < hi for lo, hi in zip(self.workspace_min_m, self.workspace_max_m)):
            raise ValueError("motion.workspace_min_m must lie below motion.workspace_max_m on every axis")
        return self

    def workspace(self) -> Workspace | None:
        """The cell's workspace limits, or None when none are set."""
        if self.workspace_min_m is None:
            return None
        return Workspace(np.array(self.workspace_min_m), np.array(self.workspace_max_m))


class CalibrationFiles(_Strict):
    camera_info: Path | None = None  # ROS camera_info YAML
    hand_eye: Path | None = None  # written by 'reelpick calibrate hand-eye'


class DaemonConfig(_Strict):
    token: str | None = None  # REELPICK_TOKEN overrides
    data_dir: Path = Path("var")
    image_budget_mb: float = Field(500.0, gt=0.0)


class CellConfig(_Strict):
    """The whole cell."""

    arm: ArmConfig = ArmConfig()
    gripper: GripperConfig = GripperConfig()
    camera: CameraConfig = CameraConfig()
    base: BaseConfig = BaseConfig()
    fingers: FingerConfig = FingerConfig()
    motion: MotionConfig = MotionConfig()
    piles: list[PileConfig] = []
    recipes: dict[str, Path] = {}  # reel type -> recipe YAML, overriding the built-in one
    calibration: CalibrationFiles = CalibrationFiles()
    daemon: DaemonConfig = DaemonConfig()

    @model_validator(mode="after")
    def _unique_piles(self):
        ids = [p.id for p in self.piles]
        if len(ids) != len(set(ids)):
            raise ValueError(f"piles: pile ids must be unique, got {ids}")
        return self

    def pile(self, pile_id: int) -> PileConfig:
        """The pile with this id; :class:`ConfigError` when there is none."""
        for p in self.piles:
            if p.id == pile_id:
                return p
        raise ConfigError(f"piles: no pile with id {pile_id}")


def _format_errors(exc: ValidationError) -> str:
    parts = []
    for err in exc.errors():
        where = ".".join(str(x) for x in err["loc"]) or "(top level)"
        parts.append(f"{where}: {err['msg']}")
    return "; ".join(parts)


def parse_config(doc: object, source: str = "config", base_dir: Path | None = None) -> CellConfig:
    """Validate a loaded YAML document; relative paths are resolved against ``base_dir``."""
    if not isinstance(doc, dict):
        raise ConfigError(f"{source}: the configuration must be a YAML mapping")
    try:
        cfg = CellConfig.model_validate(doc)
    except ValidationError as exc:
        raise ConfigError(f"{source}: {_format_errors(exc)}") from None
    if base_dir is None:
        return cfg
    def resolve(p: Path | None) -> Path | None:
        return None if p is None or p.is_absolute() else base_dir / p
    calib = cfg.calibration.model_copy(update={
        "camera_info": resolve(cfg.calibration.camera_info), "hand_eye": resolve(cfg.calibration.hand_eye)})
    recipes = {k: resolve(v) for k, v in cfg.recipes.items()}
    daemon = cfg.daemon.model_copy(update={"data_dir": resolve(cfg.daemon.data_dir)})
    return cfg.model_copy(update={"calibration": calib, "recipes": recipes, "daemon": daemon})


def load_config(path: str | Path) -> CellConfig:
    """Read and validate a cell config YAML file; :class:`ConfigError` names the field and the problem."""
    path = Path(path)
    return parse_config(read_yaml(path, "config"), str(path), path.parent)
