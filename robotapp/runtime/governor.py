"""The motion governor: the only writer to the base.

Every period T = 1 / rate_hz it sends one command u_k to the base:

- u_k = 0 when the behaviour has been silent for longer than ``command_timeout_s``,
  when the newest perception estimate is older than ``perception_timeout_s``,
  on bumper contact, after a driver error (until ``recover_s`` of zeros went
  through), and at shutdown. These safety stops bypass the ramp: zero at once.
- otherwise u_k = limit(r, u_{k-1}): the behaviour's request r with its planar
  speed |(vx, vy)| clamped to v_max (direction kept) and |omega| to omega_max,
  then the change from the previous command clamped to |du_xy| <= a_max T and
  |d omega| <= alpha_max T, so speed and acceleration limits hold for any input.

A driver error stops the motors first (``base.stop()``), then the governor backs
off (T, 2T, 4T, ... up to ``max_backoff_s``) before it tries again.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import Awaitable
from dataclasses import dataclass
from typing import TypeVar

from robotapp.common.limited_log import LimitedLogger
from robotapp.common.options import option
from robotapp.common.types import ZERO_VELOCITY, BaseState, Velocity
from robotapp.drivers.base import MobileBase
from robotapp.drivers.clock import Clock
from robotapp.runtime.events import EventLog

T = TypeVar("T")

log = logging.getLogger("robotapp.motion")


async def _within(awaitable: Awaitable[T], seconds: float) -> T:
    """``await awaitable`` for at most ``seconds`` (TimeoutError after). asyncio.timeout,
    not wait_for: Python 3.11's wait_for can swallow a cancellation that arrives as the
    inner call completes, which would leave the governor's loop uncancellable."""
    async with asyncio.timeout(seconds):
        return await awaitable


@dataclass
class MotionConfig:
    """``[motion]``: the governor's rate and limits (the app's policy, below the base's own)."""

    rate_hz: float = option(10.0, "commands per second sent to the base", min=2.0, max=100.0)
    max_speed_mps: float = option(
        0.6, "planar speed limit |(vx, vy)|", min=0.0, max=2.0, min_exclusive=True
    )
    max_omega_radps: float = option(
        1.2, "turn-rate limit |omega|", min=0.0, max=6.3, min_exclusive=True
    )
    max_accel_mps2: float = option(
        0.4, "planar acceleration limit |d(vx, vy)/dt|", min=0.0, max=5.0, min_exclusive=True
    )
    max_alpha_radps2: float = option(
        1.5, "angular acceleration limit |d omega/dt|", min=0.0, max=20.0, min_exclusive=True
    )
    command_timeout_s: float = option(
        0.5, "zero when the behaviour sent no request for this long", min=0.01, max=5.0
    )
    perception_timeout_s: float = option(
        0.6, "zero when the newest perception estimate is older than this", min=0.01, max=5.0
    )
    recover_s: float = option(
        1.0, "after a driver error, zeros for this long before motion resumes", min=0.0, max=30.0
    )
    max_backoff_s: float = option(
        2.0, "longest wait between retries after driver errors", min=0.05, max=60.0
    )


def limit(request: Velocity, previous: Velocity, config: MotionConfig) -> Velocity:
    """Clamp ``request`` to the speed limits, then its change from ``previous`` to the
    acceleration limits over one period. A non-finite request is treated as zero."""
    if not request.is_finite():
        request = ZERO_VELOCITY
    if not previous.is_finite():
        previous = ZERO_VELOCITY
    period = 1.0 / config.rate_hz
    vx, vy = request.vx, request.vy
    speed = math.hypot(vx, vy)
    if speed > config.max_speed_mps:
        scale = config.max_speed_mps / speed
        vx, vy = vx * scale, vy * scale
    omega = max(-config.max_omega_radps, min(config.max_omega_radps, request.omega))
    dvx, dvy = vx - previous.vx, vy - previous.vy
    step = math.hypot(dvx, dvy)
    max_step = config.max_accel_mps2 * period
    if step > max_step:
        scale = max_step / step
        vx, vy = previous.vx + dvx * scale, previous.vy + dvy * scale
    max_turn_step = config.max_alpha_radps2 * period
    omega = previous.omega + max(-max_turn_step, min(max_turn_step, omega - previous.omega))
    return Velocity(vx, vy, omega)


