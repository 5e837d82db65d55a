"""Configuration of the simulated devices: the kinematic base (``[base] kind =
"kinematic"``) and the closed-loop world (``[camera] kind = "sim"`` with
``[base] kind = "sim"``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from robotapp.common.options import option
from robotapp.common.types import Pose2D
from robotapp.drivers.camera import CameraRecordConfig


@dataclass
class BaseLimitsConfig:
    """The simulated base's physical limits, shared by both simulated bases."""

    max_speed_mps: float = option(
        0.8,
        "speed limit of each of vx, vy (the Robotino drive daemon's default)",
        min=0.0,
        max=3.0,
        min_exclusive=True,
    )
    max_omega_radps: float = option(
        3.1416, "turn-rate limit |omega| (180 deg/s)", min=0.0, max=10.0, min_exclusive=True
    )
    max_accel_mps2: float = option(
        0.4, "acceleration ramp of vx and vy", min=0.0, max=10.0, min_exclusive=True
    )
    max_alpha_radps2: float = option(
        3.1416, "angular acceleration ramp (180 deg/s^2)", min=0.0, max=50.0, min_exclusive=True
    )
    command_timeout_s: float = option(
        0.2,
        "the base stops when no command arrives for this long (a real Robotino: 200 ms)",
        min=0.0,
        max=5.0,
        min_exclusive=True,
    )
    trace: str = option(
        "", "JSON-lines file receiving every velocity command (empty = none)", path="out"
    )


@dataclass
class KinematicBaseConfig(BaseLimitsConfig):
    """``[base] kind = "kinematic"``: a simulated base on its own (no world around it)."""

    start_x_m: float = option(0.0, "initial odometry pose: x (m)")
    start_y_m: float = option(0.0, "initial odometry pose: y (m)")
    start_yaw_deg: float = option(
        0.0, "initial odometry pose: heading (deg, 0 = +x, 90 = +y)", min=-180.0, max=180.0
    )

    def start_pose(self) -> Pose2D:
        """The initial odometry pose (x m, y m, yaw rad): the options, the yaw in radians."""
        return Pose2D(self.start_x_m, self.start_y_m, math.radians(self.start_yaw_deg))


@dataclass
class SimWorldBaseConfig(BaseLimitsConfig):
    """``[base] kind = "sim"``: the robot of the closed-loop world; it starts at the
    scenario's ``[robot] start``."""


@dataclass
class SimCameraConfig(CameraRecordConfig):
    """``[camera] kind = "sim"``: the depth camera of the closed-loop world."""

    scenario: str = option(
        "", "scenario file (format: docs/scenario-format.md)", path="file", required=True
    )
