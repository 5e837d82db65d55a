"""Offline perception: a recording through the configured pipeline and tracker, every frame,
into one JSON line per frame (``robotapp detect``; the format: docs/detect.md).

:func:`recording_frames` builds, from a :class:`~robotapp.drivers.playback.recording.
RecordingReader`, the :class:`~robotapp.common.types.DepthFrame` the playback camera would
deliver for each recorded frame (the recording's intrinsics and mount, the line's odometry;
its ``stamp`` and ``source_stamp`` the recorded stamp; ``seq`` counting the good frames
from 0), or why the frame cannot be used (the reader's error or
:func:`~robotapp.common.types.depth_problem`, as playback skips it). :func:`detect` runs
``pipeline.process`` on each good frame in order, none dropped (what the app's worker calls
on each frame it takes), and writes each frame's line as it goes: ``t``, ``frame``,
``detections`` (box in the recording's pixels, class, score, position on the floor in the
base frame) and ``tracks`` (id, class, probability, position and velocity in the world =
odometry frame); a frame that cannot be read gets a line with ``error`` instead.
:class:`DetectStats` counts what went by, and :meth:`DetectStats.summary` is the line
``robotapp detect`` prints at the end.
"""

from __future__ import annotations

import json
import math
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, TextIO

import numpy as np

from robotapp.common.classes import CLASSES
from robotapp.common.geometry import inverse_transform, world_from_base
from robotapp.common.types import DepthFrame, Pose2D, depth_problem
from robotapp.drivers.playback.recording import FrameEntry, RecordingError, RecordingReader
from robotapp.perception.types import PeopleEstimate, PerceptionPipeline, TrackedPerson

#: Decimals kept in the output: stamps (s), pixels, metres (and m/s), scores and probabilities.
STAMP_DECIMALS, PIXEL_DECIMALS, METRE_DECIMALS, SCORE_DECIMALS = 6, 2, 4, 4
#: The most track ids the summary line names one by one.
SUMMARY_TRACKS = 20


@dataclass(frozen=True)
class RecordedFrame:
    """One line of the recording: its entry, and the frame the playback camera would
    deliver (None when it cannot be used, ``error`` saying why, naming the file)."""

    entry: FrameEntry
    frame: DepthFrame | None
    error: str = ""


def recording_frames(reader: RecordingReader) -> Iterator[RecordedFrame]:
    """Every frame of ``reader`` in order (module docstring); never raises for a bad frame."""
    meta = reader.meta
    seq = 0
    for entry in reader:
        try:
            depth = reader.load_depth(entry)
        except RecordingError as exc:  # names the file
            yield RecordedFrame(entry, None, str(exc))
            continue
        problem = depth_problem(depth, meta.intrinsics)
        if problem is not None:
            yield RecordedFrame(entry, None, f"{entry.depth_file}: {problem}")
            continue
        frame = DepthFrame(
            seq=seq,
            stamp=entry.stamp,
            depth=depth,
            intrinsics=meta.intrinsics,
            mount=meta.mount,
            odom=entry.odom,
            source_stamp=entry.stamp,
        )
        seq += 1
        yield RecordedFrame(entry, frame)


def _round(values: Any, decimals: int) -> list[float]:
    return [round(float(v), decimals) for v in values]


def base_position(world: tuple[float, float], odom: Pose2D) -> tuple[float, float]:
    """A world (odometry frame) floor point in the base frame of the robot at ``odom``:
    p_base = R_wb^T (p_world - t_wb) (:func:`~robotapp.common.geometry.world_from_base`)."""
    rotation, translation = world_from_base(odom)
    point = inverse_transform(np.array([[world[0], world[1], 0.0]]), rotation, translation)
    return float(point[0, 0]), float(point[0, 1])


def detection_json(detection: Any, odom: Pose2D) -> dict[str, Any]:
    """One detection's object: ``box``, ``class``, ``score``, ``position`` (base frame)."""
    return {
        "box": _round(detection.box, PIXEL_DECIMALS),
        "class": CLASSES[int(detection.label)],
        "score": round(float(detection.score), SCORE_DECIMALS),
        "position": _round(base_position(detection.position_world, odom), METRE_DECIMALS),
    }


def track_json(person: TrackedPerson) -> dict[str, Any]:
    """One track's object: ``id``, ``class``, ``probability``, ``position``, ``velocity``
    (world frame)."""
    return {
        "id": int(person.track_id),
        "class": person.label,
        "probability": round(person.probability, SCORE_DECIMALS),
        "position": _round(person.position, METRE_DECIMALS),
        "velocity": _round(person.velocity, METRE_DECIMALS),
    }


