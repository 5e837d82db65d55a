"""RobotinoSerialBase against the fake I/O board on a real pseudo-terminal (os.openpty):
handshake, motion and odometry, polling, faults, reconnection, hold time, close, and the
whole app (robotapp run) driving the fake board."""

from __future__ import annotations

import asyncio
import itertools
import json
import logging
import math
import re
import statistics
import time
from collections.abc import AsyncIterator, Callable, Iterator
from pathlib import Path

import pytest
import serial

from robotapp import cli
from robotapp.drivers.clock import MonotonicClock
from robotapp.drivers.errors import DriverError
from robotapp.drivers.factory import BASES, make_base
from robotapp.drivers.robotino.fake_board import FakeBoard
from robotapp.drivers.robotino.kinematics import motor_speeds
from robotapp.drivers.robotino.serial_base import CLOSE_FRAMES, RobotinoSerialBase
from robotapp.drivers.robotino.serial_config import RobotinoSerialConfig
from robotapp.drivers.robotino.serial_protocol import (
    FORBIDDEN_TAGS,
    TagId,
    encode_frame,
    set_motor_speed,
)
from tests.conftest import write_small_recording

ROOT = Path(__file__).resolve().parents[1]
SENT_BY_THE_DRIVER = {
    TagId.GET_HW_VERSION,
    TagId.GET_SW_VERSION,
    TagId.SET_MOTOR_SPEED,
    TagId.GET_ALL_MOTOR_READINGS,
    TagId.GET_BUMPER,
    TagId.SET_EMERGENCY_BUMPER,
}


def fast_config(port: str, **changes: object) -> RobotinoSerialConfig:
    """Short timeouts so faults show within a fraction of a second."""
    options: dict[str, object] = {
        "port": port,
        "reply_timeout_s": 0.05,
        "link_timeout_s": 0.15,
        "reconnect_max_s": 0.2,
    }
    options.update(changes)
    return RobotinoSerialConfig(**options)  # type: ignore[arg-type]


async def until(condition: Callable[[], bool], timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout} s: {what}")
        await asyncio.sleep(0.005)


async def drive(base: RobotinoSerialBase, v: tuple[float, float, float], seconds: float) -> float:
    """set_velocity at 10 Hz (as the governor) for ``seconds``; the real time it took."""
    start = time.monotonic()
    while time.monotonic() - start < seconds:
        await base.set_velocity(*v)
        await asyncio.sleep(0.1)
    return time.monotonic() - start


def check_board_record(board: FakeBoard) -> None:
    """What the driver sent: only its own tags, never a forbidden one, never a bad frame."""
    assert board.forbidden_received() == []
    ids = {r.tag.id for r in board.received}
    assert ids <= SENT_BY_THE_DRIVER, ids - SENT_BY_THE_DRIVER
    assert not (ids & FORBIDDEN_TAGS)
    assert not board.decoder.dropped, board.decoder.dropped


def ends_with_close_frames(board: FakeBoard) -> bool:
    """The board's last frames are close()'s: SET_MOTOR_SPEED 0 for motors 0-2, nothing else."""
    with board._lock:
        last = [tags for _, tags in board.frames[-CLOSE_FRAMES:]]
    zero = [set_motor_speed(i, 0) for i in range(3)]
    return len(last) == CLOSE_FRAMES and all(list(tags) == zero for tags in last)


@pytest.fixture
def board() -> Iterator[FakeBoard]:
    with FakeBoard() as fake:
        yield fake


@pytest.fixture
async def base(board: FakeBoard) -> AsyncIterator[RobotinoSerialBase]:
    driver = RobotinoSerialBase(fast_config(board.path), MonotonicClock())
    await driver.open()
    yield driver
    await driver.close()
    check_board_record(board)


# -- opening ------------------------------------------------------------------------------


