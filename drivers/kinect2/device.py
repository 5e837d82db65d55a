"""One open Kinect v2 through pylibfreenect2: packet pipeline, frame listener, registration.

Every call here blocks (USB, the depth decoder) and runs on the camera's device
thread (:mod:`robotapp.drivers.kinect2.camera`), never on the event loop's.

``backend`` is the pylibfreenect2 module, or in tests an object with the same
names. The names used, and nothing else, are: ``Freenect2`` (``enumerateDevices``,
``getDeviceSerialNumber``, ``openDevice(serial, pipeline=...)``),
``SyncMultiFrameListener(types)`` (``hasNewFrame``, ``waitForNewFrame``,
``release``), ``FrameType`` (``Color``, ``Depth``), ``Frame(width, height, 4)``
(``asarray(numpy.float32)``, ``timestamp``), ``Registration(ir_params,
color_params)`` (``apply(color, depth, undistorted, registered, bigdepth=...)``,
``undistortDepth(depth, undistorted)``), the device (``setColorFrameListener``,
``setIrAndDepthFrameListener``, ``startStreams(rgb, depth)`` or else ``start``,
``getColorCameraParams``, ``getIrCameraParams``, ``stop``, ``close``) and the pipeline
classes of :data:`PIPELINE_CLASSES`.

Two traps of pylibfreenect2 this module steps around:

- ``openDevice`` does not check libfreenect2's answer: a device that cannot be opened
  comes back as an object whose first use crashes the process. So the devices are
  enumerated first and only a listed serial is opened (an empty serial, which
  libfreenect2 reports when it cannot read the device, usually for lack of
  permission, is refused with the udev hint).
- ``waitForNewFrame`` has no timeout. It is called only once ``hasNewFrame()`` says a
  frame is there; :meth:`Kinect2Device.read` polls that, so a silent device gives
  ``None`` after the timeout instead of hanging the thread.

libfreenect2's OpenGL pipeline ends the process (``exit(-1)``) when it cannot create
its hidden window, so it is only tried where a display is set (``DISPLAY`` or
``WAYLAND_DISPLAY``).
"""

from __future__ import annotations

import logging
import os
import threading
import time
from typing import Any

import numpy as np

from robotapp.drivers.errors import DriverError
from robotapp.drivers.kinect2.registration import (
    BIGDEPTH_HEIGHT,
    BIGDEPTH_WIDTH,
    SD_HEIGHT,
    SD_WIDTH,
    CameraParams,
)

log = logging.getLogger("robotapp.drivers.kinect2")

#: pipeline name -> pylibfreenect2 class; "auto" tries them in this order
PIPELINE_CLASSES: dict[str, str] = {
    "cuda": "CudaPacketPipeline",
    "opencl": "OpenCLPacketPipeline",
    "opengl": "OpenGLPacketPipeline",
    "cpu": "CpuPacketPipeline",
}

#: how often read() asks the listener whether a frame is there
POLL_S = 0.002

#: libfreenect2 frame timestamps count roughly 0.1 ms
TIMESTAMP_UNIT_S = 1e-4


def _text(value: Any) -> str:
    return value.decode("utf-8", "replace") if isinstance(value, bytes) else str(value)


def _has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def make_pipeline(backend: Any, choice: str) -> tuple[Any, str]:
    """(pipeline object, its name) for ``choice`` ("auto" or a name of PIPELINE_CLASSES);
    DriverError saying why when none can be made."""
    names = list(PIPELINE_CLASSES) if choice == "auto" else [choice]
    if choice not in ("auto", *PIPELINE_CLASSES):
        raise DriverError(f"kinect2: unknown packet pipeline {choice!r}")
    why: list[str] = []
    for name in names:
        cls = getattr(backend, PIPELINE_CLASSES[name], None)
        if cls is None:
            why.append(f"{name}: pylibfreenect2 was built without it")
            continue
        if name == "opengl" and not _has_display():
            why.append(
                f"{name}: no DISPLAY or WAYLAND_DISPLAY (libfreenect2's OpenGL pipeline ends "
                "the process without one)"
            )
            continue
        try:
            return cls(), name
        except Exception as exc:  # a binding may refuse; libfreenect2 itself only logs
            why.append(f"{name}: {exc}")
    raise DriverError(
        "kinect2: no usable packet pipeline (" + "; ".join(why) + "); set [camera] pipeline "
        'to one that pylibfreenect2 was built with, e.g. "cpu"'
    )


