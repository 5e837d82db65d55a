"""``robotapp evaluate``: the perception pipeline on labelled data, scored the paper's way.

Inputs, any mix: project recordings with ground truth (``robotapp synth``), the
MobilityAids layout (a folder with ``Images_Depth/``; ``--image-set`` picks the
list), or scenario files (``*.toml``, synthesised first into the cache).

Ground truth per frame (:class:`~robotapp.evaluation.types.GtBox`):

- detector AP: the visible boxes; a person with a visible fraction under 0.25 or a
  box under 20 px high is difficult (neither a hit nor a false positive);
- framework evaluation: the amodal boxes of everyone in the camera's field of
  view, occluded people included (MobilityAids has no amodal boxes: its labelled
  boxes are used);
- distance: the body centre's camera z (MobilityAids: its ``depth``); the MAP by
  distance is the framework MAP within each range, as in the paper (whose "all"
  equals its framework MAP).

Hypotheses: the pipeline's detections (class = the segment's vote, score = that
class's probability). The KF and KF + HMM hypothesis sets and CLEAR MOT need the
tracker (a later issue): they are reported as missing (None), never faked.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

from drivers.types import CameraMount, DepthFrame, Pose2D
from robotapp.evaluation import detection
from robotapp.evaluation.types import (
    EVAL_CLASSES,
    MIN_HEIGHT_PX,
    MIN_VISIBLE_FRACTION,
    GtBox,
    Hypothesis,
)
from robotapp.perception.types import CLASSES

DISTANCE_BINS = (3, 4, 5, 6, 7, 10)

log = logging.getLogger("robotapp.evaluation")


@dataclasses.dataclass
class Collected:
    """Everything the metrics need from a run over the data."""

    visible: list[GtBox] = dataclasses.field(default_factory=list)
    amodal: list[GtBox] = dataclasses.field(default_factory=list)
    hypotheses: list[Hypothesis] = dataclasses.field(default_factory=list)
    frames: int = 0
    people: set[tuple[str, int]] = dataclasses.field(default_factory=set)
    sources: list[str] = dataclasses.field(default_factory=list)
    skipped: list[str] = dataclasses.field(default_factory=list)  # unreadable frames, why


def _difficult(box: tuple[float, float, float, float], fraction: float | None) -> bool:
    too_small = (box[3] - box[1]) < MIN_HEIGHT_PX
    hidden = fraction is not None and fraction < MIN_VISIBLE_FRACTION
    return too_small or hidden


def expand_input(path: Path) -> list[Path]:
    """A folder that is neither a recording nor a MobilityAids layout but holds
    recordings below it (a split of ``robotapp dataset synth --format recording``)
    stands for those recordings, in name order; any other path for itself."""
    layout = (path / "recording.json").exists() or (path / "Images_Depth").is_dir()
    if path.is_dir() and not layout:
        found = sorted(p.parent for p in path.rglob("recording.json"))
        if found:
            return found
    return [path]


def open_source(path: Path, image_set: str | None, cache: Path) -> tuple[Any, CameraMount, str]:
    """(dataset reader, camera mount, description) for one input path."""
    from robotapp.datasets.mobilityaids import MobilityAidsReader
    from robotapp.datasets.recording_dataset import RecordingDataset

    if path.suffix == ".toml":
        from drivers.sim.scenario import load_scenario
        from robotapp.datasets.synth import RecordingSink, synthesise

        scenario = load_scenario(path)
        out = cache / f"eval-{scenario.name}-{scenario.seed}"
        if not (out / "recording.json").exists():
            synthesise(scenario, RecordingSink(out, scenario))
        path = out
        description = f"synthetic world: {scenario.name}"
    else:
        description = ""
    if (path / "recording.json").exists():
        dataset = RecordingDataset(path)
        return dataset, dataset.reader.meta.mount, description or f"synthetic recording: {path}"
    reader = MobilityAidsReader(path, image_set=image_set)
    return reader, CameraMount(z=1.0), f"hospital data: MobilityAids {image_set or 'all'} ({path})"


def collect(
    sources: Iterable[tuple[Any, CameraMount, str]],
    pipeline: Any,
    progress: Callable[[int, int], None] | None = None,
) -> Collected:
    """Run ``pipeline`` on every frame of every source; gather ground truth and hypotheses."""
    from robotapp.datasets.recording_dataset import RecordingDataset

    out = Collected()
    sources = list(sources)
    total = sum(len(ds) for ds, _, _ in sources)
    for dataset, mount, description in sources:
        out.sources.append(description)
        for index, frame in enumerate(dataset):
            k = out.frames
            try:
                depth = frame.load_depth()
            except ValueError as exc:  # RecordingError / DatasetError: name the file, go on
                log.warning("frame %s skipped: %s", frame.name, exc)
                out.skipped.append(f"{description}: {frame.name}: {exc}")
                continue
            odom = frame.odom or Pose2D()
            depth_frame = DepthFrame(
                k, float(frame.stamp or 0.0), depth, frame.intrinsics, mount, odom, frame.stamp
            )
            for a in frame.annotations:
                out.visible.append(
                    GtBox(
                        k,
                        a.cls,
                        a.box,
                        _difficult(a.box, a.visible_fraction),
                        a.depth_m,
                        a.track_id,
                    )
                )
                out.people.add((description, a.track_id if a.track_id is not None else -1))
            if isinstance(dataset, RecordingDataset):
                _, people = dataset.truth(index)
                for p in people:
                    if p.in_fov and p.amodal_box is not None:
                        out.amodal.append(
                            GtBox(
                                k,
                                p.cls,
                                tuple(map(float, p.amodal_box)),
                                False,
                                p.camera[2],
                                p.id,
                                p.world,
                                True,
                            )
                        )
            else:
                out.amodal.extend(
                    dataclasses.replace(g, difficult=False) for g in out.visible if g.frame == k
                )
            for d in pipeline.run(depth_frame).detections:
                distance = d.distance_m if math.isfinite(d.distance_m) else None
                world = d.position_world if distance is not None else None
                out.hypotheses.append(
                    Hypothesis(
                        k, CLASSES[d.label], tuple(d.box), d.score, distance, None, world, True
                    )
                )
            out.frames += 1
            if progress is not None:
                progress(out.frames, total)
    return out


def _nan_to_none(value: float) -> float | None:
    return None if value is None or (isinstance(value, float) and math.isnan(value)) else value


def score(
    collected: Collected, model: str, model_trained: bool, params: dict[str, Any]
) -> dict[str, Any]:
    """The evaluation result (docs/evaluation.md): rates as fractions, None where missing."""
    det = detection.mean_ap(collected.visible, collected.hypotheses, EVAL_CLASSES)
    framework = detection.framework_eval(collected.amodal, collected.hypotheses, EVAL_CLASSES)
    # as the paper's distance figure (its "all" equals its framework MAP): framework MAP
    bins = detection.by_distance(
        collected.amodal, collected.hypotheses, DISTANCE_BINS, framework=True
    )
    confusion = detection.confusion_matrix(collected.visible, collected.hypotheses, EVAL_CLASSES)
    curves = {
        cls: {"precision": [float(v) for v in c.precision], "recall": [float(v) for v in c.recall]}
        for cls, c in det.curves.items()
    }
    return {
        "detector": {
            "map": _nan_to_none(float(det.map)),
            "ap": {cls: _nan_to_none(float(v)) for cls, v in det.ap.items()},
            "curves": curves,
        },
        "mot": None,  # needs tracks: the tracker is a later issue
        "framework": {
            "raw": {
                "map": _nan_to_none(float(framework.map)),
                "recall": _nan_to_none(float(framework.recall)),
            },
            "kf": None,
            "kf_hmm": None,
        },
        "by_distance": {str(k): _nan_to_none(float(bins[f"<{k}"])) for k in DISTANCE_BINS},
        "confusion": {
            "classes": ["background", *EVAL_CLASSES],
            "matrix": np.asarray(confusion).astype(int).tolist(),
        },
        "frames": collected.frames,
        "skipped_frames": collected.skipped,
        "people": len(collected.people),
        "data": "; ".join(collected.sources),
        "model": model,
        "model_trained": model_trained,
        "params": params,
    }
