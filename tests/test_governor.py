"""The motion governor: rate, safety stops within one period, clamps for any input."""

from __future__ import annotations

import asyncio
import itertools
import math

from hypothesis import given, settings
from hypothesis import strategies as st

from robotapp.common.types import BaseState, Pose2D, Velocity
from robotapp.drivers.errors import DriverError
from robotapp.drivers.sim.config import KinematicBaseConfig
from robotapp.drivers.sim.kinematic_base import KinematicBase
from robotapp.runtime.governor import MotionConfig, MotionGovernor, limit
from tests.helpers import ManualClock


def make(config: MotionConfig | None = None, clock=None):
    clock = clock or ManualClock()
    base = KinematicBase(KinematicBaseConfig(), clock)
    return MotionGovernor(config or MotionConfig(), base, clock), base, clock


def fresh(gov: MotionGovernor, clock: ManualClock, v: Velocity) -> None:
    gov.request(v)
    gov.perception_updated(clock.now())


async def cruise(gov: MotionGovernor, clock: ManualClock, v: Velocity, ticks: int) -> None:
    """``ticks`` periods of the behaviour asking for ``v`` with fresh perception."""
    for _ in range(ticks):
        fresh(gov, clock, v)
        await gov.tick()
        clock.t += gov.period


async def test_moves_when_requested_and_fresh_ramping_up():
    gov, base, clock = make()
    cfg = gov.config
    sent = []
    for _ in range(40):
        fresh(gov, clock, Velocity(0.5, 0.0, 0.0))
        sent.append(await gov.tick())
        clock.t += gov.period
    assert gov.reason == "ok"
    step = cfg.max_accel_mps2 * gov.period
    assert math.isclose(sent[0].vx, step)
    assert math.isclose(sent[-1].vx, 0.5)
    assert base.command_count == 40


async def test_silence_gives_zero_within_one_period():
    gov, base, clock = make()
    await cruise(gov, clock, Velocity(0.3, 0.0, 0.0), 30)
    assert base.commands[-1][1].vx > 0
    gov.perception_updated(clock.now())  # perception fresh, but the behaviour falls silent
    clock.t += gov.config.command_timeout_s + 1e-3
    gov.perception_updated(clock.now())
    command = await gov.tick()
    assert command == Velocity()
    assert gov.reason == "silent"


async def test_stale_perception_gives_zero():
    gov, _base, clock = make()
    await cruise(gov, clock, Velocity(0.3, 0.0, 0.2), 20)
    gov.request(Velocity(0.3, 0.0, 0.2))  # behaviour keeps asking, perception went quiet
    clock.t += gov.config.perception_timeout_s
    gov.request(Velocity(0.3, 0.0, 0.2))
    assert await gov.tick() == Velocity()
    assert gov.reason == "stale_perception"


async def test_bumper_gives_zero_on_the_next_command():
    gov, base, clock = make()
    await cruise(gov, clock, Velocity(0.4, 0.1, 0.0), 20)
    base.press_bumper()
    fresh(gov, clock, Velocity(0.4, 0.1, 0.0))
    assert await gov.tick() == Velocity()
    assert gov.reason == "bumper"
    base.release_bumper()
    fresh(gov, clock, Velocity(0.4, 0.1, 0.0))
    resumed = await gov.tick()
    assert 0 < math.hypot(resumed.vx, resumed.vy) <= gov.config.max_accel_mps2 * gov.period + 1e-9


async def test_nothing_moves_before_perception():
    gov, _, _clock = make()
    gov.request(Velocity(0.5, 0.0, 0.0))
    assert await gov.tick() == Velocity()
    assert gov.reason == "stale_perception"


class FlakyBase(KinematicBase):
    """A base whose set_velocity fails while ``broken``; records stop() calls."""

    def __init__(self, clock) -> None:
        super().__init__(KinematicBaseConfig(), clock)
        self.broken = False
        self.stops = 0

    async def set_velocity(self, vx, vy, omega):
        if self.broken and (vx, vy, omega) != (0.0, 0.0, 0.0):
            raise DriverError("link down")
        if self.broken:
            raise DriverError("link down")
        await super().set_velocity(vx, vy, omega)

    async def stop(self):
        self.stops += 1
        await super().stop()


