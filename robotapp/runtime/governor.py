"""The motion governor: the only writer to the base.

Every period T = 1 / rate_hz it sends one command u_k to the base:

- u_k = 0 (a safety stop) on shutdown, after a driver error (until ``recover_s`` of zeros
  went through), on bumper contact, when an input the motion depends on is overdue (the
  deadline rule below), on frozen odometry, and when the behaviour has been silent for
  longer than ``command_timeout_s``. Safety stops bypass the ramp: zero at once.
- otherwise u_k = limit(r, u_{k-1}): the behaviour's request r with its planar
  speed |(vx, vy)| clamped to v_max (direction kept) and |omega| to omega_max,
  then the change from the previous command clamped to |du_xy| <= a_max T and
  |d omega| <= alpha_max T, so speed and acceleration limits hold for any input.

The deadline rule: each input is due one expected interval after the previous one
arrived, and overdue ``input_grace_s`` (0.1 s) after that; the governor commands zero at
that moment (it wakes for it between its periods while the robot moves; a wake-up
only ever sends a zero), so the zero reaches the base within 0.2 s of the due time
whatever ``rate_hz`` is:

- a camera frame (the app reports each usable one, :meth:`MotionGovernor.frame_arrived`,
  by its capture stamp): due every 1 / ``DepthCamera.nominal_fps``; for a camera that
  does not say, every median interval of its recent frames, and before there are enough
  of them every 1 / ``default_camera_rate_hz``. Reason ``stale_camera``;
- a perception estimate (by its arrival): due every max(frame interval, median of the
  recent estimate intervals), so a perception slower than the camera is not a fault;
  besides, the newest estimate's frame may be no older than ``perception_timeout_s``.
  Reason ``stale_perception``;
- an odometry reading (``BaseState.stamp``): due ``odometry_period_s`` after the reading
  in hand. Reason ``stale_odometry``.

Frozen odometry: while the command in force is a motion (|(vx, vy)| >= 0.05 m/s or
|omega| >= 0.1 rad/s, counted from ``ODOMETRY_START_GRACE_S`` after it began, for the
acceleration), an odometry pose that has not changed for ``odometry_stall_s`` is a fault
(``frozen_odometry``, logged once): zeros for ``recover_s``, then one more try; a second
stall stops the robot until the odometry moves. Any change of the pose clears the fault.

Stopping is not instant (:mod:`robotapp.common.stopping`): the zero reaches the base up
to t_r after the moment it is decided, and the base then slows at a = ``stop_decel_mps2``
(the drive daemon's ramp, 0.4 m/s^2), so from speed v it goes on for
d(v) = v t_r + v^2 / (2 a). With t_r = P_e + ``input_grace_s`` + T + ``stop_latency_s``
(P_e the estimates' due interval: should the next estimate never come, the
stale_perception zero is that much later), the planar speed of a command that drives
forward (vx > 0) is capped, when the app reports the clearance ahead
(:meth:`MotionGovernor.clearance_updated`, c metres from the base's centre in the frame
captured at t_c), to

    v_cap = v_fit(c - ``obstacle_margin_m`` - v (t - t_c)),
    v_fit(D) = -a t_r + sqrt((a t_r)^2 + 2 a D)

(v the larger of the command in force and the odometry's speed; the term v (t - t_c) is
the way driven since the frame). A cap below the command applies at once (braking is
never ramped); a cap under 0.05 m/s stops the translation (reason ``obstacle``, turning in
place stays allowed); a partial cap keeps reason "ok" and says so in the detail. The
safety stops' details add the stopping distance and time at the odometry's speed.

Scaled speed: a drive daemon whose ``[omnidrive] speed`` is not "normal" scales every
command (medium 0.75, slow 0.5, snake 0.25). The governor compares the odometry's path
length with the commanded one (:class:`~robotapp.common.stopping.SpeedRatio`) over
``scaled_speed_window_s`` of readings taken while the command in force (>= 0.05 m/s) had
been steady for ``scaled_speed_settle_s``; a ratio r under ``scaled_speed_ratio`` (and
above 0.1: less is frozen odometry's business) is a warning, not a stop (the robot moves
slower than asked, and stops within less, never more): :attr:`MotionGovernor.warning`
("scaled_speed: odometry shows 0.50 of the commanded speed (drive daemon speed profile
'slow'?)"), appended to :attr:`~MotionGovernor.status_text`, logged and emitted
(``scaled_speed``) once when it begins and once when a window shows r back above the
threshold.

:attr:`MotionGovernor.reason` is the short reason ("ok", "stale_camera", ...);
:attr:`MotionGovernor.status_text` adds why, for STATUS= (e.g.
``stale_perception: no estimate for 0.31 s (due every 0.067 s)``).

A driver error stops the motors first (``base.stop()``), then the governor backs
off (T, 2T, 4T, ... up to ``max_backoff_s``) before it tries again.
"""

