"""Stop within 0.2 s of any broken input (issue 19): a deadline on every input the motion
depends on (camera frames, perception estimates, odometry readings), frozen odometry, the
stop signals, and a camera source without one usable frame.

Times are measured on the base's recorded commands (``KinematicBase.commands``, stamped
with the monotonic clock) from the moment the missing input was due. ``MEASURED ...``
lines (``pytest -s``) give the numbers of docs/hardware.md's "Time to zero velocity".
"""

from __future__ import annotations

import asyncio
import json
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import AsyncIterator
from pathlib import Path

import numpy as np
import pytest

from robotapp.common.types import (
    BaseState,
    CameraMount,
    DepthFrame,
    Intrinsics,
    Pose2D,
    Velocity,
    depth_problem,
)
from robotapp.drivers.camera import DepthCamera
from robotapp.drivers.clock import MonotonicClock
from robotapp.drivers.errors import DriverError
from robotapp.drivers.playback import depth_png
from robotapp.drivers.playback.camera import PlaybackCamera
from robotapp.drivers.playback.config import PlaybackCameraConfig
from robotapp.drivers.playback.recording import RecordingReader, RecordingWriter
from robotapp.drivers.sim.config import KinematicBaseConfig
from robotapp.drivers.sim.kinematic_base import KinematicBase
from robotapp.drivers.speech.config import LogSpeakerConfig
from robotapp.drivers.speech.log_speaker import LogSpeaker
from robotapp.perception.passthrough import PassThroughPipeline
from robotapp.runtime.app import App
from robotapp.runtime.config import load_config
from robotapp.runtime.governor import MotionConfig, MotionGovernor
from robotapp.runtime.systemd import Notifier
from tests.helpers import ManualClock

ROOT = Path(__file__).resolve().parents[1]
INTR = Intrinsics(width=32, height=24, fx=30.0, fy=30.0, cx=15.5, cy=11.5)
GOAL_S = 0.2  # zero within this long of the moment the input was due
FAST_FPS = 30.0


def measured(what: str, seconds: float) -> None:
    print(f"MEASURED {what}: {seconds * 1e3:.0f} ms")


def first_zero_after(base: KinematicBase, t: float) -> tuple[float, Velocity]:
    """(time, command before it) of the first zero command the base took after ``t``."""
    previous = None
    for stamp, command in base.commands:
        if stamp > t and command.is_zero():
            assert previous is not None and not previous.is_zero(), "it was not moving"
            return stamp, previous
        previous = command
    raise AssertionError(f"no zero command after {t}: {base.commands[-5:]}")


# -- camera stall: no frame, or only broken ones ------------------------------------------------
class ScriptedCamera(DepthCamera):
    """``good`` usable frames at ``fps``, then nothing (``after="stall"``) or only frames
    with no depth (``after="broken"``) at the same rate, until stopped. ``nominal`` False:
    it does not say its rate (the governor measures it)."""

    def __init__(self, fps: float, good: int, after: str, nominal: bool = True) -> None:
        super().__init__()
        self.fps, self.good, self.after, self.nominal = fps, good, after, nominal
        self.clock = MonotonicClock()
        self.last_good: float | None = None
        self._stopped = asyncio.Event()

    @property
    def nominal_fps(self) -> float | None:
        return self.fps if self.nominal else None

    async def start(self) -> None:
        self._stopped.clear()

    async def stop(self) -> None:
        self._stopped.set()

    async def frames(self) -> AsyncIterator[DepthFrame]:
        t0 = self.clock.now()
        k = 0
        while not self._stopped.is_set():
            await asyncio.sleep(max(0.0, t0 + k / self.fps - self.clock.now()))
            if k < self.good:
                depth = np.full((INTR.height, INTR.width), 2.0, np.float32)
            elif self.after == "broken":
                depth = np.zeros((INTR.height, INTR.width), np.float32)
            else:
                await self._stopped.wait()
                return
            stamp = self.clock.now()
            if k < self.good:
                self.last_good = stamp
            yield DepthFrame(k, stamp, depth, INTR, CameraMount())
            k += 1


def config(*overrides: str):
    return load_config(ROOT / "config/dry-run.toml", list(overrides))


