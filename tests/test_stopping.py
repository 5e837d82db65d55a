"""Stopping as the robot really stops: the model (robotapp.common.stopping), the fake REST
robot and the simulated base modelling the drive daemon, the governor's obstacle cap,
the navigation's margins and the serial base's ramped normal stops."""

from __future__ import annotations

import asyncio
import http.client
import itertools
import json
import math
import time
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from robotapp.common.stopping import (
    DAEMON_ACCEL_MPS2,
    SpeedRatio,
    profile_for_ratio,
    speed_factor,
    speed_within,
    stopping_distance,
)
from robotapp.common.types import Velocity
from robotapp.drivers.clock import MonotonicClock
from robotapp.drivers.robotino.fake_board import FakeBoard
from robotapp.drivers.robotino.fake_rest_server import FakeRobotino
from robotapp.drivers.robotino.serial_base import CLOSE_RAMP_MAX_S, RobotinoSerialBase
from robotapp.drivers.robotino.serial_config import RobotinoSerialConfig
from robotapp.drivers.sim.config import KinematicBaseConfig
from robotapp.drivers.sim.kinematic_base import KinematicBase
from robotapp.runtime.config import ConfigError, config_from_dict
from robotapp.runtime.governor import MotionConfig, MotionGovernor
from tests.helpers import ManualClock

# -- the model ----------------------------------------------------------------------------


def test_the_daemon_stops_from_half_a_metre_per_second_in_0_31_m() -> None:
    assert stopping_distance(0.5, 0.0, DAEMON_ACCEL_MPS2) == pytest.approx(0.3125)
    assert stopping_distance(-0.5, 0.2, 0.4) == pytest.approx(0.1 + 0.3125)
    assert speed_within(0.3125, 0.0, 0.4) == pytest.approx(0.5)
    assert speed_within(0.0, 0.2, 0.4) == 0.0 and speed_within(math.nan, 0.2, 0.4) == 0.0
    assert speed_within(math.inf, 0.2, 0.4) == math.inf
    with pytest.raises(ValueError, match="decel_mps2"):
        stopping_distance(0.5, 0.1, 0.0)


@given(st.floats(0.0, 3.0), st.floats(0.0, 1.0), st.floats(0.05, 5.0, allow_subnormal=False))
def test_the_speed_that_fits_a_distance_is_the_inverse_of_the_stopping_distance(
    free: float, reaction: float, decel: float
) -> None:
    v = speed_within(free, reaction, decel)
    assert stopping_distance(v, reaction, decel) == pytest.approx(free, abs=1e-9)
    assert stopping_distance(v * 1.01 + 1e-6, reaction, decel) > free


def test_speed_profiles_and_their_ratios() -> None:
    assert [speed_factor(p) for p in ("normal", "medium", "slow", "snake")] == [1, 0.75, 0.5, 0.25]
    assert speed_factor(0.6) == 0.6
    for bad in ("fast", 0.0, 1.5):
        with pytest.raises(ValueError, match="speed"):
            speed_factor(bad)
    assert profile_for_ratio(0.52) == "slow" and profile_for_ratio(0.98) == "normal"
    assert profile_for_ratio(0.62) is None


def test_speed_ratio_counts_only_steady_commands() -> None:
    ratio = SpeedRatio(window_s=1.0, settle_s=0.5)
    ratio.command(0.0, 0.4)
    x = 0.0
    for k in range(1, 31):  # 3 s at 0.2 m/s of odometry: half the commanded speed
        x += 0.2 * 0.1
        ratio.odometry(k * 0.1, x, 0.0)
        if k * 0.1 < 1.5 - 1e-9:  # settle 0.5 s, then a window of 1 s
            assert ratio.ratio is None, k
    assert ratio.ratio == pytest.approx(0.5)
    ratio.command(3.0, 0.1)  # a new command settles again: the old window stays
    ratio.odometry(3.1, x + 0.01, 0.0)
    assert ratio.ratio == pytest.approx(0.5)


