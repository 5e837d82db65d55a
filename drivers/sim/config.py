"""Configuration of the simulated devices: the kinematic base (``[base] kind =
"kinematic"``) and the closed-loop world (``[camera] kind = "sim"`` with
``[base] kind = "sim"``)."""

from __future__ import annotations

from dataclasses import dataclass

from robotapp.common.options import option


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

    start_pose: list[float] = option(
        [0.0, 0.0, 0.0], "initial odometry pose [x m, y m, yaw rad]", length=3
    )


@dataclass
class SimWorldBaseConfig(BaseLimitsConfig):
    """``[base] kind = "sim"``: the robot of the closed-loop world; it starts at the
    scenario's ``[robot] start``."""


@dataclass
class SimCameraConfig:
    """``[camera] kind = "sim"``: the depth camera of the closed-loop world."""

    scenario: str = option(
        "", "scenario file (format: ../shared/specs/scenario.md)", path="file", required=True
    )
