"""The Robotino REST driver against the fake robot: a real HTTP server on 127.0.0.1."""

from __future__ import annotations

import asyncio
import contextlib
import http.client
import itertools
import json
import logging
import math
import socket
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from robotapp.common.types import Velocity
from robotapp.drivers import factory
from robotapp.drivers.clock import MonotonicClock
from robotapp.drivers.errors import DriverError
from robotapp.drivers.robotino.fake_rest_server import BUMPER, ODOMETRY, FakeRobotino, integrate
from robotapp.drivers.robotino.rest import RobotinoRestBase, parse_bumper, parse_odometry
from robotapp.drivers.robotino.rest_config import RobotinoRestConfig
from robotapp.runtime.config import ConfigError, config_from_dict, load_config
from robotapp.runtime.governor import MotionConfig, MotionGovernor
from tests.conftest import write_small_recording

ROOT = Path(__file__).resolve().parents[1]
DRY_RUN = ROOT / "config/dry-run.toml"


@pytest.fixture
def robot():
    with FakeRobotino() as fake:
        yield fake


def make_base(robot: FakeRobotino, **options: object) -> RobotinoRestBase:
    quick = {"retry_initial_s": 0.02, "retry_max_s": 0.1, "open_timeout_s": 1.0, **options}
    return RobotinoRestBase(RobotinoRestConfig(url=robot.url, **quick), MonotonicClock())


async def wait_until(condition: Callable[[], bool], timeout: float = 1.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout} s")
        await asyncio.sleep(0.005)


async def govern(
    base: RobotinoRestBase,
    velocity: Velocity,
    duration: float,
    rate_hz: float,
    late_at: float | None = None,
) -> int:
    """Like the governor: read the state, send the command, at ``rate_hz``; one tick
    ``late_at`` seconds in comes 300 ms late. Only the documented DriverError may escape
    the driver; returns how many calls raised it."""
    refused = 0
    start = time.monotonic()
    late_done = late_at is None
    while time.monotonic() - start < duration:
        try:
            await base.state()
            await base.set_velocity(velocity.vx, velocity.vy, velocity.omega)
        except DriverError:
            refused += 1
            await base.stop()  # never raises
        if not late_done and time.monotonic() - start >= late_at:
            late_done = True
            await asyncio.sleep(0.3)
        else:
            await asyncio.sleep(1.0 / rate_hz)
    return refused


def largest_gap(robot: FakeRobotino, since: float, until: float) -> float:
    times = [c.t for c in robot.commands if since <= c.t <= until]
    return max(b - a for a, b in itertools.pairwise(times))


# -- the fake robot on its own -------------------------------------------------------------


def test_the_fake_robot_stops_200_ms_after_the_last_command(robot: FakeRobotino) -> None:
    """The watchdog the driver must never trip, seen tripping by a client that posts once."""
    conn = http.client.HTTPConnection("127.0.0.1", robot.port, timeout=1.0)
    conn.request("POST", "/data/omnidrive?sid=probe", body=b"[0.5, 0.0, 0.0]")
    assert conn.getresponse().status == 200
    conn.close()
    posted = robot.last_command
    assert posted is not None and posted.sid == "probe"
    time.sleep(0.3)
    assert robot.velocity() == (0.0, 0.0, 0.0)
    [stop] = robot.watchdog_stops
    assert stop == pytest.approx(posted.t + 0.2)
    assert robot.pose()[0] == pytest.approx(0.5 * 0.2, abs=1e-9)


def test_the_fake_robot_clamps_and_integrates_arcs() -> None:
    # a full circle at 1 m/s, 1 rad/s comes back to the start
    x, y, yaw = integrate(0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 2 * math.pi)
    assert (x, y) == pytest.approx((0.0, 0.0), abs=1e-9)
    assert yaw == pytest.approx(2 * math.pi)
    # a quarter circle of radius 1 to the left ends at (1, 1)
    assert integrate(0, 0, 0, 1.0, 0.0, 1.0, math.pi / 2)[:2] == pytest.approx((1.0, 1.0))
    with FakeRobotino() as fake:
        conn = http.client.HTTPConnection("127.0.0.1", fake.port, timeout=1.0)
        conn.request("PUT", "/data/omnidrive", body=b"[2.0, -2.0, 9.0]")
        conn.getresponse().read()
        assert fake.velocity() == pytest.approx((0.8, -0.8, math.pi))
        conn.request("POST", "/data/omnidrive", body=b"[NaN, 0, 0]")
        assert conn.getresponse().status == 400