class MotionGovernor:
    """Sends one clamped command per period; zero whenever it is not safe to move."""

    def __init__(
        self,
        config: MotionConfig,
        base: MobileBase,
        clock: Clock,
        events: EventLog | None = None,
    ) -> None:
        self.config = config
        self.base = base
        self.clock = clock
        self.events = events or EventLog(None)
        self.period = 1.0 / config.rate_hz
        self._request: Velocity | None = None
        self._request_time = -math.inf
        self._perception_stamp = -math.inf
        self._last_sent = ZERO_VELOCITY
        self._error_until = -math.inf  # zeros until then, after a driver error
        self._next_try = -math.inf  # no base call before then (backoff)
        self._consecutive_errors = 0
        self._error_log = LimitedLogger(log, first=3, every=50)  # per streak of failures
        self._shutting_down = False
        self.reason = "starting"
        self.last_state: BaseState | None = None
        self.last_tick = clock.now()
        self.alive_at = time.monotonic()  # real time of the last tick, for the watchdog
        self.sent = 0
        self.errors = 0
        self.overruns = 0
        self._task: asyncio.Task[None] | None = None

    @property
    def last_sent(self) -> Velocity:
        """The command in force: the last one the base took (zero before the first, after a
        driver error stopped the motors, and after shutdown)."""
        return self._last_sent

    # -- inputs -----------------------------------------------------------------
    def request(self, velocity: Velocity) -> None:
        """The behaviour's wish for the next commands (kept until it is renewed or times out)."""
        self._request = velocity
        self._request_time = self.clock.now()

    def perception_updated(self, stamp: float) -> None:
        """A perception estimate for a frame captured at ``stamp`` arrived."""
        self._perception_stamp = max(self._perception_stamp, stamp)

    # -- decision ---------------------------------------------------------------
    def decide(self, now: float, state: BaseState | None) -> tuple[Velocity, str]:
        """The command for this period and why: "ok", or the reason for a zero."""
        if self._shutting_down:
            return ZERO_VELOCITY, "shutdown"
        if now < self._error_until:
            return ZERO_VELOCITY, "driver_error"
        if state is None:
            return ZERO_VELOCITY, "driver_error"
        if state.bumper:
            return ZERO_VELOCITY, "bumper"
        if self._request is None or now - self._request_time > self.config.command_timeout_s:
            return ZERO_VELOCITY, "silent"
        if now - self._perception_stamp > self.config.perception_timeout_s:
            return ZERO_VELOCITY, "stale_perception"
        if not self._request.is_finite():
            return ZERO_VELOCITY, "invalid_request"
        return limit(self._request, self._last_sent, self.config), "ok"

    # -- loop -------------------------------------------------------------------
    async def tick(self) -> Velocity | None:
        """One period: read the base, decide, send. Returns the command sent, or None
        while backing off after driver errors."""
        now = self.clock.now()
        self.last_tick = now
        self.alive_at = time.monotonic()
        if now < self._next_try:
            return None
        timeout = self.period / 2
        state: BaseState | None = None
        try:
            state = await _within(self.base.state(), timeout)
            self.last_state = state
            if self._consecutive_errors:  # the base answers again: zeros for recover_s first
                self._error_until = max(self._error_until, now + self.config.recover_s)
        except Exception as exc:  # a driver failing in any way must stop the robot
            await self._driver_failed("state", exc)
        command, reason = self.decide(self.clock.now(), state)
        self._set_reason(reason)
        try:
            await _within(self.base.set_velocity(command.vx, command.vy, command.omega), timeout)
        except Exception as exc:
            await self._driver_failed("set_velocity", exc)
            return None
        self._last_sent = command
        self.sent += 1
        if state is not None:
            self._consecutive_errors = 0
            self._error_log.reset()
        return command

    async def run(self) -> None:
        """Tick at the fixed rate on an absolute schedule until cancelled."""
        next_tick = self.clock.now()
        while True:
            await self.tick()
            next_tick += self.period
            delay = next_tick - self.clock.now()
            if delay < -self.period:
                self.overruns += 1
                next_tick = self.clock.now()
                delay = 0.0
            await self.clock.sleep(delay)

    def start(self) -> asyncio.Task[None]:
        """Run the loop in a task of the running event loop."""
        self._task = asyncio.create_task(self.run(), name="motion-governor")
        return self._task

    async def shutdown(self, timeout: float = 0.3) -> bool:
        """Stop the loop, then send zero (the first step of any shutdown), so no command
        still in flight can land after the zero. True if the base took it."""
        self._shutting_down = True
        self._set_reason("shutdown")
        if self._task is not None and not self._task.done():
            self._task.cancel()
            await asyncio.wait([self._task], timeout=timeout)
        try:
            await _within(self.base.set_velocity(0.0, 0.0, 0.0), timeout)
        except Exception as exc:
            log.error("could not send zero velocity at shutdown: %s", exc)
            try:
                await _within(self.base.stop(), timeout)
            except Exception as exc2:
                log.error("base.stop() failed at shutdown too: %s", exc2)
                return False
        self._last_sent = ZERO_VELOCITY
        return True

    # -- internals --------------------------------------------------------------
    async def _driver_failed(self, call: str, exc: BaseException) -> None:
        self.errors += 1
        self._consecutive_errors += 1
        now = self.clock.now()
        self._error_until = now + self.config.recover_s
        backoff = min(self.period * 2 ** (self._consecutive_errors - 1), self.config.max_backoff_s)
        self._next_try = now + backoff if self._consecutive_errors > 1 else now
        self._last_sent = ZERO_VELOCITY  # resume from rest: the base may have stopped itself
        self._set_reason("driver_error")
        self._error_log.error(
            "base %s failed (%s: %s), %d in a row; stopping motors, retry in %.2f s",
            *(call, type(exc).__name__, exc, self._consecutive_errors, backoff),
        )
        try:
            await _within(self.base.stop(), self.period / 2)
        except Exception as stop_exc:
            log.debug("base.stop() after error failed too: %s", stop_exc)

    def _set_reason(self, reason: str) -> None:
        if reason != self.reason:
            log.info("motion: %s -> %s", self.reason, reason)
            self.events.emit("motion", state=reason, previous=self.reason)
            self.reason = reason
