"""KinematicBase: a holonomic kinematic base with velocity and acceleration limits.

Model, per integration step dt (at most 10 ms), the Robotino drive daemon's
(:class:`~robotapp.common.stopping.DriveDaemon`; the defaults of
:class:`~robotapp.drivers.sim.config.BaseLimitsConfig` are the daemon's): the commanded
body velocity u = (vx, vy, omega) is scaled by the speed profile's factor s
(``speed_profile``: normal 1, medium 0.75, slow 0.5, snake 0.25) and clamped to
|vx|, |vy| <= v_max and |omega| <= omega_max; the actual velocity v follows that target at
the acceleration ramps, v <- v + clip(s u - v, -a dt, a dt) (alpha for omega), slowing
down as well as speeding up (a zero from 0.5 m/s at 0.4 m/s^2: 1.25 s, 0.31 m); the
odometry pose integrates
heading first, then the body-frame step rotated into the world:
yaw <- yaw + omega dt, (x, y) <- (x, y) + R(yaw) (vx, vy) dt.
Like a real Robotino, the base stops (u = 0) when no command arrived for
``command_timeout_s``. ``press_bumper()`` simulates contact; the bumper then
reads true and the base stops until ``release_bumper()``. ``trace`` receives one line
per command (:mod:`robotapp.drivers.velocity_trace`; the zero of ``close()`` has source "close").
"""

from __future__ import annotations

import math

from robotapp.common.stopping import DriveDaemon, speed_factor
from robotapp.common.types import BaseState, Pose2D, Velocity
from robotapp.drivers.base import MobileBase
from robotapp.drivers.clock import Clock
from robotapp.drivers.sim.config import BaseLimitsConfig, KinematicBaseConfig
from robotapp.drivers.velocity_trace import VelocityTrace

_MAX_STEP_S = 0.01


class KinematicBase(MobileBase):
    """Simulated holonomic base integrating odometry on the given clock."""

    def __init__(self, config: BaseLimitsConfig, clock: Clock, start: Pose2D | None = None) -> None:
        """``start`` defaults to the pose of a :class:`KinematicBaseConfig`
        (``start_x_m``, ``start_y_m``, ``start_yaw_deg``), else the origin."""
        self.config = config
        self.clock = clock
        self._daemon = DriveDaemon(
            config.max_speed_mps,
            config.max_omega_radps,
            config.max_accel_mps2,
            config.max_alpha_radps2,
            speed_factor(config.speed_profile),
        )
        if start is None:
            if isinstance(config, KinematicBaseConfig):
                start = config.start_pose()
            else:
                start = Pose2D(0.0, 0.0, 0.0)
        self._pose = start
        self._velocity = Velocity()
        self._command = Velocity()
        self._last_command_time = -math.inf
        self._last_update = clock.now()
        self._bumper = False
        self._trace: VelocityTrace | None = None
        self._trace_source = "command"  # "close" from close() on
        self.commands: list[tuple[float, Velocity]] = []  # last commands, for inspection
        self.command_count = 0

    async def open(self) -> None:
        """Open the ``trace`` file, when configured (DriverError naming it on failure)."""
        self._trace_source = "command"
        if self.config.trace and self._trace is None:
            self._trace = VelocityTrace(self.config.trace)

    def _integrate(self, now: float) -> None:
        """Advance velocity and pose from the last update to ``now``."""
        cfg = self.config
        t = self._last_update
        while t < now:
            dt = min(_MAX_STEP_S, now - t)
            commanded = self._command
            if self._bumper or t - self._last_command_time > cfg.command_timeout_s:
                commanded = Velocity()
            target = self._daemon.target(commanded.vx, commanded.vy, commanded.omega)
            v = self._velocity
            vx, vy, om = self._daemon.step((v.vx, v.vy, v.omega), target, dt)
            self._velocity = Velocity(vx, vy, om)
            p = self._pose
            yaw = p.yaw + om * dt
            c, s = math.cos(yaw), math.sin(yaw)
            self._pose = Pose2D(p.x + (c * vx - s * vy) * dt, p.y + (s * vx + c * vy) * dt, yaw)
            t += dt
        self._last_update = max(self._last_update, now)

    async def set_velocity(self, vx: float, vy: float, omega: float) -> None:
        now = self.clock.now()
        self._integrate(now)
        self._command = Velocity(float(vx), float(vy), float(omega))
        self._last_command_time = now
        self.command_count += 1
        self.commands.append((now, self._command))
        del self.commands[:-1000]
        if self._trace is not None:
            self._trace.write(now, self._command, self._trace_source)

    async def state(self) -> BaseState:
        now = self.clock.now()
        self._integrate(now)
        return BaseState(stamp=now, pose=self._pose, velocity=self._velocity, bumper=self._bumper)

    def press_bumper(self) -> None:
        """Simulate bumper contact: the bumper reads true and the base stops."""
        self._bumper = True

    def release_bumper(self) -> None:
        self._bumper = False

    async def close(self) -> None:
        """Stop (traced with source "close"), then close the trace file."""
        self._trace_source = "close"
        await self.stop()
        if self._trace is not None:
            self._trace.close()
            self._trace = None