def constant_app(camera: DepthCamera, *overrides: str, pipeline=None) -> tuple[App, KinematicBase]:
    clock = MonotonicClock()
    base = KinematicBase(KinematicBaseConfig(), clock)
    app = App(
        config(
            "guidance.kind=constant",
            "guidance.vx_mps=0.3",
            "guidance.duration_s=0",
            *overrides,
        ),
        clock=clock,
        notifier=Notifier({}),
        camera=camera,
        base=base,
        speaker=LogSpeaker(LogSpeakerConfig(), clock),
        pipeline=pipeline or PassThroughPipeline(),
    )
    return app, base


@pytest.mark.parametrize("nominal", [True, False], ids=["nominal-rate", "measured-rate"])
@pytest.mark.parametrize("after", ["stall", "broken"])
async def test_a_camera_stall_stops_the_robot_within_0_2_s_of_the_frame_due(
    after: str, nominal: bool
) -> None:
    camera = ScriptedCamera(FAST_FPS, good=45, after=after, nominal=nominal)
    app, base = constant_app(camera)
    task = asyncio.create_task(app.run())
    try:
        while camera.last_good is None or time.monotonic() < camera.last_good + 0.6:
            assert not task.done()
            await asyncio.sleep(0.05)
        status = app.status_line()
    finally:
        app.request_stop("test over")
        assert await asyncio.wait_for(task, 5) == 0
    assert camera.last_good is not None
    due = camera.last_good + 1 / FAST_FPS
    zero_at, before = first_zero_after(base, camera.last_good)
    measured(f"camera {after} ({'nominal' if nominal else 'measured'} rate)", zero_at - due)
    assert before.vx > 0.1  # it was driving
    assert zero_at - due <= GOAL_S
    assert "motion stale_camera: no frame for" in status, status
    if nominal:
        assert f"(due every {1 / FAST_FPS:.3f} s)" in status
    if after == "broken":
        assert app.bad_frames > 0


async def test_a_stalled_perception_stops_the_robot_at_its_estimate_deadline() -> None:
    """Frames keep coming; the estimates stop: stale_perception within 0.2 s."""

    class StallingPipeline(PassThroughPipeline):
        def __init__(self) -> None:
            super().__init__()
            self.calls = 0
            self.last_done: float | None = None
            self.gate = threading.Event()

        def process(self, frame: DepthFrame):
            self.calls += 1
            if self.calls > 45:
                self.gate.wait(5)
                return super().process(frame)
            estimate = super().process(frame)
            self.last_done = time.monotonic()
            return estimate

    pipeline = StallingPipeline()
    camera = ScriptedCamera(FAST_FPS, good=10_000, after="stall")
    app, base = constant_app(camera, pipeline=pipeline)
    task = asyncio.create_task(app.run())
    try:
        while pipeline.calls <= 45 or time.monotonic() < (pipeline.last_done or 0) + 0.6:
            await asyncio.sleep(0.05)
        status = app.status_line()
    finally:
        pipeline.gate.set()
        app.request_stop("test over")
        assert await asyncio.wait_for(task, 5) == 0
    assert pipeline.last_done is not None
    due = pipeline.last_done + 1 / FAST_FPS  # the next estimate was due then
    zero_at, _ = first_zero_after(base, pipeline.last_done)
    measured("perception stall", zero_at - due)
    assert zero_at - due <= GOAL_S
    assert "motion stale_perception: no estimate for" in status, status


# -- the governor alone on the real clock: odometry ---------------------------------------------
class FaultyBase(KinematicBase):
    """A kinematic base whose odometry can go stale (the last reading again, its stamp
    too), freeze (fresh stamps, the same pose) or be stuck (the pose never changes)."""

    def __init__(self, clock: MonotonicClock) -> None:
        super().__init__(KinematicBaseConfig(), clock)
        self.mode = "ok"
        self.held: BaseState | None = None
        self.stuck_pose: Pose2D | None = None

    async def state(self) -> BaseState:
        real = await super().state()
        if self.mode == "stale" and self.held is not None:
            return self.held
        if self.mode == "frozen" and self.held is not None:
            return BaseState(real.stamp, self.held.pose, self.held.velocity, real.bumper)
        if self.stuck_pose is not None:
            return BaseState(real.stamp, self.stuck_pose, Velocity(), real.bumper)
        self.held = real
        return real


