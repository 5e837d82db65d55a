"""The asyncio app in-process: frames through mailbox, worker, behaviour, governor."""

from __future__ import annotations

import asyncio
import logging
import re
import threading
from collections.abc import AsyncIterator
from pathlib import Path

import numpy as np
import pytest

from robotapp import cli
from robotapp.common.classes import CLASSES, PERSON_CLASSES
from robotapp.common.types import CameraMount, DepthFrame, Intrinsics, Pose2D, Velocity
from robotapp.drivers.camera import DepthCamera
from robotapp.drivers.clock import MonotonicClock
from robotapp.drivers.errors import DriverError
from robotapp.drivers.sim.config import KinematicBaseConfig
from robotapp.drivers.sim.kinematic_base import KinematicBase
from robotapp.drivers.speech.config import LogSpeakerConfig
from robotapp.drivers.speech.log_speaker import LogSpeaker
from robotapp.perception.types import PeopleEstimate, TrackedPerson
from robotapp.runtime.app import App, PeopleSeen
from robotapp.runtime.config import load_config
from robotapp.runtime.systemd import Notifier

ROOT = Path(__file__).resolve().parents[1]
INTR = Intrinsics(width=32, height=24, fx=30.0, fy=30.0, cx=15.5, cy=11.5)


def config(*overrides: str):
    return load_config(ROOT / "config/dry-run.toml", list(overrides))


class ListCamera(DepthCamera):
    """Yields the given depth arrays (then ends, or fails once with DriverError)."""

    def __init__(
        self, arrays: list[np.ndarray], fail_after: int | None = None, period: float = 0.0
    ) -> None:
        super().__init__()
        self.arrays = arrays
        self.fail_after = fail_after
        self.period = period
        self.starts = 0
        self.clock = MonotonicClock()

    async def start(self) -> None:
        self.starts += 1

    async def stop(self) -> None:
        pass

    async def frames(self) -> AsyncIterator[DepthFrame]:
        for seq, depth in enumerate(self.arrays):
            if self.fail_after is not None and seq == self.fail_after and self.starts == 1:
                raise DriverError("USB transfer failed")
            await asyncio.sleep(self.period)
            yield DepthFrame(seq, self.clock.now(), depth, INTR, CameraMount())


def good(n: int) -> list[np.ndarray]:
    return [np.full((24, 32), 2.0, np.float32) for _ in range(n)]


def make_app(camera: DepthCamera, *overrides: str, pipeline=None) -> tuple[App, KinematicBase]:
    clock = MonotonicClock()
    base = KinematicBase(KinematicBaseConfig(), clock)
    speaker = LogSpeaker(LogSpeakerConfig(), clock)
    app = App(
        config(*overrides),
        clock=clock,
        notifier=Notifier({}),
        camera=camera,
        base=base,
        speaker=speaker,
        pipeline=pipeline,
    )
    return app, base


async def test_dry_run_on_a_recording_ends_by_itself(small_recording: Path) -> None:
    app = App(config(f"camera.path={small_recording}", "camera.pace=fast"), notifier=Notifier({}))
    code = await asyncio.wait_for(app.run(), 30)
    assert code == 0
    assert app.stop_reason == "camera stream ended"
    assert app.frames == 30
    assert app.worker.stats.processed >= 1
    assert isinstance(app.speaker, LogSpeaker)
    assert app.speaker.utterances[0][1].startswith("Hello")
    assert app.base.commands[-1][1] == Velocity()
    # drained before stopping: the last estimate decided on, every prompt spoken
    assert app.decided is app.latest_estimate and app.speech.empty()


async def test_bad_frames_from_any_camera_are_dropped_and_counted() -> None:
    frames = good(3)
    frames.insert(1, np.full((24, 32), np.nan, np.float32))
    frames.insert(2, np.zeros((24, 32), np.float32))
    frames.insert(3, np.ones((10, 10), np.float32))
    app, _ = make_app(ListCamera(frames, period=0.01))
    assert await asyncio.wait_for(app.run(), 10) == 0
    assert app.frames == 3
    assert app.bad_frames == 3


