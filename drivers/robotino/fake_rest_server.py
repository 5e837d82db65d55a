"""A fake Robotino REST server on loopback, for tests and dry runs without a robot.

A real HTTP/1.1 server (``http.server.ThreadingHTTPServer``, keep-alive) speaking the
endpoints of docs/robotino.md (section 1) that the driver uses:

- ``POST`` (or ``PUT``) ``/data/omnidrive?sid=NAME``, body ``[vx, vy, omega]``: the new
  command; answered ``{}``; a body that is not three finite numbers gets 400;
- ``GET /data/odometry``: ``[x, y, rot, vx, vy, omega, seq]`` (seq counts the reads);
- ``GET /data/bumper``: ``{"value": true/false}`` (set with :meth:`FakeRobotino.set_bumper`).

The motion model is the drive daemon's (:class:`~robotapp.common.stopping.DriveDaemon`):
each command u is scaled by the speed profile's factor s (``speed_profile``: normal,
medium, slow, snake = 1, 0.75, 0.5, 0.25, or a factor; the daemon's ``[omnidrive] speed``),
clamped (each of |vx|, |vy| to 0.8 m/s, |omega| to 180 deg/s), and the velocity ramps
towards that target at ``accel_mps2`` (vx, vy each) and ``alpha_radps2``. The default
``FakeRobotino()`` has no ramps (the velocity is the target at once: the fault tests time
the stop by the commands it receives); :meth:`FakeRobotino.like_controld3` (and the
command line below, unless ``--no-ramps``) ramps as the real daemon does, 0.4 m/s^2 and
180 deg/s^2: a zero from 0.5 m/s then takes 1.25 s and 0.31 m. A ramping velocity is
integrated in steps of at most :data:`RAMP_STEP_S` with each step's mean velocity. Over
dt at a constant velocity the pose follows the exact solution of
yaw' = omega, (x, y)' = R(yaw) (vx, vy):

    yaw1 = yaw0 + omega dt
    x1 = x0 + (vx (sin yaw1 - sin yaw0) + vy (cos yaw1 - cos yaw0)) / omega
    y1 = y0 + (vx (cos yaw0 - cos yaw1) + vy (sin yaw1 - sin yaw0)) / omega

(the straight line R(yaw0) (vx, vy) dt when omega = 0). Like the robot, the motors stop
when no command arrived for ``watchdog_s`` (200 ms: the target becomes zero, ramped
like any other); a stop while the velocity was not zero is recorded in
:attr:`FakeRobotino.watchdog_stops` (the client was supposed to keep commanding). The
bumper does not stop the motors (the app's governor does).

Faults, each for the next ``count`` matching requests (None: until
:meth:`FakeRobotino.clear_faults`), optionally only on one path (the first matching fault
wins; the faults' order is the order they were added):

=====================================  ==================================================
:meth:`~FakeRobotino.fail`             an HTTP error status (500); a command is not taken
:meth:`~FakeRobotino.reset`            no answer: the connection reset (TCP RST, as a
                                       server that crashed mid-request); a command is
                                       not taken
:meth:`~FakeRobotino.slow`             the answer after ``delay_s``; a command takes
                                       effect only then (a long delay: a hung server)
:meth:`~FakeRobotino.malformed`        200 OK with a bad body (default: a wrong type,
                                       :data:`DEFAULT_MALFORMED`); a command is taken
:meth:`~FakeRobotino.garbage`          200 OK, ``Content-Type: application/json``, a body
                                       of bytes that are neither UTF-8 nor JSON
                                       (:data:`GARBAGE`); a command is taken
:meth:`~FakeRobotino.wrong_length`     a Content-Length ``delta`` bytes off the body: more
                                       (the client waits for bytes that never come; the
                                       connection stays open) or fewer (bytes follow the
                                       answer's end); a command is taken
:meth:`~FakeRobotino.trickle`          the whole answer (status line, headers, body) one
                                       byte at a time, ``byte_delay_s`` apart (each gap
                                       shorter than any per-read timeout); a command is
                                       taken when it arrives
:meth:`~FakeRobotino.segmented`        headers and body as two writes, ``gap_s`` apart,
                                       with Nagle's algorithm on: the body waits for the
                                       client's ACK of the headers (a client that delays
                                       its ACKs stalls about 40 ms per answer)
:meth:`~FakeRobotino.freeze_odometry`  ``GET /data/odometry`` answers the same reading
                                       every time (the one at the freeze: pose, velocity,
                                       seq) while the motion model goes on
:meth:`~FakeRobotino.nan_odometry`     the odometry with one field NaN (written ``NaN``,
                                       as Python's json writes it)
=====================================  ==================================================

:meth:`~FakeRobotino.stop` and :meth:`~FakeRobotino.start` (again) serve on the same port;
between them connections are refused. Normal answers go out in one write with
TCP_NODELAY.

Run ``python -m robotapp.drivers.robotino.fake_rest_server --port 8080`` to try the driver
without a robot (docs/hardware.md).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import signal
import socket
import struct
import threading
import time
from dataclasses import dataclass, replace
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any
from urllib.parse import parse_qs, urlsplit

from robotapp.common.stopping import (
    DAEMON_ACCEL_MPS2,
    DAEMON_ALPHA_RADPS2,
    DAEMON_MAX_OMEGA_RADPS,
    DAEMON_MAX_SPEED_MPS,
    DriveDaemon,
    speed_factor,
)

log = logging.getLogger("robotapp.drivers.robotino.fake_rest_server")

ODOMETRY = "/data/odometry"
BUMPER = "/data/bumper"
OMNIDRIVE = "/data/omnidrive"
#: The longest integration step (s) while the velocity ramps.
RAMP_STEP_S = 0.005
_ZERO = (0.0, 0.0, 0.0)

#: A default malformed answer per path (a wrong type where a number or bool belongs; for
#: the command, JSON cut off).
DEFAULT_MALFORMED: dict[str, bytes] = {
    ODOMETRY: b'[0.0, 0.0, "north", 0.0, 0.0, 0.0, 1]',
    BUMPER: b'{"value": "no"}',
    OMNIDRIVE: b'{"ok": tr',
}
#: A garbage body: not UTF-8, not JSON.
GARBAGE = b"\x8b\x00\xff\xfe garbage \x9c\x80\xc3("


@dataclass(frozen=True)
class Command:
    """One omnidrive command as received: server time (time.monotonic), velocity, client sid."""

    t: float
    vx: float
    vy: float
    omega: float
    sid: str

    def is_zero(self) -> bool:
        return self.vx == 0.0 and self.vy == 0.0 and self.omega == 0.0


@dataclass
class Fault:
    """An injected fault (module doc): ``kind`` one of "error" (answer ``status``), "reset"
    (an RST instead of an answer), "slow" (answer after ``delay_s``), "malformed" (answer
    ``body``, or :data:`DEFAULT_MALFORMED`),
    "garbage" (answer ``body``, or :data:`GARBAGE`), "length" (Content-Length off by
    ``length_delta``), "trickle" (one byte every ``delay_s``), "segmented" (headers, then
    after ``delay_s`` the body, Nagle on), "frozen" (the odometry reading ``body`` again and
    again; taken at the first answer), "nan" (odometry field number ``field`` NaN); for the
    next ``count`` matching requests (None: until cleared), on ``path`` only (None: all)."""

    kind: str
    count: int | None = None
    path: str | None = None
    status: int = 500
    delay_s: float = 0.0
    body: bytes | None = None
    length_delta: int = 0
    field: int = 0

    def matches(self, path: str) -> bool:
        return self.path is None or self.path == path


def integrate(
    x: float, y: float, yaw: float, vx: float, vy: float, omega: float, dt: float
) -> tuple[float, float, float]:
    """The pose after moving with constant body velocity (vx, vy, omega) for dt (module doc)."""
    yaw1 = yaw + omega * dt
    if abs(omega) < 1e-9:
        c, s = math.cos(yaw), math.sin(yaw)
        return x + (c * vx - s * vy) * dt, y + (s * vx + c * vy) * dt, yaw1
    s0, c0, s1, c1 = math.sin(yaw), math.cos(yaw), math.sin(yaw1), math.cos(yaw1)
    dx = (vx * (s1 - s0) + vy * (c1 - c0)) / omega
    dy = (vx * (c0 - c1) + vy * (s1 - s0)) / omega
    return x + dx, y + dy, yaw1


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, address: tuple[str, int], robot: FakeRobotino) -> None:
        self.robot = robot
        self.closing = threading.Event()
        self.connections: set[socket.socket] = set()
        self.connections_lock = threading.Lock()
        super().__init__(address, _Handler)

    def handle_error(self, request: Any, client_address: Any) -> None:
        log.debug("fake robotino: request from %s failed", client_address, exc_info=True)


class _Handler(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"  # keep-alive, as a client would hope for
    timeout = 10.0  # an idle kept-alive connection is dropped after this
    disable_nagle_algorithm = True  # no delayed-ACK stall (but see FakeRobotino.segmented)
    server: _Server

    def setup(self) -> None:
        super().setup()
        with self.server.connections_lock:
            self.server.connections.add(self.connection)

    def finish(self) -> None:
        with self.server.connections_lock:
            self.server.connections.discard(self.connection)
        with contextlib.suppress(OSError):
            super().finish()

    def do_GET(self) -> None:
        self.server.robot._handle(self, "GET")

    def do_POST(self) -> None:
        self.server.robot._handle(self, "POST")

    def do_PUT(self) -> None:
        self.server.robot._handle(self, "PUT")

    def log_message(self, format: str, *args: Any) -> None:
        log.debug("fake robotino: " + format, *args)


class FakeRobotino:
    """The fake robot: its REST server, motion model, bumper, faults and records.

    Thread-safe: the server answers in its own threads; tests read and steer from theirs.
    """

    def __init__(
        self,
        port: int = 0,
        host: str = "127.0.0.1",
        watchdog_s: float = 0.2,
        max_speed_mps: float = DAEMON_MAX_SPEED_MPS,
        max_omega_radps: float = DAEMON_MAX_OMEGA_RADPS,
        accel_mps2: float = math.inf,
        alpha_radps2: float = math.inf,
        speed_profile: str | float = "normal",
    ) -> None:
        """``accel_mps2`` / ``alpha_radps2``: the ramps (inf: none); ``speed_profile``: a
        name of :data:`~robotapp.common.stopping.SPEED_PROFILES` or a factor in (0, 1]."""
        for name, value in (("accel_mps2", accel_mps2), ("alpha_radps2", alpha_radps2)):
            if not value > 0:
                raise ValueError(f"FakeRobotino {name} = {value!r} must be > 0 (inf: no ramp)")
        self.host = host
        self.port = port  # 0: a free port, chosen at the first start and kept
        self.watchdog_s = watchdog_s
        self.daemon = DriveDaemon(
            max_speed_mps, max_omega_radps, accel_mps2, alpha_radps2, speed_factor(speed_profile)
        )
        self._target = _ZERO  # the daemon's target: the command scaled and clamped
        self._lock = threading.Lock()
        self._server: _Server | None = None
        self._thread: threading.Thread | None = None
        self._pose = (0.0, 0.0, 0.0)
        self._velocity = (0.0, 0.0, 0.0)  # clamped command in force
        self._t = time.monotonic()  # the pose is integrated up to here
        self._last_command_t = -math.inf
        self._bumper = False
        self._seq = 0
        self._faults: list[Fault] = []
        self._commands: list[Command] = []
        self._watchdog_stops: list[float] = []
        self.requests: dict[str, int] = {}  # "METHOD /path" -> how many arrived

    @classmethod
    def like_controld3(cls, speed_profile: str | float = "normal", **options: Any) -> FakeRobotino:
        """A fake with the drive daemon's ramps (0.4 m/s^2, 180 deg/s^2) and the given
        speed profile; ``options`` as for the constructor."""
        options.setdefault("accel_mps2", DAEMON_ACCEL_MPS2)
        options.setdefault("alpha_radps2", DAEMON_ALPHA_RADPS2)
        return cls(speed_profile=speed_profile, **options)

    @property
    def max_speed_mps(self) -> float:
        return self.daemon.max_speed_mps

    @property
    def max_omega_radps(self) -> float:
        return self.daemon.max_omega_radps

    @property
    def ramped(self) -> bool:
        """Whether the velocity ramps (else it is the target at once)."""
        return math.isfinite(self.daemon.accel_mps2) or math.isfinite(self.daemon.alpha_radps2)

    def set_speed_profile(self, profile: str | float) -> None:
        """The daemon's ``[omnidrive] speed`` from now on (the next command is scaled by it)."""
        factor = speed_factor(profile)
        with self._lock:
            self._advance(time.monotonic())
            self.daemon = replace(self.daemon, factor=factor)

    # -- server lifecycle ----------------------------------------------------------
    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    @property
    def running(self) -> bool:
        return self._server is not None

    def start(self) -> FakeRobotino:
        """Serve (again) on the same port; returns self."""
        if self._server is not None:
            return self
        server = _Server((self.host, self.port), self)
        self.port = server.server_address[1]
        self._server = server
        self._thread = threading.Thread(
            target=server.serve_forever,
            kwargs={"poll_interval": 0.05},
            daemon=True,
            name=f"fake-robotino-{self.port}",
        )
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving and drop every open connection (clients then see refused
        connections until :meth:`start`). The pose and the records are kept."""
        server, self._server = self._server, None
        if server is None:
            return
        server.closing.set()  # slow answers in flight give up
        server.shutdown()
        server.server_close()
        with server.connections_lock:
            connections = list(server.connections)
        for conn in connections:
            with contextlib.suppress(OSError):
                conn.shutdown(socket.SHUT_RDWR)
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def restart(self) -> None:
        """Stop, then serve again on the same port."""
        self.stop()
        self.start()

    def __enter__(self) -> FakeRobotino:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- steering -------------------------------------------------------------------
    def set_bumper(self, contact: bool) -> None:
        with self._lock:
            self._bumper = bool(contact)

    def fail(self, status: int = 500, count: int | None = None, path: str | None = None) -> None:
        """Answer HTTP ``status`` to the next ``count`` requests (None: until cleared)."""
        self._add(Fault("error", count, path, status=status))

    def slow(self, delay_s: float, count: int | None = None, path: str | None = None) -> None:
        """Answer the next ``count`` requests only after ``delay_s``."""
        self._add(Fault("slow", count, path, delay_s=delay_s))

    def reset(self, count: int | None = None, path: str | None = None) -> None:
        """Reset the connection of the next ``count`` requests (a TCP RST, SO_LINGER 0)
        instead of answering them: a server that crashed mid-request. A reset command is
        not taken."""
        self._add(Fault("reset", count, path))

    def malformed(
        self, body: bytes | None = None, count: int | None = None, path: str | None = None
    ) -> None:
        """Answer the next ``count`` requests with ``body`` (default: a wrong type)."""
        self._add(Fault("malformed", count, path, body=body))

    def garbage(
        self, count: int | None = None, path: str | None = None, body: bytes = GARBAGE
    ) -> None:
        """Answer 200 OK with bytes that are neither UTF-8 nor JSON (a command is taken)."""
        self._add(Fault("garbage", count, path, body=body))

    def wrong_length(self, delta: int, count: int | None = None, path: str | None = None) -> None:
        """Declare a Content-Length ``delta`` bytes longer (> 0) or shorter (< 0) than the
        body sent."""
        if delta == 0:
            raise ValueError("delta must not be 0")
        self._add(Fault("length", count, path, length_delta=delta))

    def trickle(
        self, byte_delay_s: float = 0.02, count: int | None = None, path: str | None = None
    ) -> None:
        """Send each answer one byte at a time, ``byte_delay_s`` apart."""
        self._add(Fault("trickle", count, path, delay_s=byte_delay_s))

    def segmented(
        self, gap_s: float = 0.0, count: int | None = None, path: str | None = None
    ) -> None:
        """Send headers and body as two writes, ``gap_s`` apart, with Nagle's algorithm on."""
        self._add(Fault("segmented", count, path, delay_s=gap_s))

    def freeze_odometry(self, count: int | None = None) -> None:
        """Answer the odometry reading of now (pose, velocity, seq) to every later read."""
        self._add(Fault("frozen", count, ODOMETRY))

    def nan_odometry(self, field: str = "x", count: int | None = None) -> None:
        """Answer the odometry with ``field`` (x, y, rot, vx, vy, omega or seq) NaN."""
        names = ("x", "y", "rot", "vx", "vy", "omega", "seq")
        self._add(Fault("nan", count, ODOMETRY, field=names.index(field)))

    def clear_faults(self) -> None:
        with self._lock:
            self._faults.clear()

    def _add(self, fault: Fault) -> None:
        with self._lock:
            self._faults.append(fault)

    # -- observations ------------------------------------------------------------------
    @property
    def commands(self) -> list[Command]:
        """Every omnidrive command received, in order."""
        with self._lock:
            return list(self._commands)

    @property
    def last_command(self) -> Command | None:
        with self._lock:
            return self._commands[-1] if self._commands else None

    @property
    def watchdog_stops(self) -> list[float]:
        """Times (time.monotonic) at which the motors stopped because commands stopped
        arriving while the velocity was not zero."""
        with self._lock:
            self._advance(time.monotonic())
            return list(self._watchdog_stops)

    def pose(self) -> tuple[float, float, float]:
        """(x, y, yaw) now."""
        with self._lock:
            self._advance(time.monotonic())
            return self._pose

    def velocity(self) -> tuple[float, float, float]:
        """The body velocity in force now (zero after a watchdog stop, once ramped down)."""
        with self._lock:
            self._advance(time.monotonic())
            return self._velocity

    def target(self) -> tuple[float, float, float]:
        """The velocity the daemon ramps towards: the last command scaled and clamped (zero
        after a watchdog stop)."""
        with self._lock:
            self._advance(time.monotonic())
            return self._target

    # -- the model ---------------------------------------------------------------------
    def _advance(self, now: float) -> None:
        """Integrate the pose up to ``now``, applying the watchdog (lock held)."""
        if now <= self._t:
            return
        if any(self._velocity) or any(self._target):
            deadline = self._last_command_t + self.watchdog_s
            if now > deadline and any(self._target):
                self._move(max(self._t, deadline))
                self._set_target(_ZERO)
                self._watchdog_stops.append(deadline)
        self._move(now)

    def _set_target(self, target: tuple[float, float, float]) -> None:
        """A new target (lock held, pose integrated up to now); without ramps, in force."""
        self._target = target
        if not self.ramped:
            self._velocity = target

    def _move(self, until: float) -> None:
        """Integrate up to ``until``: at once while the velocity is the target, else in
        steps of RAMP_STEP_S with each step's mean velocity (the ramp is linear)."""
        while until > self._t:
            if self._velocity == self._target:
                self._pose = integrate(*self._pose, *self._velocity, until - self._t)
                self._t = until
                return
            dt = min(RAMP_STEP_S, until - self._t)
            v0 = self._velocity
            v1 = self.daemon.step(v0, self._target, dt)
            mean = ((v0[0] + v1[0]) / 2, (v0[1] + v1[1]) / 2, (v0[2] + v1[2]) / 2)
            self._pose = integrate(*self._pose, *mean, dt)
            self._velocity = v1
            self._t += dt

    # -- HTTP ----------------------------------------------------------------------------
    def _take_fault(self, path: str) -> Fault | None:
        with self._lock:
            for fault in self._faults:
                if fault.matches(path):
                    if fault.count is not None:
                        fault.count -= 1
                        if fault.count <= 0:
                            self._faults.remove(fault)
                    return fault
        return None

    def _handle(self, handler: _Handler, method: str) -> None:
        parts = urlsplit(handler.path)
        path = parts.path
        key = f"{method} {path}"
        try:
            length = int(handler.headers.get("Content-Length") or 0)
            body = handler.rfile.read(length) if length > 0 else b""
        except (OSError, ValueError):
            handler.close_connection = True
            return
        with self._lock:
            self.requests[key] = self.requests.get(key, 0) + 1
        fault = self._take_fault(path)
        slow = fault is not None and fault.kind == "slow"
        if slow and handler.server.closing.wait(fault.delay_s):  # type: ignore[union-attr]
            handler.close_connection = True
            return
        if fault is not None and fault.kind == "reset":
            handler.connection.setsockopt(
                socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0)
            )
            handler.close_connection = True
            with contextlib.suppress(OSError):
                handler.connection.close()  # with linger 0: an RST, not a FIN
            return
        if fault is not None and fault.kind == "error":
            self._respond(handler, fault.status, b'{"error": "injected fault"}')
            return
        status, answer = self._answer(method, path, parts.query, body)
        if fault is not None and status == 200:
            answer = self._spoil(fault, path, answer)
        self._respond(handler, status, answer, fault)

    def _spoil(self, fault: Fault, path: str, answer: bytes) -> bytes:
        """The answer a body fault makes of a good one."""
        if fault.kind == "malformed":
            return fault.body if fault.body is not None else DEFAULT_MALFORMED.get(path, b"{")
        if fault.kind == "garbage":
            return fault.body if fault.body is not None else GARBAGE
        if fault.kind == "frozen":
            with self._lock:
                if fault.body is None:
                    fault.body = answer
                return fault.body
        if fault.kind == "nan":
            value = json.loads(answer)
            value[fault.field] = math.nan
            return json.dumps(value).encode()
        return answer

    def _answer(self, method: str, path: str, query: str, body: bytes) -> tuple[int, bytes]:
        now = time.monotonic()
        if path == OMNIDRIVE and method in ("POST", "PUT"):
            try:
                value = json.loads(body)
                ok = (
                    isinstance(value, list)
                    and len(value) == 3
                    and all(
                        isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                        for v in value
                    )
                )
            except ValueError:
                ok = False
            if not ok:
                return 400, b'{"error": "expected [vx, vy, omega]"}'
            sid = parse_qs(query).get("sid", [""])[0]
            vx, vy, omega = (float(v) for v in value)
            with self._lock:
                self._advance(now)
                self._commands.append(Command(now, vx, vy, omega, sid))
                self._last_command_t = now
                self._set_target(self.daemon.target(vx, vy, omega))
            return 200, b"{}"
        if method != "GET":
            return 405, b'{"error": "method not allowed"}'
        with self._lock:
            self._advance(now)
            if path == ODOMETRY:
                self._seq += 1
                x, y, yaw = self._pose
                yaw = math.atan2(math.sin(yaw), math.cos(yaw))
                return 200, json.dumps([x, y, yaw, *self._velocity, self._seq]).encode()
            if path == BUMPER:
                return 200, json.dumps({"value": self._bumper}).encode()
        return 404, b'{"error": "not found"}'

    @staticmethod
    def _respond(handler: _Handler, status: int, body: bytes, fault: Fault | None = None) -> None:
        """Write the answer: in one write, or as ``fault`` says (module doc)."""
        kind = fault.kind if fault is not None else ""
        delta = fault.length_delta if fault is not None and kind == "length" else 0
        declared = max(0, len(body) + delta)
        try:
            phrase = HTTPStatus(status).phrase
        except ValueError:
            phrase = "Unknown"
        head = (
            f"HTTP/1.1 {status} {phrase}\r\nServer: fake-robotino\r\n"
            f"Date: {handler.date_time_string()}\r\nContent-Type: application/json\r\n"
            f"Content-Length: {declared}\r\n\r\n"
        ).encode("latin-1")
        closing = handler.server.closing
        try:
            sock = handler.connection
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 0 if kind == "segmented" else 1)
            if kind == "trickle":
                assert fault is not None
                data = head + body
                for i in range(len(data)):
                    handler.wfile.write(data[i : i + 1])
                    if closing.wait(fault.delay_s):
                        handler.close_connection = True
                        return
            elif kind == "segmented":
                assert fault is not None
                handler.wfile.write(head)
                if fault.delay_s > 0 and closing.wait(fault.delay_s):
                    handler.close_connection = True
                    return
                handler.wfile.write(body)
            else:
                handler.wfile.write(head + body)
        except OSError:  # the client gave up (timed out) or the server is stopping
            handler.close_connection = True