from __future__ import annotations

import asyncio
import logging
import math
import statistics
import time
from collections import deque
from collections.abc import Awaitable
from typing import TypeVar

from robotapp.common.limited_log import LimitedLogger
from robotapp.common.stopping import (
    SpeedRatio,
    profile_for_ratio,
    speed_within,
    stopping_distance,
    stopping_time,
)
from robotapp.common.types import ZERO_VELOCITY, BaseState, Pose2D, Velocity
from robotapp.drivers.base import MobileBase
from robotapp.drivers.clock import Clock
from robotapp.runtime.events import EventLog
from robotapp.runtime.motion_config import MotionConfig

T = TypeVar("T")

log = logging.getLogger("robotapp.motion")

#: A command in force at least this fast is a motion, for the frozen-odometry check.
MOVING_MPS = 0.05
MOVING_RADPS = 0.1
#: The frozen-odometry check starts this long after a motion began (the base accelerates).
ODOMETRY_START_GRACE_S = 0.3
#: A pose that moved less than this (m and rad) since the last change has not changed.
ODOMETRY_MOVED = 1e-4
#: Stalls before the robot stays stopped until the odometry moves (the first, then a retry).
ODOMETRY_TRIES = 2
#: Intervals measured to learn an input's rate (the median of the last ones), and how many
#: are needed before the measurement is used.
RATE_WINDOW = 15
RATE_MIN_SAMPLES = 3
#: Once a camera's rate is measured, a frame interval longer than this many times it is a
#: gap, not learnt (InputRate).
RATE_LEARN_FACTOR = 2.0
#: A deadline wake-up comes this much after the deadline, so the check sees it passed.
_WAKE_EPS_S = 1e-4


async def _within(awaitable: Awaitable[T], seconds: float) -> T:
    """``await awaitable`` for at most ``seconds`` (TimeoutError after). asyncio.timeout,
    not wait_for: Python 3.11's wait_for can swallow a cancellation that arrives as the
    inner call completes, which would leave the governor's loop uncancellable."""
    async with asyncio.timeout(seconds):
        return await awaitable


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


def planar(v: Velocity) -> float:
    """|(vx, vy)|, 0 for a non-finite velocity."""
    speed = math.hypot(v.vx, v.vy)
    return speed if math.isfinite(speed) else 0.0


def is_motion(command: Velocity) -> bool:
    """A command fast enough that the odometry must show it (the frozen-odometry check)."""
    return math.hypot(command.vx, command.vy) >= MOVING_MPS or abs(command.omega) >= MOVING_RADPS


def _moved(a: Pose2D, b: Pose2D) -> bool:
    turn = math.remainder(b.yaw - a.yaw, math.tau) if math.isfinite(b.yaw - a.yaw) else math.inf
    return math.hypot(b.x - a.x, b.y - a.y) > ODOMETRY_MOVED or abs(turn) > ODOMETRY_MOVED


