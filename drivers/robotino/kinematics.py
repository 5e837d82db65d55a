"""Robotino omnidrive kinematics and odometry (docs/robotino.md, section 4).

Three wheels at distance rb from the centre, radius rw, gear ratio ``gear``;
k = 60 gear / (2 pi rw) motor rpm per m/s (about 5093 for a Robotino 3/4).
Wheel direction vectors d0 = (-sqrt(3)/2, 1/2), d1 = (0, -1), d2 = (sqrt(3)/2, 1/2).

- inverse (body velocity -> motor rpm): m_i = k (d_i . (vx, vy) + rb omega)
- forward (measured motor rpm -> body velocity):
  vx = (m2 - m0) / (sqrt(3) k), vy = (m0 + m2 - 2 m1) / (3 k),
  omega = (m0 + m1 + m2) / (3 k rb)
- odometry over a reading's elapsed time dt: yaw <- yaw + omega dt, then
  (x, y) <- (x, y) + R(yaw) (vx, vy) dt (heading first, then the body step rotated
  into the world); a gap over ``max_gap_s`` (1 s) is not integrated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from robotapp.common.types import Pose2D, Velocity

SQRT3 = math.sqrt(3.0)
WHEEL_DIRECTIONS: tuple[tuple[float, float], ...] = (
    (-SQRT3 / 2.0, 0.5),
    (0.0, -1.0),
    (SQRT3 / 2.0, 0.5),
)
MAX_MOTOR_RPM = 3000.0
MAX_ODOMETRY_GAP_S = 1.0


@dataclass(frozen=True)
class RobotinoGeometry:
    """rb: wheel distance from the centre (m), rw: wheel radius (m), gear: gear ratio,
    max_rpm: the motor-speed clamp."""

    rb: float
    rw: float
    gear: float
    max_rpm: float = MAX_MOTOR_RPM

    @property
    def k(self) -> float:
        """Motor rpm per m/s of wheel rim speed: k = 60 gear / (2 pi rw)."""
        return 60.0 * self.gear / (2.0 * math.pi * self.rw)


ROBOTINO3 = RobotinoGeometry(rb=0.175, rw=0.060, gear=32.0)  # also the Robotino 4
ROBOTINO2 = RobotinoGeometry(rb=0.132, rw=0.040, gear=16.0)
GEOMETRIES = {2: ROBOTINO2, 3: ROBOTINO3, 4: ROBOTINO3}


def motor_speeds(
    vx: float, vy: float, omega: float, geometry: RobotinoGeometry = ROBOTINO3
) -> tuple[float, float, float]:
    """Motor rpm (m0, m1, m2) for body velocity (vx, vy, omega): m_i = k (d_i . v + rb omega).

    Clamp: when any |m_i| exceeds ``geometry.max_rpm`` (3000), all three are scaled by
    the same factor max_rpm / max|m_i|, so the robot still moves in the commanded
    direction (vx : vy : omega kept), only slower. A non-finite input gives zeros.
    """
    if not (math.isfinite(vx) and math.isfinite(vy) and math.isfinite(omega)):
        return (0.0, 0.0, 0.0)
    k, rb = geometry.k, geometry.rb
    speeds = [k * (dx * vx + dy * vy + rb * omega) for dx, dy in WHEEL_DIRECTIONS]
    peak = max(abs(m) for m in speeds)
    if peak > geometry.max_rpm:
        scale = geometry.max_rpm / peak
        speeds = [m * scale for m in speeds]
    return (speeds[0], speeds[1], speeds[2])


def body_velocity(
    m0: float, m1: float, m2: float, geometry: RobotinoGeometry = ROBOTINO3
) -> Velocity:
    """Body velocity from motor rpm: vx = (m2 - m0) / (sqrt(3) k),
    vy = (m0 + m2 - 2 m1) / (3 k), omega = (m0 + m1 + m2) / (3 k rb)."""
    k, rb = geometry.k, geometry.rb
    return Velocity(
        (m2 - m0) / (SQRT3 * k),
        (m0 + m2 - 2.0 * m1) / (3.0 * k),
        (m0 + m1 + m2) / (3.0 * k * rb),
    )


def integrate(pose: Pose2D, velocity: Velocity, dt: float) -> Pose2D:
    """One odometry step: yaw' = yaw + omega dt, then (x, y) += R(yaw') (vx, vy) dt."""
    yaw = pose.yaw + velocity.omega * dt
    c, s = math.cos(yaw), math.sin(yaw)
    return Pose2D(
        pose.x + (c * velocity.vx - s * velocity.vy) * dt,
        pose.y + (s * velocity.vx + c * velocity.vy) * dt,
        yaw,
    )


class Odometry:
    """Integrates measured body velocities, each over the time since the previous one.

    ``update(t, v)`` integrates ``v`` over t - t_previous (the reading's elapsed time);
    the first reading, a gap over ``max_gap_s`` and a non-increasing time only set the
    time base (counted in ``gaps``); :meth:`restart` forgets the previous time (after the
    link was lost, so the outage is never integrated).
    """

    def __init__(self, start: Pose2D | None = None, max_gap_s: float = MAX_ODOMETRY_GAP_S) -> None:
        self.pose = start or Pose2D()
        self.max_gap_s = max_gap_s
        self.gaps = 0
        self._last: float | None = None

    def update(self, t: float, velocity: Velocity) -> Pose2D:
        if self._last is not None:
            dt = t - self._last
            if 0.0 < dt <= self.max_gap_s:
                self.pose = integrate(self.pose, velocity, dt)
            else:
                self.gaps += 1
        self._last = t
        return self.pose

    def restart(self) -> None:
        self._last = None
