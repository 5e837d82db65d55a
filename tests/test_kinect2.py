"""The Kinect v2 camera: bigdepth -> qHD metres and intrinsics, the config check when
pylibfreenect2 is missing, and the device thread (handoff, reconnect with backoff)
against a fake pylibfreenect2 (the real library and device are not tested here)."""

from __future__ import annotations

import asyncio
import importlib.util
import logging
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from robotapp import cli
from robotapp.common.types import DepthFrame, Intrinsics, Pose2D, depth_problem
from robotapp.drivers.clock import MonotonicClock
from robotapp.drivers.errors import DriverError, DriverUnavailable
from robotapp.drivers.kinect2 import registration as reg
from robotapp.drivers.kinect2.camera import Kinect2Camera
from robotapp.drivers.kinect2.config import Kinect2CameraConfig
from robotapp.runtime.config import ConfigError, load_config

# A Kinect v2's parameters as the device reports them (native, mirrored image).
COLOR = reg.CameraParams(fx=1060.7, fy=1061.2, cx=955.3, cy=542.9)
IR = reg.CameraParams(fx=365.5, fy=365.5, cx=257.1, cy=206.4)

HERE = Path(__file__).resolve().parent


# -- registration: bigdepth -> qHD ---------------------------------------------------------
def _bigdepth(value_mm: float = 2000.0) -> np.ndarray:
    return np.full((reg.BIGDEPTH_HEIGHT, reg.BIGDEPTH_WIDTH), value_mm, np.float32)


def test_padding_rows_dropped_and_qhd_size() -> None:
    big = np.empty((reg.BIGDEPTH_HEIGHT, reg.BIGDEPTH_WIDTH), np.float32)
    big[:] = (1000.0 + np.arange(reg.BIGDEPTH_HEIGHT, dtype=np.float32))[:, None]
    big[0] = big[-1] = 3333.0  # the padding rows: never seen
    qhd = reg.bigdepth_to_qhd(big, 0.5, 4.5)
    assert qhd.shape == (540, 960) and qhd.dtype == np.float32
    # qHD row i is colour row 2i, which is bigdepth row 2i + 1
    expected_mm = 1000.0 + 2.0 * np.arange(540) + 1.0
    np.testing.assert_allclose(qhd[:, 0], expected_mm / 1000.0, rtol=1e-6)
    assert not np.isclose(qhd, 3.333).any()
    assert depth_problem(qhd, reg.qhd_intrinsics(COLOR)) is None


def test_a_tilted_plane_is_kept_where_the_qhd_intrinsics_put_it() -> None:
    """A plane n . p = d in the (true, unmirrored) optical frame, written into bigdepth at
    the native (mirrored) pixels the device parameters give, comes back on the plane when
    the qHD pixels are back-projected with the qHD intrinsics. The plane leans sideways, so
    a missing flip or a wrong cx' would show."""
    n, d = np.array([0.35, -0.25, 1.0]), 3.0
    vn, un = np.mgrid[0 : reg.COLOR_HEIGHT, 0 : reg.COLOR_WIDTH].astype(np.float64)
    x_true = -(un - COLOR.cx) / COLOR.fx  # native column un is mirrored
    y = (vn - COLOR.cy) / COLOR.fy
    z = d / (n[0] * x_true + n[1] * y + n[2])
    big = _bigdepth(reg.BIGDEPTH_EMPTY_MM)
    big[1:-1] = (z * 1000.0).astype(np.float32)
    qhd = reg.bigdepth_to_qhd(big, 0.5, 8.0)
    intr = reg.qhd_intrinsics(COLOR)
    v, u = np.mgrid[0:540, 0:960].astype(np.float64)
    valid = qhd > 0
    assert valid.mean() > 0.9
    zq = qhd[valid].astype(np.float64)
    pts = np.stack(
        [(u[valid] - intr.cx) * zq / intr.fx, (v[valid] - intr.cy) * zq / intr.fy, zq], axis=1
    )
    residual = pts @ n - d
    assert np.abs(residual).max() < 1e-4  # m: float32 rounding only