class InputRate:
    """When an input last arrived and how often it is due: every ``nominal`` s when its
    source says, else the median of its last ``RATE_WINDOW`` intervals once there are
    ``RATE_MIN_SAMPLES``, else every ``default`` s. Learnt are intervals up to
    ``max_interval`` and, with ``learn_factor`` k, once the rate is measured, up to k times
    it: a longer one is a gap (the deadline passed), not the rate. For camera frames (a
    sensor's rate is fixed), so a camera that drops most of its frames is never taken for
    a slow one; not for estimates, whose rate follows the perception's load."""

    def __init__(
        self, default: float, max_interval: float, learn_factor: float | None = None
    ) -> None:
        self.default = default
        self.max_interval = max_interval
        self.learn_factor = learn_factor
        self.nominal: float | None = None
        self.last = -math.inf  # when the newest arrived
        self._intervals: deque[float] = deque(maxlen=RATE_WINDOW)

    @property
    def seen(self) -> bool:
        return math.isfinite(self.last)

    def arrived(self, t: float) -> None:
        gap = t - self.last
        limit = self.max_interval
        if self.learn_factor is not None and len(self._intervals) >= RATE_MIN_SAMPLES:
            limit = min(limit, self.learn_factor * statistics.median(self._intervals))
        if 0.0 < gap <= limit:
            self._intervals.append(gap)
        self.last = max(self.last, t)

    def period(self) -> float:
        if self.nominal is not None:
            return self.nominal
        if len(self._intervals) >= RATE_MIN_SAMPLES:
            return statistics.median(self._intervals)
        return self.default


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
        default_period = 1.0 / config.default_camera_rate_hz
        self._frames = InputRate(default_period, config.perception_timeout_s, RATE_LEARN_FACTOR)
        self._estimates = InputRate(default_period, config.perception_timeout_s)
        self._last_sent = ZERO_VELOCITY
        self._error_until = -math.inf  # zeros until then, after a driver error
        self._error_text = ""
        self._next_try = -math.inf  # no base call before then (backoff)
        self._consecutive_errors = 0
        self._error_log = LimitedLogger(log, first=3, every=50)  # per streak of failures
        self._shutting_down = False
        # frozen odometry: the pose at its last change and when; when the motion in force
        # began; the fault (its text, zeros until, stalls so far; None: no fault)
        self._odom_pose: Pose2D | None = None
        self._odom_moved_at = -math.inf
        self._moving_since: float | None = None
        self._frozen: str | None = None
        self._frozen_until = -math.inf
        self._frozen_stalls = 0
        # the clearance ahead (m, from the base's centre) and its frame's stamp; None: unknown
        self._clearance: tuple[float, float] | None = None
        self._speed_ratio = SpeedRatio(config.scaled_speed_window_s, config.scaled_speed_settle_s)
        self.warning = ""  # "scaled_speed: ..." while the odometry shows a scaled speed
        self.reason = "starting"
        self.detail = ""
        self.last_state: BaseState | None = None
        self.last_tick = clock.now()
        self.alive_at = time.monotonic()  # real time of the last tick, for the watchdog
        self.sent = 0
        self.errors = 0
        self.overruns = 0
        self.deadline_stops = 0  # zeros sent between periods, the moment an input was overdue
        self._task: asyncio.Task[None] | None = None

    @property
    def last_sent(self) -> Velocity:
        """The command in force: the last one the base took (zero before the first, after a
        driver error stopped the motors, and after shutdown)."""
        return self._last_sent

    @property
    def status_text(self) -> str:
        """The reason with why, for STATUS=: ``ok``, ``stale_camera: no frame for ...``,
        then ``; `` and the warning, when there is one (``ok; scaled_speed: ...``)."""
        text = f"{self.reason}: {self.detail}" if self.detail else self.reason
        return f"{text}; {self.warning}" if self.warning else text

    @property
    def speed_ratio(self) -> float | None:
        """The odometry's speed over the steady commanded speed (None: not measured yet)."""
        return self._speed_ratio.ratio

    def reaction_s(self) -> float:
        """t_r of the stopping distance (module docstring): P_e + grace + T + latency."""
        cfg = self.config
        return self._estimate_period() + cfg.input_grace_s + self.period + cfg.stop_latency_s

    def stopping_distance(self, speed_mps: float) -> float:
        """d(v) = v t_r + v^2 / (2 a) with this governor's t_r and ``stop_decel_mps2``."""
        return stopping_distance(speed_mps, self.reaction_s(), self.config.stop_decel_mps2)

    # -- inputs -----------------------------------------------------------------
    def request(self, velocity: Velocity) -> None:
        """The behaviour's wish for the next commands (kept until it is renewed or times out)."""
        self._request = velocity
        self._request_time = self.clock.now()

    def perception_updated(self, stamp: float) -> None:
        """A perception estimate for a frame captured at ``stamp`` arrived."""
        self._perception_stamp = max(self._perception_stamp, stamp)
        self._estimates.arrived(self.clock.now())

    def camera_started(self, nominal_fps: float | None) -> None:
        """The camera (re)started; it delivers ``nominal_fps`` frames a second, or None when
        it cannot say (then its frames are measured)."""
        ok = nominal_fps is not None and math.isfinite(nominal_fps) and nominal_fps > 0
        self._frames.nominal = 1.0 / nominal_fps if ok and nominal_fps else None

    def frame_arrived(self, stamp: float) -> None:
        """The camera delivered a usable frame captured at ``stamp``."""
        now = self.clock.now()
        self._frames.arrived(min(stamp, now) if math.isfinite(stamp) else now)

    def clearance_updated(self, distance_m: float | None, stamp: float) -> None:
        """The free distance ahead (m, from the base's centre, in the driving corridor) in
        the frame captured at ``stamp``: None when nothing is in the corridor (no cap), NaN
        counts as no clearance (0 m). The newest frame's wins."""
        if self._clearance is not None and stamp < self._clearance[1]:
            return
        if distance_m is None:
            self._clearance = None
            return
        value = float(distance_m)
        self._clearance = (0.0 if math.isnan(value) else value, stamp)

    def halt(self) -> None:
        """Every command from now on is zero (a shutdown began). Synchronous: the first
        thing a stop request or a signal does."""
        self._shutting_down = True

    # -- decision ---------------------------------------------------------------
    def decide(self, now: float, state: BaseState | None) -> tuple[Velocity, str]:
        """The command for this period and why: "ok", or the reason for a zero."""
        command, reason, _ = self.judge(now, state)
        return command, reason

    def judge(self, now: float, state: BaseState | None) -> tuple[Velocity, str, str]:
        """:meth:`decide` with the reason's detail (STATUS=): (command, reason, detail)."""
        if self._shutting_down:
            return ZERO_VELOCITY, "shutdown", ""
        if now < self._error_until or state is None:
            return ZERO_VELOCITY, "driver_error", self._error_text
        command, reason, detail = self._judge_moving(now, state)
        if command.is_zero() and reason not in ("ok", "obstacle"):
            return command, reason, detail + self._stopping_note(state)
        return command, reason, detail

    def _judge_moving(self, now: float, state: BaseState) -> tuple[Velocity, str, str]:
        """:meth:`judge` past the driver checks: the safety stops, then the request."""
        if state.bumper:
            return ZERO_VELOCITY, "bumper", "bumper contact"
        stale = self._overdue(now, state)
        if stale is not None:
            return ZERO_VELOCITY, *stale
        if self._frozen is not None:
            if now < self._frozen_until:
                return (
                    ZERO_VELOCITY,
                    "frozen_odometry",
                    (f"{self._frozen}; trying again in {self._frozen_until - now:.1f} s"),
                )
            if self._frozen_stalls >= ODOMETRY_TRIES:
                return (
                    ZERO_VELOCITY,
                    "frozen_odometry",
                    (f"{self._frozen}; stopped until the odometry moves"),
                )
        if self._request is None:
            return ZERO_VELOCITY, "silent", "no request yet"
        silent_for = now - self._request_time
        if silent_for > self.config.command_timeout_s:
            return (
                ZERO_VELOCITY,
                "silent",
                (f"no request for {silent_for:.2f} s (limit {self.config.command_timeout_s:g} s)"),
            )
        if not self._request.is_finite():
            return ZERO_VELOCITY, "invalid_request", f"{self._request}"
        return self._obstacle_cap(now, state, limit(self._request, self._last_sent, self.config))

    def _obstacle_cap(
        self, now: float, state: BaseState, command: Velocity
    ) -> tuple[Velocity, str, str]:
        """``command`` with its planar speed capped to v_cap when it drives forward and the
        clearance is known (module docstring): (command, "ok" or "obstacle", detail)."""
        if self._clearance is None or command.vx <= 0.0:
            return command, "ok", ""
        clearance, stamp = self._clearance
        cfg = self.config
        speed = planar(command)
        moving = max(planar(self._last_sent), planar(state.velocity))
        age = max(0.0, now - stamp)
        free = clearance - cfg.obstacle_margin_m - moving * age
        cap = speed_within(free, self.reaction_s(), cfg.stop_decel_mps2)
        if speed <= cap:
            return command, "ok", ""
        why = (
            f"clearance {clearance:.2f} m ({age:.2f} s old), {max(0.0, free):.2f} m free after "
            f"the {cfg.obstacle_margin_m:g} m margin; stopping from {cap:.2f} m/s takes "
            f"{self.stopping_distance(cap):.2f} m"
        )
        if cap < MOVING_MPS:
            return Velocity(0.0, 0.0, command.omega), "obstacle", why
        scale = cap / speed
        capped = Velocity(command.vx * scale, command.vy * scale, command.omega)
        return capped, "ok", f"speed capped to {cap:.2f} m/s: {why}"

    def _stopping_note(self, state: BaseState) -> str:
        """``; stopping from v m/s: about d m, t s`` at the odometry's (or the command's)
        speed while moving, else nothing."""
        speed = max(planar(state.velocity), planar(self._last_sent))
        if speed < MOVING_MPS:
            return ""
        cfg = self.config
        seconds = stopping_time(speed, cfg.stop_latency_s, cfg.stop_decel_mps2)
        distance = stopping_distance(speed, cfg.stop_latency_s, cfg.stop_decel_mps2)
        return f"; stopping from {speed:.2f} m/s: about {distance:.2f} m, {seconds:.1f} s"

    def _overdue(self, now: float, state: BaseState) -> tuple[str, str] | None:
        """(reason, detail) for the first input past its deadline (module docstring), or None."""
        cfg, grace = self.config, self.config.input_grace_s
        age = now - state.stamp
        if not age < cfg.odometry_period_s + grace:  # NaN too
            return "stale_odometry", (
                f"newest odometry reading {age:.2f} s old (due every {cfg.odometry_period_s:g} s)"
            )
        if self._frames.seen:
            period, age = self._frames.period(), now - self._frames.last
            if age >= period + grace:
                return "stale_camera", f"no frame for {age:.2f} s (due every {period:.3f} s)"
        if not self._estimates.seen:
            return "stale_perception", "no estimate yet"
        period, age = self._estimate_period(), now - self._estimates.last
        if age >= period + grace:
            return "stale_perception", f"no estimate for {age:.2f} s (due every {period:.3f} s)"
        age = now - self._perception_stamp
        if age > cfg.perception_timeout_s:
            return "stale_perception", (
                f"newest estimate is of a frame {age:.2f} s old "
                f"(limit {cfg.perception_timeout_s:g} s)"
            )
        return None

    def _estimate_period(self) -> float:
        """Estimates are due as often as frames, or as their own recent rate when slower."""
        frames = self._frames
        floor = frames.period() if frames.seen or frames.nominal is not None else 0.0
        return max(floor, self._estimates.period())

    def next_deadline(self) -> float | None:
        """The earliest moment an input becomes overdue (or the behaviour silent, or the
        odometry frozen) while a command other than zero is in force; None otherwise."""
        if self._last_sent.is_zero() or self._shutting_down:
            return None
        cfg, grace = self.config, self.config.input_grace_s
        times = [
            self._request_time + cfg.command_timeout_s,
            self._estimates.last + self._estimate_period() + grace,
            self._perception_stamp + cfg.perception_timeout_s,
        ]
        if self._frames.seen:
            times.append(self._frames.last + self._frames.period() + grace)
        if self.last_state is not None:
            times.append(self.last_state.stamp + cfg.odometry_period_s + grace)
        if self._moving_since is not None:
            start = self._moving_since + ODOMETRY_START_GRACE_S
            times.append(max(self._odom_moved_at, start) + cfg.odometry_stall_s)
        finite = [t for t in times if math.isfinite(t)]
        return min(finite) if finite else None

    # -- loop -------------------------------------------------------------------
    async def tick(self) -> Velocity | None:
        """One period: read the base, decide, send. Returns the command sent, or None
        while backing off after driver errors."""
        now = self.clock.now()
        self.last_tick = now
        self.alive_at = time.monotonic()
        if now < self._next_try:
            return None
        state = await self._read_state(now)
        command, reason, detail = self.judge(self.clock.now(), state)
        self._set_reason(reason, detail)
        if not await self._send(command):
            return None
        if state is not None:
            self._consecutive_errors = 0
            self._error_log.reset()
        return command

    async def check_deadlines(self) -> Velocity | None:
        """Between two periods, at an input's deadline (:meth:`next_deadline`): zero at once
        if it is still missing. Never sends anything else (the ramp is per period). Returns
        the zero sent, or None."""
        now = self.clock.now()
        if now < self._next_try or self._last_sent.is_zero():
            return None
        state = await self._read_state(now)
        if state is None:  # the driver failed: the motors were stopped
            return None
        command, reason, detail = self.judge(self.clock.now(), state)
        if not command.is_zero():
            return None
        self._set_reason(reason, detail)
        if not await self._send(ZERO_VELOCITY):
            return None
        self.deadline_stops += 1
        return ZERO_VELOCITY

    async def run(self) -> None:
        """Tick at the fixed rate on an absolute schedule until cancelled; between ticks,
        wake at each input's deadline while the robot moves."""
        next_tick = self.clock.now()
        while True:
            await self.tick()
            next_tick += self.period
            if next_tick - self.clock.now() < -self.period:
                self.overruns += 1
                next_tick = self.clock.now()
            await self._sleep_until(next_tick)

    async def _sleep_until(self, when: float) -> None:
        """Sleep until ``when`` (the next period), checking each deadline before it as it
        comes; one that passed already (during the tick) is checked at once, once."""
        overdue_checked = False
        while True:
            now = self.clock.now()
            deadline = self.next_deadline()
            if deadline is None or deadline >= when or (deadline <= now and overdue_checked):
                await self.clock.sleep(when - now)
                return
            if deadline > now:
                await self.clock.sleep(deadline - now + _WAKE_EPS_S)
            else:
                overdue_checked = True
            await self.check_deadlines()

    def start(self) -> asyncio.Task[None]:
        """Run the loop in a task of the running event loop."""
        self._task = asyncio.create_task(self.run(), name="motion-governor")
        return self._task

    async def shutdown(self, timeout: float = 0.3) -> bool:
        """Stop the loop, then send zero (the first step of any shutdown), so no command
        still in flight can land after the zero. True if the base took it."""
        self.halt()
        self._set_reason("shutdown")
        if self._task is not None and not self._task.done():
            self._task.cancel()
            await asyncio.wait([self._task], timeout=timeout)
        return await self.final_zero(timeout)

    async def final_zero(self, timeout: float) -> bool:
        """Zero now, bounded by ``timeout`` (then ``base.stop()``, bounded too); every later
        command is zero as well. True if the base took it."""
        self.halt()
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
        self._moving_since = None
        return True

    # -- internals --------------------------------------------------------------
    async def _read_state(self, now: float) -> BaseState | None:
        """The base's state (bounded), or None after a driver failure (motors stopped)."""
        try:
            state = await _within(self.base.state(), self.period / 2)
        except Exception as exc:  # a driver failing in any way must stop the robot
            await self._driver_failed("state", exc)
            return None
        self.last_state = state
        if self._consecutive_errors:  # the base answers again: zeros for recover_s first
            self._error_until = max(self._error_until, now + self.config.recover_s)
        self._watch_odometry(self.clock.now(), state.pose)
        self._speed_ratio.odometry(state.stamp, state.pose.x, state.pose.y)
        self._watch_speed_scale()
        return state

    def _watch_speed_scale(self) -> None:
        """Scaled speed (module docstring): set or clear :attr:`warning` from the ratio."""
        ratio = self._speed_ratio.ratio
        if ratio is None or ratio < 0.1:
            return
        if ratio >= self.config.scaled_speed_ratio:
            if self.warning:
                log.info("odometry shows %.2f of the commanded speed again", ratio)
                self.events.emit("scaled_speed", ratio=round(ratio, 3), cleared=True)
                self.warning = ""
            return
        profile = profile_for_ratio(ratio)
        guess = (
            f"drive daemon speed profile {profile!r}?"
            if profile is not None
            else "a drive daemon speed setting, a load or wheel slip?"
        )
        first = not self.warning
        self.warning = f"scaled_speed: odometry shows {ratio:.2f} of the commanded speed ({guess})"
        if first:
            log.warning("%s", self.warning)
            self.events.emit("scaled_speed", ratio=round(ratio, 3), profile=profile)

    async def _send(self, command: Velocity) -> bool:
        """``command`` to the base (bounded); False after a driver failure."""
        try:
            await _within(
                self.base.set_velocity(command.vx, command.vy, command.omega), self.period / 2
            )
        except Exception as exc:
            await self._driver_failed("set_velocity", exc)
            return False
        self._last_sent = command
        self.sent += 1
        self._speed_ratio.command(self.clock.now(), planar(command))
        if not is_motion(command):
            self._moving_since = None
        elif self._moving_since is None:
            self._moving_since = self.clock.now()
        return True

    def _watch_odometry(self, now: float, pose: Pose2D) -> None:
        """Frozen odometry (module docstring): note a change of the pose (which clears a
        fault), or a stall of it while a motion is in force (a fault)."""
        if self._odom_pose is None or _moved(self._odom_pose, pose):
            self._odom_pose, self._odom_moved_at = pose, now
            if self._frozen is not None:
                log.warning("odometry moves again: motion may resume")
                self.events.emit("odometry_moves")
                self._frozen, self._frozen_stalls = None, 0
            return
        if self._moving_since is None:
            return
        since = max(self._odom_moved_at, self._moving_since + ODOMETRY_START_GRACE_S)
        if now - since < self.config.odometry_stall_s:
            return
        command = self._last_sent
        first = self._frozen is None
        self._frozen = (
            f"pose unchanged for {now - self._odom_moved_at:.2f} s while commanded "
            f"{math.hypot(command.vx, command.vy):.2f} m/s, {command.omega:.2f} rad/s"
        )
        self._frozen_stalls += 1
        self._frozen_until = now + self.config.recover_s
        self._moving_since = None  # the stop is on its way; a retry starts its grace again
        if first:
            log.error(
                "frozen odometry: %s; stopping, one more try after %.1f s of zeros",
                self._frozen,
                self.config.recover_s,
            )
            self.events.emit("odometry_frozen", why=self._frozen)
        elif self._frozen_stalls >= ODOMETRY_TRIES:
            log.info("odometry still frozen on the retry: stopped until it moves")

    async def _driver_failed(self, call: str, exc: BaseException) -> None:
        self.errors += 1
        self._consecutive_errors += 1
        now = self.clock.now()
        self._error_until = now + self.config.recover_s
        self._error_text = f"base {call} failed: {type(exc).__name__}: {exc}"
        backoff = min(self.period * 2 ** (self._consecutive_errors - 1), self.config.max_backoff_s)
        self._next_try = now + backoff if self._consecutive_errors > 1 else now
        self._last_sent = ZERO_VELOCITY  # resume from rest: the base may have stopped itself
        self._moving_since = None
        self._speed_ratio.command(now, 0.0)
        self._set_reason("driver_error", self._error_text)
        self._error_log.error(
            "base %s failed (%s: %s), %d in a row; stopping motors, retry in %.2f s",
            *(call, type(exc).__name__, exc, self._consecutive_errors, backoff),
        )
        try:
            await _within(self.base.stop(), self.period / 2)
        except Exception as stop_exc:
            log.debug("base.stop() after error failed too: %s", stop_exc)

    def _set_reason(self, reason: str, detail: str = "") -> None:
        self.detail = detail
        if reason != self.reason:
            log.info("motion: %s -> %s%s", self.reason, reason, f" ({detail})" if detail else "")
            self.events.emit("motion", state=reason, previous=self.reason, why=detail)
            self.reason = reason