# -- steady commanding ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("velocity", "rate_hz", "late_at"),
    [(Velocity(0.3, 0.0, 0.0), 20.0, None), (Velocity(0.0, 0.25, 0.0), 10.0, 0.3)],
    ids=["forward-20Hz", "left-10Hz-one-tick-300ms-late"],
)
async def test_steady_commanding_never_trips_the_robot_watchdog(
    robot: FakeRobotino, velocity: Velocity, rate_hz: float, late_at: float | None
) -> None:
    base = make_base(robot)
    await base.open()
    start = time.monotonic()
    assert await govern(base, velocity, 1.0, rate_hz, late_at) == 0
    moving_until = time.monotonic()
    state = await base.state()
    await base.close()

    assert robot.watchdog_stops == []
    assert largest_gap(robot, start, moving_until) < 0.2  # resends cover the late tick
    x, y, _ = robot.pose()
    speed = math.hypot(velocity.vx, velocity.vy)
    along = (x * velocity.vx + y * velocity.vy) / speed  # the distance in the commanded direction
    across = (x * velocity.vy - y * velocity.vx) / speed
    assert along == pytest.approx(speed * 1.0, rel=0.15)  # moving all the time, late tick too
    assert abs(across) < 1e-6
    assert (state.pose.x, state.pose.y) == pytest.approx((x, y), abs=0.05)
    assert state.velocity == velocity
    assert state.stamp <= time.monotonic()
    assert robot.last_command is not None and robot.last_command.is_zero()


async def test_a_silent_governor_gets_zero_within_the_hold_time(robot: FakeRobotino) -> None:
    base = make_base(robot, hold_s=0.3)
    await base.open()
    await govern(base, Velocity(0.2, 0.0, 0.1), 0.3, 20.0)
    last_call = time.monotonic()  # the governor goes silent here
    await asyncio.sleep(0.5)
    try:
        moving = [c for c in robot.commands if not c.is_zero()]
        assert moving and max(c.t for c in moving) <= last_call + 0.3 + 0.03
        after = [c for c in robot.commands if c.t > last_call + 0.3]
        assert after and all(c.is_zero() for c in after)
        assert robot.velocity() == (0.0, 0.0, 0.0)
        assert robot.watchdog_stops == []  # the driver sent zero, the robot did not time out
        assert base.holds == 1
    finally:
        await base.close()


async def test_close_leaves_zero_as_the_last_command(robot: FakeRobotino, tmp_path: Path) -> None:
    base = make_base(robot, trace=str(tmp_path / "trace" / "commands.jsonl"))
    await base.open()
    await base.set_velocity(0.4, 0.0, 0.2)
    await asyncio.sleep(0.05)
    assert not robot.last_command.is_zero()
    await base.close()
    assert robot.last_command.is_zero()
    assert base.status_text == "closed"
    count = len(robot.commands)
    with pytest.raises(DriverError, match="closed"):
        await base.set_velocity(0.1, 0.0, 0.0)
    await base.stop()  # zero after close: accepted, nothing sent
    with pytest.raises(DriverError):
        await base.state()
    await asyncio.sleep(0.15)
    assert len(robot.commands) == count
    lines = [
        json.loads(line) for line in (tmp_path / "trace/commands.jsonl").read_text().splitlines()
    ]
    assert lines[0]["source"] == "connect" and lines[-1]["source"] == "close"
    assert {"command", "close"} <= {line["source"] for line in lines}
    assert len(lines) == count and all(line["ok"] for line in lines)


async def test_the_bumper_is_read(robot: FakeRobotino) -> None:
    base = make_base(robot)
    await base.open()
    try:
        assert not (await base.state()).bumper
        robot.set_bumper(True)
        await asyncio.sleep(0.15)
        assert (await base.state()).bumper
    finally:
        await base.close()


# -- faults ----------------------------------------------------------------------------------


