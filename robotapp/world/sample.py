"""The built-in sample recording: a short corridor scene rendered by the simulated world.

It lets ``robotapp run --config config/dry-run.toml`` replay real-looking depth
frames with no download and no other step: the app calls
:func:`ensure_sample_recording` when the playback camera's ``path`` is empty.

The scene is the in-code scenario :func:`sample_scenario`, rendered open loop exactly
as ``robotapp synth`` renders a scenario file (:class:`~robotapp.world.motion.PeopleMotion`,
:class:`~robotapp.world.render.DepthRenderer` with the Kinect v2 noise model): the
corridor of ``config/scenarios/walker_approaches.toml`` (4 m wide, walls 2.6 m high, an
end wall at 14 m, a linen cart, a bench and a waste bin), the robot standing at the
origin (odometry 0, 0, 0), the Kinect v2's registered qHD depth 1.0 m above the floor,
level, at 15 frames/s for 6 s (90 frames). Two people:

- id 1, ``walker``: a person with a rollator comes up to the robot, from 6 m to about
  2.2 m away (0.65 m/s, slightly from the left);
- id 2, ``pedestrian``: a visitor walks past the robot on its left, from beside it
  into the view and away down the corridor (1.2 m/s), passes the walker, and is
  about 7.4 m away at the end, a third of him hidden behind the walker.

The shipped model detects and tracks both: the summary of ``robotapp run --config
config/dry-run.toml`` says ``people 2, seen 2 (pedestrian, walker)``. The scene is built
here rather than read from ``config/scenarios`` (the world reads no project files, and
an installed package may not have them). Generation is deterministic (the scenario's
seed; the renderer draws each frame's noise from it and the frame index): the same
version gives the same bytes, in a few seconds (4.3-5.7 s measured on two cores shared
with other work; most of it open3d's ray casting).

Each frame's ``truth`` is the simulated world's ground truth (``docs/simulation.md``,
the object ``robotapp synth`` writes): the robot's pose and, per person present, id,
class, visible and amodal boxes, visible fraction, floor position in the world and
camera frames, ``in_fov``.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
import time
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

from robotapp.common.types import Pose2D
from robotapp.drivers.playback.recording import META_FILE, RecordingWriter
from robotapp.world.motion import PeopleMotion, robot_pose_open_loop
from robotapp.world.render import DepthRenderer
from robotapp.world.spec import BoxSpec, PersonSpec, PersonTruth, Scenario, WallSpec

# Bump when the scene or the rendering changes: the cache folder is keyed by it
# (v1: an analytic numpy cylinder; v2: the simulated world's walker and pedestrian).
SAMPLE_VERSION = "v2"
SAMPLE_FPS = 15.0
SAMPLE_DURATION_S = 6.0
SAMPLE_FRAMES = round(SAMPLE_FPS * SAMPLE_DURATION_S)  # 90
SAMPLE_SEED = 20170904

_STALE_TMP_S = 3600.0  # a temporary folder this old is from an interrupted generation


def sample_scenario() -> Scenario:
    """The sample's scene (module docstring), as a validated scenario file would give it."""
    return Scenario(
        name="builtin_sample",
        duration_s=SAMPLE_DURATION_S,
        fps=SAMPLE_FPS,
        seed=SAMPLE_SEED,
        walls=(
            WallSpec((-2.0, 2.0), (14.0, 2.0), 2.6),  # the corridor, 4 m wide
            WallSpec((-2.0, -2.0), (14.0, -2.0), 2.6),
            WallSpec((14.0, -2.0), (14.0, 2.0), 2.6),  # its end
        ),
        boxes=(
            BoxSpec((4.5, -1.65), (0.9, 0.55, 1.05)),  # linen cart against the right wall
            BoxSpec((8.5, 1.75), (1.6, 0.45, 0.45)),  # bench against the left wall
            BoxSpec((2.2, 1.8), (0.35, 0.35, 0.7), math.radians(15.0)),  # waste bin
        ),
        people=(
            PersonSpec(
                id=1,
                cls="walker",
                path=((6.0, 0.5), (4.0, 0.2), (1.9, 0.1)),
                speed_mps=0.65,
                height_m=1.62,
            ),
            PersonSpec(
                id=2,
                cls="pedestrian",
                path=((0.3, 1.45), (2.5, 1.1), (9.5, 1.0)),
                speed_mps=1.2,
                height_m=1.78,
            ),
        ),
        source="robotapp.world.sample",
    )


