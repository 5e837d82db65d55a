"""The playback camera: bad frames skipped and counted, pacing, looping, stop, errors."""

from __future__ import annotations

import asyncio
import logging
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from robotapp.common.types import CameraMount, DepthFrame, Intrinsics, Pose2D
from robotapp.drivers.clock import MonotonicClock
from robotapp.drivers.errors import DriverError
from robotapp.drivers.playback import depth_png
from robotapp.drivers.playback import recording as rec
from robotapp.drivers.playback.camera import BAD_RUN_SHOWN, PlaybackCamera
from robotapp.drivers.playback.config import PlaybackCameraConfig
from robotapp.drivers.playback.recording import RecordingWriter

INTR = Intrinsics(width=64, height=48, fx=50.0, fy=50.0, cx=31.5, cy=23.5)
MOUNT = CameraMount(z=0.9, pitch=0.1)
FPS = 10.0
ALL_ZERO = "depth has no valid reading (all zero)"


class FakeClock:
    """A virtual clock: sleep() advances time at once and yields to the loop."""

    def __init__(self, start: float = 100.0) -> None:
        self.t = start
        self.slept: list[float] = []

    def now(self) -> float:
        return self.t

    async def sleep(self, seconds: float) -> None:
        self.slept.append(seconds)
        self.t += max(0.0, seconds)
        await asyncio.sleep(0)


def _depth(k: int) -> np.ndarray:
    depth = np.full((INTR.height, INTR.width), 1.0 + 0.1 * k)
    depth[:, :4] = 0.0
    return depth


def _stamp(k: int) -> float:
    return round(k / FPS, 6)


def _make(path: Path, frames: int = 10, depth=_depth) -> Path:
    with RecordingWriter(path, INTR, MOUNT, fps=FPS, source="test") as writer:
        for k in range(frames):
            writer.write(depth(k), stamp=_stamp(k), odom=Pose2D(0.1 * k, -0.2, 0.01 * k))
    return path


@pytest.fixture
def good_recording(tmp_path: Path) -> Path:
    return _make(tmp_path / "good")