async def test_a_server_restart_is_survived(robot: FakeRobotino) -> None:
    base = make_base(robot)
    await base.open()
    try:
        await govern(base, Velocity(0.3, 0.0, 0.0), 0.2, 20.0)
        robot.stop()
        await wait_until(lambda: not base.link_ok, 0.5)
        assert base.status_text.startswith("reconnecting: ")
        refused = await govern(base, Velocity(0.3, 0.0, 0.0), 0.3, 20.0)
        assert refused >= 4  # every tick while down: state() raised DriverError
        with pytest.raises(DriverError, match="refused"):
            await base.state()
        with pytest.raises(DriverError, match="link down"):
            await base.set_velocity(0.3, 0.0, 0.0)
        back = time.monotonic()
        robot.start()
        await wait_until(lambda: base.link_ok, 1.0)
        assert base.status_text == "ok"
        # the driver resumes with zero, never with the command from before the failure
        first = next(c for c in robot.commands if c.t >= back)
        assert first.is_zero()
        assert await govern(base, Velocity(0.3, 0.0, 0.0), 0.2, 20.0) == 0
        assert not robot.last_command.is_zero()
    finally:
        await base.close()
    assert robot.last_command.is_zero()


async def test_after_a_link_loss_the_old_command_is_not_resumed(robot: FakeRobotino) -> None:
    """Nobody calls the driver during the outage (a stuck governor): once the link is
    back, the robot gets zeros, not the command from before, although hold_s has not
    run out yet."""
    base = make_base(robot, hold_s=2.0)
    await base.open()
    try:
        await base.set_velocity(0.3, 0.0, 0.0)
        await asyncio.sleep(0.05)
        robot.stop()
        await wait_until(lambda: not base.link_ok, 0.5)
        back = time.monotonic()
        robot.start()
        await wait_until(lambda: base.link_ok, 1.0)
        await asyncio.sleep(0.25)
        since = [c for c in robot.commands if c.t >= back]
        assert len(since) >= 2 and all(c.is_zero() for c in since)
    finally:
        await base.close()


def _inject(kind: str) -> Callable[[FakeRobotino], None]:
    def inject(robot: FakeRobotino) -> None:
        if kind == "500":
            robot.fail()
        elif kind == "slow":
            robot.slow(0.3)  # beyond the 0.1 s read timeout
        elif kind == "bumper":
            robot.malformed(b'{"value": 1}', path=BUMPER)
        else:
            robot.malformed(MALFORMED_ODOMETRY[kind], path=ODOMETRY)

    return inject


MALFORMED_ODOMETRY = {
    "not-json": b"<html>busy</html>",
    "wrong-length": b"[1.0, 2.0, 0.5]",
    "wrong-type": b'[0.0, 0.0, "north", 0.0, 0.0, 0.0, 1]',
    "nan": b"[NaN, 0.0, 0.0, 0.0, 0.0, 0.0, 1]",
    "object": b'{"x": 0}',
}


@pytest.mark.parametrize(
    ("kind", "reason"),
    [
        ("500", "HTTP 500"),
        ("slow", "no answer to"),
        ("bumper", "malformed answer to GET /data/bumper"),
        *((k, "malformed answer to GET /data/odometry") for k in MALFORMED_ODOMETRY),
    ],
)
async def test_faults_bring_the_link_down_and_it_recovers_by_itself(
    robot: FakeRobotino, kind: str, reason: str
) -> None:
    base = make_base(robot)
    await base.open()
    try:
        await base.set_velocity(0.2, 0.0, 0.0)
        _inject(kind)(robot)
        await wait_until(lambda: not base.link_ok, 0.6)
        assert base.status_text.startswith("reconnecting: ")
        assert reason in base.status_text
        with pytest.raises(DriverError, match="reconnecting"):
            await base.state()
        await base.stop()  # zero is always accepted
        robot.clear_faults()
        await wait_until(lambda: base.link_ok, 1.0)
        assert base.status_text == "ok"
        assert (await base.state()).pose.x >= 0.0
        await base.set_velocity(0.1, 0.0, 0.0)
    finally:
        await base.close()
    assert robot.last_command.is_zero()


