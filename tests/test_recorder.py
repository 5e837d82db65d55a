"""The recorder (robotapp/runtime/recorder.py, docs/recording-format.md "Recordings the app
makes"): every frame the camera delivered, written off the loop; a slow or full disk never
holds the robot; SIGTERM, kill -9 and ENOSPC leave a readable recording; the simulated
world's truth; replay through the playback camera; the events lined up by ``app_t0``."""

from __future__ import annotations

import asyncio
import errno
import json
import logging
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections import namedtuple
from pathlib import Path

import numpy as np
import pytest

from robotapp import cli
from robotapp.common.types import CameraMount, Intrinsics, Pose2D, Velocity
from robotapp.drivers.playback import recording as recording_module
from robotapp.drivers.playback.recording import RecordingError, RecordingReader, RecordingWriter
from robotapp.runtime import recorder as recorder_module
from robotapp.runtime.app import App
from robotapp.runtime.config import ConfigError, load_config
from robotapp.runtime.recorder import new_subfolder
from robotapp.runtime.systemd import Notifier
from robotapp.tools.datasets.recording_dataset import RecordingDataset
from robotapp.view.frame import frame_event_time, load_events
from tests.helpers import SMALL_SENSOR

ROOT = Path(__file__).resolve().parents[1]


#: the dry run without the detector: frames as fast as the camera gives them
LIGHT = """
[camera]
kind = "playback"
[base]
kind = "kinematic"
[speech]
kind = "log"
[perception]
kind = "passthrough"
"""


def light_config(tmp_path: Path) -> Path:
    path = tmp_path / "light.toml"
    path.write_text(LIGHT)
    return path


def dry_run_config(small_recording: Path, record: Path, tmp_path: Path, *overrides: str):
    """A dry run on the small recording, looping as fast as it goes, recorded into
    ``record``, with passthrough perception and a robot told to drive."""
    return load_config(
        light_config(tmp_path),
        [
            f"camera.path={small_recording}",
            "camera.pace=fast",
            "camera.loop=true",
            f"camera.record={record}",
            "camera.record_min_free_mb=0",
            "guidance.kind=constant",
            "guidance.vx_mps=0.2",
            "guidance.duration_s=0",
            f"logging.event_log={tmp_path / 'events.jsonl'}",
            *overrides,
        ],
    )


def the_recording(root: Path) -> Path:
    """The one recording (subfolder) the run wrote into ``root``."""
    found = [p for p in root.iterdir() if (p / "recording.json").exists()]
    assert len(found) == 1, list(root.iterdir())
    assert re.fullmatch(r"\d{8}T\d{6}Z(-\d+)?", found[0].name), found[0].name
    return found[0]


def events_of(tmp_path: Path) -> list[dict]:
    return [json.loads(line) for line in (tmp_path / "events.jsonl").read_text().splitlines()]


def command_rate(app: App) -> float:
    """The base's commands per second over the run (first to last command)."""
    times = [t for t, _ in app.base.commands]
    assert len(times) >= 10, times
    return (len(times) - 1) / (times[-1] - times[0])


def same_as_source(recorded: RecordingReader, source: RecordingReader) -> None:
    """Every recorded frame is the source's frame of its source_stamp, to the millimetre,
    with its odometry."""
    by_stamp = {entry.stamp: entry for entry in source}
    lines = (recorded.path / "frames.jsonl").read_text().splitlines()
    for entry, line in zip(recorded, lines, strict=False):
        original = by_stamp[json.loads(line)["source_stamp"]]
        assert np.array_equal(recorded.load_depth(entry), source.load_depth(original))
        assert entry.odom == original.odom


# -- a slow disk: frames dropped and counted, the governor at its rate -------------------------


