"""RobotinoRestBase: a Festo Robotino 3/4 driven over its REST API (robot software V4+).

Endpoints (docs/robotino.md, section 1): ``POST /data/omnidrive?sid=SID`` with
``[vx, vy, omega]`` (m/s, m/s, rad/s, body frame); ``GET /data/odometry`` ->
``[x, y, rot, vx, vy, omega, seq]`` (the pose in the odometry frame, rot -> yaw; the
velocity is taken as the measured body velocity); ``GET /data/bumper`` ->
``{"value": bool}``.

Threads: one worker thread owns the HTTP connection (``http.client``, keep-alive,
``connect_timeout_s`` and ``read_timeout_s``) and makes one request at a time, by
priority: (1) a command: the governor's newest at once, else a resend of the last one
when none went out for ``command_period_s``, except that a non-zero command is replaced
by zero at exactly ``hold_s`` after the governor's last :meth:`set_velocity`; (2) the
odometry and (3) the bumper, each every ``state_period_s``. The asyncio side only
hands over commands and reads the newest readings under a lock held for bookkeeping,
never during I/O: no coroutine here blocks.

Link failures (a refused, timed-out or lost connection, an HTTP status other than 2xx,
a malformed answer) close the connection; the motors are then considered stopped (the
robot stops itself 200 ms after the last command), the command in force becomes zero,
and the worker reconnects after ``retry_initial_s``, doubling up to ``retry_max_s``.
A reconnection posts zero and reads odometry and bumper; then the link is ok again.
While the link is down:

- :meth:`state` raises :class:`~robotapp.drivers.errors.DriverError`, so the motion governor
  stops, backs off and reports ``driver_error`` (the guidance's fault state) until the
  link is back and it has sent zeros for its ``recover_s``;
- :meth:`set_velocity` with a non-zero command raises DriverError; zero (and
  :meth:`stop`) is always accepted and never raises.

:attr:`status_text` is "ok" or "reconnecting: <reason>" (for the app's STATUS= line);
each change of the link's state is logged once. ``trace`` receives one line per posted
command (:mod:`robotapp.drivers.velocity_trace`), ``source`` one of "command", "resend", "hold",
"connect", "close" and ``ok`` whether the robot accepted it; the worker thread writes it.
"""

from __future__ import annotations

import asyncio
import contextlib
import http.client
import json
import logging
import math
import threading
import time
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


class LinkError(Exception):
    """One request failed; the message is the reason shown in ``status_text``."""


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


# -- the driver ---------------------------------------------------------------------------


