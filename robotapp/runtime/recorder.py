"""The recorder: every frame the camera delivered, written as a recording in the project's
format (docs/recording-format.md), without ever holding the event loop or the motion path.

Contract:

- ``[camera] record = "DIR"`` (every camera kind: :class:`~robotapp.drivers.camera.
  CameraRecordConfig`; ``robotapp run --record DIR``, ``robotapp simulate --record DIR``):
  each run records into a new subfolder of DIR named by its UTC start time,
  ``YYYYMMDDTHHMMSSZ`` (``-2``, ``-3``, ... appended when that name is taken), so a folder
  never holds two recordings and a restarted service always records. A run that recorded
  no frame leaves no subfolder.
- On the event loop, :meth:`FrameRecorder.offer` (the camera loop, once per frame) only
  puts the frame, the motion governor's command in force and the camera's ground truth
  (:meth:`~robotapp.drivers.camera.DepthCamera.frame_truth`) in a bounded queue. When
  ``queue_frames`` frames are waiting the writer is behind: the frame is dropped, counted
  (:attr:`FrameRecorder.dropped`) and logged (rate-limited). Nothing on the loop waits for
  a file.
- One writer thread (a daemon, at nice value :data:`WRITER_NICE`: below the perception
  worker and the loop, so on busy cores the recorder drops frames rather than slowing
  perception) does all the file work: the free-space check, the folder, the PNG encoding
  and writing, ``frames.jsonl`` (one line appended and flushed per frame after its PNG),
  ``recording.json`` (written with the first frame, which gives the intrinsics and the
  mount, and rewritten atomically at the end with the summary).
- A line holds the frame's ``odom`` (the base's odometry the camera stamped it with),
  ``command`` (the governor's last command sent when the frame was delivered), the
  camera's ``source_stamp`` when it has one, and ``truth`` when the camera knows it. Its
  ``stamp`` is the frame's capture time on the app's clock less the first frame's;
  ``recording.json``'s ``app_t0`` is the first frame's time on the event log's clock, so
  a frame's event time is ``stamp + app_t0`` (``robotapp view --events`` lines up by it).
- The recording stops, once (a warning, the event ``recording_stopped``) while the robot
  runs on, when the free space of DIR's disk falls below ``record_min_free_mb`` (checked
  before the first frame and then every ``disk_check_s`` of real time, before a write) or
  a write fails (an OSError such as ENOSPC or EIO, a PNG that cannot be written). Every
  frame written before stays readable.
- :meth:`FrameRecorder.close` (the app's shutdown): no frame is taken any more; those
  waiting are written until 3/4 of ``timeout``, the rest dropped (counted); then
  ``recording.json`` gets the summary (``frame_count``, ``frames_dropped``,
  ``frames_rejected``, ``stopped``). It waits for the thread at most ``timeout``, in a
  worker thread of the loop's executor, so the loop runs on meanwhile.
- Under the virtual clock (``robotapp simulate``) :meth:`FrameRecorder.behind` is a busy
  check of the clock: virtual time waits while half the queue is waiting, so a simulated
  run records every frame (it is as fast as the computation, recording included).
"""

from __future__ import annotations

import asyncio
import contextlib
import datetime
import functools
import logging
import math
import os
import queue
import shutil
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from robotapp.common.limited_log import LimitedLogger
from robotapp.common.types import DepthFrame, Velocity
from robotapp.drivers.playback.recording import RecordingError, RecordingWriter
from robotapp.runtime.events import EventLog, wall_clock

log = logging.getLogger("robotapp.recorder")

#: frames waiting for the writer thread before a new one is dropped (a qHD float32 frame is
#: 2 MB: 32 MB at most, about 1 s of a Kinect v2 at 30 frames/s)
QUEUE_FRAMES = 16
#: the nominal rate written while the camera does not say its own (``recording.json``'s
#: ``fps`` is replaced at the end by the rate the stamps show)
FALLBACK_FPS = 15.0
MB = 1_000_000
#: the writer thread's nice value (0 normal, 19 lowest): below the rest of the app
WRITER_NICE = 10