class Kinect2Device:
    """One open session with a Kinect v2 (see the module docstring).

    ``output`` "qhd" reads colour + depth and registers them (bigdepth, 1082x1920 mm);
    "sd" reads depth only and undistorts it (424x512 mm). After :meth:`open`,
    ``pipeline_name``, ``serial``, ``color_params`` and ``ir_params`` say what was opened.
    """

    def __init__(self, backend: Any, serial: str, pipeline: str, output: str) -> None:
        self.backend = backend
        self.wanted_serial = serial
        self.pipeline_choice = pipeline
        self.output = output
        self.serial = ""
        self.pipeline_name = ""
        self.color_params: CameraParams | None = None
        self.ir_params: CameraParams | None = None
        self._context: Any = None
        self._device: Any = None
        self._listener: Any = None
        self._registration: Any = None
        self._undistorted: Any = None
        self._registered: Any = None
        self._bigdepth: Any = None
        self._started = False

    # -- open / close -------------------------------------------------------------
    def open(self) -> None:
        """Find, open and start the device; DriverError saying what to check if it fails."""
        fn2 = self.backend
        self._context = fn2.Freenect2()
        count = int(self._context.enumerateDevices())
        if count <= 0:
            raise DriverError(
                "kinect2: no Kinect v2 found: check its power supply, the USB 3 cable and "
                "port, and the udev rule (docs/hardware.md)"
            )
        listed = [self._context.getDeviceSerialNumber(i) for i in range(count)]
        serials = [_text(s) for s in listed]
        wanted = self.wanted_serial or serials[0]
        if wanted not in serials:
            raise DriverError(
                f"kinect2: no Kinect v2 with serial {wanted!r}; connected: "
                f"{', '.join(repr(s) for s in serials)} ([camera] serial)"
            )
        if not wanted:
            raise DriverError(
                "kinect2: the Kinect v2 found cannot be read (empty serial number): usually "
                "no permission on the USB device: install the udev rule (docs/hardware.md) "
                "and plug it in again"
            )
        pipeline, self.pipeline_name = make_pipeline(fn2, self.pipeline_choice)
        device = self._context.openDevice(listed[serials.index(wanted)], pipeline=pipeline)
        self._device = device
        self.serial = wanted
        sd = self.output == "sd"
        types = fn2.FrameType.Depth if sd else (fn2.FrameType.Color | fn2.FrameType.Depth)
        self._listener = fn2.SyncMultiFrameListener(types)
        if not sd:
            device.setColorFrameListener(self._listener)
        device.setIrAndDepthFrameListener(self._listener)
        if hasattr(device, "startStreams"):
            device.startStreams(rgb=not sd, depth=True)
        else:  # pylibfreenect2 before startStreams: both streams
            device.start()
        self._started = True
        self.color_params = CameraParams.of(device.getColorCameraParams())
        self.ir_params = CameraParams.of(device.getIrCameraParams())
        self._registration = fn2.Registration(
            device.getIrCameraParams(), device.getColorCameraParams()
        )
        self._undistorted = fn2.Frame(SD_WIDTH, SD_HEIGHT, 4)
        if not sd:
            self._registered = fn2.Frame(SD_WIDTH, SD_HEIGHT, 4)
            self._bigdepth = fn2.Frame(BIGDEPTH_WIDTH, BIGDEPTH_HEIGHT, 4)

    def close(self) -> None:
        """Stop the streams and close the device; each step is tried, errors are logged."""
        device, self._device = self._device, None
        if device is not None:
            if self._started:
                try:
                    device.stop()
                except Exception as exc:
                    log.debug("kinect2: stop failed: %s", exc)
            try:
                device.close()
            except Exception as exc:
                log.debug("kinect2: close failed: %s", exc)
        self._started = False
        self._listener = self._registration = None
        self._context = None

    # -- frames -------------------------------------------------------------------
    def read(self, timeout_s: float, stop: threading.Event) -> tuple[np.ndarray, float] | None:
        """The next frame as (depth in mm, device timestamp in s): bigdepth (1082, 1920) for
        "qhd", the undistorted image (424, 512) for "sd", both still mirrored as libfreenect2
        gives them (registration.py flips them). None when no frame came within
        ``timeout_s`` or ``stop`` was set. Errors of the binding propagate."""
        listener = self._listener
        if listener is None:
            raise DriverError("kinect2: read() on a closed device")
        deadline = time.monotonic() + timeout_s
        while not listener.hasNewFrame():
            if stop.is_set() or time.monotonic() >= deadline:
                return None
            time.sleep(POLL_S)
        frames = listener.waitForNewFrame()
        try:
            depth = frames["depth"]
            stamp = float(getattr(depth, "timestamp", 0)) * TIMESTAMP_UNIT_S
            if self.output == "sd":
                self._registration.undistortDepth(depth, self._undistorted)
                out = self._undistorted
            else:
                self._registration.apply(
                    frames["color"],
                    depth,
                    self._undistorted,
                    self._registered,
                    enable_filter=True,  # bigdepth is the filter's z-buffer: only written so
                    bigdepth=self._bigdepth,
                )
                out = self._bigdepth
            # a copy: the frame's memory is reused by the next apply()
            return np.array(out.asarray(np.float32), dtype=np.float32, copy=True), stamp
        finally:
            listener.release(frames)