def test_invalid_pixels_become_zero_never_nan() -> None:
    big = _bigdepth(2000.0)
    bad = {
        (1, 1919): np.inf,  # qHD (0, 0): bigdepth row 1, native column 1919
        (1, 1917): np.nan,
        (1, 1915): 0.0,
        (1, 1913): -5.0,
        (1, 1911): reg.BIGDEPTH_EMPTY_MM,  # libfreenect2's "nothing landed here"
        (1, 1909): 400.0,  # nearer than min_depth_m
        (1, 1907): 4600.0,  # farther than max_depth_m
    }
    for (r, c), value in bad.items():
        big[r, c] = value
    qhd = reg.bigdepth_to_qhd(big, 0.5, 4.5)
    assert np.isfinite(qhd).all()
    np.testing.assert_array_equal(qhd[0, :7], np.zeros(7, np.float32))
    assert (qhd[0, 7:] == 2.0).all() and (qhd[1:] == 2.0).all()
    assert not reg.bigdepth_to_qhd(_bigdepth(np.inf), 0.5, 4.5).any()


def test_depth_edges_are_not_blended() -> None:
    """Two surfaces (1.5 m and 4 m) in a random pattern: every qHD value is one of them."""
    rng = np.random.default_rng(7)
    big = np.full((1082, 1920), 4000.0, np.float32)
    big[:, 901:] = 1500.0  # one straight edge, between two sampled columns
    big[:, 300:700] = np.where(rng.random((1082, 400)) < 0.5, 1500.0, 4000.0)  # many edges
    qhd = reg.bigdepth_to_qhd(big, 0.5, 4.5)
    assert set(np.unique(qhd).tolist()) == {1.5, 4.0}


def test_a_point_lands_at_half_its_full_hd_coordinates() -> None:
    hd, q = reg.hd_intrinsics(COLOR), reg.qhd_intrinsics(COLOR)
    assert (hd.width, hd.height, q.width, q.height) == (1920, 1080, 960, 540)
    assert hd.cx == pytest.approx(1919 - COLOR.cx) and hd.cy == COLOR.cy
    assert (q.fx, q.fy, q.cx, q.cy) == pytest.approx((hd.fx / 2, hd.fy / 2, hd.cx / 2, hd.cy / 2))
    rng = np.random.default_rng(3)
    for x, y, z in zip(
        rng.uniform(-2, 2, 20), rng.uniform(-1, 1, 20), rng.uniform(1, 6, 20), strict=True
    ):
        u_hd, v_hd = hd.fx * x / z + hd.cx, hd.fy * y / z + hd.cy
        u_q, v_q = q.fx * x / z + q.cx, q.fy * y / z + q.cy
        assert (u_q, v_q) == pytest.approx((u_hd / 2, v_hd / 2))
    # and through the image: a point seen at HD pixel (2j, 2i) is in qHD pixel (j, i)
    j, i = 611, 137
    x, y, z = (2 * j - hd.cx) / hd.fx * 2.5, (2 * i - hd.cy) / hd.fy * 2.5, 2.5
    big = _bigdepth(4000.0)
    native_col = 1919 - round(hd.fx * x / z + hd.cx)
    big[1 + round(hd.fy * y / z + hd.cy), native_col] = 2500.0
    qhd = reg.bigdepth_to_qhd(big, 0.5, 4.5)
    assert list(zip(*np.nonzero(qhd == 2.5), strict=True)) == [(i, j)]


def test_sd_path_flips_and_uses_the_ir_parameters() -> None:
    und = np.full((424, 512), 3000.0, np.float32)
    und[100, 10] = 1200.0
    sd = reg.undistorted_to_sd(und, 0.5, 4.5)
    assert sd.shape == (424, 512) and sd[100, 501] == pytest.approx(1.2)
    intr = reg.sd_intrinsics(IR)
    assert (intr.width, intr.height, intr.fx, intr.fy) == (512, 424, IR.fx, IR.fy)
    assert (intr.cx, intr.cy) == pytest.approx((511 - IR.cx, IR.cy))


def test_wrong_shapes_are_refused_with_the_expected_size() -> None:
    with pytest.raises(ValueError, match="bigdepth must be 1920x1082"):
        reg.bigdepth_to_qhd(np.zeros((1080, 1920), np.float32), 0.5, 4.5)
    with pytest.raises(ValueError, match="512x424"):
        reg.undistorted_to_sd(np.zeros((512, 424), np.float32), 0.5, 4.5)
    with pytest.raises(ValueError, match="focal"):
        reg.CameraParams(fx=0.0, fy=1.0, cx=0.0, cy=0.0)


