"""The playback camera: replays a recording folder (docs/recording-format.md) as depth frames.

Contract, beyond :class:`~robotapp.drivers.camera.DepthCamera`'s:

- ``start()`` opens and validates the recording; a missing or malformed one raises
  :class:`~robotapp.drivers.errors.DriverError` with the reader's message.
- Each PNG is decoded in a worker thread (``asyncio.to_thread``), never on the
  event loop's thread.
- A frame that cannot be used (missing, unreadable or wrongly sized PNG, or one
  that fails :func:`~robotapp.common.types.depth_problem`, e.g. all zero) is skipped: it is
  counted in ``stats`` by reason and logged as a warning on ``robotapp.drivers.playback``
  naming the file (in later loops at debug level only), and playback goes on. A run of
  bad frames in a row is logged one by one for its first ``BAD_RUN_SHOWN`` frames (then
  one in ``BAD_RUN_EVERY``) and summed up in one line when it ends (how many, from which
  frame to which), so a damaged stretch never floods the journal.
- A frame's ``seq`` counts the frames this camera has emitted (from 0, across
  loops and restarts), ``stamp`` is ``clock.now()`` when it is emitted, and
  ``source_stamp`` is the recorded stamp.
- ``pace = "recorded"``: frame k of the first pass is emitted at
  ``t0 + (stamp_k - stamp_0) / speed`` (an absolute schedule, so no drift). A frame
  that is late is emitted at once; one later than a frame period re-anchors the
  schedule, so a stalled consumer never gets a burst of stale frames. With
  ``loop``, each pass continues the schedule: its first frame comes one frame
  period (1 / fps) after the previous pass's last. Bad frames still take their
  time slot. ``pace = "fast"``: frames as fast as the consumer takes them.
- ``nominal_fps`` (after ``start()``): with ``pace = "recorded"``, ``speed`` / the median
  interval of the recorded stamps (``speed`` x ``fps`` of ``recording.json`` for a
  recording of one frame): the rate the schedule delivers, so the motion governor's frame
  deadline is the recording's own and frames lost to bad files are never learnt as a
  slower rate (one usable frame in ten must stop the robot at every gap, not become the
  camera's rate after a few of them). None with ``pace = "fast"`` and before ``start()``.
- A recording without one usable frame ends playback after its first pass, with an
  error logged, with or without ``loop`` (rather than spinning forever on a broken
  recording); the app then stops with exit status 1 (a stream that ended without one
  usable frame). With ``loop``, a later pass without one usable frame (the files changed
  under it) raises :class:`~robotapp.drivers.errors.DriverError`: the app restarts the
  camera, which reopens the recording.
- ``stop()`` ends the iteration promptly, also during a wait between frames; it
  is idempotent.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import AsyncIterator

import numpy as np

from robotapp.common.limited_log import LimitedLogger
from robotapp.common.types import DepthFrame, depth_problem
from robotapp.drivers.camera import DepthCamera
from robotapp.drivers.clock import Clock, sleep_unless
from robotapp.drivers.errors import DriverError
from robotapp.drivers.playback.config import PlaybackCameraConfig
from robotapp.drivers.playback.recording import FrameEntry, RecordingError, RecordingReader

log = logging.getLogger("robotapp.drivers.playback")

PACES = ("recorded", "fast")
#: a run of bad frames in a row: this many logged one by one, then one in BAD_RUN_EVERY
BAD_RUN_SHOWN = 3
BAD_RUN_EVERY = 100


def recorded_rate(reader: RecordingReader) -> float:
    """Frames per second of the recording's stamps: 1 / the median of the positive
    intervals between consecutive stamps (robust to a gap or a burst), or ``fps`` of
    ``recording.json`` when there is no such interval (fewer than two frames)."""
    stamps = np.array([entry.stamp for entry in reader.entries], dtype=np.float64)
    intervals = np.diff(stamps)
    intervals = intervals[intervals > 0]
    return 1.0 / float(np.median(intervals)) if intervals.size else reader.meta.fps


class PlaybackCamera(DepthCamera):
    """Replays the recording at ``config.path`` on ``clock``'s time."""

    checks_depth = True  # as it loads each file, to name the file when it skips one

    def __init__(self, config: PlaybackCameraConfig, clock: Clock) -> None:
        super().__init__()
        self.config = config
        self.clock = clock
        self.reader: RecordingReader | None = None
        self._stopped = asyncio.Event()
        self._seq = 0
        self._nominal_fps: float | None = None
        self._bad_run = LimitedLogger(log, first=BAD_RUN_SHOWN, every=BAD_RUN_EVERY)
        self._bad_run_start = 0  # the first frame of the run of bad frames in progress
        self._bad_run_level = logging.DEBUG

    @property
    def nominal_fps(self) -> float | None:
        """The recorded schedule's rate (module docstring), or None: fast pace, not started."""
        return self._nominal_fps

    async def start(self) -> None:
        """Open the recording; DriverError if it is missing or malformed."""
        if self.config.pace not in PACES:
            raise DriverError(f"playback pace {self.config.pace!r} is not one of {PACES}")
        if not self.config.speed > 0:
            raise DriverError(f"playback speed must be > 0, got {self.config.speed!r}")
        try:
            self.reader = await asyncio.to_thread(RecordingReader, self.config.path)
        except RecordingError as exc:
            raise DriverError(f"playback camera: {exc}") from exc
        self._stopped.clear()
        meta = self.reader.meta
        self._nominal_fps = (
            recorded_rate(self.reader) * self.config.speed
            if self.config.pace == "recorded"
            else None
        )
        log.info(
            "playing %s: %d frames at %.3g fps, pace %s%s%s",
            self.reader.path,
            len(self.reader),
            meta.fps,
            self.config.pace,
            f" x{self.config.speed:g}" if self.config.pace == "recorded" else "",
            ", looping" if self.config.loop else "",
        )

    async def stop(self) -> None:
        """End any iteration in progress. Idempotent."""
        self._stopped.set()

    async def frames(self) -> AsyncIterator[DepthFrame]:
        """The recording's good frames, paced, until its end (or forever with loop) or stop()."""
        reader = self.reader
        if reader is None:
            raise DriverError("playback camera: frames() before start()")
        meta = reader.meta
        recorded = self.config.pace == "recorded"
        speed = float(self.config.speed)
        period = 1.0 / meta.fps
        entries = reader.entries
        if not entries:
            log.warning("%s holds no frames: nothing to play", reader.path)
            return
        span = entries[-1].stamp - entries[0].stamp + period  # recorded time of one pass
        t0: float | None = None  # the clock time that recorded time 0 of pass 0 maps to
        warned: set[int] = set()
        self._bad_run.reset()
        loop_index = 0
        while not self._stopped.is_set():
            good = 0
            for entry in entries:
                if self._stopped.is_set():
                    return
                offset = loop_index * span + entry.stamp - entries[0].stamp
                depth, reason, detail = await self._load(reader, entry)
                if self._stopped.is_set():
                    return
                if recorded:
                    now = self.clock.now()
                    if t0 is None:
                        t0 = now - offset / speed
                    due = t0 + offset / speed
                    if now > due + period / speed:
                        t0 += now - due  # far behind: re-anchor rather than burst
                    elif now < due and not await sleep_unless(self.clock, due - now, self._stopped):
                        return
                if depth is None:
                    self._bad(entry, reason, detail, warned)
                    continue
                self._end_bad_run(entry.index)
                good += 1
                frame = DepthFrame(
                    seq=self._seq,
                    stamp=self.clock.now(),
                    depth=depth,
                    intrinsics=meta.intrinsics,
                    mount=meta.mount,
                    odom=entry.odom,
                    source_stamp=entry.stamp,
                )
                self._seq += 1
                self.stats.frames += 1
                yield frame
            self._end_bad_run(len(entries))
            if good == 0 and loop_index == 0:
                log.error(
                    "%s: a whole pass of %d frames without one usable frame; stopping playback",
                    reader.path,
                    len(entries),
                )
                return
            if good == 0:
                raise DriverError(
                    f"playback camera: {reader.path}: a whole pass of {len(entries)} frames "
                    "without one usable frame (the recording changed?)"
                )
            if not self.config.loop:
                return
            loop_index += 1

    async def _load(
        self, reader: RecordingReader, entry: FrameEntry
    ) -> tuple[np.ndarray | None, str, str]:
        """(depth, "", "") for a usable frame, else (None, reason to count, message to log)."""
        try:
            depth = await asyncio.to_thread(reader.load_depth, entry)
        except RecordingError as exc:
            return None, exc.reason, exc.detail
        problem = depth_problem(depth, reader.meta.intrinsics)
        if problem is not None:
            return None, problem, problem
        return depth, "", ""

    def _bad(self, entry: FrameEntry, reason: str, detail: str, warned: set[int]) -> None:
        self.stats.count_bad(reason)
        level = logging.DEBUG if entry.index in warned else logging.WARNING
        warned.add(entry.index)
        if self._bad_run.count == 0:
            self._bad_run_start, self._bad_run_level = entry.index, level
        self._bad_run_level = max(self._bad_run_level, level)
        self._bad_run.log(level, "skipping frame %d, %s: %s", entry.index, entry.depth_file, detail)

    def _end_bad_run(self, index: int) -> None:
        """Frame ``index`` is usable (or the pass ended there): a run of bad frames before it
        that was not logged in full is summed up in one line."""
        count = self._bad_run.count
        if count > BAD_RUN_SHOWN:
            log.log(
                self._bad_run_level,
                "skipped %d frames in a row, frames %d to %d (%d logged one by one)",
                *(count, self._bad_run_start, index - 1, BAD_RUN_SHOWN + count // BAD_RUN_EVERY),
            )
        self._bad_run.reset()