async def test_open_handshakes_and_sets_the_emergency_bumper(
    board: FakeBoard, base: RobotinoSerialBase
) -> None:
    assert base.link_up
    assert base.status_text == f"link up on {board.path} (I/O board HW 3.0.0, SW 2.1.0)"
    assert (base.hw_version, base.sw_version) == ("3.0.0", "2.1.0")
    first = [r.tag.id for r in board.received[:3]]
    assert first == [TagId.GET_HW_VERSION, TagId.GET_SW_VERSION, TagId.SET_EMERGENCY_BUMPER]
    assert board.emergency_bumper
    await until(lambda: base.stats.replies >= 3, 1.0, "polls answered")
    state = await base.state()
    assert state.velocity.is_zero() and not state.bumper
    assert base.power is not None and base.power.voltage == pytest.approx(24.1)


async def test_the_emergency_bumper_is_not_set_when_configured_off(board: FakeBoard) -> None:
    driver = RobotinoSerialBase(fast_config(board.path, emergency_bumper=False), MonotonicClock())
    await driver.open()
    await driver.close()
    assert board.tags_received(TagId.SET_EMERGENCY_BUMPER) == []
    assert not board.emergency_bumper


async def test_no_answer_to_the_handshake_is_a_clear_error_naming_the_port(
    board: FakeBoard,
) -> None:
    board.silent = True
    driver = RobotinoSerialBase(fast_config(board.path), MonotonicClock())
    with pytest.raises(DriverError, match=r"no valid answer on .* to GET_HW_VERSION") as err:
        await driver.open()
    assert board.path in str(err.value) and "controld3" in str(err.value)
    assert len(board.tags_received(TagId.GET_HW_VERSION)) == 3  # three tries
    with pytest.raises(DriverError, match="not open"):
        await driver.state()


async def test_a_port_glob_is_resolved_and_a_missing_device_named_with_controld3(
    board: FakeBoard, tmp_path: Path
) -> None:
    (tmp_path / "usb-Other_Device-if00").touch()
    missing = RobotinoSerialBase(
        fast_config(str(tmp_path / "*REC_GmbH_Robotino_3*")), MonotonicClock()
    )
    with pytest.raises(DriverError, match="no serial device matches") as err:
        await missing.open()
    assert "usb-Other_Device-if00" in str(err.value) and "controld3" in str(err.value)

    link = tmp_path / "usb-REC_GmbH_Robotino_3-if00"
    link.symlink_to(board.path)
    driver = RobotinoSerialBase(
        fast_config(str(tmp_path / "*REC_GmbH_Robotino_3*")), MonotonicClock()
    )
    await driver.open()
    try:
        assert driver.port == str(link) and driver.link_up
    finally:
        await driver.close()

    with pytest.raises(DriverError, match="cannot open the Robotino I/O board's port"):
        await RobotinoSerialBase(fast_config(str(tmp_path / "nope")), MonotonicClock()).open()


def test_the_factory_builds_it_from_its_kind() -> None:
    assert BASES["robotino_serial"].config is RobotinoSerialConfig
    driver = make_base("robotino_serial", RobotinoSerialConfig(port="/dev/null"), MonotonicClock())
    assert isinstance(driver, RobotinoSerialBase)
    assert driver.status_text == "not open"
    with pytest.raises(ValueError, match=r"link_timeout_s = 0\.1 must be longer"):
        RobotinoSerialConfig(link_timeout_s=0.1)


# -- motion ---------------------------------------------------------------------------------


async def test_a_commanded_velocity_comes_back_as_odometry(
    board: FakeBoard, base: RobotinoSerialBase
) -> None:
    """0.2 m/s for 1 s -> about 0.2 m. Tolerance: the board applies a speed when the frame
    arrives and the driver integrates each reading over the previous poll, so each end of
    the motion is off by at most one poll (20 ms x 0.2 m/s = 4 mm); rpm are whole numbers
    (882 for 882.2: 0.03 %). Hence 0.2 m/s x (commanding time) within 1 cm."""
    start = (await base.state()).pose
    seconds = await drive(base, (0.2, 0.0, 0.0), 1.0)
    moving = await base.state()
    assert moving.velocity.vx == pytest.approx(0.2, abs=0.001)
    assert moving.velocity.vy == pytest.approx(0.0, abs=1e-9)
    expected = [round(m) for m in motor_speeds(0.2, 0.0, 0.0)]
    assert board.targets[:3] == expected == [-882, 0, 882]
    await base.stop()
    await until(lambda: board.speeds == [0.0] * 4, 0.5, "motors stopped")
    await until(lambda: base.stats.replies > 0 and board.replies > 60, 0.5, "a reply after stop")
    await asyncio.sleep(0.05)
    pose = (await base.state()).pose
    assert pose.x - start.x == pytest.approx(0.2 * seconds, abs=0.01)
    assert abs(pose.y - start.y) < 1e-9 and abs(pose.yaw - start.yaw) < 1e-9
    assert board.watchdog_trips == []