# -- the fake REST robot as the drive daemon -----------------------------------------------


def post(conn: http.client.HTTPConnection, v: list[float]) -> None:
    conn.request("POST", "/data/omnidrive", body=json.dumps(v).encode())
    assert conn.getresponse().read() == b"{}"


def test_the_fake_rest_robot_like_controld3_takes_1_25_s_and_0_31_m_to_stop() -> None:
    with FakeRobotino.like_controld3(watchdog_s=5.0) as robot:
        conn = http.client.HTTPConnection("127.0.0.1", robot.port, timeout=1.0)
        post(conn, [0.5, 0.0, 0.0])
        assert robot.velocity()[0] < 0.1  # ramping up, not there at once
        time.sleep(1.35)
        assert robot.velocity() == (0.5, 0.0, 0.0)
        x0 = robot.pose()[0]
        post(conn, [0.0, 0.0, 0.0])
        t0 = robot.last_command.t
        while any(robot.velocity()):
            time.sleep(0.005)
        took, way = time.monotonic() - t0, robot.pose()[0] - x0
        conn.close()
    print(f"\nfake controld3: zero from 0.5 m/s: {took:.3f} s, {way:.3f} m")
    assert took == pytest.approx(1.25, abs=0.05)
    assert way == pytest.approx(0.3125, abs=0.01)


def test_the_fake_rest_robot_scales_by_its_speed_profile_and_clamps() -> None:
    with FakeRobotino.like_controld3("slow", watchdog_s=5.0) as robot:
        conn = http.client.HTTPConnection("127.0.0.1", robot.port, timeout=1.0)
        post(conn, [0.6, 0.0, 1.0])
        time.sleep(0.9)
        assert robot.velocity() == pytest.approx((0.3, 0.0, 0.5))
        robot.set_speed_profile("normal")
        post(conn, [2.0, -2.0, 9.0])
        assert robot.target() == pytest.approx((0.8, -0.8, math.pi))
        conn.request("GET", "/data/odometry")
        odometry = json.loads(conn.getresponse().read())
        assert 0.3 <= odometry[3] < 0.8  # odometry shows the ramping velocity
        conn.close()


# -- the simulated base -------------------------------------------------------------------


async def test_the_kinematic_base_stops_like_the_daemon_and_scales_by_its_profile() -> None:
    clock = ManualClock(0.0)
    base = KinematicBase(KinematicBaseConfig(command_timeout_s=5.0), clock)
    await base.set_velocity(0.5, 0.0, 0.0)
    clock.t = 2.0
    assert (await base.state()).velocity.vx == pytest.approx(0.5)
    x0 = (await base.state()).pose.x
    await base.set_velocity(0.0, 0.0, 0.0)
    clock.t = 2.0 + 1.24
    assert (await base.state()).velocity.vx > 0.0
    clock.t = 2.0 + 1.26
    state = await base.state()
    assert state.velocity.vx == 0.0
    assert state.pose.x - x0 == pytest.approx(0.3125, abs=0.005)

    slow = KinematicBase(KinematicBaseConfig(speed_profile="medium", command_timeout_s=5.0), clock)
    await slow.set_velocity(0.4, 0.0, 0.0)
    clock.t += 2.0
    assert (await slow.state()).velocity.vx == pytest.approx(0.3)


def test_the_speed_profile_option_is_validated() -> None:
    with pytest.raises(ConfigError, match="speed_profile"):
        config_from_dict({"base": {"kind": "kinematic", "speed_profile": "fast"}}, Path("x.toml"))


# -- the governor's obstacle cap -----------------------------------------------------------


