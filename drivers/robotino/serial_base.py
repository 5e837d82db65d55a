"""RobotinoSerialBase: the Robotino 3/4 (or 2) driven through its I/O board's serial port.

All serial I/O runs in one thread of its own (never on the event loop). At
:meth:`~RobotinoSerialBase.open` the port (a path or a glob) is opened and the board
must answer GET_HW_VERSION + GET_SW_VERSION (else DriverError naming the port); then
SET_EMERGENCY_BUMPER when configured. Then, every ``poll_period_s``, the thread sends
one frame: SET_MOTOR_SPEED for motors 0-2 (the latest commanded velocity through the
kinematics, see :mod:`robotapp.drivers.robotino.kinematics`; zero once ``hold_s`` passed without
a new set_velocity, and on bumper contact) plus GET_ALL_MOTOR_READINGS and GET_BUMPER,
and reads one reply for at most ``reply_timeout_s``. Odometry integrates the measured
motor speeds; the board's INFO / WARNING / ERROR texts are logged.

Faults: no valid reply for ``link_timeout_s``, or a lost port, takes the link down:
the motors count as stopped (measured velocity zero, the command forgotten) and
``state()`` and ``set_velocity()`` raise :class:`~robotapp.drivers.errors.DriverError`, which
makes the motion governor stop and back off. A lost port is reopened (with a new
handshake) with backoff up to ``reconnect_max_s``; the link is up again at the first
valid reply. ``close()`` ramps down and sends zero speeds (a few frames), then the thread ends.
``status_text`` says the link state in one line.

Stopping: the board, left alone, stops at its own limit (about 2.4 m/s^2). A normal stop,
``set_velocity(0, 0, 0)`` while moving, is ramped instead: each frame the speed sent
v_k = (vx, vy, omega) is brought towards zero by |d(vx, vy)| <= ``stop_decel_mps2`` T
(direction kept) and |d omega| <= ``stop_alpha_radps2`` T (T = ``poll_period_s``), so from
0.5 m/s at 1 m/s^2 it takes 0.5 s and 0.125 m. ``close()`` ramps the same way, but for at
most :data:`CLOSE_RAMP_MAX_S` (steeper when faster: close keeps to the app's bound).
Safety stops are immediate: ``stop()`` (the governor's, after a driver error), bumper
contact, ``hold_s`` expired, the link down.

``trace`` (:mod:`robotapp.drivers.velocity_trace`) receives one line per ``set_velocity`` and
``stop`` (``ok`` false for a command refused: link down or not finite) and the zero of
``close()`` (source "close"); the I/O thread writes them after each frame, never the
event loop.
"""

from __future__ import annotations

import asyncio
import contextlib
import glob
import logging
import math
import os
import select
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import serial

from robotapp.common.limited_log import LimitedLogger
from robotapp.common.types import ZERO_VELOCITY, BaseState, Velocity
from robotapp.drivers.base import MobileBase
from robotapp.drivers.clock import Clock
from robotapp.drivers.errors import DriverError
from robotapp.drivers.robotino.kinematics import GEOMETRIES, Odometry, body_velocity, motor_speeds
from robotapp.drivers.robotino.serial_config import RobotinoSerialConfig
from robotapp.drivers.robotino.serial_protocol import (
    FrameDecoder,
    PowerReadings,
    Reply,
    TagId,
    encode_frame,
    parse_reply,
    request,
    set_emergency_bumper,
    set_motor_speed,
)
from robotapp.drivers.velocity_trace import VelocityTrace

log = logging.getLogger("robotapp.drivers.robotino.serial")

HANDSHAKE_TRIES = 3
CLOSE_FRAMES = 3  # zero-speed frames sent at close
#: close() ramps down for at most this long (the app gives base.close 0.3 s).
CLOSE_RAMP_MAX_S = 0.12
FIRST_BACKOFF_S = 0.1
_LOG_LEVELS = {"info": logging.INFO, "warning": logging.WARNING, "error": logging.ERROR}
CONTROLD3_HINT = (
    "the robot's drive daemon controld3 must be stopped (it owns the port), e.g. "
    "`sudo systemctl stop controld3`"
)