def frame_json(entry: FrameEntry, estimate: PeopleEstimate) -> dict[str, Any]:
    """The line of a frame that went through the pipeline."""
    return {
        "t": round(entry.stamp, STAMP_DECIMALS),
        "frame": entry.index,
        "detections": [detection_json(d, estimate.odom) for d in estimate.detections],
        "tracks": [track_json(p) for p in estimate.people],
    }


def error_json(entry: FrameEntry, error: str) -> dict[str, Any]:
    """The line of a frame that could not be read (or that perception failed on)."""
    return {"t": round(entry.stamp, STAMP_DECIMALS), "frame": entry.index, "error": error}


@dataclass
class DetectStats:
    """What :func:`detect` went through."""

    frames: int = 0  # lines written (every frame of the recording read so far)
    processed: int = 0  # frames through the pipeline
    skipped: int = 0  # frames that could not be read, or that perception failed on
    detections: Counter[str] = field(default_factory=Counter)  # per class
    track_class: dict[int, str] = field(default_factory=dict)  # id -> class on its last line
    perception_s: float = 0.0  # time in pipeline.process
    seconds: float = 0.0  # the whole run, reading and writing included

    @property
    def ms_per_frame(self) -> float:
        """Milliseconds of perception per processed frame."""
        return 1e3 * self.perception_s / self.processed if self.processed else 0.0

    def summary(self) -> str:
        """``detect: 60 frames (0 skipped) in 9.1 s, 141.2 ms/frame; detections 52 (walker
        52); tracks 1 (#1 walker)``."""
        per_class = ", ".join(f"{c} {n}" for c, n in sorted(self.detections.items()))
        ids = sorted(self.track_class)
        named = ", ".join(f"#{i} {self.track_class[i]}" for i in ids[:SUMMARY_TRACKS])
        if len(ids) > SUMMARY_TRACKS:
            named += f", ... {len(ids) - SUMMARY_TRACKS} more"
        return (
            f"detect: {self.frames} frames ({self.skipped} skipped) in {self.seconds:.1f} s, "
            f"{self.ms_per_frame:.1f} ms/frame; detections {sum(self.detections.values())}"
            + (f" ({per_class})" if per_class else "")
            + f"; tracks {len(ids)}"
            + (f" ({named})" if named else "")
        )


def detect(
    reader: RecordingReader,
    pipeline: PerceptionPipeline,
    out: TextIO,
    progress: Callable[[int, int], None] | None = None,
    warn: Callable[[str], None] | None = None,
    stats: DetectStats | None = None,
) -> DetectStats:
    """Every frame of ``reader`` through ``pipeline`` (module docstring), one JSON line per
    frame to ``out`` (flushed after each line); ``progress(done, total)`` after each frame;
    ``warn(message)`` for each frame skipped. ``stats`` (updated as it goes, so that an
    interrupted run still has its counts) is returned."""
    stats = stats if stats is not None else DetectStats()
    started = time.perf_counter()
    total = len(reader)
    try:
        for item in recording_frames(reader):
            line = _line(item, pipeline, stats)
            if "error" in line:
                stats.skipped += 1
                if warn is not None:
                    warn(f"skipping frame {item.entry.index}: {line['error']}")
            out.write(json.dumps(line, allow_nan=False, separators=(",", ":")) + "\n")
            out.flush()
            stats.frames += 1
            if progress is not None:
                progress(stats.frames, total)
    finally:
        stats.seconds = time.perf_counter() - started
    return stats


def _line(item: RecordedFrame, pipeline: PerceptionPipeline, stats: DetectStats) -> dict[str, Any]:
    if item.frame is None:
        return error_json(item.entry, item.error)
    tick = time.perf_counter()
    try:
        estimate = pipeline.process(item.frame)
    except Exception as exc:  # as the app's worker: counted, the frame dropped
        return error_json(item.entry, f"perception failed: {type(exc).__name__}: {exc}")
    stats.perception_s += time.perf_counter() - tick
    stats.processed += 1
    line = frame_json(item.entry, estimate)
    if not _finite(line):
        return error_json(item.entry, "perception gave a value that is not finite")
    stats.detections.update(d["class"] for d in line["detections"])
    for track in line["tracks"]:
        stats.track_class[track["id"]] = track["class"]
    return line


def _finite(line: dict[str, Any]) -> bool:
    numbers = [v for d in line["detections"] for v in (*d["box"], d["score"], *d["position"])]
    numbers += [
        v for p in line["tracks"] for v in (p["probability"], *p["position"], *p["velocity"])
    ]
    return all(math.isfinite(v) for v in numbers)
