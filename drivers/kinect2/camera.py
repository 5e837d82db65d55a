"""The Kinect v2 camera: libfreenect2 in a device thread, frames handed to asyncio.

Contract, beyond :class:`~robotapp.drivers.camera.DepthCamera`'s:

- ``start()`` imports pylibfreenect2 (:class:`~robotapp.drivers.errors.DriverUnavailable` with
  the install hint when it cannot) and starts the device thread, which opens the
  device (:mod:`robotapp.drivers.kinect2.device`). It returns once the device is open and
  streaming; it raises :class:`~robotapp.drivers.errors.DriverError` saying what to check when
  opening failed or took longer than ``open_timeout_s``.
- The device thread reads each frame, turns it into metres
  (:mod:`robotapp.drivers.kinect2.registration`: qHD 960x540 or SD 512x424), checks it with
  :func:`~robotapp.common.types.depth_problem` (a bad one is counted in ``stats`` by reason,
  logged, and dropped) and puts it in a one-frame handoff; the event loop is woken
  with ``call_soon_threadsafe``. A frame that ``frames()`` has not taken when the
  next arrives is replaced (``stats.overwritten``): latest frame wins, nothing queues.
- A lost device (no frame within ``frame_timeout_s``, or an error from the binding)
  is logged once as a warning (the failed attempts after it at debug level only),
  counted (``stats.outages``, and each reopen attempt in ``stats.reconnects``),
  closed, and reopened after ``reconnect_initial_s``, the wait doubling after each
  failed attempt up to ``reconnect_max_s``, until it delivers a frame again (logged
  once) or ``stop()``. Meanwhile ``frames()`` just yields nothing: the app's
  perception goes stale and the motion governor stops the robot. ``state`` (and
  :attr:`status_text`) says "ok" or "reconnecting".
- A frame's ``seq`` counts the frames this camera has emitted (from 0, across
  restarts); ``stamp`` is ``clock.now()`` when the device thread received it (the
  clock must be safe to read from another thread: the monotonic one is; the virtual
  clock is only for the simulated world); ``source_stamp`` is the device's own
  timestamp in seconds; ``intrinsics`` come from the device's camera parameters;
  ``mount`` is the configured pose on the base. The camera does not know the
  odometry: ``odom`` is ``odom_source()`` once the composition has given that callable
  with :meth:`set_odometry_source` (read on the event loop when the frame is handed on),
  else the default ``Pose2D()``, as a frame without odometry has everywhere.
- ``stop()`` ends any iteration promptly and joins the device thread (which stops the
  streams and closes the device), at most ``frame_timeout_s`` + 1 s; idempotent.

The test seam: ``backend`` replaces the pylibfreenect2 module (an object with the
names listed in :mod:`robotapp.drivers.kinect2.device`); None, the default, imports the real
one at ``start()``. Without a Kinect v2 only that seam is exercised: the path through
the real pylibfreenect2 and libfreenect2 is untested here.
"""

from __future__ import annotations

import asyncio
import contextlib
import importlib
import logging
import threading
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from robotapp.common.limited_log import LimitedLogger
from robotapp.common.types import DepthFrame, Intrinsics, Pose2D, depth_problem
from robotapp.drivers.camera import CameraStats, DepthCamera
from robotapp.drivers.clock import Clock
from robotapp.drivers.errors import DriverError, DriverUnavailable
from robotapp.drivers.kinect2 import INSTALL_HINT
from robotapp.drivers.kinect2.config import Kinect2CameraConfig
from robotapp.drivers.kinect2.device import Kinect2Device
from robotapp.drivers.kinect2.registration import (
    bigdepth_to_qhd,
    qhd_intrinsics,
    sd_intrinsics,
    undistorted_to_sd,
)

log = logging.getLogger("robotapp.drivers.kinect2")


@dataclass
class Kinect2Stats(CameraStats):
    """The camera's counters plus the device's: ``outages`` (times the device was lost),
    ``reconnects`` (reopen attempts), ``overwritten`` (frames replaced in the handoff
    before ``frames()`` took them)."""

    outages: int = 0
    reconnects: int = 0
    overwritten: int = 0


@dataclass(frozen=True)
class _Captured:
    stamp: float
    depth: np.ndarray
    intrinsics: Intrinsics
    source_stamp: float


def import_backend() -> Any:
    """The pylibfreenect2 module; DriverUnavailable saying what to install if it cannot load."""
    try:
        return importlib.import_module("pylibfreenect2")
    except (ImportError, OSError) as exc:
        raise DriverUnavailable(
            f"kinect2: pylibfreenect2 cannot be imported ({exc}); {INSTALL_HINT}; "
            "libfreenect2's lib folder must be on LD_LIBRARY_PATH when it is installed "
            "under a prefix"
        ) from exc