def main(argv: list[str] | None = None) -> int:
    """Serve until Ctrl-C or SIGTERM, printing the URL and each watchdog stop."""
    parser = argparse.ArgumentParser(
        prog="python -m robotapp.drivers.robotino.fake_rest_server",
        description="A fake Robotino REST server (odometry, bumper, omnidrive) for dry runs.",
    )
    parser.add_argument("--host", default="127.0.0.1", help="address to listen on")
    parser.add_argument("--port", type=int, default=8080, help="TCP port (0 = any free port)")
    parser.add_argument(
        "--watchdog-s", type=float, default=0.2, help="motors stop after this long without command"
    )
    parser.add_argument(
        "--speed-profile",
        default="normal",
        help="the drive daemon's [omnidrive] speed: normal, medium, slow, snake, or a factor "
        "in (0, 1] (every command is scaled by it)",
    )
    parser.add_argument(
        "--no-ramps",
        action="store_true",
        help="no acceleration ramps (default: the daemon's 0.4 m/s^2 and 180 deg/s^2)",
    )
    parser.add_argument(
        "--segmented",
        action="store_true",
        help="send headers and body of every answer as two writes with Nagle's algorithm on",
    )
    args = parser.parse_args(argv)
    try:
        profile: str | float = float(args.speed_profile)
    except ValueError:
        profile = args.speed_profile
    try:
        if args.no_ramps:
            robot = FakeRobotino(args.port, args.host, args.watchdog_s, speed_profile=profile)
        else:
            robot = FakeRobotino.like_controld3(
                profile, port=args.port, host=args.host, watchdog_s=args.watchdog_s
            )
    except ValueError as exc:
        print(f"--speed-profile: {exc}")
        return 2
    if args.segmented:
        robot.segmented()
    try:
        robot.start()
    except OSError as exc:
        print(f"cannot listen on {args.host}:{args.port}: {exc}")
        return 1
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    print(f"fake Robotino REST server on {robot.url} (Ctrl-C to stop)", flush=True)
    print(
        "  try: robotapp run --config config/dry-run.toml --set base.kind=robotino_rest "
        f"--set base.url={robot.url}",
        flush=True,
    )
    reported = 0
    while not done.wait(0.5):
        stops = robot.watchdog_stops
        for t in stops[reported:]:
            print(f"watchdog stop: no command for {robot.watchdog_s} s (t = {t:.3f})", flush=True)
        reported = len(stops)
    robot.stop()
    x, y, yaw = robot.pose()
    last = robot.last_command
    print(
        f"stopped: {len(robot.commands)} commands, {len(robot.watchdog_stops)} watchdog stops, "
        f"last command {None if last is None else (last.vx, last.vy, last.omega)}, "
        f"pose ({x:.3f} m, {y:.3f} m, {math.degrees(yaw):.1f} deg)",
        flush=True,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