async def test_a_slow_disk_drops_and_counts_frames_and_the_governor_keeps_its_10_hz(
    tmp_path: Path, small_recording: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    write_png = recording_module.write_depth_png

    def slow_png(path, units):  # a disk that takes 100 ms a frame
        time.sleep(0.1)
        write_png(path, units)

    monkeypatch.setattr(recording_module, "write_depth_png", slow_png)
    record = tmp_path / "rec"
    config = dry_run_config(small_recording, record, tmp_path, "service.max_runtime_s=3")
    app = App(config, notifier=Notifier({}))
    lags: list[float] = []

    async def probe() -> None:  # how late the loop runs a 10 ms timer
        while True:
            started = time.monotonic()
            await asyncio.sleep(0.01)
            lags.append(time.monotonic() - started - 0.01)

    prober = asyncio.create_task(probe())
    assert await asyncio.wait_for(app.run(), 30) == 0
    prober.cancel()
    recorder = app.recorder
    assert recorder is not None
    assert app.frames > 100  # the camera delivered far more than the disk takes
    assert 5 <= recorder.written <= 40 and recorder.dropped > 50
    assert recorder.written + recorder.dropped + recorder.late == app.frames
    # the motion path: 10 commands a second, on time; the loop never waited for the disk
    assert app.governor.overruns == 0
    assert 9.0 <= command_rate(app) <= 11.0
    assert max(lags) < 0.1, max(lags)
    # counted in STATUS= and in the recording's summary
    line = app.status_line()
    assert f"| recording {recorder.written} frames, {recorder.dropped + recorder.late} dropped" in (
        line
    )
    folder = the_recording(record)
    meta = json.loads((folder / "recording.json").read_text())
    assert meta["frame_count"] == recorder.written == len(RecordingReader(folder))
    assert meta["frames_dropped"] == recorder.dropped + recorder.late
    assert meta["stopped"] == "run ended: max_runtime_s = 3.0 reached"
    kinds = [e["event"] for e in events_of(tmp_path)]
    assert kinds.count("recording_started") == 1 and kinds.count("recording_closed") == 1
    assert "recording_stopped" not in kinds


async def test_the_status_line_has_no_recording_segment_without_recording(
    tmp_path: Path, small_recording: Path
) -> None:
    config = load_config(light_config(tmp_path), [f"camera.path={small_recording}"])
    app = App(config, notifier=Notifier({}))
    assert app.recorder is None and "recording" not in app.status_line()


# -- SIGTERM and kill -9 mid-recording ------------------------------------------------------------


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["sigterm", "kill-9"])
def test_a_signal_mid_recording_leaves_a_readable_recording(
    tmp_path: Path, small_recording: Path, sig: signal.Signals
) -> None:
    record = tmp_path / "rec"
    args = [sys.executable, "-m", "robotapp", "run", "--config", str(light_config(tmp_path))]
    for override in (
        f"camera.path={small_recording}",
        "camera.loop=true",
        "camera.speed=3",
        "camera.record_min_free_mb=0",  # whatever the test machine's disk holds
    ):
        args += ["--set", override]
    proc = subprocess.Popen(
        [*args, "--record", str(record)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        lines = 0
        while lines < 40 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.1)
            index = list(record.glob("*/frames.jsonl"))
            lines = index[0].read_text().count("\n") if index else 0
        assert lines >= 40, "the recording did not grow"
        proc.send_signal(sig)
        rc = proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
        output = proc.stdout.read() if proc.stdout else ""
    folder = the_recording(record)
    recorded = RecordingReader(folder)
    assert len(recorded) >= 40, output
    same_as_source(recorded, RecordingReader(small_recording))
    meta = json.loads((folder / "recording.json").read_text())
    assert not (folder / "recording.json.tmp").exists()
    if sig == signal.SIGTERM:
        assert rc == 0, output
        assert meta["stopped"] == "run ended: SIGTERM"
        assert meta["frame_count"] == len(recorded)
        assert meta["frames_dropped"] >= 0 and meta["frames_rejected"] == 0
    else:  # killed: recording.json as it was written with the first frame
        assert rc == -signal.SIGKILL
        assert meta["frame_count"] == 0 and "stopped" not in meta


def test_a_line_cut_short_and_a_png_without_its_line_are_not_frames(
    tmp_path: Path, small_recording: Path
) -> None:
    """The index is append-safe: a write interrupted inside a line, or between a PNG and
    its line, leaves the frames before it."""
    folder = tmp_path / "cut"
    shutil.copytree(small_recording, folder)
    index = folder / "frames.jsonl"
    text = index.read_text()
    last = text.splitlines()[-1]
    index.write_text(text + last.replace('"index":29', '"index":30')[:25])  # no newline
    (folder / "depth" / "000031.png").write_bytes(b"\x89PNG half")
    reader = RecordingReader(folder)
    assert len(reader) == 30 and reader.dropped_partial_line


# -- a full disk: recording stops once, the run goes on ------------------------------------------


async def test_a_write_error_stops_recording_once_and_the_run_goes_on(
    tmp_path: Path,
    small_recording: Path,
    monkeypatch: pytest.MonkeyPatch,
    caplog: pytest.LogCaptureFixture,
) -> None:
    write_png = recording_module.write_depth_png
    calls = []

    def full_disk(path, units):
        calls.append(path)
        if len(calls) > 5:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        write_png(path, units)

    monkeypatch.setattr(recording_module, "write_depth_png", full_disk)
    record = tmp_path / "rec"
    config = dry_run_config(
        small_recording, record, tmp_path, "service.max_runtime_s=2", "camera.pace=recorded"
    )
    app = App(config, notifier=Notifier({}))
    with caplog.at_level(logging.INFO):
        assert await asyncio.wait_for(app.run(), 30) == 0
    assert app.stop_reason == "max_runtime_s = 2.0 reached"  # the run went on to its end
    assert app.frames >= 25 and len(calls) == 6  # no write was tried after the error
    assert 9.0 <= command_rate(app) <= 11.0
    warnings = [
        r
        for r in caplog.records
        if r.levelno >= logging.WARNING and "recording stopped" in r.getMessage()
    ]
    assert len(warnings) == 1 and warnings[0].levelno == logging.WARNING
    assert "No space left on device" in warnings[0].getMessage()
    stopped = [e for e in events_of(tmp_path) if e["event"] == "recording_stopped"]
    assert len(stopped) == 1 and stopped[0]["frames"] == 5
    assert "| recording stopped (write error) 5 frames" in app.status_line()
    folder = the_recording(record)
    assert len(RecordingReader(folder)) == 5
    meta = json.loads((folder / "recording.json").read_text())
    assert meta["frame_count"] == 5 and meta["stopped"].startswith("write error: ")


async def test_low_disk_space_stops_recording_once_and_the_run_goes_on(
    tmp_path: Path, small_recording: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    usage = namedtuple("usage", "total used free")
    checks: list[float] = []
    real = shutil.disk_usage

    def filling(path):  # plenty at the start, 100 MB once a second has passed
        checks.append(time.monotonic())
        free = 10**12 if checks[-1] - checks[0] < 0.9 else 100 * 10**6
        return usage(real(path).total, 0, free)

    monkeypatch.setattr(recorder_module.shutil, "disk_usage", filling)
    record = tmp_path / "rec"
    config = dry_run_config(
        small_recording,
        record,
        tmp_path,
        "service.max_runtime_s=2.5",
        "camera.pace=recorded",
        "camera.record_min_free_mb=500",
    )
    app = App(config, notifier=Notifier({}))
    assert await asyncio.wait_for(app.run(), 30) == 0
    assert app.stop_reason == "max_runtime_s = 2.5 reached"
    recorder = app.recorder
    assert recorder is not None and recorder.stop_kind == "low disk space"
    assert 10 <= recorder.written <= 20  # about the first second at 15 frames/s
    assert len(checks) <= 4  # once at the start, then once a second (not per frame)
    stopped = [e for e in events_of(tmp_path) if e["event"] == "recording_stopped"]
    assert len(stopped) == 1 and "100 MB free" in stopped[0]["reason"]
    meta = json.loads((the_recording(record) / "recording.json").read_text())
    assert meta["frame_count"] == recorder.written
    assert meta["stopped"].startswith("low disk space: 100 MB free")


async def test_too_little_space_at_the_start_records_nothing_and_the_run_goes_on(
    tmp_path: Path, small_recording: Path
) -> None:
    record = tmp_path / "rec"
    config = dry_run_config(
        small_recording,
        record,
        tmp_path,
        "service.max_runtime_s=1",
        "camera.record_min_free_mb=1e15",  # a petabyte
    )
    app = App(config, notifier=Notifier({}))
    assert await asyncio.wait_for(app.run(), 30) == 0
    assert app.recorder is not None and app.recorder.written == 0
    assert list(record.iterdir()) == []  # no subfolder for a recording of nothing
    kinds = [e["event"] for e in events_of(tmp_path)]
    assert kinds.count("recording_stopped") == 1 and "recording_started" not in kinds
    assert app.governor.sent >= 8


# -- the simulated world: truth; the recording replays ------------------------------------------

SCENE = """
name = "recorded"
duration_s = 2.0
fps = 10.0
seed = 3

{sensor}
[[walls]]
from = [6.0, -3.0]
to = [6.0, 3.0]

[[people]]
id = 4
class = "walker"
path = [[3.0, 0.5], [2.0, 0.5]]
speed_mps = 0.5
"""


@pytest.fixture(scope="module")
def simulated(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(the recording, the events) of `robotapp simulate SCEN --record DIR --events EV`."""
    tmp = tmp_path_factory.mktemp("simulated")
    scene = tmp / "scene.toml"
    scene.write_text(SCENE.format(sensor=SMALL_SENSOR))
    events = tmp / "events.jsonl"
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(cli.common, "setup_logging", lambda level: None)  # keep pytest's
        code = cli.main(
            [
                "simulate",
                str(scene),
                "--quiet",
                "--record",
                str(tmp / "rec"),
                "--set",
                "camera.record_min_free_mb=0",
                "--events",
                str(events),
            ]
        )
    assert code == 0
    return the_recording(tmp / "rec"), events


def test_simulate_records_every_frame_with_its_truth(simulated: tuple[Path, Path]) -> None:
    folder, _ = simulated
    meta = json.loads((folder / "recording.json").read_text())
    assert meta["fps"] == 10.0 and meta["frames_dropped"] == 0
    assert meta["stopped"] == "run ended: camera stream ended"
    reader = RecordingReader(folder)
    assert len(reader) == 20  # every rendered frame: virtual time waits for the writer
    for k, entry in enumerate(reader):
        assert entry.stamp == pytest.approx(k / 10.0)  # virtual time
        assert entry.truth["robot"] == [entry.odom.x, entry.odom.y, entry.odom.yaw]
        assert [p["id"] for p in entry.truth["people"]] == [4]
    lines = [json.loads(line) for line in (folder / "frames.jsonl").read_text().splitlines()]
    assert all(len(line["command"]) == 3 for line in lines)
    assert [line["source_stamp"] for line in lines] == pytest.approx([k / 10 for k in range(20)])
    labelled = RecordingDataset(folder)  # the labelled-recording reader takes it as it is
    assert len(labelled) == 20


def test_the_recording_replays_through_the_playback_camera(
    simulated: tuple[Path, Path],
    monkeypatch: pytest.MonkeyPatch,
    caplog: pytest.LogCaptureFixture,
) -> None:
    folder, _ = simulated
    monkeypatch.setattr(cli.common, "setup_logging", lambda level: None)
    with caplog.at_level(logging.INFO):
        code = cli.main(
            ["run", "--config", "config/dry-run.toml", "--set", f"camera.path={folder}"]
        )
    assert code == 0, caplog.text
    summary = next(r.getMessage() for r in caplog.records if r.getMessage().startswith("summary:"))
    assert "camera ok: 20 frames" in summary and "0 bad" in summary, summary


# -- robotapp view --events: lined up by app_t0 ---------------------------------------------------


def test_view_lines_up_an_app_recording_by_its_app_t0() -> None:
    from robotapp.tools.replay import FrameSource, events_alignment

    def source(app_t0: float | None) -> FrameSource:
        frames = tuple((f"{k:06d}", 10.0 + k / 10, Pose2D(), None, lambda: None) for k in range(3))
        return FrameSource("test", 10.0, CameraMount(), frames, app_t0)  # type: ignore[arg-type]

    events = [{"t": 0.0, "event": "motion"}, {"t": 0.8, "event": "started"}]
    first, origin = events_alignment(source(2.25), events)
    assert [frame_event_time(s, first, origin) for s in (0.0, 0.1, 0.2)] == pytest.approx(
        [2.25, 2.35, 2.45]
    )
    assert frame_event_time(0.1, first, origin, 0.5) == pytest.approx(2.85)  # the override
    # a recording that does not say: the first frame at the started event, as before
    first, origin = events_alignment(source(None), events)
    assert (first, origin) == (10.0, 0.8)
    assert frame_event_time(10.2, first, origin) == pytest.approx(1.0)


def test_an_app_recording_carries_the_event_logs_clock(simulated: tuple[Path, Path]) -> None:
    """app_t0 puts the frames on the events' clock: in the simulated world a frame's scenario
    time is its virtual capture time, and the camera starts the world's clock with the run."""
    from robotapp.tools.replay import events_alignment, open_frames

    folder, events_file = simulated
    source = open_frames(folder)
    events = load_events(events_file)
    assert source.app_t0 is not None
    first, origin = events_alignment(source, events)
    started = next(e["t"] for e in events if e["event"] == "started")
    stopping = next(e["t"] for e in events if e["event"] == "stopping")
    times = [frame_event_time(stamp, first, origin) for _, stamp, *_ in source.frames]
    assert started <= times[0] <= started + 0.2  # the first frame right after the start
    assert times[-1] <= stopping + 1e-6  # (the log rounds t to the microsecond)
    lines = (folder / "frames.jsonl").read_text().splitlines()
    for t, line in zip(times, lines, strict=True):  # scenario time k / fps, on the log's clock
        assert t - times[0] == pytest.approx(json.loads(line)["source_stamp"], abs=1e-6)


# -- the writer's additions and the options ------------------------------------------------------

INTR = Intrinsics(width=8, height=6, fx=6.0, fy=6.0, cx=3.5, cy=2.5)


def test_the_writer_adds_keys_and_a_summary_and_old_recordings_still_read(
    tmp_path: Path, small_recording: Path
) -> None:
    depth = np.full((6, 8), 1.5, np.float32)
    writer = RecordingWriter(
        tmp_path / "r", INTR, CameraMount(), 15.0, "t", app_t0=1.5, info={"event_log": "e"}
    )
    writer.write(depth, 0.0, Pose2D(), extra={"command": [0.1, 0.0, 0.2]})
    with pytest.raises(ValueError, match="format's own keys"):
        writer.write(depth, 0.1, extra={"stamp": 3})
    assert json.loads((tmp_path / "r" / "recording.json").read_text())["app_t0"] == 1.5
    writer.close({"frames_dropped": 2, "stopped": "run ended"}, fps=12.5)
    meta = json.loads((tmp_path / "r" / "recording.json").read_text())
    assert (meta["frame_count"], meta["fps"], meta["frames_dropped"]) == (1, 12.5, 2)
    assert meta["event_log"] == "e" and meta["stopped"] == "run ended"
    reader = RecordingReader(tmp_path / "r")
    assert reader.meta.app_t0 == 1.5 and len(reader) == 1
    line = json.loads((tmp_path / "r" / "frames.jsonl").read_text())
    assert line["command"] == [0.1, 0.0, 0.2]
    assert RecordingReader(small_recording).meta.app_t0 is None  # written before app_t0
    with pytest.raises(ValueError, match="format's own keys"):
        RecordingWriter(tmp_path / "s", INTR, CameraMount(), 15.0, info={"fps": 3})


def test_a_failed_rewrite_of_recording_json_keeps_the_first(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    writer = RecordingWriter(tmp_path / "r", INTR, CameraMount(), 15.0, app_t0=0.5)
    writer.write(np.full((6, 8), 1.5, np.float32), 0.0)
    before = (tmp_path / "r" / "recording.json").read_text()

    def full(*args):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(recording_module.os, "replace", full)
    with pytest.raises(OSError):
        writer.close({"stopped": "x"})
    assert (tmp_path / "r" / "recording.json").read_text() == before
    assert not (tmp_path / "r" / "recording.json.tmp").exists()
    assert len(RecordingReader(tmp_path / "r")) == 1


def test_a_bad_app_t0_is_an_error_naming_the_key(tmp_path: Path, small_recording: Path) -> None:
    folder = tmp_path / "r"
    shutil.copytree(small_recording, folder)
    meta = json.loads((folder / "recording.json").read_text())
    (folder / "recording.json").write_text(json.dumps({**meta, "app_t0": "soon"}))
    with pytest.raises(RecordingError, match="'app_t0' is 'soon'"):
        RecordingReader(folder)


def test_each_run_gets_its_own_subfolder(tmp_path: Path) -> None:
    import datetime

    now = datetime.datetime(2026, 12, 18, 9, 5, 7, tzinfo=datetime.UTC)
    names = [new_subfolder(tmp_path, now).name for _ in range(3)]
    assert names == ["20261218T090507Z", "20261218T090507Z-2", "20261218T090507Z-3"]


@pytest.mark.parametrize("kind", ["playback", "sim", "kinect2"])
def test_every_camera_kind_takes_the_record_options(tmp_path: Path, kind: str) -> None:
    from robotapp.drivers import factory
    from robotapp.drivers.camera import CameraRecordConfig

    assert issubclass(factory.CAMERAS[kind].config, CameraRecordConfig)
    options = factory.CAMERAS[kind].config(record="rec", record_min_free_mb=5.0)
    assert (options.record, options.record_min_free_mb) == ("rec", 5.0)


def test_record_is_a_path_from_where_it_was_typed_and_the_minimum_is_checked(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    config = load_config(ROOT / "config/dry-run.toml", ["camera.record=rec"])
    assert config.camera.options.record == str(tmp_path / "rec")
    with pytest.raises(ConfigError, match="record_min_free_mb = -1"):
        load_config(ROOT / "config/dry-run.toml", ["camera.record_min_free_mb=-1"])


def test_run_and_simulate_record_is_the_set_it_stands_for(tmp_path: Path) -> None:
    from robotapp.cli import build_parser
    from robotapp.cli.run import record_override

    parser = build_parser()
    for command in (["run", "--config", "c.toml"], ["simulate", "walker_approaches"]):
        args = parser.parse_args([*command, "--record", str(tmp_path / "r")])
        assert record_override(args) == [f"camera.record={tmp_path / 'r'}"]
        assert record_override(parser.parse_args(command)) == []


def test_the_recorder_never_blocks_the_caller(tmp_path: Path) -> None:
    """offer() with the writer stuck: it returns at once, counting the frames it drops."""
    from robotapp.common.types import DepthFrame
    from robotapp.runtime.events import EventLog

    recorder = recorder_module.FrameRecorder(tmp_path, 0.0, EventLog(None), queue_frames=4)
    frame = DepthFrame(0, 0.0, np.ones((6, 8), np.float32), INTR, CameraMount())
    started = time.perf_counter()
    for _ in range(1000):  # never started: nothing takes from the queue
        recorder.offer(frame, Velocity())
    assert time.perf_counter() - started < 0.5
    assert (recorder.dropped, recorder._queue.qsize()) == (996, 4)
    assert recorder.behind()