def default_cache_dir() -> Path:
    """Where generated data is cached: $ROBOTAPP_CACHE, else $CACHE_DIRECTORY (set by
    systemd's CacheDirectory=; the first of several), else $XDG_CACHE_HOME/robotapp
    (if absolute), else ~/.cache/robotapp."""
    if os.environ.get("ROBOTAPP_CACHE"):
        return Path(os.environ["ROBOTAPP_CACHE"])
    if os.environ.get("CACHE_DIRECTORY"):
        return Path(os.environ["CACHE_DIRECTORY"].split(":")[0])
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    if xdg and Path(xdg).is_absolute():
        return Path(xdg) / "robotapp"
    return Path.home() / ".cache" / "robotapp"


def ensure_sample_recording(cache_dir: Path) -> Path:
    """The sample recording's folder under ``cache_dir``, generated on first use.

    The folder is named after :data:`SAMPLE_VERSION` (a sample of an older version
    is left alone and a new one generated). It is rendered into a temporary folder
    beside it and renamed into place, so it either exists complete or not at all: a
    concurrent generation loses the race harmlessly, an interrupted one leaves only
    a temporary folder (removed by a later call once stale). Takes a few seconds the
    first time.
    """
    cache_dir = Path(cache_dir)
    target = cache_dir / f"sample-recording-{SAMPLE_VERSION}"
    if (target / META_FILE).is_file():
        return target
    cache_dir.mkdir(parents=True, exist_ok=True)
    _remove_stale_temporaries(cache_dir)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=cache_dir))
    try:
        tmp.chmod(0o755)  # mkdtemp makes it private; the cache is not secret
        write_sample_recording(tmp)
        try:
            tmp.rename(target)
        except OSError:
            if not (target / META_FILE).is_file():
                raise
            # another process finished first: its copy is identical
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return target


def write_sample_recording(path: Path) -> None:
    """Render the sample into ``path`` (an empty or missing folder).

    Frame k is at t = k / fps; the PNG of frame k is encoded and written in a
    worker thread while frame k + 1 renders (open3d and zlib release the GIL)."""
    scenario = sample_scenario()
    motion = PeopleMotion(scenario, open_loop=True)
    renderer = DepthRenderer(scenario.sensor, scenario.walls, scenario.boxes, scenario.seed)
    source = (
        f"robotapp built-in sample {SAMPLE_VERSION}: a walker user approaching and a "
        f"pedestrian walking away in a corridor, seed {scenario.seed} (robotapp.world.sample)"
    )
    with (
        RecordingWriter(
            path, scenario.sensor.intrinsics(), scenario.sensor.mount(), scenario.fps, source
        ) as writer,
        ThreadPoolExecutor(max_workers=1, thread_name_prefix="sample-writer") as pool,
    ):
        pending: Future[Any] | None = None
        for k in range(SAMPLE_FRAMES):
            t = k / scenario.fps
            robot = robot_pose_open_loop(scenario.robot, t)
            result = renderer.render(robot, motion.step(t, robot), k)
            if pending is not None:
                pending.result()  # one frame in flight; the writer is used by one thread
            pending = pool.submit(
                writer.write, result.depth_m, t, robot, truth_json(robot, result.truth)
            )
        if pending is not None:
            pending.result()


def truth_json(robot: Pose2D, people: list[PersonTruth]) -> dict[str, Any]:
    """One frame's ``truth`` object, in the simulated world's ground-truth form
    (``docs/simulation.md``; read by
    :class:`~robotapp.tools.datasets.recording_dataset.RecordingDataset`)."""

    def box(b: tuple[int, int, int, int] | None) -> list[int] | None:
        return None if b is None else [int(v) for v in b]

    return {
        "robot": [float(robot.x), float(robot.y), float(robot.yaw)],
        "people": [
            {
                "id": int(p.id),
                "class": p.cls,
                "visible_box": box(p.visible_box),
                "amodal_box": box(p.amodal_box),
                "visible_fraction": round(float(p.visible_fraction), 6),
                "world": [round(float(v), 6) for v in p.world],
                "camera": [round(float(v), 6) for v in p.camera],
                "in_fov": bool(p.in_fov),
            }
            for p in people
        ],
    }


def _remove_stale_temporaries(cache_dir: Path) -> None:
    now = time.time()
    for tmp in cache_dir.glob(".sample-recording-*.tmp"):
        try:
            if tmp.is_dir() and now - tmp.stat().st_mtime > _STALE_TMP_S:
                shutil.rmtree(tmp, ignore_errors=True)
        except OSError:
            pass