def _describe(exc: BaseException) -> str:
    return str(exc) if isinstance(exc, DriverError) else f"{type(exc).__name__}: {exc}"


#: The Kinect v2 depth stream's fixed rate.
KINECT2_DEPTH_FPS = 30.0


class Kinect2Camera(DepthCamera):
    """A Kinect v2 through pylibfreenect2 (see the module docstring)."""

    def __init__(self, config: Kinect2CameraConfig, clock: Clock, *, backend: Any = None) -> None:
        super().__init__()
        self.stats: Kinect2Stats = Kinect2Stats()
        self.config = config
        self.clock = clock
        self.backend = backend
        #: stamps frames with the robot's odometry (set_odometry_source; None: Pose2D())
        self.odom_source: Callable[[], Pose2D] | None = None
        self.mount = config.mount()
        self.state = "stopped"
        self.serial = ""
        self.pipeline_name = ""
        self.intrinsics: Intrinsics | None = None
        self._thread: threading.Thread | None = None
        self._halt = threading.Event()
        self._lock = threading.Lock()
        self._slot: _Captured | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._wake = asyncio.Event()
        self._stopped = asyncio.Event()
        self._failure: str | None = None
        self._seq = 0
        self._bad_log = LimitedLogger(log)  # the first 5 bad frames, then one in 100

    # -- the interface's optional capabilities -------------------------------------
    checks_depth = True  # in the device thread, before the frame takes the handoff slot

    def set_odometry_source(self, source: Callable[[], Pose2D]) -> None:
        self.odom_source = source

    @property
    def nominal_fps(self) -> float:
        """30: the Kinect v2's depth stream runs at a fixed 30 Hz (libfreenect2 has no other
        mode), so the governor expects a frame every 1/30 s rather than learning the rate
        from frames that arrive (a device that drops most frames must not look like a slow
        one)."""
        return KINECT2_DEPTH_FPS

    @property
    def status_text(self) -> str | None:
        return self.state

    # -- lifecycle ----------------------------------------------------------------
    async def start(self) -> None:
        """Start the device thread and wait until the device is open (module docstring)."""
        if self._thread is not None and self._thread.is_alive():
            return
        backend = self.backend if self.backend is not None else import_backend()
        self._loop = asyncio.get_running_loop()
        self._halt = threading.Event()
        self._wake = asyncio.Event()
        self._stopped.clear()
        self._failure = None
        with self._lock:
            self._slot = None
        opened = threading.Event()
        outcome: list[str | None] = []
        self._thread = threading.Thread(
            target=self._run, args=(backend, opened, outcome), name="kinect2-device", daemon=True
        )
        self._thread.start()
        in_time = await asyncio.to_thread(opened.wait, self.config.open_timeout_s)
        problem = outcome[0] if outcome else None
        if not in_time:
            problem = (
                f"kinect2: the device did not open within {self.config.open_timeout_s:g} s "
                "([camera] open_timeout_s): check the USB 3 connection (docs/hardware.md)"
            )
        if problem is not None:
            await self.stop()
            raise DriverError(problem)
        self.state = "ok"

    async def stop(self) -> None:
        """End any iteration, stop the device thread (bounded wait). Idempotent."""
        self._stopped.set()
        self._halt.set()
        self._wake.set()
        thread, self._thread = self._thread, None
        self.state = "stopped"
        if thread is None or not thread.is_alive():
            return
        limit = self.config.frame_timeout_s + 1.0
        await asyncio.to_thread(thread.join, limit)
        if thread.is_alive():
            log.warning("kinect2: device thread still busy after %.1f s; left behind", limit)

    # -- frames -------------------------------------------------------------------
    async def frames(self) -> AsyncIterator[DepthFrame]:
        """The newest frame each time one arrives, until stop() (module docstring)."""
        if self._thread is None:
            raise DriverError("kinect2: frames() before start()")
        wake, stopped = self._wake, self._stopped
        while not stopped.is_set():
            if self._failure is not None:
                raise DriverError(self._failure)
            wake.clear()
            with self._lock:
                item, self._slot = self._slot, None
            if item is None:
                await wake.wait()
                continue
            odom = self.odom_source() if self.odom_source is not None else Pose2D()
            frame = DepthFrame(
                seq=self._seq,
                stamp=item.stamp,
                depth=item.depth,
                intrinsics=item.intrinsics,
                mount=self.mount,
                odom=odom,
                source_stamp=item.source_stamp,
            )
            self._seq += 1
            self.stats.frames += 1
            yield frame

    # -- the device thread ----------------------------------------------------------
    def _notify(self) -> None:
        loop = self._loop
        if loop is None:
            return
        with contextlib.suppress(RuntimeError):  # the loop closed during shutdown
            loop.call_soon_threadsafe(self._wake.set)

    def _open(self, backend: Any) -> Kinect2Device:
        cfg = self.config
        device = Kinect2Device(backend, cfg.serial, cfg.pipeline, cfg.output)
        try:
            device.open()
        except BaseException:
            device.close()
            raise
        if cfg.output == "sd":
            assert device.ir_params is not None
            self.intrinsics = sd_intrinsics(device.ir_params)
        else:
            assert device.color_params is not None
            self.intrinsics = qhd_intrinsics(device.color_params)
        self.serial = device.serial
        self.pipeline_name = device.pipeline_name
        log.info(
            "kinect2 %s open: packet pipeline %s (asked for %s), %s depth %dx%d",
            device.serial,
            device.pipeline_name,
            cfg.pipeline,
            cfg.output,
            self.intrinsics.width,
            self.intrinsics.height,
        )
        return device

    def _run(self, backend: Any, opened: threading.Event, outcome: list[str | None]) -> None:
        """The device thread: first open (reported to start()), then frames and reconnects."""
        try:
            device = self._open(backend)
        except Exception as exc:
            outcome.append(_describe(exc))
            opened.set()
            return
        outcome.append(None)
        opened.set()
        try:
            self._stream(backend, device)
        except Exception as exc:  # a bug, not a device: frames() raises it
            log.exception("kinect2: device thread failed")
            self._failure = f"kinect2: device thread failed: {exc!r}"
            self._notify()

    def _stream(self, backend: Any, device: Kinect2Device | None) -> None:
        cfg, halt = self.config, self._halt
        backoff = cfg.reconnect_initial_s
        lost: str | None = None
        attempts = 0
        try:
            while not halt.is_set():
                if device is None:  # lost: wait, then try to reopen
                    if halt.wait(backoff):
                        break
                    backoff = min(backoff * 2.0, cfg.reconnect_max_s)
                    attempts += 1
                    self.stats.reconnects += 1
                    try:
                        device = self._open(backend)
                    except Exception as exc:
                        log.debug("kinect2: reconnect attempt %d failed: %s", attempts, exc)
                    continue
                problem: str | None = None
                got: tuple[np.ndarray, float] | None = None
                try:
                    got = device.read(cfg.frame_timeout_s, halt)
                    if got is None:
                        problem = f"no frame within {cfg.frame_timeout_s:g} s"
                except Exception as exc:
                    problem = _describe(exc)
                if halt.is_set():
                    break
                if problem is not None or got is None:
                    if lost is None:
                        lost = problem
                        self.stats.outages += 1
                        self.state = "reconnecting"
                        log.warning(
                            "kinect2 %s lost (%s); reconnecting in %.3g s, then backing off up "
                            "to %.3g s",
                            self.serial,
                            problem,
                            backoff,
                            cfg.reconnect_max_s,
                        )
                    else:
                        log.debug("kinect2: still lost: %s", problem)
                    device.close()
                    device = None
                    continue
                if lost is not None:
                    log.info(
                        "kinect2 %s back after %d reconnect attempt(s) (was: %s)",
                        self.serial,
                        attempts,
                        lost,
                    )
                    lost, attempts, backoff = None, 0, cfg.reconnect_initial_s
                    self.state = "ok"
                self._deliver(*got)
        finally:
            if device is not None:
                device.close()

    def _deliver(self, depth_mm: np.ndarray, source_stamp: float) -> None:
        """Convert, check and hand over one frame (device thread)."""
        stamp = self.clock.now()
        cfg, intrinsics = self.config, self.intrinsics
        assert intrinsics is not None
        convert = undistorted_to_sd if cfg.output == "sd" else bigdepth_to_qhd
        try:
            depth = convert(depth_mm, cfg.min_depth_m, cfg.max_depth_m)
        except ValueError as exc:
            problem: str | None = str(exc)
        else:
            problem = depth_problem(depth, intrinsics)
        if problem is not None:
            self.stats.count_bad(problem)
            self._bad_log.warning(
                "kinect2: frame dropped: %s (%d bad so far)", problem, self.stats.bad_frames
            )
            return
        captured = _Captured(stamp, depth, intrinsics, source_stamp)
        with self._lock:
            if self._slot is not None:
                self.stats.overwritten += 1
            self._slot = captured
        self._notify()
