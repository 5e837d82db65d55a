"""A drive daemon with a speed profile other than "normal" scales every command: the
governor sees it in the odometry and names it (status_text, STATUS=), and doctor's
speed-profile check names it; the simulated base and the fake REST robot (real HTTP on
loopback) with each profile."""

from __future__ import annotations

import asyncio
import contextlib
import time
from pathlib import Path

import pytest

from robotapp.common.types import Velocity
from robotapp.drivers.clock import MonotonicClock
from robotapp.drivers.robotino.fake_rest_server import FakeRobotino
from robotapp.drivers.robotino.rest import RobotinoRestBase
from robotapp.drivers.robotino.rest_config import RobotinoRestConfig
from robotapp.drivers.sim.config import KinematicBaseConfig
from robotapp.drivers.sim.kinematic_base import KinematicBase
from robotapp.runtime.config import load_config
from robotapp.runtime.doctor import check_base, check_speed_profile, run_checks
from robotapp.runtime.governor import MotionConfig, MotionGovernor
from tests.helpers import ManualClock

ROOT = Path(__file__).resolve().parents[1]
DRY_RUN = ROOT / "config" / "dry-run.toml"


async def sim_detection(profile: str, seconds: float) -> tuple[MotionGovernor, float | None]:
    """The governor driving a simulated base with ``profile`` at 0.4 m/s for ``seconds``
    (simulated); when the warning came (s after the first request), or None."""
    clock = ManualClock(0.0)
    base = KinematicBase(KinematicBaseConfig(speed_profile=profile), clock)
    gov = MotionGovernor(MotionConfig(), base, clock)
    found = None
    while clock.t < seconds:
        gov.request(Velocity(0.4, 0.0, 0.0))
        gov.perception_updated(clock.now())
        await gov.tick()
        if gov.warning and found is None:
            found = clock.t
        clock.t += gov.period
    return gov, found


@pytest.mark.parametrize(("profile", "ratio"), [("medium", 0.75), ("slow", 0.5), ("snake", 0.25)])
async def test_the_governor_names_a_scaled_profile_of_the_simulated_base(
    profile: str, ratio: float
) -> None:
    gov, found = await sim_detection(profile, 6.0)
    assert found is not None and found <= 3.5  # 1 s ramp + 1 s settling + 1 s window
    assert gov.reason == "ok"  # a warning, not a stop
    assert gov.speed_ratio == pytest.approx(ratio, abs=0.02)
    assert f"scaled_speed: odometry shows {ratio:.2f} of the commanded speed" in gov.status_text
    assert f"speed profile {profile!r}?" in gov.status_text
    assert gov.last_sent.vx == pytest.approx(0.4)  # it keeps moving


async def test_a_normal_profile_gives_no_warning() -> None:
    gov, found = await sim_detection("normal", 8.0)
    assert found is None and gov.status_text == "ok"
    assert gov.speed_ratio == pytest.approx(1.0, abs=0.02)


def rest_base(robot: FakeRobotino) -> RobotinoRestBase:
    quick = {"retry_initial_s": 0.02, "retry_max_s": 0.1, "open_timeout_s": 1.0}
    return RobotinoRestBase(RobotinoRestConfig(url=robot.url, **quick), MonotonicClock())


async def test_the_governor_names_the_slow_profile_of_the_fake_rest_robot() -> None:
    """Real HTTP, real clock: the fake drive daemon ramps and scales by 0.5; the governor
    names it within a few seconds of the first request."""
    with FakeRobotino.like_controld3("slow") as robot:
        base = rest_base(robot)
        await base.open()
        clock = MonotonicClock()
        gov = MotionGovernor(MotionConfig(), base, clock)
        task = gov.start()
        t0 = time.monotonic()
        found = None
        try:
            while time.monotonic() - t0 < 6.0:
                gov.request(Velocity(0.3, 0.0, 0.0))
                gov.perception_updated(clock.now())
                if gov.warning:
                    found = time.monotonic() - t0
                    break
                await asyncio.sleep(0.03)
            text = gov.status_text
        finally:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
            await gov.final_zero(0.3)
            await base.close()
    print(f"\nslow profile named after {found} s: {text}")
    assert found is not None and found <= 4.5
    assert "odometry shows 0.5" in text and "speed profile 'slow'?" in text


async def test_doctor_names_a_slow_speed_profile_when_asked_to_move() -> None:
    with FakeRobotino.like_controld3("slow") as robot:
        config = load_config(
            DRY_RUN, ["base.kind=robotino_rest", f"base.url={robot.url}", "speech.kind=log"]
        )
        results = await run_checks(config, timeout_s=5.0, quiet_speech=True, motion_check=True)
        moved = [c for c in robot.commands if not c.is_zero()]
        last = robot.last_command
    by_name = {r.name: r for r in results}
    speed = by_name["speed profile (robotino_rest)"]
    print(f"\n{speed.line()}")
    assert by_name["base (robotino_rest)"].ok
    assert not speed.ok
    assert "odometry shows 0.5" in speed.message and "probably 'slow'" in speed.message
    assert "[omnidrive]" in speed.fix
    assert moved and last is not None and last.is_zero()  # it moved, then zero


async def test_doctor_passes_a_normal_profile_and_moves_only_when_asked() -> None:
    with FakeRobotino.like_controld3("normal") as robot:
        base = rest_base(robot)
        found = []

        async def speed(opened: RobotinoRestBase) -> None:
            found.append(await check_speed_profile("robotino_rest", opened, MonotonicClock()))

        assert (await check_base("robotino_rest", base, 5.0, speed)).ok
        [result] = found
        assert result.ok and "odometry shows 1.0" in result.message, result.line()
        assert robot.pose()[0] > 0.1  # about 0.15 m

    with FakeRobotino.like_controld3("slow") as robot:
        config = load_config(
            DRY_RUN, ["base.kind=robotino_rest", f"base.url={robot.url}", "speech.kind=log"]
        )
        results = await run_checks(config, timeout_s=5.0, quiet_speech=True)
        assert all(c.is_zero() for c in robot.commands)  # no motion check: zeros only
    assert not any(r.name.startswith("speed profile") for r in results)