@pytest.fixture
def damaged_recording(tmp_path: Path) -> Path:
    """10 frames; 2 is garbage, 5 has the wrong size, 7 has no reading at all."""
    path = _make(tmp_path / "damaged", depth=lambda k: np.zeros((48, 64)) if k == 7 else _depth(k))
    (path / "depth/000002.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"garbage" * 50)
    o3d = depth_png._open3d()
    small = o3d.geometry.Image(np.full((24, 32), 1000, np.uint16))
    assert o3d.io.write_image(str(path / "depth/000005.png"), small)
    return path


def _camera(path: Path, clock=None, **options) -> PlaybackCamera:
    config = PlaybackCameraConfig(path=str(path), **options)
    return PlaybackCamera(config, clock or FakeClock())


async def _collect(camera: PlaybackCamera, limit: int | None = None) -> list[DepthFrame]:
    frames = []
    async for frame in camera.frames():
        frames.append(frame)
        if limit is not None and len(frames) >= limit:
            break
    return frames


async def test_bad_frames_are_skipped_counted_and_logged(
    damaged_recording: Path, caplog: pytest.LogCaptureFixture
) -> None:
    camera = _camera(damaged_recording, pace="fast")
    caplog.set_level(logging.WARNING, logger="robotapp.drivers.playback")
    async with camera:
        frames = await _collect(camera)
    good = [0, 1, 3, 4, 6, 8, 9]
    assert [f.source_stamp for f in frames] == [_stamp(k) for k in good]
    assert [f.seq for f in frames] == list(range(len(good)))
    for frame, k in zip(frames, good, strict=True):
        assert frame.odom == Pose2D(0.1 * k, -0.2, 0.01 * k)
        assert frame.intrinsics == INTR and frame.mount == MOUNT
        assert frame.depth.dtype == np.float32
        np.testing.assert_array_equal(frame.depth, _depth(k).astype(np.float32))
    assert camera.stats.frames == 7
    assert camera.stats.bad_frames == 3
    assert dict(camera.stats.bad_reasons) == {
        rec.UNREADABLE_PNG: 1,
        rec.WRONG_SIZE: 1,
        ALL_ZERO: 1,
    }
    warnings = [
        r
        for r in caplog.records
        if r.name == "robotapp.drivers.playback" and r.levelname == "WARNING"
    ]
    assert len(warnings) == 3
    for record, name in zip(warnings, ["000002.png", "000005.png", "000007.png"], strict=True):
        assert name in record.getMessage()
    assert "unreadable PNG" in warnings[0].getMessage()
    assert "wrong image size" in warnings[1].getMessage()
    assert "all zero" in warnings[2].getMessage()


async def test_pngs_are_decoded_off_the_event_loop_thread(good_recording: Path) -> None:
    camera = _camera(good_recording, pace="fast")
    await camera.start()
    assert camera.reader is not None
    threads = set()
    load = camera.reader.load_depth

    def spy(entry: rec.FrameEntry) -> np.ndarray:
        threads.add(threading.get_ident())
        return load(entry)

    camera.reader.load_depth = spy  # type: ignore[method-assign]
    assert len(await _collect(camera)) == 10
    assert threads and threading.get_ident() not in threads


async def test_recorded_pace_follows_the_absolute_schedule(damaged_recording: Path) -> None:
    clock = FakeClock()
    camera = _camera(damaged_recording, clock, pace="recorded", speed=2.0)
    await camera.start()
    frames = await _collect(camera)
    t0 = frames[0].stamp
    for frame in frames:
        assert frame.stamp == pytest.approx(t0 + frame.source_stamp / 2.0, abs=1e-9)
    # bad frames keep their time slot too: playback ends at the last frame's time
    assert clock.now() == pytest.approx(t0 + _stamp(9) / 2.0)


async def test_a_late_consumer_gets_the_next_frame_at_once_without_a_burst(
    good_recording: Path,
) -> None:
    clock = FakeClock()
    camera = _camera(good_recording, clock, pace="recorded", speed=1.0)
    await camera.start()
    stamps = []
    async for frame in camera.frames():
        stamps.append(frame.stamp)
        if frame.seq == 3:
            clock.t += 5.0  # the consumer stalls for 50 frame periods
    gaps = np.diff(stamps)
    np.testing.assert_allclose(gaps[:3], 0.1, atol=1e-9)
    assert gaps[3] == pytest.approx(5.0)  # frame 4 comes as soon as it is asked for
    np.testing.assert_allclose(gaps[4:], 0.1, atol=1e-9)  # then the recorded rhythm again


async def test_recorded_pace_in_real_time(good_recording: Path) -> None:
    camera = _camera(good_recording, MonotonicClock(), pace="recorded", speed=4.0)
    await camera.start()
    start = time.monotonic()
    frames = await _collect(camera)
    elapsed = time.monotonic() - start
    assert len(frames) == 10
    expected = _stamp(9) / 4.0  # 0.225 s
    assert expected * 0.8 < elapsed < expected + 1.0


async def test_loop_continues_seq_and_the_schedule(good_recording: Path) -> None:
    clock = FakeClock()
    camera = _camera(good_recording, clock, pace="recorded", speed=1.0, loop=True)
    await camera.start()
    frames = await _collect(camera, limit=25)
    assert [f.seq for f in frames] == list(range(25))
    assert [f.source_stamp for f in frames] == [_stamp(k % 10) for k in range(25)]
    t0 = frames[0].stamp
    # one pass lasts 0.9 s of stamps plus one frame period before the next pass
    for i, frame in enumerate(frames):
        assert frame.stamp == pytest.approx(t0 + (i // 10) * 1.0 + _stamp(i % 10), abs=1e-9)
    await camera.stop()


async def test_fast_loop_yields_more_frames_than_recorded(damaged_recording: Path) -> None:
    camera = _camera(damaged_recording, MonotonicClock(), pace="fast", loop=True)
    await camera.start()
    frames = await _collect(camera, limit=30)
    seqs = [f.seq for f in frames]
    assert seqs == sorted(set(seqs)) and len(seqs) == 30
    assert camera.stats.bad_frames >= 9  # three per pass, counted every pass


async def test_stop_from_another_task_ends_a_wait_promptly(tmp_path: Path) -> None:
    path = _make(tmp_path / "slow", frames=2, depth=_depth)
    # make frame 1 come 30 s after frame 0
    frames_file = path / "frames.jsonl"
    frames_file.write_text(frames_file.read_text().replace('"stamp":0.1,', '"stamp":30.0,'))
    camera = _camera(path, MonotonicClock(), pace="recorded", loop=True)
    await camera.start()
    got: list[DepthFrame] = []

    async def consume() -> None:
        async for frame in camera.frames():
            got.append(frame)

    task = asyncio.create_task(consume())
    await asyncio.sleep(0.2)
    assert len(got) == 1  # frame 0 at once, now waiting for frame 1
    start = time.monotonic()
    await camera.stop()
    await asyncio.wait_for(task, timeout=2.0)
    assert time.monotonic() - start < 0.5
    await camera.stop()  # idempotent


async def test_stop_ends_fast_loop_iteration(good_recording: Path) -> None:
    camera = _camera(good_recording, MonotonicClock(), pace="fast", loop=True)
    await camera.start()
    count = 0
    async for _frame in camera.frames():
        count += 1
        if count == 15:
            await camera.stop()
    assert count == 15


async def test_an_all_bad_looping_recording_stops_with_an_error(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    path = _make(tmp_path / "zeros", frames=5, depth=lambda k: np.zeros((48, 64)))
    clock = FakeClock()
    camera = _camera(path, clock, pace="recorded", speed=1.0, loop=True)
    await camera.start()
    assert await asyncio.wait_for(_collect(camera), timeout=5.0) == []
    assert camera.stats.bad_frames == 5
    assert camera.stats.bad_reasons == {ALL_ZERO: 5}
    assert sum(clock.slept) == pytest.approx(0.4)  # one frame period per bad frame
    errors = [r for r in caplog.records if r.levelname == "ERROR"]
    assert errors and "without one usable frame" in errors[0].getMessage()

    fast = _camera(path, FakeClock(), pace="fast", loop=True)
    await fast.start()
    assert await asyncio.wait_for(_collect(fast), timeout=5.0) == []
    assert fast.stats.bad_frames == 5


async def test_missing_or_malformed_recording_fails_at_start(tmp_path: Path) -> None:
    with pytest.raises(DriverError, match="does not exist"):
        await _camera(tmp_path / "missing").start()
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "recording.json").write_text("{not json")
    with pytest.raises(DriverError, match=r"recording\.json:1:"):
        await _camera(tmp_path / "broken").start()


async def test_frames_before_start_is_an_error(good_recording: Path) -> None:
    with pytest.raises(DriverError, match="before start"):
        await _collect(_camera(good_recording))


async def test_the_recorded_pace_says_the_recordings_own_rate(tmp_path: Path) -> None:
    """nominal_fps: speed / the median recorded interval (a gap and a burst do not move it;
    recording.json's fps does not either), None with the fast pace and before start()."""
    stamps = [0.0, 0.05, 0.1, 0.15, 0.2, 1.2, 1.25, 1.26, 1.31, 1.36]  # a 1 s gap, a burst
    with RecordingWriter(tmp_path / "r", INTR, MOUNT, fps=12.0, source="test") as writer:
        for k, stamp in enumerate(stamps):
            writer.write(_depth(k), stamp=stamp)
    recorded = _camera(tmp_path / "r", pace="recorded", speed=2.0)
    assert recorded.nominal_fps is None
    await recorded.start()
    assert recorded.nominal_fps == pytest.approx(2.0 / 0.05)
    fast = _camera(tmp_path / "r", pace="fast")
    await fast.start()
    assert fast.nominal_fps is None
    one = _make(tmp_path / "one", frames=1)  # no interval: recording.json's fps
    single = _camera(one, pace="recorded", speed=0.5)
    await single.start()
    assert single.nominal_fps == pytest.approx(FPS * 0.5)


async def test_a_run_of_bad_frames_is_logged_by_its_first_frames_and_one_sum(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """A lone bad frame is named; a run of 7 in a row: its first BAD_RUN_SHOWN named, then
    one line with the count and the range when it ends (also at the end of a pass); a
    later loop's repeats at debug level only, the sum too."""
    path = _make(tmp_path / "runs", frames=16)
    for k in [1, *range(4, 11), *range(12, 16)]:
        (path / f"depth/{k:06d}.png").write_bytes(b"not a png")
    camera = _camera(path, pace="fast", loop=True)
    caplog.set_level(logging.DEBUG, logger="robotapp.drivers.playback")
    await camera.start()
    frames = await _collect(camera, limit=2 * 4)  # two passes of 4 usable frames
    assert [f.source_stamp for f in frames] == [_stamp(k) for k in (0, 2, 3, 11)] * 2
    lines = [(r.levelname, r.getMessage()) for r in caplog.records if "skip" in r.getMessage()]
    first_pass = [(level, text.split(",")[0]) for level, text in lines[:9]]
    assert first_pass == [
        ("WARNING", "skipping frame 1"),
        ("WARNING", "skipping frame 4"),
        ("WARNING", "skipping frame 5"),
        ("WARNING", "skipping frame 6"),
        ("WARNING", "skipped 7 frames in a row"),
        ("WARNING", "skipping frame 12"),
        ("WARNING", "skipping frame 13"),
        ("WARNING", "skipping frame 14"),
        ("WARNING", "skipped 4 frames in a row"),  # at the end of the pass
    ]
    assert (
        lines[4][1]
        == f"skipped 7 frames in a row, frames 4 to 10 ({BAD_RUN_SHOWN} logged one by one)"
    )
    assert "unreadable PNG" in lines[0][1] and "000001.png" in lines[0][1]
    assert lines[8][1].endswith("frames 12 to 15 (3 logged one by one)")
    later = lines[9:]
    assert later and all(level == "DEBUG" for level, _ in later)
    assert (
        "DEBUG",
        f"skipped 7 frames in a row, frames 4 to 10 ({BAD_RUN_SHOWN} logged one by one)",
    ) in later
    assert camera.stats.bad_frames == 12 + 8  # the second pass read up to frame 11