@dataclass(frozen=True, slots=True)
class _Item:
    frame: DepthFrame
    command: Velocity
    truth: Any


_CLOSE = object()  # the queue's last item: the writer thread finishes


def new_subfolder(root: Path, now: datetime.datetime | None = None) -> Path:
    """Create and return a new folder in ``root`` named by the UTC time ``now``
    (``YYYYMMDDTHHMMSSZ``, then ``-2``, ``-3``, ... while the name is taken). OSError when
    it cannot be created."""
    now = now or datetime.datetime.now(datetime.UTC)
    name = now.strftime("%Y%m%dT%H%M%SZ")
    for n in range(1, 1000):
        folder = root / (name if n == 1 else f"{name}-{n}")
        try:
            folder.mkdir()
            return folder
        except FileExistsError:
            continue
    raise FileExistsError(f"{root}: no free name for a recording of {name}")


def _lower_priority() -> None:
    """Give the calling thread (Linux: a thread has its own nice value) the nice value
    :data:`WRITER_NICE`, so the perception worker and the event loop come first when the
    cores are busy: the recorder then drops frames rather than slowing perception."""
    with contextlib.suppress(OSError):  # not permitted, or not Linux: the default priority
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), WRITER_NICE)


class FrameRecorder:
    """Records the frames :meth:`offer` is given into a new subfolder of ``root``
    (module docstring); :meth:`start` on the loop, :meth:`close` at the end.

    ``events``: the app's event log (its ``start`` is the origin of ``app_t0``; the
    recorder's events are emitted on the loop); ``source``: recording.json's ``source``.
    The counters (``written``, ``dropped``, ``rejected``) and ``stopped`` /
    ``stop_reason`` may be read from the loop at any time.
    """

    def __init__(
        self,
        root: str | Path,
        min_free_mb: float,
        events: EventLog,
        *,
        source: str = "",
        queue_frames: int = QUEUE_FRAMES,
        disk_check_s: float = 1.0,
    ) -> None:
        if queue_frames < 1:
            raise ValueError(f"queue_frames must be >= 1, got {queue_frames}")
        self.root = Path(root)
        self.min_free_mb = float(min_free_mb)
        self.events = events
        self.source = source
        self.queue_frames = queue_frames
        self.disk_check_s = disk_check_s
        self.folder: Path | None = None  # the run's subfolder, once created
        self.fps: float | None = None  # the camera's nominal rate, if it says
        self.written = 0  # frames in frames.jsonl
        self.dropped = 0  # frames offered while the queue was full
        self.late = 0  # frames still waiting when close()'s time ran out
        self.rejected = 0  # frames the recording cannot hold (another size or camera)
        self.stopped = False  # stopped early (low disk, a write error) or finished
        self.stop_kind = ""  # a short why, for STATUS=
        self.stop_reason = ""  # why, in full: recording.json's "stopped"
        self._queue: queue.Queue[Any] = queue.Queue()  # bounded by offer(): see there
        self._closing = False
        self._close_reason = ""
        self._deadline = math.inf  # monotonic time after which waiting frames are dropped
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._writer: RecordingWriter | None = None
        self._first_stamp = 0.0
        self._last_stamp = 0.0
        self._drop_log = LimitedLogger(log, first=3, every=100)
        self._reject_log = LimitedLogger(log, first=3, every=100)

    # -- on the loop --------------------------------------------------------------------
    def start(self, loop: asyncio.AbstractEventLoop, fps: float | None = None) -> None:
        """Start the writer thread; ``fps``: the camera's nominal rate (None: unknown)."""
        self._loop = loop
        self.fps = fps if fps is not None and math.isfinite(fps) and fps > 0 else None
        self._thread = threading.Thread(target=self._run, name="recorder", daemon=True)
        self._thread.start()

    def offer(self, frame: DepthFrame, command: Velocity, truth: Any = None) -> None:
        """Queue one delivered frame with the command in force and its ground truth (None:
        unknown); never blocks. A full queue drops the frame (counted, logged)."""
        if self.stopped or self._closing:
            return
        # only the loop puts and only the writer takes: the size cannot grow past the bound
        if self._queue.qsize() >= self.queue_frames:
            self.dropped += 1
            self._drop_log.warning(
                "recorder behind: frame %d not recorded (%d dropped so far)",
                frame.seq,
                self.dropped,
            )
            return
        self._queue.put_nowait(_Item(frame, command, truth))

    def behind(self) -> bool:
        """Half the queue or more is waiting for the writer (the virtual clock's busy
        check: virtual time waits for the recorder)."""
        return not self.stopped and self._queue.qsize() >= max(1, self.queue_frames // 2)

    def status_segment(self) -> str:
        """``recording N frames, M dropped`` for STATUS= (``recording stopped (why) N
        frames, M dropped`` once stopped early: low disk space, write error)."""
        early = self.stopped and self.stop_kind != "ended"
        what = f"recording stopped ({self.stop_kind})" if early else "recording"
        return f"{what} {self.written} frames, {self.dropped + self.late} dropped"

    async def close(self, timeout: float, reason: str = "") -> None:
        """Finish (module docstring): ``reason`` is why the run ended, for ``stopped``.
        Waits at most ``timeout`` s for the writer thread, off the loop; emits
        ``recording_closed``. Idempotent."""
        if self._closing:
            return
        self._closing = True
        self._close_reason = reason
        self._deadline = time.monotonic() + 0.75 * timeout
        thread = self._thread
        finished = True
        if thread is not None:
            self._queue.put_nowait(_CLOSE)
            await asyncio.to_thread(thread.join, timeout)
            finished = not thread.is_alive()
            if not finished:
                log.error(
                    "recorder did not finish within %.2f s: recording.json not rewritten "
                    "(frames.jsonl is readable up to its last line)",
                    timeout,
                )
        log.info(
            "recording %s: %d frames, %d dropped (%s)",
            self.folder or "(none)",
            self.written,
            self.dropped + self.late,
            self.stop_reason or "unfinished",
        )
        self.events.emit(
            "recording_closed",
            path=str(self.folder or ""),
            frames=self.written,
            dropped=self.dropped + self.late,
            stopped=self.stop_reason,
            finished=finished,
        )

    # -- the writer thread --------------------------------------------------------------
    def _run(self) -> None:
        _lower_priority()
        try:
            if self._open_folder():
                self._write_frames()
        except Exception as exc:  # a bug: recording ends, the app never does
            log.exception("recorder failed")
            self._stop("recorder failed", f"recorder failed: {exc!r}")
        finally:
            self._finish()

    def _open_folder(self) -> bool:
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            if not self._space_ok():
                return False
            self.folder = new_subfolder(self.root)
        except OSError as exc:
            self._stop("write error", f"cannot create the recording folder: {exc}")
            return False
        log.info("recording every camera frame to %s", self.folder)
        self._report("recording_started", path=str(self.folder))
        return True

    def _write_frames(self) -> None:
        next_check = time.monotonic() + self.disk_check_s
        while True:
            item = self._queue.get()
            if item is _CLOSE:
                return
            if self.stopped:
                continue  # taken before the stop: not recorded
            now = time.monotonic()
            if now > self._deadline:
                self.late += 1
                continue
            if now >= next_check:
                next_check = now + self.disk_check_s
                if not self._space_ok():
                    continue
            self._write(item)

    def _write(self, item: _Item) -> None:
        frame = item.frame
        try:
            if self._writer is None:
                self._open_writer(frame)
            writer = self._writer
            assert writer is not None
            meta = writer.meta
            if frame.intrinsics != meta.intrinsics or frame.mount != meta.mount:
                raise ValueError(
                    f"frame {frame.seq}: intrinsics or mount differ from the recording's"
                )
            stamp = max(float(frame.stamp) - self._first_stamp, self._last_stamp)
            command = item.command
            extra: dict[str, Any] = {"command": [command.vx, command.vy, command.omega]}
            if frame.source_stamp is not None:
                extra["source_stamp"] = float(frame.source_stamp)
            writer.write(frame.depth, stamp, frame.odom, item.truth, extra)
        except (RecordingError, OSError) as exc:  # RecordingError first: a ValueError too
            self._stop("write error", f"write error: {exc}{self._free_text()}")
            return
        except ValueError as exc:  # this frame cannot go into this recording
            self.rejected += 1
            self._reject_log.warning("frame %d not recorded: %s", frame.seq, exc)
            return
        self._last_stamp = stamp
        self.written += 1

    def _open_writer(self, frame: DepthFrame) -> None:
        assert self.folder is not None
        self._first_stamp = float(frame.stamp)
        self._writer = RecordingWriter(
            self.folder,
            frame.intrinsics,
            frame.mount,
            self.fps or FALLBACK_FPS,
            self.source,
            app_t0=round(float(frame.stamp) - float(self.events.start), 6),
            info={
                "event_log": str(self.events.path or ""),
                "started_wall": wall_clock(),
            },
        )

    def _space_ok(self) -> bool:
        """Whether the disk has ``min_free_mb`` free; else the recording stops."""
        try:
            free = shutil.disk_usage(self.root).free / MB
        except OSError as exc:
            self._stop("write error", f"cannot check the free space of {self.root}: {exc}")
            return False
        if free >= self.min_free_mb:
            return True
        self._stop(
            "low disk space",
            f"low disk space: {free:.0f} MB free on {self.root}, below record_min_free_mb = "
            f"{self.min_free_mb:g}",
        )
        return False

    def _free_text(self) -> str:
        try:
            return f" ({shutil.disk_usage(self.root).free / MB:.0f} MB free)"
        except OSError:
            return ""

    def _stop(self, kind: str, reason: str) -> None:
        """Stop recording early, once: say so, finish what was written."""
        if self.stopped:
            return
        self.stop_kind, self.stop_reason = kind, reason
        self.stopped = True
        log.warning(
            "recording stopped (the robot runs on): %s; %d frames in %s",
            reason,
            self.written,
            self.folder or "(none)",
        )
        self._report(
            "recording_stopped",
            reason=reason,
            frames=self.written,
            dropped=self.dropped + self.late,
        )
        self._close_writer()

    def _finish(self) -> None:
        if not self.stopped:
            reason = f"run ended: {self._close_reason}" if self._close_reason else "run ended"
            self.stop_kind, self.stop_reason = "ended", reason
            self.stopped = True
        self._close_writer()
        if self._writer is None and self.folder is not None:  # no frame: no recording
            with contextlib.suppress(OSError):
                os.rmdir(self.folder)
                self.folder = None

    def _close_writer(self) -> None:
        writer = self._writer
        if writer is None:
            return
        measured = None
        if self.fps is None and self.written >= 2 and self._last_stamp > 0:
            measured = (self.written - 1) / self._last_stamp
        summary = {
            "frames_dropped": self.dropped + self.late,
            "frames_rejected": self.rejected,
            "stopped": self.stop_reason,
        }
        try:
            writer.close(summary, fps=measured)
        except (OSError, ValueError) as exc:
            log.error("recording.json of %s not rewritten: %s", self.folder, exc)

    def _report(self, event: str, **fields: Any) -> None:
        """Emit an event on the loop (the event log belongs to the loop's thread)."""
        loop = self._loop
        if loop is None:
            return
        with contextlib.suppress(RuntimeError):  # the loop has closed: the log line said it
            loop.call_soon_threadsafe(functools.partial(self.events.emit, event, **fields))
