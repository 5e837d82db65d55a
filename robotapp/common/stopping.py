"""How the Robotino really stops: the drive daemon's limits, the stopping distance, and
the measured ratio of odometry speed to commanded speed (a scaled speed profile).

The drive daemon (controld3, the Robotino's REST base) takes a command u = (vx, vy,
omega), scales it by its ``[omnidrive] speed`` setting s (:data:`SPEED_PROFILES`), clamps
each of |vx|, |vy| to 0.8 m/s and |omega| to 180 deg/s, and ramps the wheels towards it
at 0.4 m/s^2 (vx and vy each) and 180 deg/s^2:

    target = clamp(s u),    v <- v + clip(target - v, -a dt, a dt)     (:class:`DriveDaemon`)

So a zero command is not a stop: from speed v the base goes on for

    d(v) = v t_r + v^2 / (2 a)                                        (:func:`stopping_distance`)

with t_r the time until the zero is in force at the base (the governor's period, the
command's way to the base, and, for an input that went missing, the time until that is
noticed) and a the base's deceleration (0.4 m/s^2 for the daemon: from 0.5 m/s 1.25 s and
0.31 m after the zero arrives). The inverse, the highest speed that stops within a free
distance D >= 0 (the positive root of d(v) = D):

    v_fit(D) = -a t_r + sqrt((a t_r)^2 + 2 a D)                         (:func:`speed_within`)

The I/O board alone (the serial base, no daemon) stops at its own limit,
:data:`BOARD_DECEL_MPS2`, when it hears nothing for 300-400 ms.

:class:`SpeedRatio` measures r = sum |dp_k| / sum |u_k| dt_k (odometry path length over
commanded path length) over the readings taken while a command had been steady for a
settling time: r near 1 is a base that does what it is told, r near 0.75 / 0.5 / 0.25 a
daemon with the speed profile medium / slow / snake (:func:`profile_for_ratio`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

#: The drive daemon's ``[omnidrive] speed`` settings and the factor each scales commands by.
SPEED_PROFILES: dict[str, float] = {"normal": 1.0, "medium": 0.75, "slow": 0.5, "snake": 0.25}
#: The drive daemon's clamps and ramps (controld3's defaults).
DAEMON_MAX_SPEED_MPS = 0.8
DAEMON_MAX_OMEGA_RADPS = math.pi
DAEMON_ACCEL_MPS2 = 0.4
DAEMON_ALPHA_RADPS2 = math.pi
#: The I/O board's own deceleration limit (about 12 rpm/ms at the motor) when it stops by
#: itself, 300-400 ms after the last frame.
BOARD_DECEL_MPS2 = 2.4
#: A measured ratio within this of a profile's factor names that profile.
PROFILE_TOLERANCE = 0.08


def speed_factor(profile: str | float) -> float:
    """The factor of a speed profile: a name of :data:`SPEED_PROFILES` or a number in
    (0, 1]. ValueError naming the value and what is allowed otherwise."""
    if isinstance(profile, str):
        if profile not in SPEED_PROFILES:
            raise ValueError(
                f"speed profile {profile!r} is not one of {', '.join(SPEED_PROFILES)} "
                "(or a factor in (0, 1])"
            )
        return SPEED_PROFILES[profile]
    factor = float(profile)
    if not (0.0 < factor <= 1.0):
        raise ValueError(f"speed factor {profile!r} must be in (0, 1]")
    return factor


def profile_for_ratio(ratio: float) -> str | None:
    """The profile whose factor is within :data:`PROFILE_TOLERANCE` of ``ratio``, or None."""
    for name, factor in SPEED_PROFILES.items():
        if abs(ratio - factor) <= PROFILE_TOLERANCE:
            return name
    return None


def stopping_distance(speed: float, reaction_s: float, decel_mps2: float) -> float:
    """d(v) = v t_r + v^2 / (2 a): the way from speed ``speed`` (m/s, its magnitude) to
    rest when the zero is in force ``reaction_s`` later and the base then decelerates at
    ``decel_mps2`` (> 0)."""
    if decel_mps2 <= 0:
        raise ValueError(f"decel_mps2 = {decel_mps2!r} must be > 0")
    v = abs(speed)
    return v * max(0.0, reaction_s) + v * v / (2.0 * decel_mps2)


def stopping_time(speed: float, reaction_s: float, decel_mps2: float) -> float:
    """t_r + v / a: when the base is at rest after the zero was decided."""
    if decel_mps2 <= 0:
        raise ValueError(f"decel_mps2 = {decel_mps2!r} must be > 0")
    return max(0.0, reaction_s) + abs(speed) / decel_mps2


def speed_within(free_m: float, reaction_s: float, decel_mps2: float) -> float:
    """v_fit(D) = -a t_r + sqrt((a t_r)^2 + 2 a D): the highest speed whose stopping
    distance fits the free distance ``free_m`` (0 for D <= 0 or NaN, inf for D = inf)."""
    if decel_mps2 <= 0:
        raise ValueError(f"decel_mps2 = {decel_mps2!r} must be > 0")
    if not free_m > 0:  # NaN too
        return 0.0
    if math.isinf(free_m):
        return math.inf
    at = decel_mps2 * max(0.0, reaction_s)
    return -at + math.sqrt(at * at + 2.0 * decel_mps2 * free_m)


def _clip(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))


def _approach(current: float, target: float, step: float) -> float:
    return current + _clip(target - current, step)


@dataclass(frozen=True)
class DriveDaemon:
    """The drive daemon's command handling (module docstring): scale, clamp, ramp.
    ``accel_mps2`` / ``alpha_radps2`` = inf: no ramp (the velocity is the target at once)."""

    max_speed_mps: float = DAEMON_MAX_SPEED_MPS
    max_omega_radps: float = DAEMON_MAX_OMEGA_RADPS
    accel_mps2: float = DAEMON_ACCEL_MPS2
    alpha_radps2: float = DAEMON_ALPHA_RADPS2
    factor: float = 1.0

    def target(self, vx: float, vy: float, omega: float) -> tuple[float, float, float]:
        """clamp(s u): the velocity the daemon ramps towards for command u."""
        s = self.factor
        return (
            _clip(s * vx, self.max_speed_mps),
            _clip(s * vy, self.max_speed_mps),
            _clip(s * omega, self.max_omega_radps),
        )

    def step(
        self, velocity: tuple[float, float, float], target: tuple[float, float, float], dt: float
    ) -> tuple[float, float, float]:
        """v <- v + clip(target - v, -a dt, a dt), per axis (alpha for omega)."""
        a, alpha = self.accel_mps2 * dt, self.alpha_radps2 * dt
        return (
            _approach(velocity[0], target[0], a),
            _approach(velocity[1], target[1], a),
            _approach(velocity[2], target[2], alpha),
        )


class SpeedRatio:
    """The ratio of odometry speed to commanded speed (module docstring).

    Feed :meth:`command` with each planar command speed as it comes into force and
    :meth:`odometry` with each odometry reading (its stamp and position). A reading counts
    when the command in force over its interval (at least ``min_speed_mps``) had been
    steady (within ``STEADY_TOLERANCE``) for ``settle_s`` at the interval's start; the
    ratio is known once the counted intervals add up to ``window_s``, and is taken over the
    last ``window_s`` of them. A step implausibly long (over twice the commanded way plus
    1 cm: an odometry reset) is not counted."""

    STEADY_TOLERANCE = 0.02

    def __init__(self, window_s: float, settle_s: float, min_speed_mps: float = 0.05) -> None:
        if not (window_s > 0 and settle_s >= 0):
            raise ValueError(f"window_s = {window_s!r} must be > 0, settle_s >= 0")
        self.window_s = window_s
        self.settle_s = settle_s
        self.min_speed_mps = min_speed_mps
        self._speed = 0.0
        self._since = -math.inf
        self._last: tuple[float, float, float] | None = None  # t, x, y
        self._samples: deque[tuple[float, float]] = deque()  # (odometry way, commanded way)
        self._dt: deque[float] = deque()
        self._counted_s = 0.0

    def command(self, t: float, speed_mps: float) -> None:
        """The planar command speed in force from ``t`` on."""
        speed = abs(speed_mps) if math.isfinite(speed_mps) else 0.0
        if abs(speed - self._speed) > self.STEADY_TOLERANCE * max(speed, self._speed, 1e-9):
            self._since = t
        self._speed = speed

    def odometry(self, t: float, x: float, y: float) -> None:
        """An odometry reading: position (x, y) at ``t`` (a stamp not after the previous
        one's, or a non-finite value, is skipped)."""
        if not (math.isfinite(t) and math.isfinite(x) and math.isfinite(y)):
            return
        last, self._last = self._last, (t, x, y)
        if last is None or t <= last[0]:
            if last is not None and t < last[0]:
                self._last = last
            return
        dt = t - last[0]
        steady = self._speed >= self.min_speed_mps and last[0] - self._since >= self.settle_s
        if not steady:
            return
        way = math.hypot(x - last[1], y - last[2])
        commanded = self._speed * dt
        if way > 2.0 * commanded + 0.01:
            return
        self._samples.append((way, commanded))
        self._dt.append(dt)
        self._counted_s += dt
        while self._dt and self._counted_s - self._dt[0] >= self.window_s:
            self._counted_s -= self._dt.popleft()
            self._samples.popleft()

    @property
    def ratio(self) -> float | None:
        """sum |dp| / sum |u| dt over the window, or None before a window was counted."""
        if self._counted_s < self.window_s * (1.0 - 1e-9):
            return None
        way = sum(w for w, _ in self._samples)
        commanded = sum(c for _, c in self._samples)
        return way / commanded if commanded > 0 else None

    def reset(self) -> None:
        """Forget the measurement (not the command in force)."""
        self._samples.clear()
        self._dt.clear()
        self._counted_s = 0.0
        self._last = None