async def closed_loop_to_a_wall(wall_x: float, request: float, report: bool) -> tuple[float, list]:
    """The governor on a simulated base (the daemon's ramps), asked for ``request`` m/s
    towards a wall at ``wall_x``; the clearance (of frames 0.1 s old) reported when
    ``report``. (final x, [(speed, clearance, reaction)] of each tick)."""
    clock = ManualClock(0.0)
    base = KinematicBase(KinematicBaseConfig(), clock)
    gov = MotionGovernor(MotionConfig(max_speed_mps=1.0), base, clock)
    seen = []
    frame_x: list[float] = []
    for _ in range(150):
        state = await base.state()
        frame_x.append(state.pose.x)
        gov.request(Velocity(request, 0.0, 0.0))
        gov.perception_updated(clock.now())
        if report and len(frame_x) > 1:  # the frame of one period ago
            gov.clearance_updated(wall_x - frame_x[-2], clock.now() - gov.period)
        await gov.tick()
        seen.append((math.hypot(state.velocity.vx, state.velocity.vy), wall_x - state.pose.x))
        clock.t += gov.period
    return (await base.state()).pose.x, seen


async def test_the_governor_caps_speed_so_the_real_stop_fits_the_clearance() -> None:
    config = MotionConfig()
    final, seen = await closed_loop_to_a_wall(2.0, 1.0, report=True)
    margin = config.obstacle_margin_m
    print(f"\nwall at 2.0 m, margin {margin} m: stopped at x = {final:.3f} m")
    assert 2.0 - margin - 0.2 < final <= 2.0 - margin  # stopped short of the margin, near it
    for speed, clearance in seen:  # at every tick the real stop still fitted
        assert stopping_distance(speed, 0.0, 0.4) <= clearance - margin + 1e-6
    assert max(s for s, _ in seen) > 0.5  # it did drive fast while the wall was far
    # the same run without the clearance drives into the wall
    blind, _ = await closed_loop_to_a_wall(2.0, 1.0, report=False)
    assert blind > 2.0


async def test_the_obstacle_stop_is_named_and_turning_stays_allowed() -> None:
    clock = ManualClock(0.0)
    base = KinematicBase(KinematicBaseConfig(), clock)
    gov = MotionGovernor(MotionConfig(), base, clock)
    gov.perception_updated(clock.now())
    gov.clearance_updated(0.25, clock.now())  # inside the 0.3 m margin
    gov.request(Velocity(0.3, 0.0, 0.5))
    sent = await gov.tick()
    assert sent is not None and (sent.vx, sent.vy) == (0.0, 0.0) and sent.omega > 0
    assert gov.reason == "obstacle" and "clearance 0.25 m" in gov.status_text
    gov.clearance_updated(None, clock.now())  # nothing in the corridor: no cap
    gov.request(Velocity(0.3, 0.0, 0.0))
    assert (await gov.tick()).vx > 0 and gov.reason == "ok"
    # a stale-input stop says how far the robot still goes
    gov._last_sent = Velocity(0.5, 0.0, 0.0)
    clock.t += 1.0
    gov.request(Velocity(0.3, 0.0, 0.0))
    await gov.tick()
    assert gov.reason == "stale_perception" and "stopping from 0.50 m/s: about" in gov.detail


# -- navigation ---------------------------------------------------------------------------


def test_navigation_margins_must_hold_the_stopping_distance() -> None:
    need = 1.0 * 0.3 + 1.0**2 / (2 * 0.4)  # d(v_max) with the default reaction and decel
    with pytest.raises(ConfigError, match="stopping distance") as info:
        config_from_dict(
            {"navigation": {"max_speed_mps": 1.0, "slow_distance_m": 1.0}}, Path("x.toml")
        )
    message = str(info.value)
    print(f"\n{message}")
    assert f"raise slow_distance_m to at least {0.5 + need:.2f}" in message
    assert f"max_speed_mps to {speed_within(0.5, 0.3, 0.4):.2f}" in message
    fits = config_from_dict(
        {"navigation": {"max_speed_mps": 1.0, "slow_distance_m": 0.5 + need}}, Path("x.toml")
    )
    assert fits.navigation.stopping_distance(1.0) == pytest.approx(need)


