"""Configuration of the simulated devices: the kinematic base (``[base] kind =
"kinematic"``) and the closed-loop world (``[camera] kind = "sim"`` with
``[base] kind = "sim"``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from robotapp.common.options import option
from robotapp.common.stopping import SPEED_PROFILES
from robotapp.common.types import Pose2D
from robotapp.drivers.camera import CameraRecordConfig


@dataclass
class BaseLimitsConfig:
    """The simulated base's physical limits, shared by both simulated bases.

    The defaults are the Robotino drive daemon's (controld3, the REST base:
    :mod:`robotapp.common.stopping`): each of |vx|, |vy| clamped to 0.8 m/s, |omega| to
    180 deg/s, ramps of 0.4 m/s^2 and 180 deg/s^2 (a zero from 0.5 m/s takes 1.25 s and
    0.31 m), every command scaled by ``speed_profile`` first. For a serial base (no
    daemon) set the ramps to what it does (``[base] stop_decel_mps2`` of robotino_serial
    for its stops)."""

    max_speed_mps: float = option(
        0.8,
        "speed limit of each of vx, vy (the Robotino drive daemon's clamp)",
        min=0.0,
        max=3.0,
        min_exclusive=True,
    )
    max_omega_radps: float = option(
        3.1416, "turn-rate limit |omega| (180 deg/s)", min=0.0, max=10.0, min_exclusive=True
    )
    max_accel_mps2: float = option(
        0.4,
        "acceleration ramp of vx and vy, speeding up and slowing down (the drive daemon's 0.4 "
        "m/s^2)",
        min=0.0,
        max=10.0,
        min_exclusive=True,
    )
    max_alpha_radps2: float = option(
        3.1416,
        "angular acceleration ramp (the drive daemon's 180 deg/s^2)",
        min=0.0,
        max=50.0,
        min_exclusive=True,
    )
    speed_profile: str = option(
        "normal",
        "the drive daemon's [omnidrive] speed setting: every command is scaled by 1 (normal), "
        "0.75 (medium), 0.5 (slow) or 0.25 (snake) before the clamp, as on a real Robotino",
        choices=tuple(SPEED_PROFILES),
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