async def test_a_fault_for_a_few_requests_passes_by_itself(robot: FakeRobotino) -> None:
    base = make_base(robot)
    await base.open()
    try:
        robot.fail(count=3)
        await wait_until(lambda: not base.link_ok, 0.5)
        await wait_until(lambda: base.link_ok, 1.0)  # nobody cleared anything
        await asyncio.sleep(0.1)
        assert base.link_ok and base.failures == 3
    finally:
        await base.close()


async def test_a_lasting_fault_is_logged_once_not_at_every_retry(
    robot: FakeRobotino, caplog: pytest.LogCaptureFixture
) -> None:
    base = make_base(robot)
    await base.open()
    caplog.set_level(logging.INFO, logger="robotapp.drivers.robotino.rest")
    caplog.clear()  # the opening "link ok" (captured when an earlier test left INFO on)
    try:
        robot.fail()
        await asyncio.sleep(0.5)
        assert base.failures >= 5
        robot.clear_faults()
        await wait_until(lambda: base.link_ok, 1.0)
    finally:
        await base.close()
    messages = [r.getMessage() for r in caplog.records]
    assert sum("link lost" in m for m in messages) == 1
    assert sum("link ok again" in m for m in messages) == 1
    # the reason may change once (the first retry fails on its POST, not on a GET)
    assert len(messages) <= 3, messages


async def test_the_governor_stops_on_link_loss_and_resumes_after_it(robot: FakeRobotino) -> None:
    base = make_base(robot)
    await base.open()
    clock = MonotonicClock()
    config = MotionConfig(rate_hz=20.0, recover_s=0.2, max_backoff_s=0.2, max_accel_mps2=5.0)
    governor = MotionGovernor(config, base, clock)

    async def behaviour() -> None:
        while True:
            governor.request(Velocity(0.2, 0.0, 0.0))
            governor.perception_updated(clock.now())
            await asyncio.sleep(0.02)

    feeding = asyncio.create_task(behaviour())
    governor.start()
    try:
        await wait_until(lambda: governor.reason == "ok" and not robot.last_command.is_zero())
        robot.fail()
        await wait_until(lambda: governor.reason == "driver_error", 0.5)
        robot.clear_faults()
        await wait_until(lambda: base.link_ok, 1.0)
        # zeros first (recover_s), then motion again
        back = time.monotonic()
        await wait_until(lambda: governor.reason == "ok" and not robot.last_command.is_zero(), 1.5)
        assert any(c.is_zero() for c in robot.commands if c.t >= back)
    finally:
        feeding.cancel()
        assert await governor.shutdown()
        await base.close()
    assert robot.last_command.is_zero()


async def test_open_fails_clearly_when_nobody_answers() -> None:
    with FakeRobotino() as fake:
        url = fake.url  # a port nobody listens on once stopped
    base = RobotinoRestBase(RobotinoRestConfig(url=url, open_timeout_s=0.2), MonotonicClock())
    with pytest.raises(DriverError, match=f"{url} did not answer within 0.2 s.*refused"):
        await base.open()
    assert base.status_text == "closed"
    await base.close()  # idempotent


async def test_non_finite_commands_are_refused_and_zero_is_sent(robot: FakeRobotino) -> None:
    base = make_base(robot)
    await base.open()
    try:
        await base.set_velocity(0.2, 0.0, 0.0)
        with pytest.raises(DriverError, match="not finite"):
            await base.set_velocity(math.nan, 0.0, 0.0)
        await asyncio.sleep(0.05)
        assert robot.last_command.is_zero()
    finally:
        await base.close()


# -- parsing -----------------------------------------------------------------------------------

json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
    lambda children: (
        st.lists(children, max_size=8) | st.dictionaries(st.text(max_size=5), children)
    ),
    max_leaves=12,
)


@given(json_values)
def test_parsers_accept_only_the_documented_shapes(value: object) -> None:
    data = json.dumps(value).encode()  # NaN and Infinity too, as Python writes them
    try:
        pose, velocity, seq = parse_odometry(data)
    except ValueError:
        pass
    else:
        assert isinstance(value, list) and len(value) == 7
        assert velocity.is_finite() and math.isfinite(pose.x + pose.y + pose.yaw)
        assert seq == value[6]
    try:
        contact = parse_bumper(data)
    except ValueError:
        pass
    else:
        assert value == {"value": contact, **value}


def test_odometry_rot_is_the_yaw() -> None:
    pose, velocity, seq = parse_odometry(b"[1.5, -2, 0.75, 0.1, 0.2, 0.3, 42]")
    assert (pose.x, pose.y, pose.yaw) == (1.5, -2.0, 0.75)
    assert velocity == Velocity(0.1, 0.2, 0.3)
    assert seq == 42
    with pytest.raises(ValueError, match="seq"):
        parse_odometry(b"[0, 0, 0, 0, 0, 0, 1.5]")
    with pytest.raises(ValueError, match="rot"):
        parse_odometry(b"[0, 0, true, 0, 0, 0, 1]")
    with pytest.raises(ValueError, match="not JSON"):
        parse_odometry(b"[" * 100000)


# -- configuration -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("url", "problem"),
    [
        ("192.168.0.1", "no scheme"),
        ("https://192.168.0.1", "plain http"),
        ("ftp://robot", "plain http"),
        ("http://", "no host"),
        ("http://robot:99999", "cannot be parsed"),
        ("http://robot/data", "path"),
    ],
)
def test_a_bad_url_is_a_clear_config_error(url: str, problem: str) -> None:
    override = f"base.url={url}"
    with pytest.raises(ConfigError) as caught:
        load_config(DRY_RUN, ["base.kind=robotino_rest", override])
    message = str(caught.value)
    assert message.startswith(f"--set {override}: [base] url = {url!r}")
    assert problem in message and "robotino_rest" in message
    data = {"base": {"kind": "robotino_rest", "url": url}}
    with pytest.raises(ConfigError, match=r"robot\.toml: \[base\] url = .*" + problem):
        config_from_dict(data, Path("robot.toml"))


def test_the_kind_is_registered_with_safe_defaults() -> None:
    config = load_config(DRY_RUN, ["base.kind=robotino_rest"])
    options = config.base.options
    assert isinstance(options, RobotinoRestConfig)
    assert options.url == "http://192.168.0.1" and options.trace == ""
    assert options.command_period_s < 0.2 and options.hold_s >= options.command_period_s
    assert factory.BASES["robotino_rest"].load() is RobotinoRestBase
    with pytest.raises(ConfigError, match=r"\[base\] hold_s = 0.05 must be at least"):
        load_config(DRY_RUN, ["base.kind=robotino_rest", "base.hold_s=0.05"])
    with pytest.raises(ConfigError, match=r"command_period_s = 0.3 is out of range"):
        load_config(DRY_RUN, ["base.kind=robotino_rest", "base.command_period_s=0.3"])


# -- the whole app ------------------------------------------------------------------------------


def test_the_dry_run_drives_the_fake_robot(
    robot: FakeRobotino, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from robotapp.cli import main

    recording = write_small_recording(tmp_path / "rec", frames=8)
    trace = tmp_path / "commands.jsonl"
    systemd = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    systemd.bind(str(tmp_path / "notify.sock"))
    systemd.setblocking(False)
    monkeypatch.setenv("NOTIFY_SOCKET", str(tmp_path / "notify.sock"))
    root = logging.getLogger()
    handlers, level = root.handlers[:], root.level
    try:
        code = main(
            [
                "run",
                "--config",
                str(DRY_RUN),
                "--set",
                "base.kind=robotino_rest",
                "--set",
                f"base.url={robot.url}",
                "--set",
                f"base.trace={trace}",
                "--set",
                f"camera.path={recording}",
            ]
        )
    finally:  # main() sets up logging for a process of its own
        root.handlers[:] = handlers
        root.setLevel(level)
    assert code == 0
    notes = []
    with contextlib.suppress(BlockingIOError):
        while True:
            notes.append(systemd.recv(4096).decode())
    systemd.close()
    statuses = [n for n in notes if n.startswith("STATUS=camera")]
    assert statuses and statuses[0].endswith("| base ok")  # the link state in STATUS=
    lines = [json.loads(line) for line in trace.read_text().splitlines()]
    assert sum(line["source"] == "command" for line in lines) >= 3  # the governor's commands
    assert lines[-1]["source"] == "close" and lines[-1]["ok"]
    assert len(robot.commands) == len(lines)
    assert robot.last_command.is_zero() and robot.last_command.sid == "robotapp"
    assert robot.watchdog_stops == []
