"""The closed-loop simulated world: one scenario, one robot, one camera on it.

:class:`SimWorld` owns the scenario's people (:class:`~robotapp.world.motion.PeopleMotion`),
the renderer and the robot. Its :class:`SimWorldBase` is the app's mobile base (a
:class:`~robotapp.drivers.sim.kinematic_base.KinematicBase` starting at the scenario's
``[robot] start``, so odometry = world pose), and its :class:`SimCamera` renders
frame k at scenario time k / fps from where that base is at that instant: the
app's own velocity commands move the view, and ``follow_robot`` people follow
the robot. Everything runs on the app's clock; with a
:class:`~robotapp.drivers.clock.VirtualClock` a run is as fast as rendering allows and
repeats exactly. The scenario's own ``[robot] path`` (an open-loop drive for
``robotapp synth``) is ignored here: the app drives.

The stream ends after ``duration_s``; the ground truth of every rendered frame
is kept in :attr:`SimWorld.truth` for evaluation, and the camera gives each frame's
(:meth:`SimCamera.frame_truth`, the recorder's ``truth``).
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from robotapp.common.types import DepthFrame, Pose2D
from robotapp.drivers.camera import DepthCamera
from robotapp.drivers.clock import Clock, sleep_unless
from robotapp.drivers.errors import DriverError
from robotapp.drivers.sim.config import BaseLimitsConfig
from robotapp.drivers.sim.kinematic_base import KinematicBase
from robotapp.world.motion import PeopleMotion
from robotapp.world.render import DepthRenderer
from robotapp.world.sample import truth_json
from robotapp.world.scenario import load_scenario
from robotapp.world.spec import PersonTruth, Scenario


@dataclass(frozen=True)
class FrameTruth:
    """Ground truth of one rendered frame: scenario time, robot pose, people."""

    seq: int
    t: float
    robot: Pose2D
    people: tuple[PersonTruth, ...]


class SimWorldBase(KinematicBase):
    """The world's robot: a kinematic base starting at the scenario's robot pose."""


class SimCamera(DepthCamera):
    """Renders the world from the world's robot, one frame per 1 / fps of clock time."""

    def __init__(self, world: SimWorld) -> None:
        super().__init__()
        self.world = world
        self._stopped = asyncio.Event()
        self._rendering = False
        add_busy_check = getattr(world.clock, "add_busy_check", None)
        if add_busy_check is not None:
            add_busy_check(lambda: self._rendering)

    @property
    def nominal_fps(self) -> float:
        """The frame rate of the scenario (frames per second of simulated time)."""
        return float(self.world.scenario.fps)

    def frame_truth(self, frame: DepthFrame) -> Any:
        """The ground truth of a frame this camera rendered (by its ``seq``), in the
        recording format's ``truth`` form (the robot's true pose, every person), or None
        for a frame it no longer knows. The newest frames are looked up first."""
        for truth in reversed(self.world.truth):
            if truth.seq == frame.seq:
                return truth_json(truth.robot, list(truth.people))
            if truth.seq < frame.seq:
                break
        return None

    async def start(self) -> None:
        self._stopped.clear()

    async def stop(self) -> None:
        self._stopped.set()

    async def frames(self) -> AsyncIterator[DepthFrame]:
        world = self.world
        scenario = world.scenario
        period = 1.0 / scenario.fps
        count = round(scenario.duration_s * scenario.fps)
        clock = world.clock
        t0 = clock.now()
        intrinsics, mount = scenario.sensor.intrinsics(), scenario.sensor.mount()
        first = world.next_seq  # a restarted camera goes on where it stopped
        for k in range(first, count):
            due = t0 + (k - first) * period
            if clock.now() < due and not await sleep_unless(
                clock, due - clock.now(), self._stopped
            ):
                return
            if self._stopped.is_set():
                return
            pose = (await world.base.state()).pose
            t = k * period
            people = world.motion.step(t, pose)
            self._rendering = True
            try:
                result = await asyncio.to_thread(world.renderer.render, pose, people, k)
            except Exception as exc:
                raise DriverError(f"rendering frame {k} of {scenario.name} failed: {exc}") from exc
            finally:
                self._rendering = False
            world.truth.append(FrameTruth(k, t, pose, tuple(result.truth)))
            world.next_seq = k + 1
            self.stats.frames += 1
            yield DepthFrame(
                seq=k,
                stamp=clock.now(),
                depth=result.depth_m,
                intrinsics=intrinsics,
                mount=mount,
                odom=pose,
                source_stamp=t,
            )


class SimWorld:
    """A scenario come alive: people, renderer, robot base and camera, on one clock."""

    def __init__(self, scenario: Scenario, base_config: BaseLimitsConfig, clock: Clock) -> None:
        self.scenario = scenario
        self.clock = clock
        self.motion = PeopleMotion(scenario)
        self.renderer = DepthRenderer(
            scenario.sensor, scenario.walls, scenario.boxes, scenario.seed
        )
        x, y, yaw = scenario.robot.start
        self.base = SimWorldBase(base_config, clock, start=Pose2D(x, y, yaw))
        self.camera = SimCamera(self)
        self.truth: list[FrameTruth] = []
        self.next_seq = 0  # a restarted camera goes on where it stopped

    @classmethod
    def from_file(cls, path: str | Path, base_config: BaseLimitsConfig, clock: Clock) -> SimWorld:
        """The world of the scenario file at ``path`` (ScenarioError names a bad key)."""
        return cls(load_scenario(path), base_config, clock)
