"""A fake Robotino I/O board on a pseudo-terminal, for tests and dry runs.

``FakeBoard().start()`` opens a pty (os.openpty) and serves the protocol of
docs/robotino.md (section 3) on its master side in a thread; ``path`` is the
slave device the driver opens with pyserial. The board:

- answers one frame per received frame that asks for something (GET_* tags), with
  the answers plus POWER_SOURCE_READINGS and POWER_BUTTON (and, with
  ``unknown_tag``, a tag of id :data:`UNKNOWN_TAG` the driver must skip); a set-only
  frame gets no answer unless it held an error (then an ERROR tag);
- simulates motors 0-3: each speed follows its SET_MOTOR_SPEED target at once, or at
  ``ramp_rpm_per_s``; positions integrate the speed at :data:`TICKS_PER_REV` ticks per
  motor revolution; the bumper is settable (with SET_EMERGENCY_BUMPER on, contact stops
  the motors);
- its watchdog stops the motors when no valid frame came for ``watchdog_s`` (0.3 s)
  while a motor ran, and records it in ``watchdog_trips``;
- injects faults on request (:meth:`inject`): garbage before a reply, a truncated
  reply, a reply with a bad checksum; ``silent`` stops all replies; :meth:`unplug`
  closes the pty (the port is lost);
- records every tag it received (``received``) and every frame (``frames``).

``python -m robotapp.drivers.robotino.fake_board`` prints the pty path and serves until Ctrl-C.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import os
import random
import select
import struct
import sys
import threading
import time
import tty
from collections import Counter, deque
from dataclasses import dataclass

from robotapp.drivers.robotino.serial_protocol import (
    FORBIDDEN_TAGS,
    REQUESTS,
    START,
    FrameDecoder,
    MotorReadings,
    PowerReadings,
    ProtocolError,
    Tag,
    TagId,
    checksum,
    decode_flag,
    decode_set_motor_speed,
    encode_all_motor_readings,
    encode_body,
    encode_frame,
    encode_power_source_readings,
    encode_text,
    escape,
)

TICKS_PER_REV = 2000  # the fake's encoder resolution (the driver integrates speeds, not ticks)
UNKNOWN_TAG = 200  # an id the protocol does not define, sent with unknown_tag=True
FAULTS = ("garbage", "truncated", "bad_checksum")
_MESSAGE_TAGS = {"info": TagId.INFO, "warning": TagId.WARNING, "error": TagId.ERROR}


@dataclass(frozen=True)
class Received:
    """One tag the board received, with the monotonic time its frame arrived."""

    t: float
    tag: Tag


class FakeBoard:
    """The fake I/O board (module docstring). Thread-safe controls; records for tests."""

    def __init__(
        self,
        *,
        hw_version: str = "3.0.0",
        sw_version: str = "2.1.0",
        ramp_rpm_per_s: float | None = None,
        watchdog_s: float = 0.3,
        unknown_tag: bool = False,
        seed: int = 0,
    ) -> None:
        self.hw_version = hw_version
        self.sw_version = sw_version
        self.ramp_rpm_per_s = ramp_rpm_per_s
        self.watchdog_s = watchdog_s
        self.unknown_tag = unknown_tag
        self.silent = False
        self.bumper = False
        self.power_button = False
        self.emergency_bumper = False
        self.targets = [0.0, 0.0, 0.0, 0.0]  # rpm
        self.speeds = [0.0, 0.0, 0.0, 0.0]  # rpm
        self.positions = [0.0, 0.0, 0.0, 0.0]  # ticks
        self.received: list[Received] = []
        self.frames: list[tuple[float, tuple[Tag, ...]]] = []
        self.watchdog_trips: list[float] = []
        self.replies = 0
        self.faults_sent: Counter[str] = Counter()
        self.write_errors = 0
        self.decoder = FrameDecoder()
        self._rng = random.Random(seed)
        self._faults: deque[str] = deque()
        self._messages: deque[Tag] = deque()
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._master: int | None = None
        self._slave: int | None = None
        self._last_valid = time.monotonic()
        self._last_step = time.monotonic()
        self._counter = 0
        self.path = ""

    # -- lifecycle --------------------------------------------------------------
    def start(self) -> FakeBoard:
        """Open the pty and serve in a thread; ``path`` is then the device to open."""
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no line discipline: bytes pass unchanged
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self.path = os.ttyname(slave)
        self._last_valid = self._last_step = time.monotonic()
        self._stop.clear()
        self._thread = threading.Thread(target=self._serve, name="fake-io-board", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving and close the pty. Idempotent."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
            self._thread = None
        self._close_fds()

    def unplug(self) -> None:
        """Simulate the USB cable pulled: the pty is closed, the driver's port is lost."""
        self.stop()

    def __enter__(self) -> FakeBoard:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- controls ---------------------------------------------------------------
    def inject(self, fault: str, count: int = 1) -> None:
        """Spoil the next ``count`` replies: "garbage" (random bytes before it),
        "truncated" (only its first half is sent), "bad_checksum"."""
        if fault not in FAULTS:
            raise ValueError(f"unknown fault {fault!r}; known: {', '.join(FAULTS)}")
        with self._lock:
            self._faults.extend([fault] * count)

    def say(self, level: str, text: str) -> None:
        """Send an INFO, WARNING or ERROR text with the next reply."""
        with self._lock:
            self._messages.append(encode_text(_MESSAGE_TAGS[level], text[:60]))

    def set_bumper(self, contact: bool) -> None:
        with self._lock:
            self.bumper = contact

    # -- records ----------------------------------------------------------------
    def tags_received(self, tag_id: int) -> list[Received]:
        with self._lock:
            return [r for r in self.received if r.tag.id == tag_id]

    def motor_commands(self) -> list[tuple[float, int, int]]:
        """(t, motor, rpm) of every SET_MOTOR_SPEED received."""
        out = []
        for r in self.tags_received(TagId.SET_MOTOR_SPEED):
            with contextlib.suppress(ProtocolError):
                out.append((r.t, *decode_set_motor_speed(r.tag.payload)))
        return out

    def frame_times(self) -> list[float]:
        with self._lock:
            return [t for t, _ in self.frames]

    def forbidden_received(self) -> list[Received]:
        with self._lock:
            return [r for r in self.received if r.tag.id in FORBIDDEN_TAGS]

    # -- serving ----------------------------------------------------------------
    def _serve(self) -> None:
        assert self._master is not None
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._master], [], [], 0.005)
            except (OSError, ValueError):
                return
            now = time.monotonic()
            if ready:
                try:
                    data = os.read(self._master, 4096)
                except BlockingIOError:
                    data = b""
                except OSError as exc:  # EIO: no process holds the slave open
                    if exc.errno != errno.EIO:
                        return
                    data = b""
                    time.sleep(0.002)
                for frame in self.decoder.feed(data):
                    self._on_frame(now, frame.tags)
            with self._lock:
                self._step(now)

    def _step(self, now: float) -> None:
        """Motors follow their targets; positions integrate; the watchdog watches."""
        dt = max(0.0, now - self._last_step)
        self._last_step = now
        running = any(self.targets) or any(self.speeds)
        if running and now - self._last_valid > self.watchdog_s:
            self.targets = [0.0] * 4
            self.watchdog_trips.append(now)
        if self.emergency_bumper and self.bumper:
            self.targets = [0.0] * 4
        for i in range(4):
            if self.ramp_rpm_per_s is None:
                self.speeds[i] = self.targets[i]
            else:
                step = self.ramp_rpm_per_s * dt
                delta = self.targets[i] - self.speeds[i]
                self.speeds[i] += max(-step, min(step, delta))
            self.positions[i] += self.speeds[i] / 60.0 * TICKS_PER_REV * dt

    def _on_frame(self, now: float, tags: tuple[Tag, ...]) -> None:
        with self._lock:
            self._step(now)
            self._last_valid = now
            self.frames.append((now, tags))
            self.received.extend(Received(now, tag) for tag in tags)
            answers: list[Tag] = []
            asked = False
            for tag in tags:
                if tag.id in REQUESTS:
                    asked = True
                    answers.extend(self._answer(tag.id))
                else:
                    self._apply(tag)
            self._step(now)  # a new target takes effect at once (without a ramp)
            if not asked and not self._messages:
                return
            if self.silent:
                return
            reply = self._reply_frame(answers)
            fault = self._faults.popleft() if self._faults else None
        self._write(self._spoil(reply, fault) if fault else reply)
        with self._lock:
            self.replies += 1
            if fault:
                self.faults_sent[fault] += 1

    def _apply(self, tag: Tag) -> None:
        try:
            if tag.id == TagId.SET_MOTOR_SPEED:
                motor, rpm = decode_set_motor_speed(tag.payload)
                if motor > 3:
                    raise ProtocolError(f"SET_MOTOR_SPEED motor {motor} is not 0-3")
                stopped = self.emergency_bumper and self.bumper
                self.targets[motor] = 0.0 if stopped else float(rpm)
            elif tag.id == TagId.SET_EMERGENCY_BUMPER:
                self.emergency_bumper = decode_flag(tag.id, tag.payload)
            elif tag.id in FORBIDDEN_TAGS:
                self._messages.append(encode_text(TagId.ERROR, f"fake board: tag {tag.id}"))
        except ProtocolError as exc:
            self._messages.append(encode_text(TagId.ERROR, str(exc)[:60]))

    def _answer(self, tag_id: int) -> list[Tag]:
        if tag_id == TagId.GET_HW_VERSION:
            return [encode_text(TagId.HW_VERSION, self.hw_version)]
        if tag_id == TagId.GET_SW_VERSION:
            return [encode_text(TagId.SW_VERSION, self.sw_version)]
        if tag_id == TagId.GET_BUMPER:
            return [Tag(TagId.BUMPER, bytes((int(self.bumper),)))]
        if tag_id == TagId.GET_ALL_MOTOR_READINGS:
            s = [max(-32768, min(32767, round(v))) for v in self.speeds]
            p = [_i32(v) for v in self.positions]
            a = [0.1 + 0.0004 * abs(v) for v in self.speeds]  # a plausible current, A
            readings = MotorReadings(
                (s[0], s[1], s[2], s[3]), (p[0], p[1], p[2], p[3]), (a[0], a[1], a[2], a[3])
            )
            return [encode_all_motor_readings(readings)]
        if tag_id == TagId.GET_DISTANCE_SENSOR_READINGS:
            return [Tag(TagId.DISTANCE_SENSOR_READINGS, struct.pack("<9f", *([0.3] * 9)))]
        return []

    def _reply_frame(self, answers: list[Tag]) -> bytes:
        self._counter = (self._counter + 1) & 0xFFFFFFFF
        power = PowerReadings(24.1, 1.2, False, 0, 1, False, self._counter)
        tags = []
        if self.unknown_tag:
            tags.append(Tag(UNKNOWN_TAG, bytes((0xAA, 0x55, 7))))
        tags += answers
        tags += [
            encode_power_source_readings(power),
            Tag(TagId.POWER_BUTTON, bytes((int(self.power_button),))),
        ]
        while self._messages:
            tags.append(self._messages.popleft())
        while len(encode_body(tags)) >= 128:  # too many messages: drop the last ones
            tags.pop()
        return encode_frame(tags)

    def _spoil(self, frame: bytes, fault: str) -> bytes:
        if fault == "garbage":
            return bytes(self._rng.randrange(256) for _ in range(self._rng.randint(1, 24))) + frame
        if fault == "truncated":
            return frame[: max(2, len(frame) // 2)]
        # bad checksum: the same body with its checksum off by one
        body = _unescaped_body(frame)
        head = struct.pack("<H", len(body)) + body
        return bytes((START,)) + escape(head + struct.pack("<H", (checksum(head) + 1) & 0xFFFF))

    def _write(self, data: bytes) -> None:
        if self._master is None:
            return
        try:
            os.write(self._master, data)
        except OSError:  # the driver is not reading (buffer full) or the pty closed
            self.write_errors += 1

    def _close_fds(self) -> None:
        for fd in (self._master, self._slave):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = None


def _i32(ticks: float) -> int:
    """A position counter as the board's i32 (wraps around)."""
    return (int(ticks) + 2**31) % 2**32 - 2**31


def _unescaped_body(frame: bytes) -> bytes:
    decoder = FrameDecoder()
    (decoded,) = decoder.feed(frame)
    return decoded.body


def main(argv: list[str] | None = None) -> int:
    """Serve a fake board until Ctrl-C, printing its pty path and a status line a second."""
    parser = argparse.ArgumentParser(
        prog="python -m robotapp.drivers.robotino.fake_board",
        description="A fake Robotino I/O board on a pseudo-terminal, for trying the "
        "robotino_serial base without a robot.",
    )
    parser.add_argument(
        "--ramp",
        type=float,
        default=None,
        metavar="RPM_PER_S",
        help="motors reach their commanded speed at this rate (default: at once)",
    )
    parser.add_argument("--unknown-tag", action="store_true", help="send a tag to be skipped")
    args = parser.parse_args(argv)
    board = FakeBoard(ramp_rpm_per_s=args.ramp, unknown_tag=args.unknown_tag).start()
    print(board.path, flush=True)
    print(
        f"fake I/O board on {board.path}; try:\n  robotapp run --config config/dry-run.toml "
        f"--set base.kind=robotino_serial --set base.port={board.path}",
        file=sys.stderr,
        flush=True,
    )
    try:
        while True:
            time.sleep(1.0)
            with board._lock:
                rpm = ", ".join(f"{s:.0f}" for s in board.speeds[:3])
                line = (
                    f"frames {len(board.frames)}, replies {board.replies}, motors [{rpm}] rpm, "
                    f"watchdog trips {len(board.watchdog_trips)}"
                )
            print(line, file=sys.stderr, flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        board.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
