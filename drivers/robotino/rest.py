"""RobotinoRestBase: a Festo Robotino 3/4 driven over its REST API (robot software V4+).

Endpoints (docs/robotino.md, section 1): ``POST /data/omnidrive?sid=SID`` with
``[vx, vy, omega]`` (m/s, m/s, rad/s, body frame); ``GET /data/odometry`` ->
``[x, y, rot, vx, vy, omega, seq]`` (the pose in the odometry frame, rot -> yaw; the
velocity is taken as the measured body velocity); ``GET /data/bumper`` ->
``{"value": bool}``.

Threads: one worker thread owns the HTTP connection (:class:`HttpChannel`: one
keep-alive HTTP/1.1 connection, TCP_NODELAY, each request sent in one write) and makes
one request at a time, by priority: (1) a command: the governor's newest at once, else a
resend of the last one when none went out for ``command_period_s``, except that a
non-zero command is replaced by zero at exactly ``hold_s`` after the governor's last
:meth:`set_velocity`; (2) the odometry and (3) the bumper, each every
``state_period_s``. The asyncio side only hands over commands and reads the newest
readings under a lock held for bookkeeping, never during I/O: no coroutine here blocks.

Every request has a total deadline: ``connect_timeout_s`` for a new connection, then
``read_timeout_s`` from sending the request to the last byte of its answer (a server that
trickles its answer byte by byte cannot stretch it). On Linux every read first re-arms
TCP_QUICKACK, so a server that sends its headers and its body as separate segments with
Nagle's algorithm on is not stalled for a delayed ACK (40 ms per answer).

Link failures (a refused, timed-out or lost connection, an HTTP status other than 2xx,
a malformed answer: odometry or bumper not as documented, an answer to the command that
is neither empty nor JSON, an answer that is longer or shorter than its Content-Length,
not HTTP) close the connection; the motors are then considered stopped (the robot stops
itself 200 ms after the last command), the command in force becomes zero, and the worker
reconnects at once, then after ``retry_initial_s``, doubling up to ``retry_max_s``. A
reconnection posts zero (so a server that still takes commands gets zero at once) and
reads odometry and bumper; then the link is ok again. While the link is down:

- :meth:`state` raises :class:`~robotapp.drivers.errors.DriverError`, so the motion governor
  stops, backs off and reports ``driver_error`` (the guidance's fault state) until the
  link is back and it has sent zeros for its ``recover_s``;
- :meth:`set_velocity` with a non-zero command raises DriverError; zero (and
  :meth:`stop`) is always accepted and never raises.

Readings are passed on as the robot sent them: :class:`BaseState` ``stamp`` is the clock
time the odometry answer arrived (not a time the robot reported), so a robot whose
odometry froze (the same reading, answered in time) shows fresh stamps with an
unchanged pose, while a dead link shows no new stamps and :meth:`state` raises.

:meth:`close` ends the request in flight at once (:meth:`HttpChannel.interrupt`), then the
worker posts zero over a new connection, up to ``close_tries`` times, all within
``close_timeout_s``; when that runs out it gives up (logged) and the robot's own 200 ms
stop holds. Nothing here can keep the shutdown waiting longer.

:attr:`status_text` is "ok" or "reconnecting: <reason>" (for the app's STATUS= line);
each change of the link's state is logged once. ``trace`` receives one line per posted
command (:mod:`robotapp.drivers.velocity_trace`), ``source`` one of "command", "resend", "hold",
"connect", "close" and ``ok`` whether the robot accepted it; the worker thread writes it.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import re
import socket
import threading
import time
from dataclasses import dataclass
from typing import Any
from urllib.parse import quote, urlsplit

from robotapp.common.types import ZERO_VELOCITY, BaseState, Pose2D, Velocity
from robotapp.drivers.base import MobileBase
from robotapp.drivers.clock import Clock
from robotapp.drivers.errors import DriverError
from robotapp.drivers.robotino.rest_config import RobotinoRestConfig
from robotapp.drivers.velocity_trace import VelocityTrace

log = logging.getLogger("robotapp.drivers.robotino.rest")

ODOMETRY_PATH = "/data/odometry"
BUMPER_PATH = "/data/bumper"
OMNIDRIVE_PATH = "/data/omnidrive"
ODOMETRY_FIELDS = ("x", "y", "rot", "vx", "vy", "omega", "seq")
#: Answers longer than this are refused (the documented ones are under 200 bytes).
MAX_ANSWER_BYTES = 16384
#: Status line and headers longer than this are refused.
MAX_HEAD_BYTES = 8192
#: Linux's TCP_QUICKACK (None elsewhere): re-armed before every read, see the module doc.
QUICKACK: int | None = getattr(socket, "TCP_QUICKACK", None)


class LinkError(Exception):
    """One request failed; the message is the reason shown in ``status_text``."""


class StaleConnection(LinkError):
    """A connection ended before any byte of the answer came (a kept-alive connection the
    server had closed: the request is worth one more try on a new connection)."""


# -- parsing the answers -----------------------------------------------------------------


def _shown(value: Any, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _json(data: bytes) -> Any:
    try:
        return json.loads(data)
    except (ValueError, RecursionError):  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        raise ValueError(f"not JSON: {_shown(data)}") from None


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    number = float(value)
    return number if math.isfinite(number) else None


def parse_odometry(data: bytes) -> tuple[Pose2D, Velocity, int]:
    """``[x, y, rot, vx, vy, omega, seq]`` -> (pose, body velocity, seq).

    Raises ValueError, saying what is wrong, unless the answer is a JSON list of 7
    finite numbers whose last is an integer.
    """
    value = _json(data)
    if not isinstance(value, list) or len(value) != 7:
        raise ValueError(f"expected [x, y, rot, vx, vy, omega, seq], got {_shown(value)}")
    numbers: list[float] = []
    for name, raw in zip(ODOMETRY_FIELDS, value, strict=True):
        number = _number(raw)
        if number is None:
            raise ValueError(f"{name} = {_shown(raw)} is not a finite number")
        numbers.append(number)
    x, y, rot, vx, vy, omega, seq = numbers
    if not seq.is_integer():
        raise ValueError(f"seq = {_shown(value[6])} is not an integer")
    return Pose2D(x, y, rot), Velocity(vx, vy, omega), int(seq)


def parse_bumper(data: bytes) -> bool:
    """``{"value": true/false}`` -> contact. Raises ValueError for anything else."""
    value = _json(data)
    if not isinstance(value, dict) or not isinstance(value.get("value"), bool):
        raise ValueError(f'expected {{"value": true/false}}, got {_shown(value)}')
    return value["value"]


def parse_command_answer(data: bytes) -> None:
    """The answer to ``POST /data/omnidrive``: empty (or only white space) or any JSON
    value (the REST API's bodies are JSON; the fake answers ``{}``). Raises ValueError for
    anything else: bytes that are not UTF-8, text that is not JSON."""
    if data.strip():
        _json(data)


# -- HTTP ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Answer:
    """One HTTP answer: status, reason phrase, Content-Type ("" when none) and body."""

    status: int
    reason: str
    content_type: str
    body: bytes


class _Malformed(Exception):
    """The answer is not HTTP as it should be (the message says how)."""


class _Ended(Exception):
    """The server closed the connection (or it was interrupted)."""


_STATUS_LINE = re.compile(rb"HTTP/1\.([01]) ([0-9]{3})(?: ([^\r\n]*))?")
_TOKEN = re.compile(rb"[!#$%&'*+.^_`|~0-9A-Za-z-]+")
_DIGITS = re.compile(r"[0-9]+")
_CHUNK_SIZE = re.compile(rb"\s*([0-9A-Fa-f]+)\s*(?:;[^\r\n]*)?\r?")


class HttpChannel:
    """One keep-alive HTTP/1.1 connection to the robot, used by one thread at a time (its
    owner); only :meth:`interrupt` may come from another thread.

    Every request goes out in one write (request line, headers and body together) on a
    socket with TCP_NODELAY, and its answer must be complete by a deadline (a total one:
    not per read). The answer's framing is checked: a body shorter than its
    Content-Length runs into the deadline, bytes beyond it (or beyond the last chunk) are
    a malformed answer, and so are a status line or headers that are not HTTP.
    """

    def __init__(self, host: str, port: int) -> None:
        self.host = host
        self.port = port
        self.where = f"{host}:{port}"
        name = f"[{host}]" if ":" in host else host
        self._host_header = name if port == 80 else f"{name}:{port}"
        self._lock = threading.Lock()  # _sock and _interrupted, against interrupt()
        self._sock: socket.socket | None = None
        self._interrupted = False
        self._buf = bytearray()
        self._got = 0  # bytes of the current answer received so far

    @property
    def connected(self) -> bool:
        return self._sock is not None

    def interrupt(self) -> None:
        """(any thread) End the request in flight at once and refuse every later one."""
        with self._lock:
            self._interrupted = True
            if self._sock is not None:
                with contextlib.suppress(OSError):
                    self._sock.shutdown(socket.SHUT_RDWR)

    def close(self) -> None:
        with self._lock:
            sock, self._sock = self._sock, None
        self._buf.clear()
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.close()

    def connect(self, timeout: float) -> None:
        """A new connection within ``timeout``; LinkError saying why not."""
        self.close()
        if self._interrupted:
            raise LinkError("closing")
        if timeout <= 0:
            raise LinkError(f"no time left to connect to {self.where}")
        try:
            sock = socket.create_connection((self.host, self.port), timeout=timeout)
        except ConnectionRefusedError:
            raise LinkError(f"connection to {self.where} refused") from None
        except TimeoutError:
            raise LinkError(f"no connection to {self.where} within {timeout:g} s") from None
        except OSError as exc:
            raise LinkError(f"cannot connect to {self.where}: {exc.strerror or exc}") from None
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        with self._lock:
            if not self._interrupted:
                self._sock = sock
                return
        sock.close()
        raise LinkError("closing")

    def exchange(
        self, method: str, target: str, body: bytes | None, within: float, what: str
    ) -> Answer:
        """Send one request, return its answer, complete ``within`` seconds of now.

        LinkError for any failure, the connection then closed; StaleConnection when the
        connection ended before any byte of the answer came."""
        deadline = time.monotonic() + within
        sock = self._sock
        if sock is None:
            raise LinkError(f"{what}: not connected")
        self._got = 0
        try:
            self._settimeout(sock, deadline)
            sock.sendall(self._encode(method, target, body))
            answer, keep = self._read_answer(deadline)
        except _Malformed as exc:
            self.close()
            raise LinkError(f"malformed answer to {what}: {exc}") from None
        except TimeoutError:
            self.close()
            if self._got:  # (not how many bytes came: the reason must repeat to be said once)
                raise LinkError(f"answer to {what} not complete within {within:.2g} s") from None
            raise LinkError(f"no answer to {what} within {within:.2g} s") from None
        except (_Ended, OSError) as exc:
            self.close()
            if self._interrupted:
                raise LinkError(f"{what} interrupted (closing)") from None
            why = "closed" if isinstance(exc, _Ended) else type(exc).__name__
            if not self._got and isinstance(exc, _Ended | ConnectionError):
                raise StaleConnection(f"connection lost on {what} ({why})") from None
            raise LinkError(f"connection lost during the answer to {what} ({why})") from None
        if not keep:
            self.close()
        return answer

    def _encode(self, method: str, target: str, body: bytes | None) -> bytes:
        lines = [f"{method} {target} HTTP/1.1", f"Host: {self._host_header}"]
        lines.append("Accept: application/json")
        if body is not None:
            lines += ["Content-Type: application/json", f"Content-Length: {len(body)}"]
        return ("\r\n".join(lines) + "\r\n\r\n").encode("ascii") + (body or b"")

    @staticmethod
    def _settimeout(sock: socket.socket, deadline: float) -> None:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError
        sock.settimeout(left)

    def _recv(self, deadline: float) -> None:
        """One read into the buffer, bounded by what is left of the deadline."""
        sock = self._sock
        if sock is None:
            raise _Ended
        self._settimeout(sock, deadline)
        if QUICKACK is not None:
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.IPPROTO_TCP, QUICKACK, 1)
        chunk = sock.recv(4096)
        if not chunk:
            raise _Ended
        self._got += len(chunk)
        self._buf += chunk

    def _read_answer(self, deadline: float) -> tuple[Answer, bool]:
        """(answer, whether the connection stays open for the next request)."""
        while True:
            status, reason, http11, headers = self._read_head(deadline)
            if status == 101:
                raise _Malformed("101 Switching Protocols")
            if not 100 <= status < 200:  # 1xx: an interim answer, the real one follows
                break
        body, framed = self._read_body(status, headers, deadline)
        connection = ",".join(headers.get("connection", [])).lower()
        keep = framed and ("close" not in connection if http11 else "keep-alive" in connection)
        if self._buf.strip(b"\r\n"):
            raise _Malformed(
                f"{len(self._buf)} bytes after its end (Content-Length or chunks wrong): "
                f"{_shown(bytes(self._buf))}"
            )
        if keep:
            keep = self._nothing_more()
        content_type = headers.get("content-type", [""])[-1]
        return Answer(status, reason, content_type, body), keep

    def _read_head(self, deadline: float) -> tuple[int, str, bool, dict[str, list[str]]]:
        """The status line and headers: (status, reason, HTTP/1.1, lower-case name -> values)."""
        while True:
            while self._buf[:1] in (b"\r", b"\n"):  # empty lines before a status line
                del self._buf[:1]
            end = self._buf.find(b"\n\r\n")
            end2 = self._buf.find(b"\n\n")
            if end >= 0 and (end2 < 0 or end < end2):
                head, rest = bytes(self._buf[:end]), end + 3
                break
            if end2 >= 0:
                head, rest = bytes(self._buf[:end2]), end2 + 2
                break
            if len(self._buf) > MAX_HEAD_BYTES:
                raise _Malformed(f"no end of its headers in {MAX_HEAD_BYTES} bytes")
            self._recv(deadline)
        del self._buf[:rest]
        first, *lines = head.split(b"\n")
        match = _STATUS_LINE.fullmatch(first.rstrip(b"\r"))
        if match is None:
            raise _Malformed(f"not an HTTP status line: {_shown(first)}")
        headers: dict[str, list[str]] = {}
        for raw in lines:
            line = raw.rstrip(b"\r")
            name, colon, value = line.partition(b":")
            if not colon or not _TOKEN.fullmatch(name):
                raise _Malformed(f"not an HTTP header line: {_shown(line)}")
            key = name.decode("ascii").lower()
            headers.setdefault(key, []).append(value.strip().decode("latin-1"))
        reason = (match[3] or b"").decode("latin-1").strip()
        return int(match[2]), reason, match[1] == b"1", headers

    def _read_body(
        self, status: int, headers: dict[str, list[str]], deadline: float
    ) -> tuple[bytes, bool]:
        """(body, whether its end was framed: by a length, by chunks, or by its status)."""
        codings = headers.get("transfer-encoding")
        if codings:
            if [c.strip().lower() for c in ",".join(codings).split(",")] != ["chunked"]:
                raise _Malformed(f"Transfer-Encoding {', '.join(codings)!r} is not supported")
            return self._read_chunked(deadline), True
        lengths = headers.get("content-length")
        if lengths:
            if len(set(lengths)) != 1 or not _DIGITS.fullmatch(lengths[0]):
                raise _Malformed(f"Content-Length {', '.join(lengths)!r} is not one number")
            length = int(lengths[0])
            if length > MAX_ANSWER_BYTES:
                raise _Malformed(f"longer than {MAX_ANSWER_BYTES} bytes (Content-Length {length})")
            return self._read_exactly(length, deadline), True
        if status in (204, 304):
            return b"", True
        return self._read_to_end(deadline), False

    def _read_exactly(self, length: int, deadline: float) -> bytes:
        while len(self._buf) < length:
            self._recv(deadline)
        data = bytes(self._buf[:length])
        del self._buf[:length]
        return data

    def _read_line(self, deadline: float) -> bytes:
        while (end := self._buf.find(b"\n")) < 0:
            if len(self._buf) > 1024:
                raise _Malformed("a chunk line longer than 1024 bytes")
            self._recv(deadline)
        line = bytes(self._buf[:end])
        del self._buf[: end + 1]
        return line

    def _read_chunked(self, deadline: float) -> bytes:
        body = bytearray()
        while True:
            line = self._read_line(deadline)
            match = _CHUNK_SIZE.fullmatch(line)
            if match is None:
                raise _Malformed(f"not a chunk size: {_shown(line)}")
            size = int(match[1], 16)
            if size == 0:
                while self._read_line(deadline).rstrip(b"\r"):  # trailers, up to an empty line
                    pass
                return bytes(body)
            if len(body) + size > MAX_ANSWER_BYTES:
                raise _Malformed(f"longer than {MAX_ANSWER_BYTES} bytes")
            body += self._read_exactly(size, deadline)
            if self._read_line(deadline).rstrip(b"\r"):
                raise _Malformed("a chunk longer than its size")

    def _read_to_end(self, deadline: float) -> bytes:
        """A body without a length: everything until the server closes."""
        with contextlib.suppress(_Ended):
            while len(self._buf) <= MAX_ANSWER_BYTES:
                self._recv(deadline)
        if len(self._buf) > MAX_ANSWER_BYTES:
            raise _Malformed(f"longer than {MAX_ANSWER_BYTES} bytes")
        data = bytes(self._buf)
        self._buf.clear()
        return data

    def _nothing_more(self) -> bool:
        """After a complete answer: whether the connection can carry the next request.
        Bytes already waiting beyond the answer are a malformed answer."""
        sock = self._sock
        if sock is None:
            return False
        sock.settimeout(0.0)
        try:
            extra = sock.recv(256, socket.MSG_PEEK)
        except (BlockingIOError, InterruptedError):
            return True
        except OSError:
            return False
        if not extra:
            return False  # the server closed after its answer
        if extra.strip(b"\r\n"):
            raise _Malformed(
                f"bytes after its end (Content-Length or chunks wrong): {_shown(extra)}"
            )
        return True


# -- the driver ---------------------------------------------------------------------------


class RobotinoRestBase(MobileBase):
    """The Robotino over HTTP; see the module docstring for the threads and the faults.

    ``clock`` stamps the readings (it is read from the worker thread: the monotonic
    clock is); the driver's own timing (resends, hold, backoff, staleness, deadlines)
    runs on ``time.monotonic``, since the robot's watchdog is real time.
    """

    def __init__(self, config: RobotinoRestConfig, clock: Clock) -> None:
        self.config = config
        self.clock = clock
        parts = urlsplit(config.url)
        self._host = parts.hostname or ""
        self._port = parts.port or 80
        self._omnidrive = f"{OMNIDRIVE_PATH}?sid={quote(config.sid, safe='')}"
        self._cond = threading.Condition()
        # shared with the worker, under _cond
        self._command = ZERO_VELOCITY
        self._command_at = -math.inf  # time.monotonic() of the governor's last set_velocity
        self._fresh = False  # a command the worker has not posted yet
        self._link_ok = False
        self._reason = ""
        self._down_since = time.monotonic()
        self._failed_tries = 0
        self._odom: tuple[float, Pose2D, Velocity] | None = None  # (stamp, pose, velocity)
        self._odom_at = -math.inf
        self._bumper = False
        self._bumper_at = -math.inf
        self._closing = False
        self._close_by = math.inf  # time.monotonic() by which close() has given up
        self._closed = False
        self._ever_ok = threading.Event()
        self._thread: threading.Thread | None = None
        # the worker's own (interrupt() from close() excepted)
        self._channel = HttpChannel(self._host, self._port)
        self._trace: VelocityTrace | None = None
        self._last_post_at = -math.inf
        self.seq = -1  # the robot's odometry sequence number, last read
        self.posts = 0  # commands the robot accepted
        self.failures = 0  # failed requests
        self.holds = 0  # times the driver zeroed a command the governor stopped renewing
        self.odometry_reads = 0  # odometry answers taken
        self.bumper_reads = 0  # bumper answers taken

    # -- the interface -----------------------------------------------------------------
    async def open(self) -> None:
        """Start the worker and wait until the robot accepted a zero command and answered
        odometry and bumper; DriverError naming the URL after ``open_timeout_s``."""
        if self._closed or self._closing:
            raise DriverError(f"Robotino REST at {self.config.url}: already closed")
        if self._thread is not None:
            return
        if self.config.trace:
            self._trace = await asyncio.to_thread(VelocityTrace, self.config.trace)
        self._thread = threading.Thread(target=self._work, name="robotino-rest", daemon=True)
        self._thread.start()
        deadline = time.monotonic() + self.config.open_timeout_s
        while not self._ever_ok.is_set():
            if time.monotonic() >= deadline:
                with self._cond:
                    reason = self._reason or "no answer"
                await self.close()
                raise DriverError(
                    f"Robotino REST at {self.config.url} did not answer within "
                    f"{self.config.open_timeout_s:g} s ({reason})"
                )
            await asyncio.sleep(0.005)

    async def set_velocity(self, vx: float, vy: float, omega: float) -> None:
        """Hand the command to the worker, which posts it at once and repeats it (module
        doc). Zero is always accepted. DriverError for a non-finite command (zero is
        sent instead), and for a non-zero one before open, after close or while the
        link is down (the robot cannot be moving then)."""
        command = Velocity(float(vx), float(vy), float(omega))
        with self._cond:
            running = self._thread is not None and not self._closing
            if not command.is_finite():
                self._set_command(ZERO_VELOCITY)
                raise DriverError(f"velocity command {command} is not finite; sent zero instead")
            if command.is_zero():
                if running:
                    self._set_command(ZERO_VELOCITY)
                return
            if not running:
                state = "closed" if self._closing else "not open"
                raise DriverError(f"Robotino REST at {self.config.url} is {state}")
            if not self._link_ok:
                raise DriverError(
                    f"Robotino REST at {self.config.url}: link down ({self._reason}); not moving"
                )
            self._set_command(command)

    async def stop(self) -> None:
        """Command zero now (the worker posts it at once). Never raises."""
        await self.set_velocity(0.0, 0.0, 0.0)

    async def state(self) -> BaseState:
        """The newest odometry and bumper readings, stamped when the odometry arrived.

        DriverError while the link is down, before the first reading, and when the
        newest odometry or bumper reading is older than ``stale_after_s``."""
        with self._cond:
            if self._odom is None or not self._link_ok or self._closing:
                raise DriverError(f"Robotino REST at {self.config.url}: {self._status()}")
            age = time.monotonic() - min(self._odom_at, self._bumper_at)
            if age > self.config.stale_after_s:
                raise DriverError(
                    f"Robotino REST at {self.config.url}: newest reading is {age:.2f} s old "
                    f"(more than {self.config.stale_after_s:g} s)"
                )
            stamp, pose, velocity = self._odom
            return BaseState(stamp=stamp, pose=pose, velocity=velocity, bumper=self._bumper)

    def reading_ages(self) -> tuple[float, float]:
        """Seconds (time.monotonic) since the newest odometry and the newest bumper answer
        arrived; inf before the first."""
        with self._cond:
            now = time.monotonic()
            return now - self._odom_at, now - self._bumper_at

    async def close(self) -> None:
        """End the request in flight, have the worker post zero (up to ``close_tries``
        times, when the robot ever answered) and stop, all within ``close_timeout_s``.
        Idempotent. If this coroutine is cancelled the worker still finishes the same way
        on its own, within the same bound."""
        with self._cond:
            if not self._closing:
                self._closing = True
                self._close_by = time.monotonic() + self.config.close_timeout_s
            self._command = ZERO_VELOCITY
            self._fresh = False
            self._cond.notify_all()
        self._channel.interrupt()  # the zero must not wait for a slow or trickling answer
        thread = self._thread
        if thread is not None:
            while thread.is_alive() and time.monotonic() < self._close_by + 0.05:
                await asyncio.sleep(0.005)
            if thread.is_alive():
                log.error("Robotino REST worker did not stop in time (left: daemon thread)")
        elif self._trace is not None:
            self._trace.close()
            self._trace = None
        self._closed = True

    # -- link state ----------------------------------------------------------------------
    @property
    def link_ok(self) -> bool:
        with self._cond:
            return self._link_ok and not self._closing

    @property
    def status_text(self) -> str:
        """ "ok", "reconnecting: <reason>", "connecting", "stale: ...", "not open" or "closed"."""
        with self._cond:
            return self._status()

    def _status(self) -> str:
        if self._closing:
            return "closed"
        if self._thread is None:
            return "not open"
        if not self._link_ok:
            return f"reconnecting: {self._reason}" if self._reason else "connecting"
        age = time.monotonic() - min(self._odom_at, self._bumper_at)
        if age > self.config.stale_after_s:
            return f"stale: newest reading {age:.1f} s old"
        return "ok"

    def _set_command(self, command: Velocity) -> None:
        """(lock held) The command the worker posts next and repeats."""
        self._command = command
        self._command_at = time.monotonic()
        self._fresh = True
        self._cond.notify_all()

    # -- the worker thread -----------------------------------------------------------------
    def _work(self) -> None:
        cfg = self.config
        retry_at = 0.0
        backoff = cfg.retry_initial_s
        next_odom = next_bumper = 0.0
        try:
            while True:
                with self._cond:
                    if self._closing:
                        return
                    now = time.monotonic()
                    if not self._link_ok and now < retry_at:
                        self._cond.wait(retry_at - now)
                        continue
                    job: tuple[str, Velocity] | str | None = None
                    if self._link_ok:
                        job, wake = self._next_job(now, next_odom, next_bumper)
                        if job is None:
                            self._cond.wait(max(0.0, wake - now))
                            continue
                try:
                    if not self._link_ok:
                        self._connect()
                        backoff = cfg.retry_initial_s
                        next_odom = next_bumper = time.monotonic() + cfg.state_period_s
                    elif job == "odometry":
                        self._read_odometry()
                        next_odom = time.monotonic() + cfg.state_period_s
                    elif job == "bumper":
                        self._read_bumper()
                        next_bumper = time.monotonic() + cfg.state_period_s
                    else:
                        assert isinstance(job, tuple)
                        source, command = job
                        self._post(command, source)
                except Exception as exc:
                    if self._closing:
                        continue  # interrupted by close(): the zero at close follows
                    if not isinstance(exc, LinkError):  # a bug must not kill the link silently
                        log.exception("Robotino REST worker failed")
                        exc = LinkError(f"driver error {type(exc).__name__}: {exc}")
                    # the first retry at once (its zero reaches a server that still takes
                    # commands), then backing off
                    retry_at = time.monotonic() + (0.0 if self._link_ok else backoff)
                    if not self._link_ok:
                        backoff = min(2 * backoff, cfg.retry_max_s)
                    self._link_down(str(exc))
        finally:
            self._finish()

    def _next_job(
        self, now: float, next_odom: float, next_bumper: float
    ) -> tuple[tuple[str, Velocity] | str | None, float]:
        """(lock held) The next request due now, or (None, when one will be due)."""
        cfg = self.config
        command = self._command
        if self._fresh:
            self._fresh = False
            return ("command", command), now
        hold_until = self._command_at + cfg.hold_s
        if not command.is_zero() and now >= hold_until:
            self._command = ZERO_VELOCITY
            self.holds += 1
            log.warning(
                "Robotino: no new command for %.2f s (base.hold_s): sending zero",
                now - self._command_at,
            )
            return ("hold", ZERO_VELOCITY), now
        resend_at = self._last_post_at + cfg.command_period_s
        if now >= resend_at:
            return ("resend", command), now
        if now >= next_odom:
            return "odometry", now
        if now >= next_bumper:
            return "bumper", now
        wake = min(resend_at, next_odom, next_bumper)
        if not command.is_zero():
            wake = min(wake, hold_until)
        return None, wake

    def _connect(self) -> None:
        """A (re)connection: post zero, read odometry and bumper; then the link is ok."""
        self._post(ZERO_VELOCITY, "connect")
        self._read_odometry()
        self._read_bumper()
        with self._cond:
            was_down_s = time.monotonic() - self._down_since
            tries = self._failed_tries
            first = not self._ever_ok.is_set()
            self._link_ok = True
            self._reason = ""
            self._failed_tries = 0
            if not self._closing and self._command.is_zero():
                self._fresh = False  # zero just went out
        if first:
            log.info("Robotino REST at %s: link ok", self.config.url)
        else:
            log.warning(
                "Robotino REST at %s: link ok again after %.1f s (%d failed tries)",
                self.config.url,
                was_down_s,
                tries,
            )
        self._ever_ok.set()  # after the log line: open() returns once "link ok" is logged

    def _link_down(self, reason: str) -> None:
        """A request failed: close the connection, consider the motors stopped, log a
        change of state once."""
        self._channel.close()
        self.failures += 1
        with self._cond:
            was_ok = self._link_ok
            changed = reason != self._reason
            self._link_ok = False
            self._reason = reason
            self._failed_tries += 1
            self._command = ZERO_VELOCITY  # never resume an old command after reconnecting
            self._fresh = False
            if was_ok:
                self._down_since = time.monotonic()
        url = self.config.url
        if was_ok:
            log.warning(
                "Robotino REST at %s: link lost (%s); motors considered stopped, reconnecting",
                url,
                reason,
            )
        elif changed:
            log.warning("Robotino REST at %s: reconnecting: %s", url, reason)

    def _post(
        self,
        command: Velocity,
        source: str,
        channel: HttpChannel | None = None,
        until: float = math.inf,
    ) -> None:
        """POST the command; its answer must be empty or JSON (:func:`parse_command_answer`)."""
        self._last_post_at = time.monotonic()
        body = json.dumps([command.vx, command.vy, command.omega]).encode()
        ok = False
        try:
            data = self._request("POST", self._omnidrive, body, channel, until)
            try:
                parse_command_answer(data)
            except ValueError as exc:
                raise LinkError(f"malformed answer to POST {OMNIDRIVE_PATH}: {exc}") from None
            ok = True
            self.posts += 1
        finally:
            if self._trace is not None:
                self._trace.write(self.clock.now(), command, source, ok)

    def _read_odometry(self) -> None:
        data = self._request("GET", ODOMETRY_PATH)
        stamp = self.clock.now()  # when it arrived, whatever it says
        try:
            pose, velocity, seq = parse_odometry(data)
        except ValueError as exc:
            raise LinkError(f"malformed answer to GET {ODOMETRY_PATH}: {exc}") from None
        with self._cond:
            self._odom = (stamp, pose, velocity)
            self._odom_at = time.monotonic()
        self.seq = seq
        self.odometry_reads += 1

    def _read_bumper(self) -> None:
        data = self._request("GET", BUMPER_PATH)
        try:
            contact = parse_bumper(data)
        except ValueError as exc:
            raise LinkError(f"malformed answer to GET {BUMPER_PATH}: {exc}") from None
        with self._cond:
            self._bumper = contact
            self._bumper_at = time.monotonic()
        self.bumper_reads += 1

    def _request(
        self,
        method: str,
        path: str,
        body: bytes | None = None,
        channel: HttpChannel | None = None,
        until: float = math.inf,
    ) -> bytes:
        """One request's answer body, by ``read_timeout_s`` after sending it (and by
        ``until``); LinkError for any failure (the connection is then closed). A
        kept-alive connection the server had closed is retried once, new."""
        cfg = self.config
        channel = channel or self._channel
        what = f"{method} {path.partition('?')[0]}"
        for attempt in (1, 2):
            reused = channel.connected
            if not reused:
                channel.connect(min(cfg.connect_timeout_s, until - time.monotonic()))
            within = min(cfg.read_timeout_s, until - time.monotonic())
            try:
                answer = channel.exchange(method, path, body, within, what)
            except StaleConnection:
                if reused and attempt == 1:
                    continue
                raise
            if not 200 <= answer.status < 300:
                channel.close()
                status = f"HTTP {answer.status} {answer.reason}".rstrip()
                raise LinkError(f"{status} on {what}")
            return answer.body
        raise AssertionError("unreachable")

    def _finish(self) -> None:
        """The worker's last act: zero to the robot (when it ever answered), then close."""
        self._channel.close()
        if self._ever_ok.is_set():
            self._zero_at_close()
        with self._cond:
            self._link_ok = False
        if self._trace is not None:
            self._trace.close()
            self._trace = None

    def _zero_at_close(self) -> None:
        """Zero over a new connection (the worker's own may be stuck in a bad answer), up to
        ``close_tries`` times, until ``close_timeout_s`` after close() began."""
        cfg = self.config
        url = cfg.url
        stop = HttpChannel(self._host, self._port)
        try:
            for attempt in range(1, cfg.close_tries + 1):
                if time.monotonic() >= self._close_by:
                    break
                try:
                    self._post(ZERO_VELOCITY, "close", stop, until=self._close_by)
                    return
                except LinkError as exc:
                    log.warning(
                        "Robotino REST at %s: zero at close failed (try %d of %d): %s",
                        url,
                        attempt,
                        cfg.close_tries,
                        exc,
                    )
                    stop.close()
                    left = self._close_by - time.monotonic()
                    time.sleep(max(0.0, min(cfg.retry_initial_s, 0.05, left)))
                except Exception:
                    log.exception("Robotino REST: zero at close failed")
                    break
            log.warning(
                "Robotino REST at %s: no zero confirmed at close within %g s (base."
                "close_timeout_s); the robot stops by itself 200 ms after its last command",
                url,
                cfg.close_timeout_s,
            )
        finally:
            stop.close()