@pytest.mark.parametrize("speed", [0.3, 0.6, 1.0])
def test_with_valid_margins_the_navigators_obstacle_cap_always_stops_in_time(
    speed: float,
) -> None:
    """At the validation's boundary (D_s - D_0 = d(v_max)) the navigator's speed at every
    clearance in the slow zone still stops outside stop_distance_m."""
    from robotapp.behaviors.navigation import NavigationConfig, Navigator
    from robotapp.common.types import BaseState, Pose2D

    probe = NavigationConfig(max_speed_mps=speed, slow_distance_m=5.0)
    cfg = NavigationConfig(
        stairs_route=[[20.0, 0.0]],
        stairs_yaw_deg=0.0,
        max_speed_mps=speed,
        slow_distance_m=probe.stop_distance_m + probe.stopping_distance(speed),
    )
    for k in range(1, 40):
        clearance = cfg.stop_distance_m + k / 40 * (cfg.slow_distance_m - cfg.stop_distance_m)
        nav = Navigator(cfg)
        nav.start("stairs", speed)
        for n in range(80):  # up to speed with nothing seen
            nav.step(BaseState(n * 0.1, Pose2D(), Velocity()), n * 0.1, None)
        step = nav.step(BaseState(8.0, Pose2D(), Velocity()), 8.0, clearance)
        v = math.hypot(step.velocity.vx, step.velocity.vy)
        assert v > 0 or step.status == "blocked"
        assert cfg.stopping_distance(v) <= clearance - cfg.stop_distance_m + 1e-9, clearance


# -- the serial base ----------------------------------------------------------------------


def rpm0_after(board: FakeBoard, t: float) -> list[tuple[float, int]]:
    return [(tt, rpm) for tt, motor, rpm in board.motor_commands() if motor == 0 and tt >= t]


async def test_the_serial_base_ramps_a_normal_stop_and_stops_at_once_for_safety() -> None:
    with FakeBoard() as board:
        config = RobotinoSerialConfig(port=board.path, reply_timeout_s=0.05, link_timeout_s=0.15)
        base = RobotinoSerialBase(config, MonotonicClock())
        await base.open()
        try:
            for _ in range(3):
                await base.set_velocity(0.5, 0.0, 0.0)
                await asyncio.sleep(0.1)
            full = abs(rpm0_after(board, 0.0)[-1][1])
            t0 = time.monotonic()
            await base.set_velocity(0.0, 0.0, 0.0)  # a normal stop
            await asyncio.sleep(0.7)
            ramp = rpm0_after(board, t0)
            zero_at = next(tt for tt, rpm in ramp if rpm == 0) - t0
            speeds = [abs(rpm) for _, rpm in ramp]
            assert all(b <= a for a, b in itertools.pairwise(speeds))  # monotone
            assert len({s for s in speeds if 0 < s < full}) >= 10  # many steps down
            print(f"\nserial normal stop from 0.5 m/s at 1 m/s^2: zero after {zero_at:.3f} s")
            assert zero_at == pytest.approx(0.5, abs=0.08)
            # a safety stop (the governor's stop() after an error) is immediate
            for _ in range(3):
                await base.set_velocity(0.5, 0.0, 0.0)
                await asyncio.sleep(0.1)
            t1 = time.monotonic()
            await base.stop()
            await asyncio.sleep(0.1)
            first = rpm0_after(board, t1)[0][1]
            assert first == 0
            # close ramps too, within its bound
            for _ in range(3):
                await base.set_velocity(0.5, 0.0, 0.0)
                await asyncio.sleep(0.1)
            t2 = time.monotonic()
        finally:
            await base.close()
        took = time.monotonic() - t2
        closing = [abs(rpm) for _, rpm in rpm0_after(board, t2)]
        assert closing[-1] == 0 and len([s for s in closing if 0 < s < full]) >= 3
        assert took < CLOSE_RAMP_MAX_S + 0.15