async def test_a_failing_camera_is_restarted_and_the_loop_goes_on() -> None:
    camera = ListCamera(good(5), fail_after=2, period=0.01)
    app, _ = make_app(camera, "service.camera_retry_max_s=0.1")
    assert await asyncio.wait_for(app.run(), 10) == 0
    assert camera.starts == 2
    assert app.frames == 2 + 5


class Exploding:
    def __init__(self) -> None:
        self.calls = 0

    def process(self, frame: DepthFrame) -> PeopleEstimate:
        self.calls += 1
        if self.calls % 2:
            raise RuntimeError("model blew up")
        return PeopleEstimate(frame.seq, frame.stamp, frame.odom)


async def test_a_failing_pipeline_is_counted_and_the_worker_goes_on() -> None:
    pipeline = Exploding()
    app, _ = make_app(ListCamera(good(10), period=0.05), pipeline=pipeline)
    assert await asyncio.wait_for(app.run(), 10) == 0
    assert app.worker.stats.errors >= 3
    assert app.worker.stats.processed >= 3
    assert app.worker.stats.errors + app.worker.stats.processed == pipeline.calls


class Stuck:
    def __init__(self) -> None:
        self.release = threading.Event()

    def process(self, frame: DepthFrame) -> PeopleEstimate:
        self.release.wait(10)
        return PeopleEstimate(frame.seq, frame.stamp, frame.odom)


async def test_a_stuck_worker_withholds_the_watchdog_and_the_robot_stops() -> None:
    pipeline = Stuck()
    app, base = make_app(
        ListCamera(good(200), period=0.02),
        "service.stall_timeout_s=0.3",
        "guidance.kind=constant",
        pipeline=pipeline,
    )
    task = asyncio.create_task(app.run())
    try:
        await asyncio.sleep(0.6)
        healthy, why = app.health()
        assert not healthy and "perception worker" in why
        assert app.governor.reason in ("silent", "stale_perception")
        assert base.commands[-1][1] == Velocity()
        assert app.mailbox.dropped > 0  # frames kept coming, old ones were dropped
    finally:
        pipeline.release.set()
        app.request_stop("test over")
        assert await asyncio.wait_for(task, 5) == 0


async def test_the_behavior_drives_the_base_through_the_governor() -> None:
    app, base = make_app(
        ListCamera(good(40), period=1 / 15),
        "guidance.kind=constant",
        "guidance.vx_mps=0.3",
        "guidance.duration_s=0",
    )
    assert await asyncio.wait_for(app.run(), 10) == 0
    speeds = [v.vx for _, v in base.commands]
    assert max(speeds) > 0.1  # it moved
    assert max(speeds) <= app.config.motion.max_speed_mps + 1e-9
    steps = np.diff(speeds)
    assert steps[:-1].max() <= app.config.motion.max_accel_mps2 / app.config.motion.rate_hz + 1e-9
    assert speeds[-1] == 0.0  # stopped at the end
    state = await base.state()
    assert state.pose.x > 0.05


async def test_a_base_that_fails_to_open_gives_exit_1() -> None:
    class DeadBase(KinematicBase):
        async def open(self) -> None:
            raise DriverError("no answer from 192.0.2.1")

    clock = MonotonicClock()
    app = App(
        config(),
        clock=clock,
        notifier=Notifier({}),
        camera=ListCamera(good(2)),
        base=DeadBase(KinematicBaseConfig(), clock),
        speaker=LogSpeaker(LogSpeakerConfig(), clock),
    )
    assert await app.run() == 1


async def test_max_runtime_stops_cleanly(small_recording: Path) -> None:
    app = App(
        config(f"camera.path={small_recording}", "camera.loop=true", "service.max_runtime_s=0.5"),
        notifier=Notifier({}),
    )
    assert await asyncio.wait_for(app.run(), 10) == 0
    assert "max_runtime_s" in app.stop_reason


