"""The playback camera: replays a recording folder (docs/recording-format.md) as depth frames.

Contract, beyond :class:`~robotapp.drivers.camera.DepthCamera`'s:

- ``start()`` opens and validates the recording; a missing or malformed one raises
  :class:`~robotapp.drivers.errors.DriverError` with the reader's message.
- Each PNG is decoded in a worker thread (``asyncio.to_thread``), never on the
  event loop's thread.
- A frame that cannot be used (missing, unreadable or wrongly sized PNG, or one
  that fails :func:`~robotapp.common.types.depth_problem`, e.g. all zero) is skipped: it is
  counted in ``stats`` by reason and logged as a warning on ``robotapp.drivers.playback``
  naming the file (in later loops at debug level only), and playback goes on.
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

from robotapp.common.types import DepthFrame, depth_problem
from robotapp.drivers.camera import DepthCamera
from robotapp.drivers.clock import Clock, sleep_unless
from robotapp.drivers.errors import DriverError
from robotapp.drivers.playback.config import PlaybackCameraConfig
from robotapp.drivers.playback.recording import FrameEntry, RecordingError, RecordingReader

log = logging.getLogger("robotapp.drivers.playback")

PACES = ("recorded", "fast")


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
        log.log(level, "skipping frame %d, %s: %s", entry.index, entry.depth_file, detail)