class RobotinoRestBase(MobileBase):
    """The Robotino over HTTP; see the module docstring for the threads and the faults.

    ``clock`` stamps the readings (it is read from the worker thread: the monotonic
    clock is); the driver's own timing (resends, hold, backoff, staleness) runs on
    ``time.monotonic``, since the robot's watchdog is real time.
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
        self._closed = False
        self._ever_ok = threading.Event()
        self._thread: threading.Thread | None = None
        # the worker's own
        self._conn: http.client.HTTPConnection | None = None
        self._trace: VelocityTrace | None = None
        self._last_post_at = -math.inf
        self.seq = -1  # the robot's odometry sequence number, last read
        self.posts = 0  # commands the robot accepted
        self.failures = 0  # failed requests
        self.holds = 0  # times the driver zeroed a command the governor stopped renewing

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

    async def close(self) -> None:
        """Send zero (up to ``close_tries`` times, when the robot ever answered), then stop
        the worker and close the connection. Idempotent. If this coroutine is cancelled
        the worker still finishes the same way on its own."""
        with self._cond:
            self._closing = True
            self._command = ZERO_VELOCITY
            self._fresh = False
            self._cond.notify_all()
        thread = self._thread
        if thread is not None:
            cfg = self.config
            per_try = cfg.connect_timeout_s + 2 * cfg.read_timeout_s
            deadline = time.monotonic() + cfg.close_tries * per_try + 1.0
            while thread.is_alive() and time.monotonic() < deadline:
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
                except LinkError as exc:
                    retry_at = time.monotonic() + backoff
                    backoff = min(2 * backoff, cfg.retry_max_s)
                    self._link_down(str(exc))
                except Exception as exc:  # a bug here must not kill the link silently
                    log.exception("Robotino REST worker failed")
                    retry_at = time.monotonic() + backoff
                    backoff = min(2 * backoff, cfg.retry_max_s)
                    self._link_down(f"driver error {type(exc).__name__}: {exc}")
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
        self._close_connection()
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

    def _post(self, command: Velocity, source: str) -> None:
        self._last_post_at = time.monotonic()
        body = json.dumps([command.vx, command.vy, command.omega]).encode()
        ok = False
        try:
            self._request("POST", self._omnidrive, body)
            ok = True
            self.posts += 1
        finally:
            if self._trace is not None:
                self._trace.write(self.clock.now(), command, source, ok)

    def _read_odometry(self) -> None:
        data = self._request("GET", ODOMETRY_PATH)
        try:
            pose, velocity, seq = parse_odometry(data)
        except ValueError as exc:
            raise LinkError(f"malformed answer to GET {ODOMETRY_PATH}: {exc}") from None
        stamp = self.clock.now()
        with self._cond:
            self._odom = (stamp, pose, velocity)
            self._odom_at = time.monotonic()
        self.seq = seq

    def _read_bumper(self) -> None:
        data = self._request("GET", BUMPER_PATH)
        try:
            contact = parse_bumper(data)
        except ValueError as exc:
            raise LinkError(f"malformed answer to GET {BUMPER_PATH}: {exc}") from None
        with self._cond:
            self._bumper = contact
            self._bumper_at = time.monotonic()

    # -- HTTP --------------------------------------------------------------------------------
    def _connection(self) -> http.client.HTTPConnection:
        """The open connection, or a new one (connect timeout, then the read timeout)."""
        conn = self._conn
        if conn is not None and conn.sock is not None:
            return conn
        if conn is None:
            conn = http.client.HTTPConnection(
                self._host, self._port, timeout=self.config.connect_timeout_s
            )
            self._conn = conn
        where = f"{self._host}:{self._port}"
        try:
            conn.timeout = self.config.connect_timeout_s
            conn.connect()
            assert conn.sock is not None
            conn.sock.settimeout(self.config.read_timeout_s)
        except ConnectionRefusedError:
            self._close_connection()
            raise LinkError(f"connection to {where} refused") from None
        except TimeoutError:
            self._close_connection()
            raise LinkError(
                f"no connection to {where} within {self.config.connect_timeout_s:g} s"
            ) from None
        except OSError as exc:
            self._close_connection()
            raise LinkError(f"cannot connect to {where}: {exc.strerror or exc}") from None
        return conn

    def _request(self, method: str, path: str, body: bytes | None = None) -> bytes:
        """One request's answer body; LinkError for any failure (the connection is then
        closed). A kept-alive connection the server had closed is retried once, new."""
        what = f"{method} {path.partition('?')[0]}"
        headers = {"Content-Type": "application/json"} if body is not None else {}
        for attempt in (1, 2):
            reused = self._conn is not None and self._conn.sock is not None
            conn = self._connection()
            try:
                conn.request(method, path, body=body, headers=headers)
                answer = conn.getresponse()
                data = answer.read(MAX_ANSWER_BYTES + 1)
                if not answer.isclosed() or answer.will_close:
                    self._close_connection()  # a long answer's rest, or the server's wish
            except (ConnectionResetError, BrokenPipeError, ConnectionAbortedError) as exc:
                self._close_connection()
                if reused and attempt == 1:
                    continue
                raise LinkError(f"connection lost on {what} ({type(exc).__name__})") from None
            except TimeoutError:
                self._close_connection()
                raise LinkError(
                    f"no answer to {what} within {self.config.read_timeout_s:g} s"
                ) from None
            except (OSError, http.client.HTTPException) as exc:
                self._close_connection()
                raise LinkError(f"{what} failed: {type(exc).__name__}: {exc}") from None
            if len(data) > MAX_ANSWER_BYTES:
                raise LinkError(f"answer to {what} is longer than {MAX_ANSWER_BYTES} bytes")
            if not 200 <= answer.status < 300:
                self._close_connection()
                raise LinkError(f"HTTP {answer.status} {answer.reason} on {what}")
            return data
        raise AssertionError("unreachable")

    def _close_connection(self) -> None:
        conn, self._conn = self._conn, None
        if conn is not None:
            with contextlib.suppress(Exception):
                conn.close()

    def _finish(self) -> None:
        """The worker's last act: zero to the robot (when it ever answered), then close."""
        if self._ever_ok.is_set():
            for attempt in range(1, self.config.close_tries + 1):
                try:
                    self._post(ZERO_VELOCITY, "close")
                    break
                except LinkError as exc:
                    log.warning(
                        "Robotino REST at %s: zero at close failed (try %d of %d): %s",
                        self.config.url,
                        attempt,
                        self.config.close_tries,
                        exc,
                    )
                    self._close_connection()
                    time.sleep(min(self.config.retry_initial_s, 0.05))
                except Exception:
                    log.exception("Robotino REST: zero at close failed")
        self._close_connection()
        with self._cond:
            self._link_ok = False
        if self._trace is not None:
            self._trace.close()
            self._trace = None