# -- configuration -------------------------------------------------------------------------
KINECT_TOML = """
[camera]
kind = "kinect2"
pipeline = "cpu"
mount_z_m = 1.1
mount_pitch_deg = 10.0

[perception]
kind = "passthrough"
"""


def test_kinect2_kind_is_refused_when_pylibfreenect2_is_missing(tmp_path: Path) -> None:
    assert importlib.util.find_spec("pylibfreenect2") is None  # absent in this virtualenv
    path = tmp_path / "robot.toml"
    path.write_text(KINECT_TOML)
    with pytest.raises(ConfigError) as err:
        load_config(path)
    text = str(err.value)
    assert text.startswith(f'{path}: [camera] kind = "kinect2"')
    assert "pylibfreenect2 is not installed" in text
    assert "'robotapp[kinect]'" in text and "docs/hardware.md" in text


def test_check_config_exits_2_naming_camera_kind(capsys: pytest.CaptureFixture[str]) -> None:
    code = cli.main(["check-config", "config/dry-run.toml", "--set", "camera.kind=kinect2"])
    assert code == 2
    err = capsys.readouterr().err
    assert '--set camera.kind=kinect2: [camera] kind = "kinect2"' in err
    assert "extra `kinect`" in err


def _pretend_installed(monkeypatch: pytest.MonkeyPatch) -> None:
    real = importlib.util.find_spec

    def find_spec(name: str, *args: Any) -> Any:
        return object() if name == "pylibfreenect2" else real(name, *args)

    monkeypatch.setattr(importlib.util, "find_spec", find_spec)


