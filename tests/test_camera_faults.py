"""Camera faults end to end (issue 19, "safety under faults"): the whole app, with the
playback camera on a real recording folder (written with the project's RecordingWriter),
the constant behaviour requesting 0.2 m/s, and the ``robotino_rest`` base against the fake
Robotino over loopback HTTP. Each case damages the recording in its middle, the way a
disk, a copy or a live recorder can: a corrupt PNG (random bytes), a truncated PNG, a
missing file, a wrong-size frame, an all-zero frame, a 1.5 s stretch of bad frames (every
kind in turn), a stall (a 1 s gap in the recorded stamps, replayed with ``pace =
"recorded"``), and a camera that delivers one usable frame in ten for 3 s.

Measured on what the robot imitation received (``FakeRobotino.commands``, stamped with
the monotonic clock, the app's clock too): the time from the moment a fresh frame was due
(the last good frame's emission + one frame interval, the governor's deadline rule) to the
first zero command, and the time from the first good frame after the fault to the first
moving command again (recovery: the governor's next period, at most 0.1 s, as its
deadline wake-ups only ever send zeros). The goal: zero within 0.2 s of the due time.
Every case also asserts that the run survives (it ends with the recording, exit status 0,
every good frame delivered) and says why it stopped (the governor's ``stale_camera`` log
line or STATUS=, the playback camera's warning naming the file). ``MEASURED`` lines
(``python -m pytest tests/test_camera_faults.py -s``) give the table of docs/hardware.md.

The recording runs at 30 frames/s (the Kinect v2's rate), and the playback camera says so
(``nominal_fps``, the recorded stamps' rate). The governor counts a frame missing
``input_grace_s`` (0.1 s) after it was due, 1/30 s after the last one, so a single bad
frame (the next good one comes 1/15 s after the last) passes no deadline and is
tolerated: the robot drives on. Each single-frame fault is therefore injected twice: once
alone (asserted: no zero command at all while it passes) and then as a burst of
``BURST`` frames (0.2 s without a usable frame, a deadline passes: asserted to stop).
The perception is the pass-through pipeline, so the times are the camera path's and the
governor's, not the detector's speed on this machine; the stretch runs with the shipped
detector as well.
"""

from __future__ import annotations

import asyncio
import itertools
import logging
import math
import random
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from robotapp.common.types import CameraMount, DepthFrame, Intrinsics, Pose2D
from robotapp.drivers.playback.camera import BAD_RUN_SHOWN
from robotapp.drivers.playback.depth_png import encode_depth_mm, write_depth_png
from robotapp.drivers.playback.recording import FrameEntry, RecordingWriter
from robotapp.drivers.robotino.fake_rest_server import Command, FakeRobotino
from robotapp.runtime.app import App
from robotapp.runtime.config import load_config
from robotapp.runtime.systemd import Notifier

INTR = Intrinsics(width=64, height=48, fx=50.0, fy=50.0, cx=31.5, cy=23.5)
FPS = 30.0
SPEED = 0.2  # m/s, the constant behaviour's request
GOAL_S = 0.2  # zero within this long of the moment the frame was due
RECOVERY_S = 0.35  # moving again within this long of the first good frame after the fault
SINGLE_AT = 30  # the lone bad frame (1 s in: the robot drives)
BURST_AT = 55  # the burst's first frame
BURST = 5  # bad frames in a burst: 6/30 s between good frames, a deadline passes
STRETCH_S = 1.5  # the stretch of bad frames
STALL_S = 1.0  # the gap in the recorded stamps
TAIL_S = 1.3  # good frames after the last fault: recovery, then full speed again


def measured(what: str, seconds: float) -> None:
    print(f"MEASURED {what}: {seconds * 1e3:.0f} ms")


# -- the recording and its damage ---------------------------------------------------------------
def scene(k: int) -> np.ndarray:
    """A floor-like ramp with a near blob moving across (metres)."""
    depth = np.tile(np.linspace(4.0, 1.0, INTR.height, dtype=np.float32)[:, None], (1, INTR.width))
    depth[10:40, 20 + k % 20 : 28 + k % 20] = 2.0
    return depth


