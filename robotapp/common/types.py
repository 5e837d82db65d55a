"""Data types that cross the hardware-abstraction boundary.

Frames follow ROS REP 103: base and world frames have x forward, y left, z up;
the camera optical frame has z forward, x right, y down. Units are SI (m, s, rad).
The world frame is the odometry frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, slots=True)
class Intrinsics:
    """Pinhole model of the depth image: pixel (u, v) of a point (X, Y, Z) in the
    optical frame is u = fx X / Z + cx, v = fy Y / Z + cy."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def kinect2_qhd(cls) -> Intrinsics:
        """Default registered qHD (960x540) intrinsics of the iai_kinect2 tools."""
        return cls(width=960, height=540, fx=540.686, fy=540.686, cx=479.75, cy=269.75)


@dataclass(frozen=True, slots=True)
class CameraMount:
    """Pose of the camera body on the base (base frame, REP 103).

    ``z`` is the optical centre's height above the floor; ``pitch`` > 0 looks down
    (a rotation about the base's +y axis), ``yaw`` > 0 looks left.
    """

    x: float = 0.0
    y: float = 0.0
    z: float = 1.0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0


@dataclass(frozen=True, slots=True)
class Pose2D:
    """Planar pose in the odometry (world) frame: position (x, y) in m, heading yaw in rad."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0


@dataclass(frozen=True, slots=True)
class Velocity:
    """Body-frame velocity command or measurement: vx, vy in m/s, omega in rad/s."""

    vx: float = 0.0
    vy: float = 0.0
    omega: float = 0.0

    def is_zero(self) -> bool:
        return self.vx == 0.0 and self.vy == 0.0 and self.omega == 0.0

    def is_finite(self) -> bool:
        return math.isfinite(self.vx) and math.isfinite(self.vy) and math.isfinite(self.omega)


ZERO_VELOCITY = Velocity()


@dataclass(frozen=True, slots=True)
class DepthFrame:
    """One depth image with everything needed to put its pixels into the world.

    ``depth`` is an (height, width) float32 array in metres, 0 where there is no
    reading (never NaN once it leaves a driver). ``stamp`` is the capture time on
    the application clock; ``source_stamp`` the time recorded by the source (a
    playback file's own stamp), if any. ``odom`` is the robot's odometry pose at
    capture time; ``mount`` the camera pose on the base.
    """

    seq: int
    stamp: float
    depth: np.ndarray
    intrinsics: Intrinsics
    mount: CameraMount
    odom: Pose2D = field(default_factory=Pose2D)
    source_stamp: float | None = None


@dataclass(frozen=True, slots=True)
class BaseState:
    """What the mobile base reports: odometry pose, measured body velocity, bumper
    contact, and the clock time the reading was taken."""

    stamp: float
    pose: Pose2D
    velocity: Velocity
    bumper: bool = False


#: No depth sensor the app uses reads this far (the Kinect v2 reads to 4.5 m); a depth at
#: or beyond it is no reading: e.g. 65535 mm, the largest value a 16-bit PNG stores, which
#: sensors and recorders use for "no return".
MAX_DEPTH_M = 20.0


def depth_problem(depth: object, intrinsics: Intrinsics) -> str | None:
    """Why a depth array cannot be used, or None if it can.

    A usable array is 2-D float32 or float64 of shape (intrinsics.height,
    intrinsics.width), finite everywhere, non-negative, with at least one reading
    (> 0 and below :data:`MAX_DEPTH_M`).
    """
    if not isinstance(depth, np.ndarray):
        return f"depth is a {type(depth).__name__}, not a numpy array"
    if depth.ndim != 2:
        return f"depth has {depth.ndim} dimensions, expected 2"
    expected = (intrinsics.height, intrinsics.width)
    if depth.shape != expected:
        return (
            f"depth is {depth.shape[1]}x{depth.shape[0]}, expected "
            f"{intrinsics.width}x{intrinsics.height}"
        )
    if depth.dtype not in (np.float32, np.float64):
        return f"depth dtype is {depth.dtype}, expected float32 metres"
    if not np.isfinite(depth).all():
        return "depth contains NaN or infinite values"
    if not depth.any():
        return "depth has no valid reading (all zero)"
    if (depth < 0).any():
        return "depth has negative values"
    if not ((depth > 0) & (depth < MAX_DEPTH_M)).any():
        return f"depth has no valid reading (every reading at or beyond {MAX_DEPTH_M:g} m)"
    return None