async def feed(gov: MotionGovernor, velocity: Velocity, stop: asyncio.Event) -> None:
    """The camera, perception and behaviour, all healthy at 30 Hz."""
    clock = gov.clock
    gov.camera_started(FAST_FPS)
    while not stop.is_set():
        now = clock.now()
        gov.frame_arrived(now)
        gov.perception_updated(now)
        gov.request(velocity)
        await asyncio.sleep(1 / FAST_FPS)


async def run_governor(config: MotionConfig, base: FaultyBase, script) -> MotionGovernor:
    """The governor and a healthy feed around ``await script(gov)``."""
    gov = MotionGovernor(config, base, base.clock)
    stop = asyncio.Event()
    feeder = asyncio.create_task(feed(gov, Velocity(0.3, 0.0, 0.0), stop))
    gov.start()
    try:
        await script(gov)
    finally:
        stop.set()
        await gov.shutdown()
        await feeder
    return gov


async def wait_until(condition, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        await asyncio.sleep(0.005)


async def test_a_stale_odometry_reading_stops_the_robot_within_0_2_s_of_its_due_time() -> None:
    base = FaultyBase(MonotonicClock())
    config = MotionConfig()

    async def script(gov: MotionGovernor) -> None:
        await asyncio.sleep(1.2)
        assert gov.reason == "ok" and gov.last_sent.vx > 0.1
        base.mode = "stale"
        await asyncio.sleep(0.6)
        assert gov.reason == "stale_odometry", gov.status_text
        assert "newest odometry reading" in gov.status_text

    await run_governor(config, base, script)
    assert base.held is not None
    due = base.held.stamp + config.odometry_period_s
    zero_at, _ = first_zero_after(base, base.held.stamp)
    measured("stale odometry", zero_at - due)
    assert zero_at - due <= GOAL_S


async def test_frozen_odometry_stops_the_robot_and_it_recovers_when_the_odometry_moves(
    caplog: pytest.LogCaptureFixture,
) -> None:
    base = FaultyBase(MonotonicClock())
    config = MotionConfig(odometry_stall_s=0.5)
    frozen_at: list[float] = []

    async def script(gov: MotionGovernor) -> None:
        await asyncio.sleep(1.2)
        assert gov.reason == "ok" and gov.last_sent.vx > 0.1
        base.mode = "frozen"
        frozen_at.append(time.monotonic())
        await wait_until(lambda: gov.reason == "frozen_odometry", 2.0)
        assert "pose unchanged for" in gov.status_text
        assert "trying again in" in gov.status_text
        await asyncio.sleep(0.3)
        assert gov.last_sent.is_zero()
        base.mode = "ok"  # the odometry moves again (the base did move meanwhile)
        await wait_until(lambda: gov.reason == "ok" and not gov.last_sent.is_zero(), 1.0)

    with caplog.at_level(logging.INFO, logger="robotapp.motion"):
        await run_governor(config, base, script)
    zero_at, _ = first_zero_after(base, frozen_at[0])
    measured("frozen odometry (odometry_stall_s 0.5 s), freeze to zero", zero_at - frozen_at[0])
    assert zero_at - frozen_at[0] <= config.odometry_stall_s + GOAL_S
    errors = [r for r in caplog.records if r.levelname == "ERROR"]
    assert len(errors) == 1 and "frozen odometry" in errors[0].getMessage()
    assert any("odometry moves again" in r.getMessage() for r in caplog.records)


async def test_a_robot_that_never_moves_tries_once_more_then_stays_stopped(
    caplog: pytest.LogCaptureFixture,
) -> None:
    base = FaultyBase(MonotonicClock())
    base.stuck_pose = Pose2D(1.0, 2.0, 0.5)  # the wheels are blocked: odometry never moves
    config = MotionConfig(odometry_stall_s=0.3, recover_s=0.3)
    tries: list[float] = []

    async def script(gov: MotionGovernor) -> None:
        await wait_until(lambda: gov.reason == "frozen_odometry", 3.0)
        tries.append(time.monotonic())
        await wait_until(lambda: gov.reason == "ok", 1.0)  # the one retry
        await wait_until(lambda: gov.reason == "frozen_odometry", 3.0)
        tries.append(time.monotonic())
        await asyncio.sleep(1.5)
        assert gov.reason == "frozen_odometry"
        assert "stopped until the odometry moves" in gov.status_text
        assert all(v.is_zero() for t, v in base.commands if t > tries[1] + 0.05)
        base.stuck_pose = Pose2D(1.1, 2.0, 0.5)  # pushed by hand: the odometry moves
        await wait_until(lambda: gov.reason == "ok" and not gov.last_sent.is_zero(), 1.0)

    with caplog.at_level(logging.INFO, logger="robotapp.motion"):
        await run_governor(config, base, script)
    errors = [r for r in caplog.records if r.levelname == "ERROR"]
    assert len(errors) == 1 and "frozen odometry" in errors[0].getMessage()


def test_a_camera_that_drops_most_frames_is_not_learnt_as_a_slow_one() -> None:
    """A camera that does not say its rate, 30 frames/s, then only one frame in ten: the
    gaps (0.33 s) are not learnt as its rate, so each one stays a stale_camera stop."""
    clock = ManualClock()
    base = KinematicBase(KinematicBaseConfig(), clock)
    gov = MotionGovernor(MotionConfig(), base, clock)
    for _ in range(10):
        clock.t += 1 / 30
        gov.frame_arrived(clock.now())
    assert gov._frames.period() == pytest.approx(1 / 30)
    for _ in range(20):
        clock.t += 10 / 30
        gov.frame_arrived(clock.now())
    assert gov._frames.period() == pytest.approx(1 / 30)
    gov.perception_updated(clock.now())
    gov.request(Velocity(0.2, 0, 0))
    clock.t += 0.2
    state = BaseState(clock.now(), Pose2D(), Velocity())
    assert gov.judge(clock.now(), state)[1] == "stale_camera"


def test_the_deadline_rule_nominal_measured_and_default_rates() -> None:
    """Frames due every 1 / nominal_fps, else the median of recent intervals, else the
    default; estimates as often as frames or their own slower rate; odometry every
    odometry_period_s; each overdue input_grace_s after it was due."""
    clock = ManualClock()
    base = KinematicBase(KinematicBaseConfig(), clock)
    gov = MotionGovernor(MotionConfig(), base, clock)
    gov.request(Velocity(0.2, 0, 0))
    gov.perception_updated(clock.now())
    gov.frame_arrived(clock.now())
    assert gov._frames.period() == pytest.approx(0.1)  # the default rate, 10 Hz
    for _ in range(5):
        clock.t += 0.05
        gov.frame_arrived(clock.now())
        gov.perception_updated(clock.now())
        gov.request(Velocity(0.2, 0, 0))
    assert gov._frames.period() == pytest.approx(0.05)  # measured
    gov.camera_started(30.0)
    assert gov._frames.period() == pytest.approx(1 / 30)  # nominal
    assert gov._estimate_period() == pytest.approx(0.05)  # estimates slower than frames
    now = clock.now()
    assert gov.judge(now, BaseState(now, Pose2D(), Velocity()))[1] == "ok"
    clock.t += 1 / 30 + 0.1 + 1e-6
    command, reason, detail = gov.judge(clock.now(), BaseState(clock.now(), Pose2D(), Velocity()))
    assert (command, reason) == (Velocity(), "stale_camera")
    assert detail == "no frame for 0.13 s (due every 0.033 s)"
    gov.frame_arrived(clock.now())
    clock.t += 0.02
    reason, detail = gov.judge(clock.now(), BaseState(clock.now(), Pose2D(), Velocity()))[1:]
    assert reason == "stale_perception" and detail == "no estimate for 0.15 s (due every 0.050 s)"
    old = BaseState(clock.now() - 0.25, Pose2D(), Velocity())
    gov.perception_updated(clock.now())
    reason, detail = gov.judge(clock.now(), old)[1:]
    assert reason == "stale_odometry" and detail == (
        "newest odometry reading 0.25 s old (due every 0.1 s)"
    )


async def test_a_deadline_wake_up_sends_only_a_zero_and_only_when_an_input_is_missing() -> None:
    clock = ManualClock()
    base = KinematicBase(KinematicBaseConfig(), clock)
    gov = MotionGovernor(MotionConfig(), base, clock)
    gov.camera_started(FAST_FPS)

    def inputs() -> None:
        gov.frame_arrived(clock.now())
        gov.perception_updated(clock.now())
        gov.request(Velocity(0.3, 0.0, 0.0))

    for _ in range(10):
        inputs()
        await gov.tick()
        clock.t += gov.period
    assert gov.reason == "ok" and gov.last_sent.vx > 0.2
    inputs()
    count = base.command_count
    odometry_due = gov.next_deadline()  # the reading of the last tick is due first
    assert odometry_due == pytest.approx(clock.now() - gov.period + 0.1 + 0.1)
    clock.t = odometry_due + 1e-4
    assert await gov.check_deadlines() is None  # a fresh reading: nothing sent
    assert base.command_count == count
    frame_due = gov.next_deadline()
    assert frame_due == pytest.approx(clock.now() - 1e-4 + 1 / FAST_FPS)
    clock.t = frame_due + 1e-4
    assert await gov.check_deadlines() == Velocity()
    assert base.command_count == count + 1 and gov.reason == "stale_camera"
    assert gov.deadline_stops == 1
    assert gov.next_deadline() is None  # standing: the periods do the rest


def test_depth_at_or_beyond_the_sensors_maximum_is_no_reading() -> None:
    far = np.full((INTR.height, INTR.width), 65.535, np.float32)  # 65535 mm everywhere
    assert "no valid reading" in depth_problem(far, INTR)
    far[:5] = 0.0
    assert "no valid reading" in depth_problem(far, INTR)
    assert "no valid reading" in depth_problem(np.full_like(far, 25.0), INTR)
    far[0, 0] = 3.0  # one real reading: usable
    assert depth_problem(far, INTR) is None


# -- a source without one usable frame -------------------------------------------------------
def recording_of(path: Path, value_m: float, frames: int = 6) -> Path:
    with RecordingWriter(path, INTR, CameraMount(z=1.0), 15.0, source="tests") as writer:
        for k in range(frames):
            writer.write(np.full((INTR.height, INTR.width), value_m), stamp=k / 15, odom=Pose2D())
    return path


@pytest.mark.parametrize("loop", [False, True], ids=["once", "loop"])
@pytest.mark.parametrize("value_m", [0.0, 65.535], ids=["all-zero", "all-65535mm"])
async def test_a_recording_without_one_usable_frame_is_a_failure(
    tmp_path: Path, loop: bool, value_m: float
) -> None:
    path = recording_of(tmp_path / "bad", value_m)
    app = App(
        load_config(
            write_config(tmp_path),
            [f"camera.path={path}", "camera.pace=fast", f"camera.loop={str(loop).lower()}"],
        ),
        notifier=Notifier({}),
    )
    assert await asyncio.wait_for(app.run(), 20) == 1
    assert "without one usable frame" in app.stop_reason
    assert "all 6 frames unusable" in app.stop_reason
    assert app.frames == 0


async def test_a_later_looping_pass_without_a_usable_frame_restarts_the_camera(
    tmp_path: Path,
) -> None:
    path = recording_of(tmp_path / "good", 2.0, frames=4)
    camera = PlaybackCamera(
        PlaybackCameraConfig(path=str(path), pace="fast", loop=True), MonotonicClock()
    )
    await camera.start()
    entries = RecordingReader(path).entries
    frames = 0
    with pytest.raises(DriverError, match="without one usable frame"):
        async for _frame in camera.frames():
            frames += 1
            if frames == len(entries):  # the files change under the running playback
                for entry in entries:
                    depth_png.write_depth_png(
                        entry.depth_file, np.zeros((INTR.height, INTR.width), np.uint16)
                    )
    assert frames == len(entries)


def write_config(tmp_path: Path) -> Path:
    """A dry run with the pass-through perception (quick to start)."""
    path = tmp_path / "run.toml"
    path.write_text(
        '[camera]\nkind = "playback"\n[base]\nkind = "kinematic"\n[speech]\nkind = "log"\n'
        '[perception]\nkind = "passthrough"\n[guidance]\nkind = "hold"\n'
    )
    return path


def robotapp_run(tmp_path: Path, *overrides: str) -> subprocess.Popen:
    args = [sys.executable, "-m", "robotapp", "run", "--config", str(write_config(tmp_path))]
    for override in overrides:
        args += ["--set", override]
    return subprocess.Popen(
        args, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )


def test_robotapp_run_on_an_all_zero_looping_recording_exits_1(tmp_path: Path) -> None:
    path = recording_of(tmp_path / "zeros", 0.0)
    proc = robotapp_run(tmp_path, f"camera.path={path}", "camera.loop=true", "camera.pace=fast")
    output, _ = proc.communicate(timeout=60)
    assert proc.returncode == 1, output
    assert "camera stream ended without one usable frame" in output


# -- stop signals ------------------------------------------------------------------------------
def trace_lines(trace: Path) -> list[dict]:
    if not trace.exists():
        return []
    return [json.loads(line) for line in trace.read_text().splitlines() if line.endswith("}")]


def start_driving(tmp_path: Path, small_recording: Path) -> tuple[subprocess.Popen, Path]:
    """``robotapp run`` with the constant behaviour, once the base is driving."""
    trace = tmp_path / "commands.jsonl"
    proc = robotapp_run(
        tmp_path,
        f"camera.path={small_recording}",
        "camera.loop=true",
        "guidance.kind=constant",
        "guidance.vx_mps=0.2",
        "guidance.duration_s=0",
        f"base.trace={trace}",
    )
    deadline = time.monotonic() + 60
    while not any(line["vx"] > 0.1 for line in trace_lines(trace)):
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            raise AssertionError(f"never drove: {proc.communicate()[0]}")
        time.sleep(0.05)
    return proc, trace


def assert_stopped_at_zero(trace: Path, sent: float) -> float:
    """The trace ends with zero, the app's last command too; returns the time from ``sent``
    (the signal, on the monotonic clock the base stamps its trace with) to the first zero."""
    lines = trace_lines(trace)
    zero = next(line for line in lines if line["t"] >= sent - 1e-6 and line["vx"] == 0)
    last = lines[-1]
    assert (last["vx"], last["vy"], last["omega"]) == (0, 0, 0), last
    commands = [line for line in lines if line["source"] == "command"]
    last_command = commands[-1]
    assert (last_command["vx"], last_command["vy"], last_command["omega"]) == (0, 0, 0)
    return zero["t"] - sent


@pytest.mark.parametrize("sig", ["SIGHUP", "SIGQUIT", "SIGTERM", "SIGINT"])
def test_each_stop_signal_stops_at_zero_and_exits_0(
    tmp_path: Path, small_recording: Path, sig: str
) -> None:
    proc, trace = start_driving(tmp_path, small_recording)
    try:
        sent = time.monotonic()
        proc.send_signal(getattr(signal, sig))
        rc = proc.wait(timeout=5)
        elapsed = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
        output = proc.communicate()[0]
    assert rc == 0, output
    assert elapsed < 2.0
    assert f"stopping: {sig}" in output
    to_zero = assert_stopped_at_zero(trace, sent)
    measured(f"{sig} to zero", to_zero)
    measured(f"{sig} to exit", elapsed)
    assert to_zero <= GOAL_S


def test_a_second_signal_during_the_shutdown_exits_at_once(
    tmp_path: Path, small_recording: Path
) -> None:
    proc, trace = start_driving(tmp_path, small_recording)
    try:
        sent = time.monotonic()
        os.kill(proc.pid, signal.SIGTERM)
        os.kill(proc.pid, signal.SIGINT)
        rc = proc.wait(timeout=5)
        elapsed = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
        output = proc.communicate()[0]
    measured("second signal to exit", elapsed)
    assert rc == 1, output
    assert elapsed < 1.0
    assert "SIGINT during the shutdown (after SIGTERM): exiting now" in output
    assert_stopped_at_zero(trace, sent)