def write_recording(path: Path, frames: int, gap_at: int | None = None) -> list[FrameEntry]:
    """``frames`` frames at FPS with the project's writer; with ``gap_at``, frame ``gap_at``
    and all after it are stamped STALL_S later (the camera stalled before it)."""
    entries = []
    with RecordingWriter(path, INTR, CameraMount(z=1.0), FPS, source="tests") as writer:
        for k in range(frames):
            stamp = k / FPS + (STALL_S if gap_at is not None and k >= gap_at else 0.0)
            entries.append(writer.write(scene(k), stamp=stamp, odom=Pose2D()))
    return entries


def corrupt(entry: FrameEntry) -> None:
    """Random bytes where the PNG was."""
    entry.depth_file.write_bytes(random.Random(entry.index).randbytes(4000))


def truncate(entry: FrameEntry) -> None:
    """The PNG cut in half (a copy or a write interrupted)."""
    data = entry.depth_file.read_bytes()
    entry.depth_file.write_bytes(data[: len(data) // 2])


def remove(entry: FrameEntry) -> None:
    entry.depth_file.unlink()


def wrong_size(entry: FrameEntry) -> None:
    """A valid 16-bit PNG of another size than the recording's intrinsics."""
    write_depth_png(entry.depth_file, encode_depth_mm(np.full((24, 32), 2.0)))


def all_zero(entry: FrameEntry) -> None:
    """A valid PNG with no reading at all."""
    write_depth_png(entry.depth_file, np.zeros((INTR.height, INTR.width), np.uint16))


DAMAGE: dict[str, tuple[Callable[[FrameEntry], None], str]] = {
    # name: (how, what the playback camera's warning says)
    "corrupt PNG": (corrupt, "unreadable PNG: not a PNG file (bad signature)"),
    "truncated PNG": (truncate, "unreadable PNG: truncated (the file ends inside a 'IDAT' chunk)"),
    "missing file": (remove, "missing depth file: no such file"),
    "wrong-size frame": (
        wrong_size,
        "wrong image size: the image is 32x24, the recording's intrinsics say 64x48",
    ),
    "all-zero frame": (all_zero, "depth has no valid reading (all zero)"),
}


# -- the app against the fake robot ---------------------------------------------------------
class StatusNotifier(Notifier):
    """No systemd; keeps every STATUS= text the app sends."""

    def __init__(self) -> None:
        super().__init__({})
        self.statuses: list[str] = []

    def status(self, text: str) -> bool:
        self.statuses.append(text)
        return False


@dataclass
class Run:
    """What one run left: the robot's commands, the frames the camera delivered (emission
    time, recorded stamp), the STATUS= texts, the exit code and the camera's counts."""

    commands: list[Command]
    frames: list[tuple[float, float]]
    statuses: list[str]
    exit_code: int
    bad_frames: int
    stop_reason: str

    def last_good_before(self, stamp: float) -> float:
        """Emission time of the last frame delivered with a recorded stamp before ``stamp``."""
        return max(t for t, s in self.frames if s < stamp - 1e-9)

    def first_good_from(self, stamp: float) -> float:
        return min(t for t, s in self.frames if s >= stamp - 1e-9)

    def first_zero_after(self, t: float, driving: bool = True) -> float:
        """The first zero command after ``t``; with ``driving``, the robot was moving at
        more than half SPEED before it."""
        previous = None
        for c in self.commands:
            if c.t > t and c.is_zero():
                if driving:
                    assert previous is not None and previous.vx > SPEED / 2, previous
                return c.t
            previous = c
        raise AssertionError(f"no zero command after {t}")

    def in_force(self, t: float) -> Command:
        """The last command the robot received up to ``t``."""
        return [c for c in self.commands if c.t <= t][-1]

    def first_moving_after(self, t: float) -> float:
        return next(c.t for c in self.commands if c.t > t and not c.is_zero())

    def zeros_between(self, t0: float, t1: float) -> list[float]:
        return [c.t for c in self.commands if t0 <= c.t <= t1 and c.is_zero()]


#: ``[perception]`` of a run: the pass-through pipeline (the camera path's own times), or the
#: shipped detector and tracker, the dry run's (the whole app as it runs on the robot)
PERCEPTION = {
    "passthrough": 'kind = "passthrough"\n',
    "detector": 'kind = "proposals"\nmodel = "shipped"\n[tracking]\nparams = "shipped"\n',
}


def write_config(folder: Path, perception: str = "passthrough") -> Path:
    """The run: the playback camera on its recorded schedule (not looping: the run ends
    with the recording), the REST base, ``perception`` (a key of PERCEPTION), the constant
    behaviour, STATUS= every 0.1 s. The camera's deadline is the default one under test;
    the base's are relaxed (a whole answer within 0.3 s, an odometry reading due every
    0.3 s), so that the load of a shared test machine (the fake robot's threads share the
    interpreter with the app) does not show as link or odometry faults, which are
    tests/test_rest_faults.py's and tests/test_fault_deadlines.py's."""
    path = folder / "run.toml"
    path.write_text(
        '[camera]\nkind = "playback"\npace = "recorded"\n'
        '[base]\nkind = "robotino_rest"\nread_timeout_s = 0.3\nconnect_timeout_s = 0.3\n'
        '[speech]\nkind = "log"\n'
        f"[perception]\n{PERCEPTION[perception]}"
        f'[guidance]\nkind = "constant"\nvx_mps = {SPEED}\nduration_s = 0\n'
        "[motion]\nodometry_period_s = 0.3\n"
        "[service]\nstatus_interval_s = 0.1\n"
    )
    return path


async def run_app(recording: Path, perception: str = "passthrough") -> Run:
    """The app of :func:`write_config` on ``recording``, driving a fake robot."""
    with FakeRobotino() as robot:
        config = load_config(
            write_config(recording.parent, perception),
            [f"camera.path={recording}", f"base.url={robot.url}"],
        )
        notifier = StatusNotifier()
        app = App(config, notifier=notifier)
        frames: list[tuple[float, float]] = []
        put = app.mailbox.put

        def tap(frame: DepthFrame) -> None:
            frames.append((frame.stamp, frame.source_stamp))
            put(frame)

        app.mailbox.put = tap  # type: ignore[method-assign]
        exit_code = await asyncio.wait_for(app.run(), 30)
        commands = list(robot.commands)
    return Run(commands, frames, notifier.statuses, exit_code, app.bad_frames, app.stop_reason)


def playback_log(caplog: pytest.LogCaptureFixture) -> list[str]:
    """What the playback camera logged at warning level or above (its bad frames)."""
    return [
        r.getMessage()
        for r in caplog.records
        if r.name == "robotapp.drivers.playback" and r.levelno >= logging.WARNING
    ]


def why(caplog: pytest.LogCaptureFixture) -> list[str]:
    """The governor's changes of reason and the base driver's link changes (for a failure's
    message: what stopped the robot)."""
    names = ("robotapp.motion", "robotapp.drivers.robotino.rest")
    return [r.getMessage() for r in caplog.records if r.name in names]


def assert_ran_to_the_end(run: Run, frames: int) -> None:
    """No crash: the run ended with the recording, exit 0, every good frame delivered."""
    assert run.exit_code == 0, run.stop_reason
    assert run.stop_reason == "camera stream ended"
    assert len(run.frames) == frames - run.bad_frames
    assert run.commands[-1].is_zero()


def assert_drives_again(run: Run, after: float) -> None:
    """Up to full speed again after ``after`` (the ramp from rest takes 0.5 s)."""
    moving = [c.vx for c in run.commands if c.t > after and not c.is_zero()]
    assert moving and max(moving) == pytest.approx(SPEED, abs=0.02), moving


# -- the cases ---------------------------------------------------------------------------------
@pytest.mark.parametrize("fault", list(DAMAGE))
async def test_a_bad_frame_is_tolerated_a_burst_stops_the_robot_within_0_2_s(
    tmp_path: Path, fault: str, caplog: pytest.LogCaptureFixture
) -> None:
    """One bad frame: the next good one comes 2/30 s after the last, before the deadline
    (1/30 s + input_grace_s): no zero command at all. Then BURST bad frames in a row:
    a deadline passes, zero within 0.2 s of the due time (``stale_camera``, logged), and
    the robot drives on once good frames return."""
    damage, says = DAMAGE[fault]
    frames = BURST_AT + BURST + round(TAIL_S * FPS)
    entries = write_recording(tmp_path / "rec", frames)
    burst = entries[BURST_AT : BURST_AT + BURST]
    for entry in [entries[SINGLE_AT], *burst]:
        damage(entry)
    with caplog.at_level(logging.INFO):
        run = await run_app(tmp_path / "rec")

    assert_ran_to_the_end(run, frames)
    assert run.bad_frames == 1 + BURST
    assert playback_log(caplog) == [
        f"skipping frame {SINGLE_AT}, {entries[SINGLE_AT].depth_file}: {says}",
        *(f"skipping frame {e.index}, {e.depth_file}: {says}" for e in burst[:BAD_RUN_SHOWN]),
        f"skipped {BURST} frames in a row, frames {BURST_AT} to {BURST_AT + BURST - 1} "
        f"({BAD_RUN_SHOWN} logged one by one)",
    ]
    # the lone bad frame: no deadline passed, the robot drove on
    before = run.last_good_before(entries[SINGLE_AT].stamp)
    after = run.first_good_from(entries[SINGLE_AT + 1].stamp)
    assert run.in_force(before).vx > SPEED / 2  # driving
    assert run.zeros_between(before, after + GOAL_S) == [], why(caplog)
    gap = after - before
    measured(f"{fault}, 1 frame: gap between good frames (no zero)", gap)
    assert gap < 3 / FPS  # the bad frame's slot only: the next good frame is not delayed
    # the burst: stopped within 0.2 s of the due frame
    due = run.last_good_before(burst[0].stamp) + 1 / FPS
    to_zero = run.first_zero_after(due - 1 / FPS) - due
    back = run.first_good_from(burst[-1].stamp + 1e-6)
    recovery = run.first_moving_after(back) - back
    measured(f"{fault}, {BURST} frames: due -> zero", to_zero)
    measured(f"{fault}, {BURST} frames: good frame -> moving", recovery)
    assert to_zero <= GOAL_S
    assert recovery <= RECOVERY_S
    assert_drives_again(run, back + recovery)
    stale = [r.getMessage() for r in caplog.records if "-> stale_camera" in r.getMessage()]
    assert stale and "no frame for" in stale[0], stale
    assert f"(due every {1 / FPS:.3f} s)" in stale[0]  # the recording's rate, said by the camera


@pytest.mark.parametrize("perception", list(PERCEPTION))
async def test_a_stretch_of_bad_frames_stops_the_robot_until_good_frames_return(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, perception: str
) -> None:
    """STRETCH_S of bad frames, every kind in turn: zero within 0.2 s of the first missing
    frame's due time, zero all along (STATUS= says stale_camera), moving again after. With
    the shipped detector too (about 50 ms a frame here, slower than the camera: its own
    estimate deadline may stop the robot now and then, so there only the camera's
    bounds are asserted, not an uninterrupted drive)."""
    start, count = 30, round(STRETCH_S * FPS)
    frames = start + count + round(TAIL_S * FPS)
    entries = write_recording(tmp_path / "rec", frames)
    kinds = list(DAMAGE.values())
    for k, entry in enumerate(entries[start : start + count]):
        kinds[k % len(kinds)][0](entry)
    with caplog.at_level(logging.INFO):
        run = await run_app(tmp_path / "rec", perception)

    assert_ran_to_the_end(run, frames)
    assert run.bad_frames == count
    logged = playback_log(caplog)  # not one line per bad frame: the first few, then a sum
    assert len(logged) == BAD_RUN_SHOWN + 1, logged
    assert logged[-1] == (
        f"skipped {count} frames in a row, frames {start} to {start + count - 1} "
        f"({BAD_RUN_SHOWN} logged one by one)"
    )
    last = run.last_good_before(entries[start].stamp)
    due = last + 1 / FPS
    to_zero = run.first_zero_after(last, driving=perception == "passthrough") - due
    back = run.first_good_from(entries[start + count].stamp)
    recovery = run.first_moving_after(back) - back
    measured(f"{STRETCH_S:g} s of bad frames ({perception}): due -> zero", to_zero)
    measured(f"{STRETCH_S:g} s of bad frames ({perception}): good frame -> moving", recovery)
    assert to_zero <= GOAL_S
    assert run.in_force(due + GOAL_S).is_zero()
    assert all(c.is_zero() for c in run.commands if due + GOAL_S < c.t < back)
    assert any("motion stale_camera: no frame for" in s for s in run.statuses), run.statuses
    if perception == "passthrough":
        assert recovery <= RECOVERY_S
        assert_drives_again(run, back + recovery)
    else:  # an estimate first (the detector's time), then the next period
        assert recovery <= RECOVERY_S + 0.25


async def test_a_stall_in_the_recorded_stamps_stops_the_robot_until_frames_return(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """A 1 s gap in the recorded stamps, replayed on the recorded schedule: no frame at all
    for 1 s; zero within 0.2 s of the due time, moving again once frames come."""
    at = 30
    frames = at + round(TAIL_S * FPS)
    entries = write_recording(tmp_path / "rec", frames, gap_at=at)
    with caplog.at_level(logging.INFO):
        run = await run_app(tmp_path / "rec")

    assert_ran_to_the_end(run, frames)
    assert run.bad_frames == 0
    due = run.last_good_before(entries[at].stamp) + 1 / FPS
    to_zero = run.first_zero_after(due - 1 / FPS) - due
    back = run.first_good_from(entries[at].stamp)
    recovery = run.first_moving_after(back) - back
    measured(f"stall {STALL_S:g} s: due -> zero", to_zero)
    measured(f"stall {STALL_S:g} s: good frame -> moving", recovery)
    assert back - due == pytest.approx(STALL_S, abs=0.05)  # the camera kept the schedule
    assert to_zero <= GOAL_S
    assert recovery <= RECOVERY_S
    assert any("motion stale_camera: no frame for" in s for s in run.statuses), run.statuses
    stale = [r.getMessage() for r in caplog.records if "-> stale_camera" in r.getMessage()]
    assert stale, "the governor did not log the stop"
    assert_drives_again(run, back + recovery)


async def test_a_camera_that_delivers_one_frame_in_ten_stops_the_robot_at_every_gap(
    tmp_path: Path,
) -> None:
    """3 s in which only one frame in 10 is usable (the others corrupt): 3 frames/s where
    30 are due. Every gap passes a deadline, so every one ends in zero within 0.2 s of
    the frame due after the last good one, however many gaps came before (the camera's
    rate is the recording's, not learnt from the gaps); between them the robot gets no
    more than the ramp's first steps from rest."""
    start, count, keep = 30, 90, 10
    frames = start + count + round(TAIL_S * FPS)
    entries = write_recording(tmp_path / "rec", frames)
    for entry in entries[start : start + count]:
        if (entry.index - start) % keep != keep - 1:
            corrupt(entry)
    run = await run_app(tmp_path / "rec")

    assert_ran_to_the_end(run, frames)
    assert run.bad_frames == count - count // keep
    good = [
        t for t, s in run.frames if entries[start - 1].stamp <= s < entries[start + count].stamp
    ]
    assert len(good) == 1 + count // keep
    late = []  # per gap: the first zero after its last moving command, from the due time
    for last, following in itertools.pairwise(good):
        moving = [c.t for c in run.commands if last < c.t < following and not c.is_zero()]
        if moving:
            stop = min(run.zeros_between(moving[-1], following), default=math.inf)
            late.append(stop - last - 1 / FPS)
    assert late, "it never moved between the good frames"
    measured("1 frame in 10 for 3 s: worst due -> zero over the gaps", max(late))
    assert max(late) <= GOAL_S, late
    during = [c.vx for c in run.commands if good[0] + GOAL_S < c.t < good[-1] + GOAL_S]
    assert max(during) < SPEED / 2, during
    back = run.first_good_from(entries[start + count].stamp)
    assert_drives_again(run, run.first_moving_after(back))