def test_with_pylibfreenect2_the_kinect2_options_validate(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _pretend_installed(monkeypatch)
    path = tmp_path / "robot.toml"
    path.write_text(KINECT_TOML)
    config = load_config(path)
    assert config.camera.kind == "kinect2"
    options = config.camera.options
    assert (options.pipeline, options.output, options.serial) == ("cpu", "qhd", "")
    assert options.mount().z == 1.1 and options.mount().pitch == pytest.approx(np.radians(10))
    with pytest.raises(ConfigError, match=r"\[camera\] pipeline = \"vulkan\" is not allowed"):
        load_config(path, ["camera.pipeline=vulkan"])
    with pytest.raises(ConfigError, match=r"--set camera.min_depth_m=5.*must be less than"):
        load_config(path, ["camera.min_depth_m=5.0"])


# -- a fake pylibfreenect2 -----------------------------------------------------------------
@dataclass
class Hub:
    """What the fake library sees: connected devices, whether they deliver, the scene."""

    connected: int = 1
    delivering: bool = True
    fail_reads: int = 0  # the next n waitForNewFrame() calls raise
    zero_frames: int = 0  # the next n frames carry no depth at all
    fps: float = 100.0
    serial: bytes = b"018154141947"
    enumerations: list[float] = field(default_factory=list)
    opened: int = 0
    closed: int = 0
    produced: int = 0
    lock: threading.Lock = field(default_factory=threading.Lock)


class FakeFrame:
    def __init__(self, width: int, height: int, bytes_per_pixel: int) -> None:
        assert bytes_per_pixel == 4
        self.width, self.height = width, height
        self.array = np.zeros((height, width), np.float32)
        self.timestamp = 0

    def asarray(self, dtype: Any) -> np.ndarray:
        assert dtype is np.float32
        return self.array


def make_backend(hub: Hub, pipelines: tuple[str, ...] = ("CpuPacketPipeline",)) -> Any:
    """A module-like object with the pylibfreenect2 names robotapp.drivers.kinect2.device uses."""

    class FrameType:
        Color, Ir, Depth = 1, 2, 4

    class Listener:
        def __init__(self, types: int) -> None:
            self.types = types
            self.device: Any = None
            self.last = 0.0
            self.released = 0

        def hasNewFrame(self) -> bool:
            dev = self.device
            ok = dev is not None and dev.streaming and hub.delivering and hub.connected > 0
            return ok and time.monotonic() - self.last >= 1.0 / hub.fps

        def waitForNewFrame(self) -> dict[str, Any]:
            self.last = time.monotonic()
            if hub.fail_reads > 0:
                hub.fail_reads -= 1
                raise RuntimeError("LIBUSB_ERROR_NO_DEVICE")
            with hub.lock:
                hub.produced += 1
                k = hub.produced
            depth = FakeFrame(512, 424, 4)
            depth.timestamp = k * 333  # 0.1 ms ticks
            depth.array[:] = 0.0 if hub.zero_frames > 0 else 1000.0 + k
            hub.zero_frames = max(0, hub.zero_frames - 1)
            return {"color": FakeFrame(1920, 1080, 4), "depth": depth}

        def release(self, frames: dict[str, Any]) -> None:
            self.released += 1

    class Registration:
        def __init__(self, ir: Any, color: Any) -> None:
            assert ir.fx == IR.fx and color.fx == COLOR.fx

        def apply(self, color, depth, undistorted, registered, enable_filter, bigdepth):
            assert enable_filter and (bigdepth.width, bigdepth.height) == (1920, 1082)
            bigdepth.array[:] = depth.array[0, 0]  # the frame's depth everywhere
            bigdepth.array[0] = bigdepth.array[-1] = reg.BIGDEPTH_EMPTY_MM

        def undistortDepth(self, depth, undistorted) -> None:
            undistorted.array[:] = depth.array

    class Device:
        def __init__(self) -> None:
            self.streaming = False
            self.listeners: list[Any] = []

        def setColorFrameListener(self, listener: Listener) -> None:
            self.listeners.append(listener)

        def setIrAndDepthFrameListener(self, listener: Listener) -> None:
            listener.device = self
            self.listeners.append(listener)

        def startStreams(self, rgb: bool, depth: bool) -> None:
            self.streaming = True

        def getColorCameraParams(self) -> Any:
            return SimpleNamespace(fx=COLOR.fx, fy=COLOR.fy, cx=COLOR.cx, cy=COLOR.cy)

        def getIrCameraParams(self) -> Any:
            return SimpleNamespace(fx=IR.fx, fy=IR.fy, cx=IR.cx, cy=IR.cy)

        def stop(self) -> None:
            self.streaming = False

        def close(self) -> None:
            hub.closed += 1

    class Freenect2:
        def enumerateDevices(self) -> int:
            hub.enumerations.append(time.monotonic())
            return hub.connected

        def getDeviceSerialNumber(self, index: int) -> bytes:
            return hub.serial

        def openDevice(self, serial: bytes, pipeline: Any = None) -> Device:
            assert serial == hub.serial and pipeline is not None
            hub.opened += 1
            return Device()

    names: dict[str, Any] = {
        "FrameType": FrameType,
        "Frame": FakeFrame,
        "SyncMultiFrameListener": Listener,
        "Registration": Registration,
        "Freenect2": Freenect2,
    }
    for name in pipelines:
        names[name] = type(name, (), {})
    return SimpleNamespace(**names)


def fast_config(**overrides: Any) -> Kinect2CameraConfig:
    values: dict[str, Any] = {
        "frame_timeout_s": 0.1,
        "reconnect_initial_s": 0.02,
        "reconnect_max_s": 0.08,
        "open_timeout_s": 2.0,
        "mount_z_m": 1.2,
    }
    values.update(overrides)
    return Kinect2CameraConfig(**values)


async def take(camera: Kinect2Camera, n: int, timeout: float = 2.0) -> list[DepthFrame]:
    frames: list[DepthFrame] = []
    async with asyncio.timeout(timeout):
        async for frame in camera:
            frames.append(frame)
            if len(frames) == n:
                break
    return frames


# -- the camera --------------------------------------------------------------------------
async def test_frames_come_through_with_qhd_intrinsics_and_the_mount(
    caplog: pytest.LogCaptureFixture,
) -> None:
    caplog.set_level(logging.INFO, logger="robotapp.drivers.kinect2")
    hub = Hub()
    camera = Kinect2Camera(fast_config(), MonotonicClock(), backend=make_backend(hub))
    camera.odom_source = lambda: Pose2D(1.0, 2.0, 0.5)
    await camera.start()
    try:
        frames = await take(camera, 3)
    finally:
        await camera.stop()
    assert [f.seq for f in frames] == [0, 1, 2]
    for frame in frames:
        assert frame.depth.shape == (540, 960)
        assert depth_problem(frame.depth, frame.intrinsics) is None
        assert frame.intrinsics == reg.qhd_intrinsics(COLOR)
        assert frame.mount.z == 1.2 and frame.odom == Pose2D(1.0, 2.0, 0.5)
    # the depth values are the frames' own (1000 + k mm), newer ones later
    depths = [float(f.depth[0, 0]) for f in frames]
    assert depths == sorted(depths) and all(1.0 < d < 1.5 for d in depths)
    assert camera.pipeline_name == "cpu" and camera.stats.frames == 3
    assert any("packet pipeline cpu (asked for auto)" in r.getMessage() for r in caplog.records)
    assert hub.closed == hub.opened == 1  # stop() closed the device
    # the governor's frame deadline: the fixed 30 Hz stream, never learnt from arrivals
    assert camera.nominal_fps == 30.0


async def test_a_device_that_stops_delivering_is_reopened_with_backoff(
    caplog: pytest.LogCaptureFixture,
) -> None:
    caplog.set_level(logging.DEBUG, logger="robotapp.drivers.kinect2")
    hub = Hub()
    cfg = fast_config()
    camera = Kinect2Camera(cfg, MonotonicClock(), backend=make_backend(hub))
    await camera.start()
    try:
        await take(camera, 2)
        hub.delivering = False  # frames stop: then the device is gone for a while
        hub.connected = 0
        lost_at = time.monotonic()
        while camera.state != "reconnecting":
            assert time.monotonic() - lost_at < 1.0
            await asyncio.sleep(0.01)
        await asyncio.sleep(0.35)
        hub.connected, hub.delivering = 1, True
        again = await take(camera, 2)
    finally:
        await camera.stop()
    assert camera.state == "stopped" and len(again) == 2
    assert camera.stats.outages == 1 and camera.stats.reconnects >= 3
    assert hub.opened >= 2
    # detection took about one frame timeout
    attempts = hub.enumerations[1:]  # [0] was the first open
    assert attempts[0] - lost_at >= cfg.frame_timeout_s + cfg.reconnect_initial_s * 0.9
    # the waits between attempts double from reconnect_initial_s up to reconnect_max_s
    gaps = np.diff(attempts)
    expected = [
        min(cfg.reconnect_initial_s * 2 ** (k + 1), cfg.reconnect_max_s) for k in range(len(gaps))
    ]
    assert all(g >= 0.9 * e for g, e in zip(gaps, expected, strict=True)), (gaps, expected)
    assert len(attempts) <= 8  # 0.45 s of outage: no busy retrying
    warnings = [r for r in caplog.records if r.levelname == "WARNING"]
    assert len(warnings) == 1 and "lost (no frame within 0.1 s)" in warnings[0].getMessage()
    assert any("back after" in r.getMessage() for r in caplog.records if r.levelname == "INFO")


async def test_an_error_while_reading_counts_as_lost_and_recovers() -> None:
    hub = Hub()
    camera = Kinect2Camera(fast_config(), MonotonicClock(), backend=make_backend(hub))
    await camera.start()
    try:
        await take(camera, 1)
        hub.fail_reads = 1
        frames = await take(camera, 2)
    finally:
        await camera.stop()
    assert len(frames) == 2 and camera.stats.outages == 1 and hub.opened == 2


async def test_bad_frames_are_counted_and_dropped_not_raised() -> None:
    hub = Hub(zero_frames=3)
    camera = Kinect2Camera(fast_config(), MonotonicClock(), backend=make_backend(hub))
    await camera.start()
    try:
        frames = await take(camera, 2)
    finally:
        await camera.stop()
    assert all(f.depth.any() for f in frames)
    assert camera.stats.bad_frames == 3
    assert camera.stats.bad_reasons == {"depth has no valid reading (all zero)": 3}


async def test_a_slow_consumer_gets_the_newest_frame() -> None:
    hub = Hub()
    camera = Kinect2Camera(fast_config(), MonotonicClock(), backend=make_backend(hub))
    await camera.start()
    try:
        await asyncio.sleep(0.2)  # ~20 frames arrive while nobody takes them
        (frame,) = await take(camera, 1)
        produced = hub.produced
    finally:
        await camera.stop()
    assert camera.stats.overwritten >= 5
    assert frame.source_stamp is not None
    assert frame.source_stamp >= (produced - 2) * 333 * 1e-4  # one of the last frames


async def test_sd_output_uses_the_depth_camera() -> None:
    hub = Hub()
    camera = Kinect2Camera(fast_config(output="sd"), MonotonicClock(), backend=make_backend(hub))
    await camera.start()
    try:
        (frame,) = await take(camera, 1)
    finally:
        await camera.stop()
    assert frame.depth.shape == (424, 512) and frame.intrinsics == reg.sd_intrinsics(IR)


async def test_start_fails_clearly_without_a_device() -> None:
    hub = Hub(connected=0)
    camera = Kinect2Camera(fast_config(), MonotonicClock(), backend=make_backend(hub))
    with pytest.raises(DriverError, match=r"no Kinect v2 found.*udev rule"):
        await camera.start()
    assert camera.state == "stopped"
    hub.connected = 1
    with pytest.raises(DriverError, match=r"serial 'nope'.*'018154141947'"):
        await Kinect2Camera(
            fast_config(serial="nope"), MonotonicClock(), backend=make_backend(hub)
        ).start()
    assert hub.opened == 0


async def test_pipeline_choice(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    hub = Hub()
    all_four = (
        "CudaPacketPipeline",
        "OpenCLPacketPipeline",
        "OpenGLPacketPipeline",
        "CpuPacketPipeline",
    )
    camera = Kinect2Camera(fast_config(), MonotonicClock(), backend=make_backend(hub, all_four))
    await camera.start()
    await camera.stop()
    assert camera.pipeline_name == "cuda"
    gl_only = make_backend(hub, ("OpenGLPacketPipeline", "CpuPacketPipeline"))
    camera = Kinect2Camera(fast_config(), MonotonicClock(), backend=gl_only)
    await camera.start()
    await camera.stop()
    assert camera.pipeline_name == "cpu"  # OpenGL skipped: no display
    with pytest.raises(DriverError, match="opengl: no DISPLAY"):
        await Kinect2Camera(
            fast_config(pipeline="opengl"), MonotonicClock(), backend=gl_only
        ).start()
    with pytest.raises(DriverError, match="cuda: pylibfreenect2 was built without it"):
        await Kinect2Camera(fast_config(pipeline="cuda"), MonotonicClock(), backend=gl_only).start()
    monkeypatch.setenv("DISPLAY", ":0")
    camera = Kinect2Camera(fast_config(), MonotonicClock(), backend=gl_only)
    await camera.start()
    await camera.stop()
    assert camera.pipeline_name == "opengl"


async def test_stop_ends_a_waiting_iteration_promptly_and_is_idempotent() -> None:
    hub = Hub(delivering=False)
    camera = Kinect2Camera(
        fast_config(frame_timeout_s=5.0), MonotonicClock(), backend=make_backend(hub)
    )
    await camera.start()
    got: list[DepthFrame] = []

    async def consume() -> None:
        async for frame in camera:
            got.append(frame)

    task = asyncio.create_task(consume())
    await asyncio.sleep(0.05)
    t0 = time.monotonic()
    await camera.stop()
    await asyncio.wait_for(task, 1.0)
    await camera.stop()
    assert time.monotonic() - t0 < 0.5 and got == [] and hub.closed == 1


async def test_the_real_backend_is_missing_here() -> None:
    camera = Kinect2Camera(fast_config(), MonotonicClock())
    with pytest.raises(DriverUnavailable, match=r"pylibfreenect2 cannot be imported.*\[kinect\]"):
        await camera.start()


def test_intrinsics_default_matches_iai_kinect2_for_a_centred_camera() -> None:
    """With the iai_kinect2 default colour matrix (cx = 959.5, cy = 539.5), the flip is a
    no-op and the qHD matrix is Intrinsics.kinect2_qhd()'s."""
    q = reg.qhd_intrinsics(reg.CameraParams(fx=1081.372, fy=1081.372, cx=959.5, cy=539.5))
    assert q == Intrinsics.kinect2_qhd()
