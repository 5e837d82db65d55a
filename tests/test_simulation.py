"""The closed loop: the app's commands move the simulated robot, and so the view."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from robotapp.drivers.clock import VirtualClock
from robotapp.runtime.app import App
from robotapp.runtime.config import ConfigError, load_config
from robotapp.runtime.systemd import Notifier
from tests.helpers import SMALL_SENSOR

ROOT = Path(__file__).resolve().parents[1]

SCENE = """
name = "closed_loop"
duration_s = {duration}
fps = 10.0
seed = 2

{sensor}
[[walls]]
from = [6.0, -3.0]
to = [6.0, 3.0]

[[people]]
id = 7
class = "pedestrian"
path = [[3.0, 0.0], [3.0, 0.0]]
speed_mps = 0.0
then = "{then}"
"""


def scenario(tmp_path: Path, duration: float = 4.0, then: str = "stay") -> Path:
    path = tmp_path / "scene.toml"
    path.write_text(SCENE.format(duration=duration, then=then, sensor=SMALL_SENSOR))
    return path


def sim_app(path: Path, *overrides: str) -> App:
    config = load_config(ROOT / "config/sim.toml", [f"camera.scenario={path}", *overrides])
    return App(config, notifier=Notifier({}))


async def test_commands_move_the_camera_through_the_world(tmp_path: Path) -> None:
    app = sim_app(
        scenario(tmp_path),
        "guidance.kind=constant",
        "guidance.vx_mps=0.4",
        "guidance.duration_s=2.0",
    )
    assert isinstance(app.clock, VirtualClock)
    assert await asyncio.wait_for(app.run(), 120) == 0
    world_truth = app.camera.world.truth
    assert len(world_truth) == 40
    xs = [frame.robot.x for frame in world_truth]
    assert xs[0] == 0.0 and xs[-1] > 0.5  # the robot drove
    # and stopped: 2 s of driving from the first estimate (70 ms of perception latency in
    # sim.toml), then the governor's deceleration; still by the last half second
    assert max(xs[-5:]) - min(xs[-5:]) < 1e-3
    person_z = [next(p for p in f.people if p.id == 7).camera[2] for f in world_truth]
    assert person_z[0] > person_z[-1] + 0.5  # the person is closer in the camera's eyes
    assert app.clock.now() >= 3.9 - 1e-9  # the last frame, 39 / 10 s of virtual time


async def test_a_follower_leaves_three_seconds_after_the_robot_stops(tmp_path: Path) -> None:
    app = sim_app(
        scenario(tmp_path, duration=8.0, then="follow_robot"),
        "guidance.kind=constant",
        "guidance.vx_mps=0.4",
        "guidance.duration_s=2.0",
    )
    assert await asyncio.wait_for(app.run(), 180) == 0
    truth = app.camera.world.truth
    present = [any(p.id == 7 for p in f.people) for f in truth]
    assert present[0] and not present[-1]
    stopped_at = next(f.t for f in truth if f.t > 1.0 and f.robot.x == truth[-1].robot.x)
    gone_at = next(f.t for f, here in zip(truth, present, strict=True) if not here)
    assert 2.5 <= gone_at - stopped_at <= 4.0


async def test_two_runs_decide_the_same(tmp_path: Path) -> None:
    runs = []
    for _ in range(2):
        app = sim_app(
            scenario(tmp_path, duration=3.0),
            "guidance.kind=constant",
            "guidance.vx_mps=0.3",
            "guidance.omega_radps=0.3",
            "guidance.duration_s=0",
        )
        assert await asyncio.wait_for(app.run(), 120) == 0
        runs.append(
            (
                [(round(t, 9), v) for t, v in app.base.commands],
                [(f.t, f.robot) for f in app.camera.world.truth],
            )
        )
    assert runs[0] == runs[1]
    assert len(runs[0][0]) >= 25


def test_the_world_comes_whole_and_virtual_time_never_drives_hardware(tmp_path: Path) -> None:
    path = scenario(tmp_path)
    with pytest.raises(ConfigError, match="both kinds"):
        load_config(ROOT / "config/sim.toml", [f"camera.scenario={path}", "base.kind=kinematic"])
    with pytest.raises(ConfigError, match="virtual"):
        load_config(ROOT / "config/dry-run.toml", ["service.clock=virtual"])
    with pytest.raises(ConfigError, match="scenario is required"):
        load_config(ROOT / "config/sim.toml", ['camera.scenario=""'])


def test_simulate_command_and_bad_scenario(tmp_path: Path) -> None:
    import subprocess
    import sys

    good = subprocess.run(
        [sys.executable, "-m", "robotapp", "simulate", str(scenario(tmp_path, duration=1.0))],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert good.returncode == 0, good.stdout + good.stderr
    assert "camera stream ended" in good.stdout
    bad = tmp_path / "bad.toml"
    bad.write_text(SCENE.format(duration=1.0, then="dance", sensor=SMALL_SENSOR))
    result = subprocess.run(
        [sys.executable, "-m", "robotapp", "simulate", str(bad)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2 and "then" in result.stderr


async def test_the_proposal_pipeline_runs_in_the_app_worker(tmp_path: Path) -> None:
    from robotapp.tools.untrained_model import build_untrained_model

    model = build_untrained_model(tmp_path / "untrained.onnx")
    app = sim_app(
        scenario(tmp_path, duration=1.0),
        "perception.kind=proposals",
        f"perception.model={model}",
        "perception.threads=1",
    )
    assert await asyncio.wait_for(app.run(), 120) == 0
    assert app.worker.stats.processed == 10 and app.worker.stats.errors == 0
    estimate = app.latest_estimate
    assert estimate is not None
    assert {"backproject", "ground", "clustering", "templates"} <= set(estimate.stage_ms)
