"""A recording through the real pipeline into the operator view's video (docs/view.md).

:func:`replay` reads every frame of one source (:func:`open_frames`: a project
recording, with or without ground truth; a scenario file, rendered once into the cache
as ``robotapp evaluate`` does; a MobilityAids folder), runs the
:class:`~robotapp.perception.pipeline.ProposalPipeline` on it and draws each frame
(:func:`robotapp.view.draw.draw_view`) into an H.264 video
(:class:`robotapp.view.video.VideoWriter`) at the recording's frame rate: one video
frame per recorded frame, a frame whose depth cannot be read included (drawn with no
reading and the reason).

Per frame the network runs once: ``pipeline.run(frame)`` gives the ROIs (the proposals
drawn) and the detections, then ``pipeline.track(frame, result)`` the tracks, as
:meth:`ProposalPipeline.process` does. With an events file the guidance
state, the last spoken line and the decision follow the events, lined up by
:func:`robotapp.view.frame.frame_event_time` from :func:`events_alignment`: a recording the
app made (``[camera] record``) says where its stamps sit on the event log's clock
(``recording.json``'s ``app_t0``), so its frames line up exactly; for any other source the
first frame is put at the ``started`` event. ``events_offset_s`` moves the frames further,
in either case.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from robotapp.behaviors.guidance import GuidanceConfig
from robotapp.behaviors.navigation import NavigationConfig
from robotapp.common.types import CameraMount, DepthFrame, Intrinsics, Pose2D
from robotapp.perception.pipeline import ProposalPipeline, ProposalPipelineConfig
from robotapp.perception.tracking.tracker import TrackerConfig
from robotapp.perception.types import PeopleEstimate
from robotapp.view.draw import ViewStyle, draw_view
from robotapp.view.errors import ViewError
from robotapp.view.frame import (
    ViewFrame,
    ViewState,
    events_origin,
    frame_event_time,
    load_events,
)
from robotapp.view.video import VideoWriter

log = logging.getLogger("robotapp.view")

#: The frame rate of a source that does not say its own (a MobilityAids folder; the
#: paper's camera ran at 15 frames/s).
DEFAULT_FPS = 15.0


@dataclass(frozen=True)
class FrameSource:
    """One source's frames: ``description``, nominal ``fps``, camera ``mount`` and per
    frame (name, stamp s, odometry pose, intrinsics, depth loader); ``app_t0``: the event
    log's time of stamp 0, for a recording the app made (None: unknown)."""

    description: str
    fps: float
    mount: CameraMount
    frames: tuple[tuple[str, float, Pose2D, Intrinsics, Callable[[], np.ndarray]], ...]
    app_t0: float | None = None

    def __len__(self) -> int:
        return len(self.frames)


def events_alignment(
    source: FrameSource, events: Iterable[Mapping[str, Any]]
) -> tuple[float, float]:
    """(first_stamp, origin) for :func:`~robotapp.view.frame.frame_event_time`: a frame
    stamped ``s`` is at event time ``s - first_stamp + origin (+ offset)``. A source with
    ``app_t0`` (recorded by the app) gives (0, app_t0), so ``t = s + app_t0`` exactly;
    otherwise the first frame goes to the first ``started`` event: (stamp_0, t_started)."""
    if source.app_t0 is not None:
        return 0.0, float(source.app_t0)
    first_stamp = source.frames[0][1] if source.frames else 0.0
    return first_stamp, events_origin(events)


def _reader_frames(reader: Any) -> tuple[Any, ...]:
    intrinsics = reader.meta.intrinsics
    return tuple(
        (
            e.depth_file.stem,
            float(e.stamp),
            e.odom,
            intrinsics,
            (lambda entry=e: reader.load_depth(entry)),
        )
        for e in reader
    )


def open_frames(path: str | Path, cache: Path | None = None) -> FrameSource:
    """The frames of one recording, scenario (rendered into ``cache``, default the
    project's cache folder) or MobilityAids folder; a folder above recordings must hold
    exactly one. Raises :class:`ViewError` naming the path for anything unreadable."""
    from robotapp.drivers.playback.recording import RecordingReader
    from robotapp.tools.evaluation.run import expand_input, open_source
    from robotapp.world.sample import default_cache_dir

    path = Path(path)
    if not path.exists():
        raise ViewError(f"{path}: no such recording, scenario or dataset")
    found = expand_input(path)
    if len(found) != 1:
        names = ", ".join(p.name for p in found[:4]) + (", ..." if len(found) > 4 else "")
        raise ViewError(f"{path} holds {len(found)} recordings ({names}): view one of them")
    path = found[0]
    recording = (path / "recording.json").exists()
    if not (recording or path.suffix == ".toml" or (path / "Images_Depth").is_dir()):
        raise ViewError(
            f"{path}: neither a recording (no recording.json), a scenario file (.toml) nor a "
            "MobilityAids folder (no Images_Depth)"
        )
    try:
        if recording:  # with ground truth or without: only the frames count
            reader = RecordingReader(path)
            meta = reader.meta
            return FrameSource(
                f"recording {path}", meta.fps, meta.mount, _reader_frames(reader), meta.app_t0
            )
        dataset, mount, description = open_source(path, None, cache or default_cache_dir())
        reader = getattr(dataset, "reader", None)  # a scenario: its rendered recording
        if reader is not None:
            return FrameSource(description, reader.meta.fps, mount, _reader_frames(reader))
        frames = []
        for k, f in enumerate(dataset):
            stamp = float(f.stamp) if f.stamp is not None else k / DEFAULT_FPS
            frames.append((f.name, stamp, f.odom or Pose2D(), f.intrinsics, f.load_depth))
        return FrameSource(description, DEFAULT_FPS, mount, tuple(frames))
    except ValueError as exc:  # RecordingError, DatasetError, ScenarioError
        raise ViewError(f"{path}: {exc}") from None