async def test_turning_and_sideways_motion_integrate_heading_first(
    board: FakeBoard, base: RobotinoSerialBase
) -> None:
    seconds = await drive(base, (0.0, 0.1, 1.0), 0.5)
    state = await base.state()
    assert state.velocity.omega == pytest.approx(1.0, abs=0.002)
    assert state.velocity.vy == pytest.approx(0.1, abs=0.001)
    await base.stop()
    await until(lambda: board.speeds == [0.0] * 4, 0.5, "motors stopped")
    await asyncio.sleep(0.05)
    pose = (await base.state()).pose
    assert pose.yaw == pytest.approx(seconds, abs=0.05)  # 1 rad/s; one poll at each end
    # sideways 0.1 m/s while turning: an arc of radius 0.1 m swept through `seconds` rad
    assert pose.x == pytest.approx(-0.1 * (1 - math.cos(seconds)), abs=0.006)
    assert pose.y == pytest.approx(0.1 * math.sin(seconds), abs=0.006)


async def test_it_polls_every_20_ms_and_the_board_watchdog_never_fires(
    board: FakeBoard, base: RobotinoSerialBase
) -> None:
    board.frames.clear()
    await drive(base, (0.1, 0.0, 0.3), 0.6)
    times = board.frame_times()
    gaps = [b - a for a, b in itertools.pairwise(times)]
    assert len(times) >= 25  # 0.6 s / 20 ms = 30
    assert statistics.median(gaps) == pytest.approx(0.02, abs=0.004)
    assert max(gaps) < 0.15  # far inside the board's 0.3 s watchdog
    assert board.watchdog_trips == []
    # every poll frame: speeds for motors 0-2 plus the two requests
    ids = [tag.id for tag in board.frames[-1][1]]
    assert ids == [9, 9, 9, TagId.GET_ALL_MOTOR_READINGS, TagId.GET_BUMPER]


def test_the_board_watchdog_is_real_when_frames_stop(board: FakeBoard) -> None:
    """The check above could not fail if the fake's watchdog did nothing: one frame with
    speeds, then nothing, and the board stops the motors itself after ~0.3 s."""
    with serial.Serial(board.path, 115200, timeout=0) as port:
        port.write(encode_frame([set_motor_speed(i, 500) for i in range(3)]))
        sent = time.monotonic()
        deadline = sent + 1.0
        while not board.watchdog_trips and time.monotonic() < deadline:
            time.sleep(0.005)
    assert board.watchdog_trips, "the watchdog did not fire"
    assert 0.3 <= board.watchdog_trips[0] - sent < 0.4
    assert board.targets == [0.0] * 4 and board.speeds == [0.0] * 4


async def test_measured_speeds_follow_the_board_not_the_command(board: FakeBoard) -> None:
    board.ramp_rpm_per_s = 2000.0  # 882 rpm reached after 0.44 s
    driver = RobotinoSerialBase(fast_config(board.path), MonotonicClock())
    await driver.open()
    try:
        await drive(driver, (0.2, 0.0, 0.0), 0.2)
        early = (await driver.state()).velocity.vx
        assert 0.02 < early < 0.15  # part way up the ramp
        await drive(driver, (0.2, 0.0, 0.0), 0.4)
        assert (await driver.state()).velocity.vx == pytest.approx(0.2, abs=0.002)
    finally:
        await driver.close()


