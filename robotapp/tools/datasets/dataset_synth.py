"""``robotapp dataset synth``: many random scenes, rendered in parallel, split by scene.

Scene i (:func:`~robotapp.tools.datasets.random_scenes.random_scene`: the scenario, its
camera with that camera's sensor model, and the mount's roll) has
``frames_per_scene`` frames at 5 frames/s (the last scene fewer, so the total is
exactly ``frames``) and goes to the split :func:`~robotapp.tools.datasets.random_scenes.split_of`
gives it. Output, by ``fmt``:

- ``"recording"`` (the default): one project recording per scene,
  ``out/<split>/<scene name>/``, with the full ground truth (track ids, amodal boxes,
  visible fractions, world positions); each split folder is what ``robotapp train
  --data``, ``robotapp estimate-params --data`` (which needs the world ground truth
  for its transition and noise models) and ``robotapp evaluate`` take;
- ``"mobilityaids"``: one MobilityAids layout under ``out`` (``Images_Depth/``,
  ``Annotations_DepthJet/``, ``odometry_TestSet2/``, ``camera_calibration.txt``)
  with ``ImageSets/train.txt``, ``val.txt``, ``test.txt`` (read with ``--data out
  --image-set train``); frame names ``seq_<1.5e9 + 1000 i + t>``, unique across scenes.

Plus ``out/dataset.json``: seed, counts per split and class, and the command's
parameters. Scenes render in ``workers`` processes (spawned, not forked: open3d
keeps threads); the same seed gives the same files whatever ``workers`` is.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import time
from collections import Counter
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

from robotapp import __version__
from robotapp.tools.datasets.mobilityaids import MobilityAidsWriter
from robotapp.tools.datasets.random_scenes import (
    CAMERA_WEIGHTS,
    GENERATOR_REVISION,
    random_scene,
    split_of,
)
from robotapp.tools.datasets.synth import (
    MobilityAidsSink,
    RecordingSink,
    annotations_of,
    synthesise,
)
from robotapp.world.spec import SensorSpec

SPLITS = ("train", "val", "test")
SCENE_FPS = 5.0
#: The MobilityAids layout has one camera_calibration.txt: its scenes use one camera.
MOBILITYAIDS_CAMERAS = ("kinect2_qhd",)


@dataclass(frozen=True)
class SceneResult:
    index: int
    split: str
    frames: int
    names: tuple[str, ...]
    classes: dict[str, int]


class _CountingSink:
    """Forwards frames to a sink and counts the annotated classes."""

    def __init__(self, sink: MobilityAidsSink | RecordingSink) -> None:
        self.sink = sink
        self.classes: Counter[str] = Counter()

    def write(self, index, t, depth_m, robot, people) -> None:  # type: ignore[no-untyped-def]
        self.classes.update(a.cls for a in annotations_of(people))
        self.sink.write(index, t, depth_m, robot, people)

    def close(self) -> None:
        self.sink.close()


def render_scene(
    out: Path, seed: int, index: int, frames: int, fmt: str, cameras: tuple[str, ...] | None = None
) -> SceneResult:
    """Render scene ``index`` (a worker process's job); its camera is drawn among
    ``cameras`` (default: all for recordings; the Kinect v2 for the MobilityAids layout,
    which has one camera calibration for all its frames)."""
    if cameras is None and fmt == "mobilityaids":
        cameras = MOBILITYAIDS_CAMERAS
    drawn = random_scene(seed, index, frames, SCENE_FPS, cameras)
    scenario = drawn.scenario
    split = split_of(index, seed)
    if fmt == "mobilityaids":
        sink: MobilityAidsSink | RecordingSink = MobilityAidsSink(
            out, scenario, image_set="", epoch_s=1.5e9 + 1000.0 * index
        )
    else:
        sink = RecordingSink(out / split / scenario.name, scenario, drawn.mount())
    counting = _CountingSink(sink)
    synthesise(scenario, counting, renderer_options=drawn.renderer_options())
    names = tuple(sink.names) if isinstance(sink, MobilityAidsSink) else (scenario.name,)
    return SceneResult(index, split, frames, names, dict(counting.classes))


def synth_dataset(
    out: Path,
    frames: int,
    seed: int,
    workers: int = 1,
    frames_per_scene: int = 10,
    fmt: str = "recording",
    progress: Callable[[int, int], None] | None = None,
    cameras: tuple[str, ...] | None = None,
) -> dict[str, object]:
    """Render ``frames`` frames of random scenes into ``out``; returns the manifest.
    ``cameras``: the camera names drawn from (:func:`render_scene` says the default)."""
    if frames < 1 or frames_per_scene < 1 or workers < 1:
        raise ValueError("frames, frames_per_scene and workers must be >= 1")
    if fmt not in ("mobilityaids", "recording"):
        raise ValueError(f"format {fmt!r}: must be 'mobilityaids' or 'recording'")
    out.mkdir(parents=True, exist_ok=True)
    scenes = math.ceil(frames / frames_per_scene)
    sizes = [min(frames_per_scene, frames - i * frames_per_scene) for i in range(scenes)]
    started = time.perf_counter()
    results: list[SceneResult] = []
    done = 0
    if workers == 1:
        for i, size in enumerate(sizes):
            results.append(render_scene(out, seed, i, size, fmt, cameras))
            done += size
            if progress:
                progress(done, frames)
    else:
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(workers, mp_context=context) as pool:
            futures = [
                pool.submit(render_scene, out, seed, i, size, fmt, cameras)
                for i, size in enumerate(sizes)
            ]
            for future in as_completed(futures):
                result = future.result()
                results.append(result)
                done += result.frames
                if progress:
                    progress(done, frames)
    results.sort(key=lambda r: r.index)
    if fmt == "mobilityaids":
        writer = MobilityAidsWriter(out, SensorSpec().intrinsics())
        for split in SPLITS:
            writer.write_image_set(split, [n for r in results if r.split == split for n in r.names])
    manifest: dict[str, object] = {
        "format": fmt,
        "generator": {"robotapp": __version__, "scene_revision": GENERATOR_REVISION},
        "seed": seed,
        "frames": frames,
        "scenes": scenes,
        "frames_per_scene": frames_per_scene,
        "fps": SCENE_FPS,
        "cameras": list(
            cameras or (MOBILITYAIDS_CAMERAS if fmt == "mobilityaids" else CAMERA_WEIGHTS)
        ),
        "splits": {
            split: {
                "scenes": sum(r.split == split for r in results),
                "frames": sum(r.frames for r in results if r.split == split),
                "instances": dict(
                    sum((Counter(r.classes) for r in results if r.split == split), Counter())
                ),
            }
            for split in SPLITS
        },
        "seconds": round(time.perf_counter() - started, 2),
    }
    (out / "dataset.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest
