"""REST faults (issue 19, "safety under faults"): each fault injected into the fake robot
while the driver is commanded as the motion governor commands it (10 Hz, 0.2 m/s, zero
while the driver refuses), measuring what the robot itself saw: the time from the
fault's start to the first zero command it took (or to its own 200 ms stop where the
link carries no commands), and the time from the fault's end until it moves again.

The figures in docs/hardware.md ("Faults", the table) come from these cases
(``python -m pytest tests/test_rest_faults.py -s`` prints one line per case). Only
loopback servers (127.0.0.1); every wait is bounded.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import math
import os
import random
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

from robotapp.common.types import Velocity
from robotapp.drivers.clock import MonotonicClock
from robotapp.drivers.errors import DriverError
from robotapp.drivers.robotino import rest
from robotapp.drivers.robotino.fake_rest_server import (
    BUMPER,
    GARBAGE,
    ODOMETRY,
    OMNIDRIVE,
    FakeRobotino,
)
from robotapp.drivers.robotino.rest import RobotinoRestBase
from robotapp.drivers.robotino.rest_config import RobotinoRestConfig
from robotapp.runtime.governor import MotionConfig, MotionGovernor

ROOT = Path(__file__).resolve().parents[1]
SPEED = 0.2  # m/s, as in the outside tester's run
RATE_HZ = 10.0  # the governor's default [motion] rate_hz
FAULT_S = 0.8  # how long each fault lasts


def make_base(robot: FakeRobotino, **options: object) -> RobotinoRestBase:
    """The driver with its default timing (retry, deadlines), against ``robot``."""
    return RobotinoRestBase(RobotinoRestConfig(url=robot.url, **options), MonotonicClock())


async def wait_until(condition: Callable[[], bool], timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout} s")
        await asyncio.sleep(0.002)


async def command_like_the_governor(base: RobotinoRestBase, refused: list[float]) -> None:
    """Until cancelled: read the state and command SPEED at RATE_HZ; zero when the
    driver refuses (its DriverError is the only exception allowed out)."""
    while True:
        try:
            await base.state()
            await base.set_velocity(SPEED, 0.0, 0.0)
        except DriverError:
            refused.append(time.monotonic())
            await base.stop()
        await asyncio.sleep(1.0 / RATE_HZ)


@dataclass(frozen=True)
class Case:
    """One fault: how to inject and end it, the reason the driver must give, and the
    bound on the time to zero it must meet (None: the link carries no commands, the
    robot's own 200 ms stop must hold instead)."""

    name: str
    inject: Callable[[FakeRobotino], None]
    reason: str
    zero_within: float | None
    end: Callable[[FakeRobotino], None] = FakeRobotino.clear_faults


@dataclass(frozen=True)
class Measured:
    to_zero: float | None  # fault start -> first zero command the robot took
    to_stop: float  # fault start -> the motors stopped (a zero command or the watchdog)
    moving_after: float  # fault start -> the last non-zero command the robot took
    down_after: float  # fault start -> the driver reported the link down
    recovery: float  # fault end -> the robot took a non-zero command again
    reason: str  # the driver's status_text during the fault


CASES = [
    Case(
        "garbage answer to POST",
        lambda r: r.garbage(path=OMNIDRIVE),
        "malformed answer to POST /data/omnidrive: not JSON",
        0.2,
    ),
    Case(
        "non-JSON answer to POST",
        lambda r: r.malformed(b"<html>busy</html>", path=OMNIDRIVE),
        "malformed answer to POST /data/omnidrive: not JSON",
        0.2,
    ),
    Case(
        "POST answer longer than its Content-Length",
        lambda r: r.wrong_length(-1, path=OMNIDRIVE),  # {} declared as 1 byte
        "malformed answer to POST /data/omnidrive: 1 bytes after its end",
        0.2,
    ),
    Case(
        "POST answer shorter than its Content-Length",
        lambda r: r.wrong_length(+5, path=OMNIDRIVE),
        "answer to POST /data/omnidrive not complete within 0.1 s",
        0.3,
    ),
    Case(
        "garbage odometry",
        lambda r: r.garbage(path=ODOMETRY),
        "malformed answer to GET /data/odometry: not JSON",
        0.2,
    ),
    Case(
        "garbage bumper",
        lambda r: r.garbage(path=BUMPER),
        "malformed answer to GET /data/bumper: not JSON",
        0.2,
    ),
    Case(
        "NaN odometry",
        lambda r: r.nan_odometry("x"),
        "malformed answer to GET /data/odometry: x = nan is not a finite number",
        0.2,
    ),
    Case(
        "trickled answers (20 ms a byte)",
        lambda r: r.trickle(0.02),
        "not complete within 0.1 s",
        0.3,
    ),
    Case(
        "trickled answer to POST",
        lambda r: r.trickle(0.02, path=OMNIDRIVE),
        "answer to POST /data/omnidrive not complete within 0.1 s",
        0.3,
    ),
    Case("HTTP 500 to everything", lambda r: r.fail(), "HTTP 500 Internal Server Error", None),
    Case("HTTP 500 to POST", lambda r: r.fail(path=OMNIDRIVE), "HTTP 500", None),
    Case("answers 0.3 s late", lambda r: r.slow(0.3), "no answer to", None),
    Case("server gone", FakeRobotino.stop, "refused", None, end=FakeRobotino.start),
    Case("connection reset on every request", lambda r: r.reset(), "ConnectionResetError", None),
    Case(
        "connection reset on the POST", lambda r: r.reset(path=OMNIDRIVE), "connection lost", None
    ),
    Case("no answer at all (hang)", lambda r: r.slow(60.0), "no answer to", None),
]


async def run_fault(case: Case, fault_s: float = FAULT_S) -> Measured:
    """Command the robot, inject the fault for ``fault_s``, end it; what the robot saw."""
    robot = FakeRobotino().start()
    base = make_base(robot)
    refused: list[float] = []
    await base.open()
    governor = asyncio.create_task(command_like_the_governor(base, refused))
    try:
        await wait_until(lambda: (c := robot.last_command) is not None and not c.is_zero(), 1.0)
        await asyncio.sleep(0.3 + random.uniform(0.0, 1.0 / RATE_HZ))  # any phase of the tick
        assert base.link_ok and robot.watchdog_stops == []
        t0 = time.monotonic()
        case.inject(robot)
        await wait_until(lambda: not base.link_ok, fault_s)
        down_after = time.monotonic() - t0
        reason = base.status_text
        with pytest.raises(DriverError):
            await base.state()
        await asyncio.sleep(max(0.0, t0 + fault_s - time.monotonic()))
        assert robot.velocity() == (0.0, 0.0, 0.0), "moving at the end of the fault"
        t1 = time.monotonic()
        case.end(robot)
        await wait_until(lambda: any(c.t >= t1 and not c.is_zero() for c in robot.commands), 2.0)
        recovery = time.monotonic() - t1
        assert base.link_ok and base.status_text == "ok"
    finally:
        governor.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await governor
        await base.close()
        robot.stop()
    during = [c for c in robot.commands if t0 <= c.t < t1]
    zeros = [c.t - t0 for c in during if c.is_zero()]
    moving = [c.t - t0 for c in during if not c.is_zero()]
    stops = [t - t0 for t in robot.watchdog_stops if t0 <= t < t1]
    to_zero = min(zeros) if zeros else None
    return Measured(
        to_zero=to_zero,
        to_stop=min([*zeros, *stops]),
        moving_after=max(moving, default=-math.inf),
        down_after=down_after,
        recovery=recovery,
        reason=reason,
    )


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
async def test_each_fault_ends_in_zero_velocity_and_passes(case: Case) -> None:
    m = await run_fault(case)
    print(
        f"\n{case.name}: zero after {m.to_zero}, stopped after {m.to_stop:.3f} s, "
        f"last moving command {m.moving_after:.3f} s, link down after {m.down_after:.3f} s, "
        f"recovery {m.recovery:.3f} s ({m.reason})"
    )
    assert case.reason in m.reason
    if case.zero_within is not None:  # the link still carries commands: zero must arrive
        assert m.to_zero is not None and m.to_zero <= case.zero_within
        assert m.moving_after < m.to_zero  # and nothing moving after it
    else:  # no command gets through in time: the robot's own stop holds
        assert m.to_stop <= 0.2 + 0.05
    assert m.recovery <= 1.5  # the backoff is at most retry_max_s (1 s)


@pytest.mark.parametrize(
    ("inject", "reason"),
    [
        (lambda r: r.garbage(path=OMNIDRIVE), "malformed answer to POST /data/omnidrive"),
        (lambda r: r.trickle(0.02), "not complete within 0.1 s"),
    ],
    ids=["garbage-answer-to-post", "trickle"],
)
async def test_a_lasting_fault_is_caught_logged_once_and_recovered(
    caplog: pytest.LogCaptureFixture, inject: Callable[[FakeRobotino], None], reason: str
) -> None:
    """The outside tester's case: 200 OK with a garbage body to every command while the
    robot is commanded 0.2 m/s (the driver did not notice for the whole fault); and a
    link that trickles every answer."""
    caplog.set_level(logging.INFO, logger="robotapp.drivers.robotino.rest")
    with FakeRobotino() as robot:
        base = make_base(robot)
        await base.open()
        refused: list[float] = []
        governor = asyncio.create_task(command_like_the_governor(base, refused))
        try:
            await asyncio.sleep(0.3)
            caplog.clear()
            t0 = time.monotonic()
            inject(robot)
            await asyncio.sleep(1.5)
            moving = [c.t - t0 for c in robot.commands if c.t >= t0 and not c.is_zero()]
            assert max(moving, default=0.0) <= 0.15  # at most the one whose answer was bad
            assert robot.velocity() == (0.0, 0.0, 0.0)
            assert robot.last_command.is_zero()  # zero is the command in force
            assert len(refused) >= 10  # state() and set_velocity() raised DriverError
            robot.clear_faults()
            await wait_until(lambda: base.link_ok, 1.5)
            await wait_until(lambda: not robot.last_command.is_zero(), 0.5)
        finally:
            governor.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await governor
            await base.close()
    messages = [r.getMessage() for r in caplog.records]
    lost = [m for m in messages if "link lost" in m]
    assert len(lost) == 1 and reason in lost[0]
    assert sum("link ok again" in m for m in messages) == 1
    # the reason may change once (the first failure on a GET, every retry on its POST)
    assert sum(": reconnecting: " in m for m in messages) <= 1, messages


# -- the zero at close while the worker is stuck --------------------------------------------


async def test_close_sends_zero_at_once_while_the_worker_is_stuck_in_a_trickle() -> None:
    """A read timeout of 2 s: only close()'s interrupt can end the trickling read; the
    zero goes out over a new connection at once and close() keeps to its bound."""
    with FakeRobotino() as robot:
        base = make_base(robot, read_timeout_s=2.0, stale_after_s=3.0)
        await base.open()
        await base.set_velocity(SPEED, 0.0, 0.0)
        await asyncio.sleep(0.05)
        asked = sum(robot.requests.values())
        robot.trickle(0.02)  # an answer of ~150 bytes takes ~3 s
        await wait_until(lambda: sum(robot.requests.values()) > asked, 0.5)
        await asyncio.sleep(0.1)  # the worker is inside the trickling answer
        assert base.link_ok
        assert not robot.last_command.is_zero()
        t = time.monotonic()
        await base.close()
        took = time.monotonic() - t
        zeros = [c.t - t for c in robot.commands if c.t >= t and c.is_zero()]
        print(f"\nclose() took {took:.3f} s; zeros received {zeros[:1]} s after close()")
        assert zeros and zeros[0] <= 0.05
        assert took <= base.config.close_timeout_s + 0.1  # its answer trickles: gave up
        assert robot.velocity() == (0.0, 0.0, 0.0)


async def test_the_apps_shutdown_gets_zero_through_a_trickling_link() -> None:
    """As App._shutdown does it: the governor's zero (within 0.3 s), then base.close()
    (cancelled after 0.3 s); the robot must have zero in force well within that."""
    with FakeRobotino() as robot:
        base = make_base(robot)
        await base.open()
        clock = MonotonicClock()
        governor = MotionGovernor(MotionConfig(rate_hz=RATE_HZ, max_accel_mps2=5.0), base, clock)

        async def behaviour() -> None:
            while True:
                governor.request(Velocity(SPEED, 0.0, 0.0))
                governor.perception_updated(clock.now())
                await asyncio.sleep(0.02)

        feeding = asyncio.create_task(behaviour())
        governor.start()
        try:
            await wait_until(lambda: not robot.last_command.is_zero(), 1.0)
            await asyncio.sleep(0.2)
            robot.trickle(0.02)
            await asyncio.sleep(0.05)
        finally:
            t = time.monotonic()
            feeding.cancel()
            await governor.shutdown(timeout=0.3)
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(0.3):
                    await base.close()
            took = time.monotonic() - t
        zeros = [c.t - t for c in robot.commands if c.t >= t and c.is_zero()]
        print(f"\nshutdown took {took:.3f} s; first zero {zeros[:1]} s after it began")
        assert zeros and zeros[0] <= 0.2
        assert took <= 0.3 + 0.3 + 0.05
        assert not any(c.t >= t + zeros[0] and not c.is_zero() for c in robot.commands)


async def test_the_bumper_stops_the_robot_through_the_governor_and_it_moves_again() -> None:
    """Bumper contact on the robot: the driver reads it (every state_period_s, 0.05 s), the
    governor's next tick commands zero (at most one period, 0.1 s): the robot takes a zero
    within 0.2 s of the contact and nothing moving while it lasts; after the release it
    moves again."""
    with FakeRobotino() as robot:
        base = make_base(robot)
        await base.open()
        clock = MonotonicClock()
        governor = MotionGovernor(MotionConfig(rate_hz=RATE_HZ), base, clock)

        async def behaviour() -> None:
            while True:
                governor.request(Velocity(SPEED, 0.0, 0.0))
                governor.perception_updated(clock.now())
                governor.frame_arrived(clock.now())
                await asyncio.sleep(0.02)

        feeding = asyncio.create_task(behaviour())
        governor.start()
        try:
            await wait_until(lambda: not robot.last_command.is_zero(), 2.0)
            await asyncio.sleep(0.3 + random.uniform(0.0, 1.0 / RATE_HZ))
            t0 = time.monotonic()
            robot.set_bumper(True)
            await wait_until(lambda: governor.reason == "bumper", 1.0)
            await asyncio.sleep(0.5)
            t1 = time.monotonic()
            robot.set_bumper(False)
            await wait_until(
                lambda: any(c.t >= t1 and not c.is_zero() for c in robot.commands), 3.0
            )
        finally:
            feeding.cancel()
            await governor.shutdown(timeout=0.3)
            await base.close()
        during = [c for c in robot.commands if t0 <= c.t < t1]
        zeros = [c.t - t0 for c in during if c.is_zero()]
        recovery = min(c.t for c in robot.commands if c.t >= t1 and not c.is_zero()) - t1
        print(f"\nbumper: first zero {zeros[:1]} s after contact, moving again {recovery:.3f} s")
        assert zeros and zeros[0] <= 0.2
        assert not any(c.t - t0 > zeros[0] and not c.is_zero() for c in during)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_sigterm_while_the_link_trickles_still_stops_the_robot(tmp_path: Path) -> None:
    """The outside tester's case end to end: ``robotapp run`` driving the fake robot,
    the link starts trickling, SIGTERM: zero reaches the robot and the run exits."""
    with FakeRobotino(port=_free_port()) as robot:
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        command = [
            sys.executable,
            "-m",
            "robotapp",
            "run",
            "--config",
            str(ROOT / "config/dry-run.toml"),
            "--set",
            "base.kind=robotino_rest",
            "--set",
            f"base.url={robot.url}",
            "--set",
            "guidance.kind=constant",
            "--set",
            "camera.loop=true",
            "--set",
            "service.max_runtime_s=30",
            "--set",  # a long read timeout: only close()'s interrupt ends the trickling read
            "base.read_timeout_s=2.0",
            "--set",
            "base.stale_after_s=3.0",
        ]
        app = subprocess.Popen(
            command, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT
        )
        try:
            deadline = time.monotonic() + 60
            while robot.last_command is None or robot.last_command.is_zero():
                assert app.poll() is None, app.stdout.read().decode() if app.stdout else ""
                assert time.monotonic() < deadline, "the run never moved the robot"
                time.sleep(0.02)
            time.sleep(0.3)
            robot.trickle(0.02)
            time.sleep(0.15)  # the worker is inside a trickling answer
            t = time.monotonic()
            app.send_signal(signal.SIGTERM)
            code = app.wait(timeout=20)
        finally:
            if app.poll() is None:
                app.kill()
                app.wait(timeout=5)
        output = app.stdout.read().decode() if app.stdout else ""
        zeros = [c.t - t for c in robot.commands if c.t >= t and c.is_zero()]
        print(f"\nSIGTERM: first zero {zeros[:1]} s after the signal")
        assert code == 0, output[-3000:]
        assert zeros and zeros[0] <= 0.3, output[-3000:]
        assert robot.last_command.is_zero()
        assert not any(c.t >= t + zeros[0] and not c.is_zero() for c in robot.commands)


# -- timing under a server that segments its answers -----------------------------------------


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


async def _staleness(robot: FakeRobotino, seconds: float) -> tuple[list[float], list[float], float]:
    """Odometry and bumper ages sampled every 10 ms while commanding; reads per second."""
    base = make_base(robot)
    await base.open()
    try:
        reads0 = base.odometry_reads, base.bumper_reads
        odometry: list[float] = []
        bumper: list[float] = []
        t0 = time.monotonic()
        while time.monotonic() - t0 < seconds:
            await base.set_velocity(0.1, 0.0, 0.0)
            for _ in range(5):
                a, b = base.reading_ages()
                odometry.append(a)
                bumper.append(b)
                await asyncio.sleep(0.01)
        elapsed = time.monotonic() - t0
        rate = min(base.odometry_reads - reads0[0], base.bumper_reads - reads0[1]) / elapsed
        assert robot.watchdog_stops == []
    finally:
        await base.close()
    return odometry, bumper, rate


async def test_segmented_answers_with_nagle_do_not_slow_the_readings() -> None:
    """The tester's server: headers and body as separate segments, Nagle on. Odometry
    and bumper still every 50 ms (the 20 Hz poll), their age bounded."""
    with FakeRobotino() as robot:
        robot.segmented()
        odometry, bumper, rate = await _staleness(robot, 2.0)
    for name, ages in (("odometry", odometry), ("bumper", bumper)):
        p95, worst = _percentile(ages, 0.95), max(ages)
        print(f"\nsegmented: {name} age p95 {p95:.3f} s, max {worst:.3f} s; {rate:.1f} reads/s")
        assert p95 < 0.1 and worst < 0.2, (name, p95, worst)
    assert rate >= 16.0


def test_the_segmented_fault_really_stalls_a_client_that_delays_its_acks() -> None:
    """The fault mode is real: a plain keep-alive client (no TCP_QUICKACK) waits for
    its delayed ACK, about 40 ms on Linux, for most segmented answers."""
    if rest.QUICKACK is None:
        pytest.skip("no TCP_QUICKACK here (not Linux): the stall is the kernel's")
    with FakeRobotino() as robot:
        robot.segmented(path=ODOMETRY)
        with socket.create_connection(("127.0.0.1", robot.port), timeout=1.0) as sock:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            times = []
            for _ in range(30):
                t = time.monotonic()
                sock.sendall(b"GET /data/odometry HTTP/1.1\r\nHost: x\r\n\r\n")
                data = b""
                while not data.endswith(b"]"):
                    chunk = sock.recv(4096)
                    assert chunk
                    data += chunk
                times.append(time.monotonic() - t)
                time.sleep(0.005)
    assert _percentile(times, 0.5) > 0.02, times


# -- frozen odometry: readings passed on faithfully ---------------------------------------------


async def test_frozen_odometry_comes_with_fresh_stamps_a_dead_link_without() -> None:
    """The robot answers the same odometry every time while it is commanded to move: the
    driver passes it on as it is (same pose, velocity, seq) with the time each answer
    arrived, so the governor can tell a frozen robot (fresh stamps, same reading) from a
    dead link (state() raises, no new stamp)."""
    with FakeRobotino() as robot:
        base = make_base(robot)
        await base.open()
        try:
            for _ in range(5):
                await base.set_velocity(SPEED, 0.0, 0.0)
                await asyncio.sleep(0.05)
            robot.freeze_odometry()
            await asyncio.sleep(0.12)
            seq = base.seq
            states = []
            for _ in range(6):
                await base.set_velocity(SPEED, 0.0, 0.0)
                states.append(await base.state())
                await asyncio.sleep(0.08)
            assert base.link_ok and base.seq == seq
            assert len({(s.pose, s.velocity) for s in states}) == 1  # the same reading
            stamps = [s.stamp for s in states]
            assert all(b > a for a, b in itertools.pairwise(stamps))  # fresh
            assert max(base.reading_ages()) < 0.1
            assert robot.pose()[0] > states[-1].pose.x + 0.05  # the robot did move on
            robot.clear_faults()
            await asyncio.sleep(0.1)
            assert base.seq > seq and (await base.state()).pose.x > states[-1].pose.x
            # a dead link: no new stamp, state() raises
            robot.stop()
            await wait_until(lambda: not base.link_ok, 0.5)
            with pytest.raises(DriverError):
                await base.state()
            age = base.reading_ages()[0]
            await asyncio.sleep(0.1)
            assert base.reading_ages()[0] >= age + 0.09  # nothing new came
        finally:
            await base.close()


# -- the HTTP client on its own -------------------------------------------------------------------


class _OneShotServer:
    """A loopback server that answers each request on a connection with ``answers`` in
    turn (raw bytes), for the framing cases the fake does not make."""

    def __init__(self, answers: list[bytes]) -> None:
        self.answers = answers
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.port = self.listener.getsockname()[1]
        self.listener.settimeout(2.0)

    async def serve(self) -> None:
        conn, _ = await asyncio.to_thread(self.listener.accept)
        with conn:
            conn.settimeout(2.0)
            for answer in self.answers:
                data = b""
                while b"\r\n\r\n" not in data:
                    chunk = await asyncio.to_thread(conn.recv, 4096)
                    if not chunk:
                        return
                    data += chunk
                head, _, rest_ = data.partition(b"\r\n\r\n")
                length = 0
                for line in head.split(b"\r\n"):
                    if line.lower().startswith(b"content-length:"):
                        length = int(line.split(b":")[1])
                while len(rest_) < length:
                    rest_ += await asyncio.to_thread(conn.recv, 4096)
                conn.sendall(answer)
            if answer.startswith(b"HTTP/1.0"):
                return  # its end is the end of the connection
            with contextlib.suppress(OSError):  # keep the connection until the client ends it
                while await asyncio.to_thread(conn.recv, 4096):
                    pass

    def close(self) -> None:
        self.listener.close()


@pytest.mark.parametrize(
    ("answer", "status", "body"),
    [
        (b"HTTP/1.1 200 OK\r\nContent-Length: 2\r\n\r\n{}", 200, b"{}"),
        (b"HTTP/1.1 204 No Content\r\n\r\n", 204, b""),
        (b"HTTP/1.1 200 OK\r\nTransfer-Encoding: chunked\r\n\r\n2\r\n{}\r\n0\r\n\r\n", 200, b"{}"),
        (b"HTTP/1.1 100 Continue\r\n\r\nHTTP/1.1 200 OK\r\nContent-Length: 0\r\n\r\n", 200, b""),
        (b"HTTP/1.0 200 OK\r\n\r\n[1]", 200, b"[1]"),  # no length: until the server closes
    ],
    ids=["length", "204", "chunked", "100-continue", "http-1.0-to-close"],
)
async def test_the_http_client_reads_well_framed_answers(
    answer: bytes, status: int, body: bytes
) -> None:
    server = _OneShotServer([answer])
    serving = asyncio.create_task(server.serve())
    channel = rest.HttpChannel("127.0.0.1", server.port)
    try:
        await asyncio.to_thread(channel.connect, 0.5)
        got = await asyncio.to_thread(channel.exchange, "POST", "/x", b"[0]", 1.0, "POST /x")
        assert (got.status, got.body) == (status, body)
    finally:
        channel.close()
        serving.cancel()
        with contextlib.suppress(asyncio.CancelledError, OSError):
            await serving
        server.close()


@pytest.mark.parametrize(
    ("answer", "reason"),
    [
        (b"garbage\r\n\r\n", "not an HTTP status line"),
        (b"HTTP/1.1 200 OK\r\nContent-Length: two\r\n\r\n{}", "Content-Length 'two'"),
        (b"HTTP/1.1 200 OK\r\nContent-Length: 1\r\n\r\n{}", "bytes after its end"),
        (b"HTTP/1.1 200 OK\r\nContent-Length: 9\r\n\r\n{}", "not complete within"),
        (b"HTTP/1.1 200 OK\r\nContent-Length: 99999\r\n\r\n", "longer than 16384 bytes"),
        (b"HTTP/1.1 200 OK\r\nbad header\r\n\r\n", "not an HTTP header line"),
        (b"HTTP/1.1 200 OK\r\nTransfer-Encoding: gzip\r\n\r\n", "is not supported"),
        (b"HTTP/1.1 200 OK\r\nTransfer-Encoding: chunked\r\n\r\nzz\r\n", "not a chunk size"),
    ],
    ids=["status", "length-nan", "too-long", "too-short", "huge", "header", "gzip", "chunk"],
)
async def test_the_http_client_refuses_badly_framed_answers(answer: bytes, reason: str) -> None:
    server = _OneShotServer([answer])
    serving = asyncio.create_task(server.serve())
    channel = rest.HttpChannel("127.0.0.1", server.port)
    try:
        await asyncio.to_thread(channel.connect, 0.5)
        with pytest.raises(rest.LinkError, match=reason.replace("(", r"\(")):
            await asyncio.to_thread(channel.exchange, "GET", "/x", None, 0.2, "GET /x")
        assert not channel.connected  # closed after a failure
    finally:
        channel.close()
        serving.cancel()
        with contextlib.suppress(asyncio.CancelledError, OSError):
            await serving
        server.close()


def test_every_request_goes_out_in_one_write_with_nodelay() -> None:
    """The request line, headers and body in one send (no Nagle/delayed-ACK stall on the
    robot's side either)."""
    sent: list[bytes] = []
    listener = socket.create_server(("127.0.0.1", 0))
    channel = rest.HttpChannel("127.0.0.1", listener.getsockname()[1])
    try:
        channel.connect(0.5)
        conn, _ = listener.accept()
        sock = channel._sock
        assert sock is not None
        assert sock.getsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY) == 1
        original = sock.sendall

        class Recorder:
            def __getattr__(self, name: str) -> object:
                return getattr(sock, name)

            def sendall(self, data: bytes) -> None:
                sent.append(bytes(data))
                original(data)

        channel._sock = Recorder()  # type: ignore[assignment]
        with pytest.raises(rest.LinkError):  # nobody answers: the deadline ends it
            channel.exchange("POST", "/data/omnidrive?sid=a", b"[0.0, 0.0, 0.0]", 0.05, "POST")
        conn.settimeout(1.0)
        received = conn.recv(4096)
        conn.close()
    finally:
        channel.close()
        listener.close()
    assert len(sent) == 1 and sent[0] == received
    assert received.startswith(b"POST /data/omnidrive?sid=a HTTP/1.1\r\n")
    assert received.endswith(b"\r\n\r\n[0.0, 0.0, 0.0]")
    assert b"Content-Length: 15\r\n" in received


def test_the_answer_to_a_command_must_be_empty_or_json() -> None:
    for good in (b"", b"  \r\n", b"{}", b"[]", b'{"ok": true}', b"null"):
        rest.parse_command_answer(good)
    for bad in (GARBAGE, b"OK", b"{", b"<html>"):
        with pytest.raises(ValueError, match="not JSON"):
            rest.parse_command_answer(bad)