def replay(
    source: str | Path,
    out: str | Path,
    events: str | Path | Iterable[Mapping[str, Any]] | None = None,
    *,
    perception: ProposalPipelineConfig | None = None,
    tracking: TrackerConfig | None = None,
    guidance: GuidanceConfig | None = None,
    navigation: NavigationConfig | None = None,
    style: ViewStyle | None = None,
    events_offset_s: float = 0.0,
    progress: Callable[[int, int], None] | None = None,
    cache: Path | None = None,
) -> int:
    """Draw every frame of ``source`` into the video ``out``; returns the frame count.

    ``events``: a JSON-lines events file or the events themselves (module docstring);
    ``perception``: the pipeline's options (``model`` required), ``tracking`` the
    tracker's (default: :func:`robotapp.tools.evaluation.run.tracker_config`, the parameters
    ``robotapp evaluate`` uses); ``guidance`` and ``navigation`` what the map shows
    (default: their dataclass defaults); ``events_offset_s`` moves the frames against
    the events (on top of :func:`events_alignment`). Raises :class:`ViewError` for bad
    input (nothing is left at ``out``).
    """
    from robotapp.tools.evaluation.run import tracker_config

    if perception is None or not perception.model:
        raise ViewError("a detector model is needed (perception.model)")
    if not math.isfinite(events_offset_s):
        raise ViewError(f"the events offset must be a finite number, got {events_offset_s!r}")
    if events is None:
        timeline = ViewState()
    elif isinstance(events, str | Path):
        timeline = ViewState(load_events(events))
    else:
        timeline = ViewState(events)
    try:
        pipeline = ProposalPipeline(perception, tracking=tracking or tracker_config())
    except ValueError as exc:  # a bad model or tracking parameter file
        raise ViewError(f"cannot build the pipeline: {exc}") from None
    frames = open_frames(source, cache)  # after the cheap checks: a scenario renders first
    if not len(frames):
        raise ViewError(f"{source}: the recording has no frame")
    guidance = guidance or GuidanceConfig()
    navigation = navigation or NavigationConfig()
    first_stamp, origin = events_alignment(frames, timeline.events)
    if events is not None and frames.app_t0 is not None:
        log.info("events lined up by the recording's app_t0 = %.3f s", frames.app_t0)
    total = len(frames)
    with VideoWriter(out, frames.fps) as video:
        for k, (name, stamp, odom, intrinsics, load) in enumerate(frames.frames):
            t = frame_event_time(stamp, first_stamp, origin, events_offset_s)
            timeline.events_until(t)
            view = _view_of(pipeline, k, name, stamp, odom, intrinsics, frames.mount, load)
            view = dataclasses.replace(
                view, state=timeline.state, said=timeline.said, decision=timeline.decision, t=t
            )
            video.write(draw_view(view, guidance, navigation, style))
            if progress is not None:
                progress(k + 1, total)
    return video.frames


def _view_of(
    pipeline: ProposalPipeline,
    seq: int,
    name: str,
    stamp: float,
    odom: Pose2D,
    intrinsics: Intrinsics,
    mount: CameraMount,
    load: Callable[[], np.ndarray],
) -> ViewFrame:
    """One frame through the pipeline and the tracker (the network once), or a frame
    with no reading and the reason when its depth cannot be read."""
    try:
        depth = load()
    except ValueError as exc:  # RecordingError / DatasetError name the file
        log.warning("frame %s unreadable: %s", name, exc)
        depth = np.zeros((intrinsics.height, intrinsics.width), np.float32)
        frame = DepthFrame(seq, stamp, depth, intrinsics, mount, odom, stamp)
        estimate = PeopleEstimate(seq, stamp, odom, notes=(f"frame {name} unreadable: {exc}",))
        return ViewFrame(frame, estimate)
    frame = DepthFrame(seq, stamp, depth, intrinsics, mount, odom, stamp)
    result = pipeline.run(frame)
    return ViewFrame(frame, pipeline.track(frame, result), np.asarray(result.rois.boxes))