async def test_driver_error_stops_backs_off_and_recovers():
    clock = ManualClock()
    base = FlakyBase(clock)
    gov = MotionGovernor(MotionConfig(), base, clock)
    await cruise(gov, clock, Velocity(0.3, 0.0, 0.0), 10)
    base.broken = True
    calls_before = base.command_count
    attempts = 0
    for _ in range(30):
        fresh(gov, clock, Velocity(0.3, 0.0, 0.0))
        if await gov.tick() is None:
            attempts += 1
        clock.t += gov.period
    assert gov.reason == "driver_error"
    assert base.stops >= 1
    assert gov.errors < 30  # backoff: not every period is retried
    assert base.command_count == calls_before
    base.broken = False
    recovered_at = None
    while recovered_at is None:  # the next retry comes after the backoff
        fresh(gov, clock, Velocity(0.3, 0.0, 0.0))
        if await gov.tick() is not None:
            recovered_at = clock.now()
        clock.t += gov.period
    assert base.commands[-1][1] == Velocity()  # recovering: zeros first
    assert gov.reason == "driver_error"
    clock.t = recovered_at + gov.config.recover_s
    fresh(gov, clock, Velocity(0.3, 0.0, 0.0))
    command = await gov.tick()
    assert gov.reason == "ok" and 0 < command.vx <= gov.config.max_accel_mps2 * gov.period + 1e-9


async def test_shutdown_sends_zero_last():
    gov, base, clock = make()
    gov.start()
    for _ in range(5):
        fresh(gov, clock, Velocity(0.3, 0.0, 0.0))
        await asyncio.sleep(0)
    assert await gov.shutdown()
    assert gov._task is not None and gov._task.done()  # the loop really ended
    count = base.command_count
    assert base.commands[-1][1] == Velocity()
    await asyncio.sleep(0)
    assert base.command_count == count


async def test_commands_keep_flowing_at_the_rate_on_the_real_clock():
    from robotapp.drivers.clock import MonotonicClock

    clock = MonotonicClock()
    base = KinematicBase(KinematicBaseConfig(), clock)
    gov = MotionGovernor(MotionConfig(rate_hz=20.0), base, clock)
    gov.start()
    await asyncio.sleep(1.0)
    await gov.shutdown()
    stamps = [t for t, _ in base.commands]
    gaps = [b - a for a, b in itertools.pairwise(stamps)]
    assert 15 <= len(stamps) <= 25  # 20 Hz for 1 s, plus the shutdown zero
    assert max(gaps[:-1]) < 0.2  # never near the Robotino's 200 ms timeout


finite = st.floats(-50, 50, allow_nan=False)
anything = st.floats(allow_nan=True, allow_infinity=True)


@settings(max_examples=300, deadline=None)
@given(
    requests=st.lists(st.tuples(anything, anything, anything), min_size=1, max_size=40),
    rate=st.floats(2, 100),
    vmax=st.floats(0.05, 2.0),
    wmax=st.floats(0.05, 6.0),
    amax=st.floats(0.05, 5.0),
    alpha=st.floats(0.05, 20.0),
)
def test_limit_clamps_speed_and_acceleration_for_any_input(requests, rate, vmax, wmax, amax, alpha):
    cfg = MotionConfig(
        rate_hz=rate,
        max_speed_mps=vmax,
        max_omega_radps=wmax,
        max_accel_mps2=amax,
        max_alpha_radps2=alpha,
    )
    period = 1.0 / rate
    previous = Velocity()
    for vx, vy, w in requests:
        out = limit(Velocity(vx, vy, w), previous, cfg)
        assert out.is_finite()
        assert math.hypot(out.vx, out.vy) <= vmax * (1 + 1e-9) + 1e-12
        assert abs(out.omega) <= wmax * (1 + 1e-9) + 1e-12
        assert (
            math.hypot(out.vx - previous.vx, out.vy - previous.vy)
            <= amax * period * (1 + 1e-9) + 1e-12
        )
        assert abs(out.omega - previous.omega) <= alpha * period * (1 + 1e-9) + 1e-12
        previous = out


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(finite, finite, finite, st.booleans()), min_size=1, max_size=30))
def test_governor_output_is_always_within_limits(steps):
    """Whatever the behaviour asks and whatever the bumper does, each command sent is
    within the speed limits, and within the acceleration limits unless it is a zero."""

    async def scenario() -> None:
        gov, base, clock = make()
        cfg = gov.config
        previous = Velocity()
        for vx, vy, w, bump in steps:
            (base.press_bumper if bump else base.release_bumper)()
            fresh(gov, clock, Velocity(vx, vy, w))
            out = await gov.tick()
            assert out is not None
            assert math.hypot(out.vx, out.vy) <= cfg.max_speed_mps + 1e-9
            assert abs(out.omega) <= cfg.max_omega_radps + 1e-9
            if not out.is_zero():
                dv = math.hypot(out.vx - previous.vx, out.vy - previous.vy)
                assert dv <= cfg.max_accel_mps2 * gov.period + 1e-9
            previous = out
            clock.t += gov.period

    asyncio.run(scenario())


def test_decide_reports_driver_error_without_state():
    gov, _, clock = make()
    fresh(gov, clock, Velocity(0.2, 0, 0))
    assert gov.decide(clock.now(), None) == (Velocity(), "driver_error")
    state = BaseState(clock.now(), Pose2D(), Velocity(), bumper=False)
    assert gov.decide(clock.now(), state)[1] == "ok"
