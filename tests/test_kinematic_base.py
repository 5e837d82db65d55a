"""KinematicBase: limits, ramps, odometry, command timeout, bumper, trace."""

from __future__ import annotations

import json
import math
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st

from robotapp.drivers.sim.config import KinematicBaseConfig
from robotapp.drivers.sim.kinematic_base import KinematicBase
from tests.helpers import ManualClock as Clock


async def drive(
    base: KinematicBase,
    clock: Clock,
    v: tuple[float, float, float],
    seconds: float,
    rate: float = 10.0,
) -> None:
    for _ in range(round(seconds * rate)):
        await base.set_velocity(*v)
        clock.t += 1.0 / rate


async def test_ramps_up_at_the_acceleration_limit_and_caps_speed() -> None:
    clock = Clock()
    base = KinematicBase(KinematicBaseConfig(), clock)
    await drive(base, clock, (2.0, 0.0, 0.0), 1.0)
    state = await base.state()
    assert math.isclose(state.velocity.vx, 0.4, abs_tol=1e-6)  # 0.4 m/s^2 for 1 s
    await drive(base, clock, (2.0, 0.0, 0.0), 3.0)
    assert math.isclose((await base.state()).velocity.vx, 0.8, abs_tol=1e-6)  # speed cap


async def test_a_full_circle_returns_to_the_start() -> None:
    clock = Clock()
    cfg = KinematicBaseConfig(max_accel_mps2=100.0, max_alpha_radps2=100.0)
    base = KinematicBase(cfg, clock)
    omega = 0.5
    await drive(base, clock, (0.25, 0.0, omega), 2 * math.pi / omega, rate=100)
    pose = (await base.state()).pose
    assert math.hypot(pose.x, pose.y) < 0.02
    assert math.isclose(pose.yaw % (2 * math.pi), 0.0, abs_tol=0.02) or math.isclose(
        pose.yaw % (2 * math.pi), 2 * math.pi, abs_tol=0.02
    )


async def test_sideways_motion_is_rotated_into_the_world() -> None:
    clock = Clock()
    base = KinematicBase(
        KinematicBaseConfig(start_x_m=1.0, start_y_m=2.0, start_yaw_deg=90.0, max_accel_mps2=100.0),
        clock,
    )
    await drive(base, clock, (0.5, 0.0, 0.0), 2.0, rate=100)
    pose = (await base.state()).pose
    assert math.isclose(pose.x, 1.0, abs_tol=1e-3) and math.isclose(pose.y, 3.0, abs_tol=0.02)


async def test_the_start_pose_options_are_metres_and_degrees() -> None:
    config = KinematicBaseConfig(start_x_m=1.0, start_y_m=-2.0, start_yaw_deg=-90.0)
    pose = (await KinematicBase(config, Clock()).state()).pose
    assert (pose.x, pose.y) == (1.0, -2.0) and math.isclose(pose.yaw, -math.pi / 2)


async def test_stops_without_commands_and_on_bumper() -> None:
    clock = Clock()
    base = KinematicBase(KinematicBaseConfig(), clock)
    await drive(base, clock, (0.4, 0.0, 0.0), 2.0)
    clock.t += 2.0  # no command: the base times out and ramps down
    assert (await base.state()).velocity.vx == 0.0
    await drive(base, clock, (0.4, 0.0, 0.0), 2.0)
    base.press_bumper()
    await drive(base, clock, (0.4, 0.0, 0.0), 2.0)
    state = await base.state()
    assert state.bumper and state.velocity.vx == 0.0


async def test_trace_records_every_command(tmp_path: Path) -> None:
    clock = Clock()
    trace = tmp_path / "runs" / "commands.jsonl"
    base = KinematicBase(KinematicBaseConfig(trace=str(trace)), clock)
    await base.open()
    await drive(base, clock, (0.1, 0.0, 0.2), 0.5)
    await base.close()
    lines = [json.loads(line) for line in trace.read_text().splitlines()]
    assert len(lines) == 6  # 5 commands and the zero of close()
    assert lines[0]["vx"] == 0.1 and lines[-1] == {
        "t": lines[-1]["t"],
        "vx": 0.0,
        "vy": 0.0,
        "omega": 0.0,
        "source": "close",
        "ok": True,
    }
    assert {line["source"] for line in lines[:-1]} == {"command"}


@settings(max_examples=50, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-10, 10), st.floats(0.001, 0.5)),
        min_size=1,
        max_size=20,
    )
)
def test_velocity_never_exceeds_limits_nor_jumps(commands) -> None:
    import asyncio

    async def run() -> None:
        clock = Clock()
        cfg = KinematicBaseConfig()
        base = KinematicBase(cfg, clock)
        previous = (await base.state()).velocity
        for vx, vy, w, dt in commands:
            await base.set_velocity(vx, vy, w)
            clock.t += dt
            v = (await base.state()).velocity
            assert abs(v.vx) <= cfg.max_speed_mps + 1e-9 and abs(v.vy) <= cfg.max_speed_mps + 1e-9
            assert abs(v.omega) <= cfg.max_omega_radps + 1e-9
            assert abs(v.vx - previous.vx) <= cfg.max_accel_mps2 * dt + 1e-9
            assert abs(v.omega - previous.omega) <= cfg.max_alpha_radps2 * dt + 1e-9
            previous = v

    asyncio.run(run())