def test_the_status_line_shows_a_live_cameras_link_and_a_real_bases(
    small_recording: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A camera with its own link state (kinect2: "ok" / "reconnecting") and a base with a
    status_text (the Robotino drivers) show in STATUS=; a playback camera adds nothing."""
    app = App(config(f"camera.path={small_recording}"), notifier=Notifier({}))
    assert "(device" not in app.status_line() and "| base" not in app.status_line()
    link = {"camera": "reconnecting"}
    monkeypatch.setattr(type(app.camera), "status_text", property(lambda _: link["camera"]))
    monkeypatch.setattr(
        type(app.base), "status_text", property(lambda _: "reconnecting: connection refused")
    )
    line = app.status_line()
    assert line.startswith("camera starting (device reconnecting): ")
    assert line.endswith("| base reconnecting: connection refused")
    link["camera"] = "ok"
    assert "(device" not in app.status_line()


# -- what perception found over the run ----------------------------------------------------
def person(track_id: int, cls: str, matched: bool = True) -> TrackedPerson:
    probs = np.full(len(CLASSES), 0.02)
    probs[CLASSES.index(cls)] = 0.9
    return TrackedPerson(
        track_id, (2.0, 0.0), np.eye(2), (0.0, 0.0), np.eye(2), probs, 2, matched, False
    )


def estimate(stamp: float, *people: TrackedPerson) -> PeopleEstimate:
    return PeopleEstimate(0, stamp, Pose2D(), people)


def test_people_seen_counts_the_tracks_that_lasted_by_their_final_class() -> None:
    seen = PeopleSeen(min_s=1.0)
    assert seen.summary() == "seen 0"
    for k in range(16):  # 1.5 s at 10 Hz
        t = k / 10
        tracks = [person(1, "pedestrian" if k < 8 else "walker")]  # the HMM changes its mind
        if k < 5:
            tracks.append(person(2, "crutches"))  # 0.4 s: a blip
        if k >= 6:
            tracks.append(person(3, "pedestrian"))  # 0.9 s so far
        seen.update(estimate(t, *tracks))
    assert seen.summary() == "seen 1 (walker)"
    seen.update(estimate(1.7, person(3, "pedestrian")))  # track 1 ends; 3 has lasted 1.1 s
    assert seen.summary() == "seen 2 (pedestrian, walker)"
    assert dict(seen.finished) == {"walker": 1}  # track 1 counted and forgotten
    seen.update(estimate(0.0, person(3, "pedestrian")))  # a replay starting over
    seen.update(estimate(1.0, person(3, "pedestrian"), person(4, "pedestrian")))
    assert seen.summary() == "seen 3 (2 pedestrian, walker)"  # the new track 3 counts anew
    seen.update(estimate(1.1))
    assert seen.counts() == {"walker": 1, "pedestrian": 2} and not seen._active
    # a track that coasts on after its person left drifts to background: counted as it was
    for k in range(20):
        seen.update(estimate(2 + k / 10, person(5, "crutches" if k < 12 else "background", k < 12)))
    seen.update(estimate(4.0))
    assert seen.summary() == "seen 4 (2 pedestrian, crutches, walker)"


def test_the_dry_run_of_the_built_in_sample_says_who_was_seen(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    """`robotapp run --config config/dry-run.toml` as a newcomer runs it (robotapp.cli.main,
    in-process; the built-in sample, generated on first use, replayed at its recorded
    pace): the summary names the people perception found and their classes."""
    monkeypatch.setattr(cli.common, "setup_logging", lambda level: None)  # keep pytest's
    with caplog.at_level(logging.INFO):
        assert cli.main(["run", "--config", str(ROOT / "config/dry-run.toml")]) == 0
    summaries = [r.getMessage() for r in caplog.records if r.getMessage().startswith("summary:")]
    assert len(summaries) == 1, caplog.text
    match = re.search(r" \| people (\d+), seen (\d+) \(([a-z_, \d]+)\) \| ", summaries[0])
    assert match, summaries[0]
    classes = {c.split()[-1] for c in match[3].split(", ")}
    assert int(match[2]) >= 1 and classes <= set(PERSON_CLASSES)
    assert "walker" in classes  # the person with the rollator coming up to the robot