def resolve_port(pattern: str) -> str:
    """The device named by ``pattern``: the path itself, or the first match of a glob.

    Raises DriverError naming the pattern, the devices that are there, and controld3."""
    if not any(c in pattern for c in "*?["):
        return pattern
    matches = sorted(glob.glob(pattern))
    if matches:
        if len(matches) > 1:
            log.warning("port %s matches %s; using %s", pattern, ", ".join(matches), matches[0])
        return matches[0]
    folder = os.path.dirname(pattern) or "."
    try:
        present = ", ".join(sorted(os.listdir(folder))) or "nothing"
    except OSError:
        present = "nothing (the folder does not exist: no USB serial device is connected)"
    raise DriverError(
        f"no serial device matches base.port = {pattern!r}; {folder} holds: {present}. "
        f"Is the Robotino I/O board's USB cable connected? Also, {CONTROLD3_HINT}."
    )


@dataclass
class SerialStats:
    """Counters of the serial link (read from any thread; written by the I/O thread)."""

    polls: int = 0
    replies: int = 0
    missed: int = 0
    link_downs: int = 0
    reconnects: int = 0
    hold_stops: int = 0
    board_messages: int = 0
    bad_payloads: int = 0


class RobotinoSerialBase(MobileBase):
    """The Robotino base over the I/O board's serial protocol (module docstring)."""

    def __init__(self, config: RobotinoSerialConfig, clock: Clock) -> None:
        self.config = config
        self.clock = clock
        self.geometry = GEOMETRIES[config.robot_model]
        self.stats = SerialStats()
        self.port = ""  # the resolved device, once opened
        self.hw_version = ""
        self.sw_version = ""
        self.power: PowerReadings | None = None
        self.sent_rpm: tuple[int, int, int] = (0, 0, 0)  # the last speeds sent
        self.decoder = FrameDecoder()
        self._lock = threading.Lock()
        self._command = ZERO_VELOCITY
        self._command_time = -math.inf
        self._immediate = False  # the zero in force is a safety stop: not ramped
        self.sent_velocity = ZERO_VELOCITY  # what the last frame's speeds stand for
        self._holding = False
        self._odometry = Odometry()
        self._velocity = ZERO_VELOCITY
        self._bumper = False
        self._stamp = 0.0
        self._last_reply = -math.inf  # clock time of the last valid frame from the board
        self._link_up = False
        self._status = "not open"
        self._serial: serial.Serial | None = None
        self._thread: threading.Thread | None = None
        self._closing = threading.Event()
        self._wake_r, self._wake_w = -1, -1
        self._trace: VelocityTrace | None = None
        # (t, command, source, ok) for the I/O thread to write
        self._trace_queue: deque[tuple[float, Velocity, str, bool]] = deque(maxlen=10_000)
        self._bad_payload_log = LimitedLogger(log)

    # -- the MobileBase interface (event loop; never blocks) ------------------------
    async def open(self) -> None:
        """Open the port, handshake (DriverError naming the port on failure), start the
        I/O thread. A second call does nothing."""
        if self._thread is not None:
            return
        self._closing.clear()
        try:
            await asyncio.to_thread(self._open_blocking)
        except BaseException:
            self._release()
            raise
        self._thread = threading.Thread(target=self._run, name="robotino-serial", daemon=True)
        self._thread.start()

    async def set_velocity(self, vx: float, vy: float, omega: float) -> None:
        """Keep (vx, vy, omega) for the I/O thread's next frames (for ``hold_s`` at most).

        Raises DriverError when the base is not open, the link is down (the command is
        then dropped: zero is kept), or the command is not finite."""
        command = Velocity(float(vx), float(vy), float(omega))
        now = self.clock.now()
        with self._lock:
            self._check_thread()
            if not command.is_finite():
                self._trace_queue.append((now, command, "command", False))
                self._command, self._command_time = ZERO_VELOCITY, now
                raise DriverError(f"robotino_serial base: non-finite command {command}")
            if not self._link_up:
                self._trace_queue.append((now, command, "command", False))
                self._command, self._command_time = ZERO_VELOCITY, now
                raise DriverError(f"robotino_serial base on {self._where()}: {self._status}")
            self._trace_queue.append((now, command, "command", True))
            self._command, self._command_time = command, now
            self._immediate = False  # a zero here is a normal stop: ramped

    async def stop(self) -> None:
        """Zero speeds from the next frame on, at once (a safety stop: no ramp). Never
        raises: with the link down the board's own watchdog has stopped the motors."""
        self._zero("command", immediate=True)

    def _zero(self, source: str, immediate: bool = False) -> None:
        """Command zero now (ramped unless ``immediate``); traced with ``source`` while the
        I/O thread runs."""
        now = self.clock.now()
        with self._lock:
            self._command, self._command_time = ZERO_VELOCITY, now
            self._immediate = immediate
            if self._thread is not None:
                self._trace_queue.append((now, ZERO_VELOCITY, source, True))

    async def state(self) -> BaseState:
        """Odometry, measured velocity and bumper of the last reply, stamped at its arrival.
        Raises DriverError when the base is not open or the link is down."""
        with self._lock:
            self._check_thread()
            if not self._link_up:
                raise DriverError(f"robotino_serial base on {self._where()}: {self._status}")
            return BaseState(
                stamp=self._stamp,
                pose=self._odometry.pose,
                velocity=self._velocity,
                bumper=self._bumper,
            )

    async def close(self) -> None:
        """Zero speeds (a few frames), then the I/O thread ends and the port closes.
        Idempotent."""
        self._zero("close")
        thread = self._thread
        if thread is None:
            return
        self._closing.set()
        self._wake()
        await asyncio.to_thread(thread.join, 2.0)
        with self._lock:
            self._thread = None
            self._status = "closed"
            self._link_up = False

    # -- link state -------------------------------------------------------------------
    @property
    def link_up(self) -> bool:
        return self._link_up

    @property
    def status_text(self) -> str:
        """One line: "link up on PORT (I/O board HW x, SW y)", "link down: why
        (reconnecting)", "not open" or "closed"."""
        with self._lock:
            return self._status

    def _check_thread(self) -> None:
        if self._thread is None:
            raise DriverError(f"robotino_serial base: {self._status}")
        if not self._thread.is_alive() and not self._closing.is_set():
            self._link_up = False
            raise DriverError(f"robotino_serial base on {self._where()}: the I/O thread ended")

    def _where(self) -> str:
        return self.port or self.config.port

    # -- the I/O thread -----------------------------------------------------------------
    def _open_blocking(self) -> None:
        if self.config.trace and self._trace is None:
            self._trace = VelocityTrace(self.config.trace)
        if self._wake_r < 0:
            self._wake_r, self._wake_w = os.pipe()
            os.set_blocking(self._wake_r, False)
            os.set_blocking(self._wake_w, False)
        self._connect()

    def _wake(self) -> None:
        with contextlib.suppress(OSError):
            os.write(self._wake_w, b"x")

    def _connect(self) -> None:
        """Open the port, handshake, set the emergency bumper; the link is then up."""
        port = resolve_port(self.config.port)
        self.port = port
        try:
            ser = serial.Serial(
                port,
                self.config.baud,
                bytesize=serial.EIGHTBITS,
                parity=serial.PARITY_NONE,
                stopbits=serial.STOPBITS_ONE,
                timeout=0,  # reads never block: the thread waits in select()
                write_timeout=self.config.reply_timeout_s,
                exclusive=True,
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            hint = (
                "the service user must be in the dialout group (config/udev/90-robotapp.rules)"
                if "ermission" in str(exc)
                else CONTROLD3_HINT
            )
            raise DriverError(
                f"cannot open the Robotino I/O board's port {port}: {exc}; {hint}"
            ) from exc
        try:
            ser.reset_input_buffer()
            self.decoder = FrameDecoder()
            versions = self._handshake(ser)
            if versions is None:
                drops = dict(self.decoder.dropped) or "nothing"
                raise DriverError(
                    f"no valid answer on {port} to GET_HW_VERSION + GET_SW_VERSION "
                    f"({HANDSHAKE_TRIES} tries, {self.config.reply_timeout_s} s each; "
                    f"dropped: {drops}): is it the Robotino I/O board (115200 8N1), and is "
                    "controld3 stopped?"
                )
            if self.config.emergency_bumper:
                ser.write(encode_frame([set_emergency_bumper(True)]))
        except (serial.SerialException, OSError) as exc:
            ser.close()
            raise DriverError(
                f"Robotino I/O board on {port} lost during the handshake: {exc}"
            ) from exc
        except DriverError:
            ser.close()
            raise
        self.hw_version, self.sw_version = versions
        now = self.clock.now()
        with self._lock:
            self._serial = ser
            self._link_up = True
            self._last_reply = self._stamp = now
            self._velocity = ZERO_VELOCITY
            self._odometry.restart()
            self._status = f"link up on {port} (I/O board HW {versions[0]}, SW {versions[1]})"
        log.info("robotino_serial: %s", self._status)

    def _handshake(self, ser: serial.Serial) -> tuple[str, str] | None:
        frame = encode_frame([request(TagId.GET_HW_VERSION), request(TagId.GET_SW_VERSION)])
        for _ in range(HANDSHAKE_TRIES):
            if self._closing.is_set():
                return None
            ser.write(frame)
            deadline = time.monotonic() + self.config.reply_timeout_s
            reply = self._read_reply(
                ser, deadline, lambda r: r.hw_version is not None and r.sw_version is not None
            )
            if reply is not None:
                assert reply.hw_version is not None and reply.sw_version is not None
                return reply.hw_version, reply.sw_version
        return None

    def _read_reply(
        self, ser: serial.Serial, deadline: float, wanted: Callable[[Reply], bool]
    ) -> Reply | None:
        """Read until a frame ``wanted`` accepts arrives (returned), a complete frame was
        rejected (the board's one answer is spoilt: None), the deadline passes or close
        wakes the thread (None). Every valid frame read on the way is handled."""
        fd = ser.fileno()
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            ready, _, _ = select.select([fd, self._wake_r], [], [], remaining)
            if self._wake_r in ready:
                with contextlib.suppress(OSError):
                    os.read(self._wake_r, 64)
                if self._closing.is_set():
                    return None
            if fd not in ready:
                continue
            data = ser.read(max(1, ser.in_waiting))
            rejected = self.decoder.rejected
            found: Reply | None = None
            for frame in self.decoder.feed(data):
                reply = parse_reply(frame)
                self._handle(reply)
                if found is None and wanted(reply):
                    found = reply
            if found is not None:
                return found
            if self.decoder.rejected > rejected and not self.decoder.pending:
                return None

    def _handle(self, reply: Reply) -> None:
        """Take in one valid frame from the board."""
        now = self.clock.now()
        for level, text in reply.messages:
            self.stats.board_messages += 1
            log.log(_LOG_LEVELS[level], "Robotino I/O board says: %s", text)
        for problem in reply.problems:
            self.stats.bad_payloads += 1
            self._bad_payload_log.warning("robotino_serial: tag skipped: %s", problem)
        if reply.power is not None:
            self.power = reply.power
        with self._lock:
            self._last_reply = now
            if reply.motors is not None:
                m0, m1, m2, _ = reply.motors.speeds_rpm
                self._velocity = body_velocity(m0, m1, m2, self.geometry)
                self._odometry.update(now, self._velocity)
                self._stamp = now
            if reply.bumper is not None:
                self._bumper = reply.bumper

    def _run(self) -> None:
        backoff = FIRST_BACKOFF_S
        reopen_failures = LimitedLogger(log, first=3, every=20)  # reset at each reopening
        next_poll = time.monotonic()
        while not self._closing.is_set():
            if self._serial is None:
                try:
                    self._connect()
                except Exception as exc:  # DriverError, or a bug: reported, retried
                    if not isinstance(exc, DriverError):
                        log.exception("robotino_serial: reopening failed unexpectedly")
                    self._link_down(f"{exc} (reconnecting, next try in {backoff:.1f} s)")
                    reopen_failures.error(
                        "robotino_serial: reopen failed (%d): %s", reopen_failures.count + 1, exc
                    )
                    self._write_trace()
                    self._sleep(backoff)
                    backoff = min(2 * backoff, self.config.reconnect_max_s)
                    continue
                self.stats.reconnects += 1
                reopen_failures.count, backoff = 0, FIRST_BACKOFF_S
                next_poll = time.monotonic()
            try:
                self._poll()
            except (serial.SerialException, OSError) as exc:
                self._lost(exc)
                continue
            except Exception as exc:  # a bug: the link counts as lost, never a silent thread
                log.exception("robotino_serial: poll failed unexpectedly")
                self._lost(exc)
                self._sleep(backoff)
                continue
            self._write_trace()
            next_poll += self.config.poll_period_s
            now = time.monotonic()
            if next_poll <= now:
                next_poll = now  # behind (a reply timed out): the next frame goes out at once
            else:
                self._sleep(next_poll - now)
        self._finish()

    def _poll(self) -> None:
        """One frame out (speeds + requests), one reply in."""
        ser = self._serial
        assert ser is not None
        now = self.clock.now()
        with self._lock:
            command, since = self._command, now - self._command_time
            hold_expired = since > self.config.hold_s and not command.is_zero()
            if hold_expired and not self._holding:
                self.stats.hold_stops += 1
                log.warning(
                    "robotino_serial: no set_velocity for %.2f s (hold_s %.2f): motors stopped",
                    since,
                    self.config.hold_s,
                )
            self._holding = hold_expired
            if hold_expired or self._bumper or self._immediate:
                command = ZERO_VELOCITY  # a safety stop: at once
            elif command.is_zero():  # a normal stop: ramped
                command = self._ramp_down(self.sent_velocity, self.config.poll_period_s)
        self.sent_velocity = command
        rpm = tuple(round(m) for m in motor_speeds(*_xyw(command), self.geometry))
        frame = encode_frame(
            [
                *(set_motor_speed(i, rpm[i]) for i in range(3)),
                request(TagId.GET_ALL_MOTOR_READINGS),
                request(TagId.GET_BUMPER),
            ]
        )
        ser.write(frame)
        self.sent_rpm = (rpm[0], rpm[1], rpm[2])
        self.stats.polls += 1
        deadline = time.monotonic() + self.config.reply_timeout_s
        reply = self._read_reply(ser, deadline, lambda r: r.motors is not None)
        now = self.clock.now()
        if reply is not None:
            self.stats.replies += 1
            with self._lock:
                if not self._link_up:
                    self._link_up = True
                    self._odometry.restart()
                    self._status = (
                        f"link up on {self.port} (I/O board HW {self.hw_version}, "
                        f"SW {self.sw_version}), after an outage"
                    )
                    log.warning("robotino_serial: %s", self._status)
            return
        self.stats.missed += 1
        with self._lock:
            silent_for = now - self._last_reply
            down = self._link_up and silent_for > self.config.link_timeout_s
        if down:
            self._link_down(
                f"no valid reply from the I/O board on {self.port} for {silent_for:.2f} s "
                f"(dropped so far: {dict(self.decoder.dropped) or 'nothing'})"
            )

    def _ramp_down(self, v: Velocity, dt: float, scale: float = 1.0) -> Velocity:
        """v one step ``dt`` closer to zero: |(vx, vy)| less by stop_decel_mps2 dt (direction
        kept), |omega| by stop_alpha_radps2 dt; both ``scale`` times steeper."""
        speed = math.hypot(v.vx, v.vy)
        left = max(0.0, speed - scale * self.config.stop_decel_mps2 * dt)
        k = left / speed if speed > 0 else 0.0
        turn = max(0.0, abs(v.omega) - scale * self.config.stop_alpha_radps2 * dt)
        return Velocity(v.vx * k, v.vy * k, math.copysign(turn, v.omega))

    def _link_down(self, why: str) -> None:
        """The motors count as stopped; the command is forgotten; odometry restarts."""
        with self._lock:
            was_up = self._link_up
            self._link_up = False
            self._velocity = ZERO_VELOCITY
            self._command = ZERO_VELOCITY
            self.sent_velocity = ZERO_VELOCITY  # the board's watchdog stops the motors
            self._odometry.restart()
            self._status = f"link down: {why}"
        if was_up:
            self.stats.link_downs += 1
            log.error("robotino_serial: %s", self._status)

    def _lost(self, exc: BaseException) -> None:
        self._link_down(f"port {self.port} lost ({exc}); reopening")
        ser, self._serial = self._serial, None
        if ser is not None:
            with contextlib.suppress(Exception):
                ser.close()

    def _sleep(self, seconds: float) -> None:
        """Wait ``seconds`` unless close wakes the thread first."""
        if seconds > 0:
            with contextlib.suppress(OSError, ValueError):
                ready, _, _ = select.select([self._wake_r], [], [], seconds)
                if ready:
                    os.read(self._wake_r, 64)

    def _finish(self) -> None:
        """Close: zero speeds for a few frames (set-only: no answer), then the port."""
        ser, self._serial = self._serial, None
        if ser is not None:
            zero = encode_frame([set_motor_speed(i, 0) for i in range(3)])
            try:
                self._ramp_at_close(ser)
                for i in range(CLOSE_FRAMES):
                    ser.write(zero)
                    if i < CLOSE_FRAMES - 1:
                        time.sleep(self.config.poll_period_s)
                ser.flush()
                self.sent_rpm = (0, 0, 0)
            except (serial.SerialException, OSError) as exc:
                log.error("robotino_serial: could not send zero speeds at close: %s", exc)
            with contextlib.suppress(Exception):
                ser.close()
        self._write_trace()
        self._release()
        log.info("robotino_serial: closed %s", self.port)

    def _ramp_at_close(self, ser: serial.Serial) -> None:
        """From the speed sent last down to zero (set-only frames, one per poll period),
        at the configured deceleration or steeper, for at most CLOSE_RAMP_MAX_S."""
        period, v = self.config.poll_period_s, self.sent_velocity
        if self._immediate or self._bumper or self._holding:
            v = ZERO_VELOCITY
        cfg = self.config
        needed = max(
            math.hypot(v.vx, v.vy) / cfg.stop_decel_mps2, abs(v.omega) / cfg.stop_alpha_radps2
        )
        scale = max(1.0, needed / CLOSE_RAMP_MAX_S)
        while not v.is_zero():
            v = self._ramp_down(v, period, scale)
            rpm = [round(m) for m in motor_speeds(*_xyw(v), self.geometry)]
            if not any(rpm):
                break
            ser.write(encode_frame([set_motor_speed(i, rpm[i]) for i in range(3)]))
            self.sent_velocity = v
            time.sleep(period)
        self.sent_velocity = ZERO_VELOCITY

    def _release(self) -> None:
        """Close the trace file and the wake pipe."""
        if self._trace is not None:
            self._trace.close()
            self._trace = None
        for fd in (self._wake_r, self._wake_w):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._wake_r = self._wake_w = -1

    def _write_trace(self) -> None:
        """(I/O thread) Write the queued commands to the trace, or drop them without one."""
        if self._trace is None:
            self._trace_queue.clear()
            return
        while self._trace_queue:
            self._trace.write(*self._trace_queue.popleft())


def _xyw(v: Velocity) -> tuple[float, float, float]:
    return v.vx, v.vy, v.omega
