"""Open-loop synthesis: a scenario rendered frame by frame into a dataset on disk.

Frame k is at scenario time t_k = k / fps for k = 0 .. round(duration_s * fps) - 1.
The robot follows the scenario's open-loop ``[robot] path``
(:func:`~robotapp.world.motion.robot_pose_open_loop`); people move as
:class:`~robotapp.world.motion.PeopleMotion` says (``follow_robot`` = ``stay``, as the
scenario format says of open-loop runs); :class:`~robotapp.world.render.DepthRenderer` renders.
The frames go to a sink: the project's recording format with the ground truth in
each frame's ``truth`` (:func:`~robotapp.tools.datasets.recording_dataset.truth_to_json`),
or the MobilityAids layout.
Writing (PNG encoding) runs in one thread beside the rendering, so the two overlap.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from robotapp.common.types import CameraMount, Pose2D
from robotapp.drivers.playback.recording import RecordingWriter
from robotapp.tools.datasets.annotations import Annotation
from robotapp.tools.datasets.mobilityaids import MobilityAidsWriter, frame_name
from robotapp.tools.datasets.recording_dataset import truth_to_json
from robotapp.world.motion import PeopleMotion, robot_pose_open_loop
from robotapp.world.render import DepthRenderer
from robotapp.world.spec import PersonTruth, Scenario


class FrameSink(Protocol):
    """Where synthesised frames go."""

    def write(
        self, index: int, t: float, depth_m: np.ndarray, robot: Pose2D, people: list[PersonTruth]
    ) -> None: ...

    def close(self) -> None: ...


class RecordingSink:
    """The project's recording format, ground truth in every frame's ``truth``."""

    def __init__(self, out: Path, scenario: Scenario, mount: CameraMount | None = None) -> None:
        self.writer = RecordingWriter(
            out,
            scenario.sensor.intrinsics(),
            mount or scenario.sensor.mount(),
            scenario.fps,
            source=f"robotapp synth: scenario {scenario.name!r} seed {scenario.seed}"
            + (f" ({scenario.source})" if scenario.source else ""),
        )

    def write(
        self, index: int, t: float, depth_m: np.ndarray, robot: Pose2D, people: list[PersonTruth]
    ) -> None:
        self.writer.write(depth_m, stamp=t, odom=robot, truth=truth_to_json(robot, people))

    def close(self) -> None:
        self.writer.close()


def annotations_of(people: list[PersonTruth]) -> list[Annotation]:
    """The people with a visible box, as dataset annotations (box = visible box,
    depth = the body centre's camera z)."""
    return [
        Annotation(
            cls=p.cls,
            box=p.visible_box,
            depth_m=p.camera[2] if p.camera[2] > 0 else None,
            track_id=p.id,
            visible_fraction=min(1.0, max(0.0, p.visible_fraction)),
        )
        for p in people
        if p.visible_box is not None
    ]


class MobilityAidsSink:
    """The MobilityAids layout; frame names ``seq_<sec>.<nsec>`` from ``epoch_s`` + t, the
    frame list written as ``ImageSets/<image_set>.txt`` at close (default: the scenario's
    name; "" = no list)."""

    def __init__(
        self, out: Path, scenario: Scenario, image_set: str | None = None, epoch_s: float = 1.5e9
    ) -> None:
        self.writer = MobilityAidsWriter(out, scenario.sensor.intrinsics())
        self.image_set = scenario.name if image_set is None else image_set
        self.epoch_s = epoch_s
        self.names: list[str] = []

    def write(
        self, index: int, t: float, depth_m: np.ndarray, robot: Pose2D, people: list[PersonTruth]
    ) -> None:
        name = frame_name(self.epoch_s + t)
        self.writer.write(name, depth_m, annotations_of(people), robot)
        self.names.append(name)

    def close(self) -> None:
        if self.names and self.image_set:
            self.writer.write_image_set(self.image_set, self.names)
        self.writer.close()


@dataclass
class SynthStats:
    frames: int = 0
    seconds: float = 0.0
    render_s: float = 0.0

    @property
    def fps(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0


def synthesise(
    scenario: Scenario,
    sink: FrameSink,
    progress: Callable[[int, int], None] | None = None,
    renderer_options: Mapping[str, Any] | None = None,
) -> SynthStats:
    """Render every frame of ``scenario`` into ``sink`` (which is closed at the end);
    ``renderer_options``: keyword options of the renderer (the sensor model, ray step,
    mount of a :class:`~robotapp.tools.datasets.random_scenes.RandomScene`)."""
    motion = PeopleMotion(scenario, open_loop=True)
    renderer = DepthRenderer(
        scenario.sensor, scenario.walls, scenario.boxes, scenario.seed, **(renderer_options or {})
    )
    count = round(scenario.duration_s * scenario.fps)
    stats = SynthStats()
    started = time.perf_counter()
    pending: Future[None] | None = None
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="synth-writer") as pool:
        try:
            for k in range(count):
                t = k / scenario.fps
                robot = robot_pose_open_loop(scenario.robot, t)
                people = motion.step(t, robot)
                tick = time.perf_counter()
                result = renderer.render(robot, people, k)
                stats.render_s += time.perf_counter() - tick
                if pending is not None:
                    pending.result()  # one frame in flight: bounded memory, errors surface
                pending = pool.submit(sink.write, k, t, result.depth_m, robot, list(result.truth))
                stats.frames += 1
                if progress is not None:
                    progress(k + 1, count)
            if pending is not None:
                pending.result()
        finally:
            sink.close()
    stats.seconds = time.perf_counter() - started
    return stats