async def test_the_hold_time_stops_the_motors_when_the_governor_is_silent(
    board: FakeBoard,
) -> None:
    driver = RobotinoSerialBase(fast_config(board.path, hold_s=0.15), MonotonicClock())
    await driver.open()
    try:
        await driver.set_velocity(0.2, 0.0, 0.0)
        sent = time.monotonic()
        await until(lambda: any(board.targets), 0.1, "motors running")
        await until(lambda: not any(board.targets), 0.5, "motors stopped by the hold time")
        assert 0.15 <= time.monotonic() - sent < 0.35  # hold_s, then the next poll or two
        assert driver.stats.hold_stops == 1
        assert driver.link_up  # a silent governor is not a link fault
        await driver.set_velocity(0.2, 0.0, 0.0)  # a new command moves again
        await until(lambda: any(board.targets), 0.1, "motors running again")
    finally:
        await driver.close()
    check_board_record(board)


async def test_bumper_contact_is_reported_and_zeros_are_sent(board: FakeBoard) -> None:
    # without the board's own emergency stop: the driver's zeros are what stops the motors
    driver = RobotinoSerialBase(fast_config(board.path, emergency_bumper=False), MonotonicClock())
    await driver.open()
    try:
        await driver.set_velocity(0.1, 0.0, 0.0)
        await until(lambda: any(board.targets), 0.1, "motors running")
        board.set_bumper(True)
        await until(lambda: not any(board.targets), 0.2, "zeros on bumper contact")
        await driver.set_velocity(0.1, 0.0, 0.0)
        assert (await driver.state()).bumper
        await asyncio.sleep(0.06)
        assert not any(board.targets)
    finally:
        await driver.close()


async def test_close_sends_zero_speeds_last(board: FakeBoard) -> None:
    driver = RobotinoSerialBase(fast_config(board.path), MonotonicClock())
    await driver.open()
    await driver.set_velocity(0.2, 0.0, 0.5)
    await until(lambda: any(board.targets), 0.1, "motors running")
    started = time.monotonic()
    await driver.close()  # no stop() first: close itself must zero the motors
    assert time.monotonic() - started < 0.3  # inside the app's budget for base.close
    await until(lambda: not any(board.targets), 0.1, "zero at the board")
    await until(lambda: ends_with_close_frames(board), 0.2, "zero-speed frames last")
    assert driver.status_text == "closed"
    with pytest.raises(DriverError, match="closed"):
        await driver.state()
    await driver.close()  # idempotent
    check_board_record(board)


# -- faults --------------------------------------------------------------------------------


async def test_garbage_bad_checksums_and_truncated_replies_do_not_break_it(
    board: FakeBoard, caplog: pytest.LogCaptureFixture
) -> None:
    board.unknown_tag = True  # every reply also carries a tag to skip
    board.inject("garbage", 6)
    board.inject("bad_checksum", 4)
    board.inject("truncated", 2)
    board.inject("garbage", 3)
    board.say("warning", "battery low")
    driver = RobotinoSerialBase(fast_config(board.path, link_timeout_s=0.5), MonotonicClock())
    with caplog.at_level(logging.INFO, logger="robotapp.drivers.robotino.serial"):
        await driver.open()
        try:
            start = time.monotonic()
            while time.monotonic() - start < 0.6:
                await driver.set_velocity(0.2, 0.0, 0.0)
                await driver.state()  # never raises: the link stays up throughout
                await asyncio.sleep(0.05)
            assert (await driver.state()).velocity.vx == pytest.approx(0.2, abs=0.001)
        finally:
            await driver.close()
    assert sum(board.faults_sent.values()) == 15
    dropped = driver.decoder.dropped
    assert dropped["bad_checksum"] == 4
    assert dropped["truncated"] >= 2
    assert dropped["garbage_bytes"] > 0
    assert driver.stats.link_downs == 0
    assert board.watchdog_trips == []
    assert "Robotino I/O board says: battery low" in caplog.text
    check_board_record(board)


