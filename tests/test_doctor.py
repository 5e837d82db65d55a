"""robotapp doctor: every device checked once, OK/FAIL lines with fix hints, exit status,
and nothing but zero velocity ever sent to the base."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import pytest

from robotapp import cli
from robotapp.common.types import BaseState, DepthFrame, Pose2D, Velocity
from robotapp.drivers import factory
from robotapp.drivers.base import MobileBase
from robotapp.drivers.camera import DepthCamera
from robotapp.drivers.errors import DriverError
from robotapp.runtime import config as config_module
from robotapp.runtime.doctor import check_base, check_camera

ROOT = Path(__file__).resolve().parents[1]
DRY_RUN = str(ROOT / "config" / "dry-run.toml")


def doctor(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, list[str], str]:
    code = cli.main(["doctor", *args])
    captured = capsys.readouterr()
    return code, captured.out.splitlines(), captured.err


def test_dry_run_config_passes_every_check(capsys: pytest.CaptureFixture[str]) -> None:
    code, lines, _ = doctor(capsys, "--config", DRY_RUN)
    assert code == 0, lines
    assert lines[0] == f"OK   config: {DRY_RUN} validates"
    names = [line.split(":", 1)[0] for line in lines[1:5]]
    assert names == [
        "OK   camera (playback)",
        "OK   base (kinematic)",
        "OK   speech (log)",
        "OK   model (proposals)",
    ]
    assert "valid 960x540 frame" in lines[1]
    assert "zero velocity sent" in lines[2]
    assert "detector.onnx loaded: fast-rcnn-v1" in lines[4] and "dummy run" in lines[4]
    assert lines[5] == "4 of 4 device checks passed"


def test_the_simulated_world_is_checked_as_one(capsys: pytest.CaptureFixture[str]) -> None:
    scenario = ROOT / "config" / "scenarios" / "pedestrian_approaches.toml"
    code, lines, _ = doctor(
        capsys,
        "--config",
        str(ROOT / "config" / "sim.toml"),
        "--set",
        f"camera.scenario={scenario}",
        "--quiet-speech",
    )
    assert code == 0, lines
    assert lines[1].startswith("OK   camera (sim): valid ")
    assert lines[2].startswith("OK   base (sim): answered")
    assert lines[3] == "OK   speech (log): not spoken (--quiet-speech)"


def test_a_model_file_that_is_missing_stops_at_the_config(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    missing = tmp_path / "gone.onnx"
    code, lines, err = doctor(capsys, "--config", DRY_RUN, "--set", f"perception.model={missing}")
    assert code == 2
    assert lines[0].startswith("FAIL config: ") and str(missing) in lines[0]
    assert f'[perception] model = "{missing}" names a file that does not exist' in lines[0]
    assert str(missing) not in err  # the failure is said once, on its FAIL line


def test_a_model_file_that_cannot_be_loaded_stops_at_the_config(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, small_recording: Path
) -> None:
    # config validation opens the model (option check, tests/test_bad_inputs.py): a file
    # that is no ONNX model is a configuration error, said once on the FAIL config line
    broken = tmp_path / "detector.onnx"
    broken.write_bytes(b"this is not an ONNX model")
    code, lines, err = doctor(
        capsys,
        "--config",
        DRY_RUN,
        "--set",
        f"perception.model={broken}",
        "--set",
        f"camera.path={small_recording}",
    )
    assert code == 2
    assert lines[0].startswith("FAIL config: ")
    assert f'[perception] model = "{broken}" is not a usable detector model' in lines[0]
    assert not [line for line in lines if line.startswith("FAIL model")]
    assert str(broken) not in err


def test_an_unreachable_robotino_fails_with_a_hint(
    capsys: pytest.CaptureFixture[str], small_recording: Path
) -> None:
    assert "robotino_rest" in factory.BASES
    code, lines, err = doctor(
        capsys,
        "--config",
        DRY_RUN,
        "--set",
        f"camera.path={small_recording}",
        "--set",
        "base.kind=robotino_rest",
        "--set",
        "base.url=http://127.0.0.1:9",
        "--set",
        "base.open_timeout_s=0.3",
        "--timeout",
        "2",
    )
    assert code == 1
    (base_line,) = [line for line in lines if line.startswith("FAIL base")]
    assert base_line.startswith("FAIL base (robotino_rest): Robotino REST at http://127.0.0.1:9")
    assert "refused" in base_line
    assert "-> check [base] url, that the Robotino is switched on" in base_line
    assert "refused" not in err  # said once: the driver's own warnings are held back


def test_a_camera_that_cannot_open_fails_with_a_hint(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    empty = tmp_path / "not-a-recording"
    empty.mkdir()
    code, lines, _ = doctor(capsys, "--config", DRY_RUN, "--set", f"camera.path={empty}")
    assert code == 1
    assert lines[1].startswith("FAIL camera (playback): playback camera: ")
    assert "-> check [camera] path" in lines[1]
    assert lines[2].startswith("OK   base (kinematic)")  # the other checks still ran


def test_bad_timeout_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = doctor(capsys, "--config", DRY_RUN, "--timeout", "0")
    assert code == 2 and "--timeout must be > 0" in err


# -- fakes through the factory registry --------------------------------------------------
@dataclass
class RecordingBaseConfig:
    fail_state: bool = False
    trace: str = ""  # config/dry-run.toml sets it


class RecordingBase(MobileBase):
    """Remembers every command; ``state()`` fails when configured to."""

    instances: ClassVar[list[RecordingBase]] = []

    def __init__(self, config: RecordingBaseConfig, clock: object) -> None:
        self.config = config
        self.commands: list[Velocity] = []
        self.opened = self.closed = False
        RecordingBase.instances.append(self)

    async def open(self) -> None:
        self.opened = True

    async def set_velocity(self, vx: float, vy: float, omega: float) -> None:
        self.commands.append(Velocity(vx, vy, omega))

    async def state(self) -> BaseState:
        if self.config.fail_state:
            raise DriverError("odometry request timed out")
        return BaseState(stamp=0.0, pose=Pose2D(1.5, -0.5, 0.25), velocity=Velocity(), bumper=True)

    async def close(self) -> None:
        self.closed = True
        await super().close()


@pytest.fixture
def recording_base(monkeypatch: pytest.MonkeyPatch) -> type[RecordingBase]:
    """Register RecordingBase as ``[base] kind = "recording"`` for one test."""
    RecordingBase.instances = []
    kind = factory.DriverKind(RecordingBaseConfig, "tests.test_doctor:RecordingBase", "test base")
    monkeypatch.setitem(factory.BASES, "recording", kind)
    kinds = config_module.SECTIONS["base"].kinds
    assert kinds is not None
    monkeypatch.setitem(kinds, "recording", RecordingBaseConfig)
    return RecordingBase


def test_doctor_only_ever_sends_zero_velocity(
    capsys: pytest.CaptureFixture[str], small_recording: Path, recording_base: type[RecordingBase]
) -> None:
    code, lines, _ = doctor(
        capsys,
        "--config",
        DRY_RUN,
        "--set",
        f"camera.path={small_recording}",
        "--set",
        "base.kind=recording",
    )
    assert code == 0, lines
    assert lines[2] == (
        "OK   base (recording): answered: odometry x 1.500 m, y -0.500 m, yaw 14.3 deg, "
        "bumper PRESSED; zero velocity sent"
    )
    (base,) = recording_base.instances
    assert base.opened and base.closed
    assert len(base.commands) >= 2 and all(c.is_zero() for c in base.commands)


def test_a_base_that_does_not_report_odometry_fails(
    capsys: pytest.CaptureFixture[str], small_recording: Path, recording_base: type[RecordingBase]
) -> None:
    code, lines, _ = doctor(
        capsys,
        "--config",
        DRY_RUN,
        "--set",
        f"camera.path={small_recording}",
        "--set",
        "base.kind=recording",
        "--set",
        "base.fail_state=true",
    )
    assert code == 1
    assert lines[2].startswith("FAIL base (recording): odometry request timed out -> check its")
    (base,) = recording_base.instances
    assert base.closed and all(c.is_zero() for c in base.commands)


class SilentCamera(DepthCamera):
    """Starts, then never delivers a frame."""

    def __init__(self) -> None:
        super().__init__()
        self.stopped = asyncio.Event()

    async def start(self) -> None:
        pass

    async def stop(self) -> None:
        self.stopped.set()

    async def frames(self) -> AsyncIterator[DepthFrame]:
        await self.stopped.wait()
        return
        yield  # an async generator


async def test_a_silent_camera_times_out_and_is_stopped() -> None:
    camera = SilentCamera()
    result = await check_camera("kinect2", camera, timeout_s=0.2)
    assert not result.ok and camera.stopped.is_set()
    assert result.line().startswith("FAIL camera (kinect2): no valid frame within 0.2 s -> ")
    assert "USB 3" in result.fix


class HangingBase(RecordingBase):
    async def open(self) -> None:
        await asyncio.sleep(10)


async def test_a_base_that_hangs_times_out_and_is_closed() -> None:
    base = HangingBase(RecordingBaseConfig(), None)
    result = await check_base("robotino_serial", base, timeout_s=0.2)
    assert not result.ok and result.message == "no answer within 0.2 s"
    assert "controld3" in result.fix and base.closed


def test_motion_check_names_a_scaled_speed_profile(capsys: pytest.CaptureFixture[str]) -> None:
    """``--motion-check`` drives a short way and compares odometry with the command: a
    base set to the drive daemon's 'slow' profile fails naming it; 'normal' passes."""
    code, lines, _ = doctor(
        capsys, "--config", DRY_RUN, "--quiet-speech", "--motion-check",
        "--set", "base.speed_profile=slow",
    )  # fmt: skip
    assert code == 1, lines
    failed = [line for line in lines if line.startswith("FAIL")]
    assert failed and "slow" in " ".join(failed), lines
    code, lines, _ = doctor(capsys, "--config", DRY_RUN, "--quiet-speech", "--motion-check")
    assert code == 0, lines