async def test_silence_takes_the_link_down_then_it_recovers(
    board: FakeBoard, base: RobotinoSerialBase
) -> None:
    await drive(base, (0.1, 0.0, 0.0), 0.2)
    assert any(board.targets)
    board.silent = True
    went_silent = time.monotonic()
    await until(lambda: not base.link_up, 0.5, "link down")
    assert 0.15 <= time.monotonic() - went_silent < 0.45  # link_timeout_s + a reply timeout
    with pytest.raises(
        DriverError, match=re.escape(f"no valid reply from the I/O board on {board.path}")
    ):
        await base.state()
    with pytest.raises(DriverError, match="link down"):
        await base.set_velocity(0.1, 0.0, 0.0)
    assert base.status_text.startswith("link down: no valid reply")
    # the driver took the motors as stopped and keeps feeding the board zeros
    await until(lambda: not any(board.targets), 0.1, "zeros sent while the link is down")
    board.silent = False
    await until(lambda: base.link_up, 0.3, "link up again")
    state = await base.state()
    assert state.velocity.is_zero()
    assert base.status_text.endswith("after an outage")
    assert base.stats.link_downs == 1
    await asyncio.sleep(0.05)
    assert not any(board.targets)  # the old command is not revived
    await base.set_velocity(0.1, 0.0, 0.0)
    await until(lambda: any(board.targets), 0.1, "moving on a new command")
    assert board.watchdog_trips == []


async def test_a_lost_port_is_reopened_with_a_new_handshake(tmp_path: Path) -> None:
    link = tmp_path / "robotino-io"
    first = FakeBoard().start()
    link.symlink_to(first.path)
    driver = RobotinoSerialBase(fast_config(str(link)), MonotonicClock())
    await driver.open()
    second = FakeBoard(hw_version="3.0.1")
    try:
        await driver.set_velocity(0.1, 0.0, 0.0)
        first.unplug()
        await until(lambda: not driver.link_up, 0.5, "link down")
        with pytest.raises(DriverError, match=r"lost|cannot open"):
            await driver.state()
        await asyncio.sleep(0.3)  # reopen attempts fail meanwhile (nothing at the link)
        second.start()
        link.unlink()
        link.symlink_to(second.path)
        await until(lambda: driver.link_up, 1.0, "reopened")
        assert driver.stats.reconnects == 1
        assert "HW 3.0.1" in driver.status_text
        assert [r.tag.id for r in second.received[:2]] == [1, 3]  # handshake on the new port
        assert not any(second.targets)  # the command from before the loss is gone
        assert (await driver.state()).velocity.is_zero()
    finally:
        await driver.close()
        second.stop()
        first.stop()
    check_board_record(second)


# -- the whole app ------------------------------------------------------------------------


def test_robotapp_run_drives_the_fake_board(
    board: FakeBoard,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    caplog: pytest.LogCaptureFixture,
) -> None:
    """`robotapp run` (robotapp.cli.main, in-process) with the dry-run config and this base:
    the governor's commands reach the board as motor speeds, and the last speeds are zeros.
    """
    recording = write_small_recording(tmp_path / "rec", frames=12, fps=15.0)  # 0.8 s
    trace = tmp_path / "commands.jsonl"
    argv = [
        "run",
        "--config",
        str(ROOT / "config/dry-run.toml"),
        "--set",
        "base.kind=robotino_serial",
        "--set",
        f"base.port={board.path}",
        "--set",
        f"base.trace={trace}",
        "--set",
        f"camera.path={recording}",
        "--set",
        "guidance.kind=constant",  # request 0.1 m/s forward, so real speeds flow
    ]
    # the CLI's logging setup would replace pytest's log capture: keep pytest's
    monkeypatch.setattr(cli.common, "setup_logging", lambda level: None)
    with caplog.at_level(logging.INFO):
        assert cli.main(argv) == 0, caplog.text
    assert f"link up on {board.path}" in caplog.text
    assert "camera stream ended" in caplog.text
    commands = board.motor_commands()
    rpm_of_motor_2 = [rpm for _, motor, rpm in commands if motor == 2]
    assert max(rpm_of_motor_2) > 100  # moving forward: motor 2 turns positive
    deadline = time.monotonic() + 0.2  # the board's thread may still read the last bytes
    while not ends_with_close_frames(board) and time.monotonic() < deadline:
        time.sleep(0.005)
    assert ends_with_close_frames(board)  # zeros last
    assert not any(board.targets)
    assert board.watchdog_trips == []
    check_board_record(board)
    lines = [json.loads(line) for line in trace.read_text().splitlines()]
    assert max(line["vx"] for line in lines) > 0.0 and lines[-1]["vx"] == 0.0
    assert lines[-1]["source"] == "close" and all(line["ok"] for line in lines)
