"""The operator view of a running app, written to a video in a thread of its own.

:class:`ViewRecorder` takes :class:`~robotapp.view.frame.ViewFrame` objects from the
perception thread (:meth:`offer`) and draws and encodes them in its own thread, so
drawing never delays perception on the robot. Two modes:

- ``lossless`` (``robotapp simulate --video``): every frame is written; when the
  queue is full, :meth:`offer` waits, which holds a virtual clock (the perception
  thread stays busy) rather than drop a frame;
- otherwise (``robotapp run`` with ``[view] video``): a full queue drops the new
  frame and counts it (``dropped``) - the robot never waits for its video.
"""

from __future__ import annotations

import logging
import queue
import threading
from pathlib import Path

from robotapp.behaviors.guidance import GuidanceConfig
from robotapp.behaviors.navigation import NavigationConfig
from robotapp.view.draw import ViewStyle, draw_view
from robotapp.view.errors import ViewError
from robotapp.view.frame import ViewFrame
from robotapp.view.video import VideoWriter

log = logging.getLogger("robotapp.view")

QUEUE_FRAMES = 8
_END = None


class ViewRecorder:
    """Draws offered view frames and writes them to ``path`` (module docstring)."""

    def __init__(
        self,
        path: str | Path,
        fps: float,
        guidance: GuidanceConfig | None = None,
        navigation: NavigationConfig | None = None,
        *,
        lossless: bool = False,
        style: ViewStyle | None = None,
    ) -> None:
        self.path = Path(path)
        self.guidance = guidance or GuidanceConfig()
        self.navigation = navigation or NavigationConfig()
        self.style = style or ViewStyle()
        self.lossless = lossless
        self.dropped = 0
        self.failed: str | None = None  # why the video stopped, if it did
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = VideoWriter(self.path, fps)  # fails here when imageio-ffmpeg is missing
        self._queue: queue.Queue[ViewFrame | None] = queue.Queue(QUEUE_FRAMES)
        self._thread = threading.Thread(target=self._run, name="view-recorder", daemon=True)
        self._thread.start()

    @property
    def frames(self) -> int:
        """Frames written so far."""
        return self._writer.frames

    def offer(self, view: ViewFrame) -> None:
        """Queue one frame (module docstring: waits when lossless, else may drop it)."""
        if self.failed is not None:
            return
        if self.lossless:
            self._queue.put(view)
            return
        try:
            self._queue.put_nowait(view)
        except queue.Full:
            self.dropped += 1

    def _run(self) -> None:
        while True:
            view = self._queue.get()
            if view is _END:
                return
            if self.failed is not None:
                continue  # drain: offer() must never block on a dead writer
            try:
                self._writer.write(draw_view(view, self.guidance, self.navigation, self.style))
            except Exception as exc:  # a full disk or a bad frame ends the video, not the app
                self.failed = f"{type(exc).__name__}: {exc}"
                log.error("video %s stopped at frame %d: %s", self.path, self.frames, self.failed)

    def close(self, timeout: float = 30.0) -> Path | None:
        """Write the frames still queued, finish the file; returns its path, or None when
        nothing was written or the video failed (then no file is left)."""
        self._queue.put(_END)
        self._thread.join(timeout)
        if self._thread.is_alive():
            log.error("video %s: the recorder did not finish in %.0f s", self.path, timeout)
            self._writer.abort()
            return None
        if self.failed is not None or self.frames == 0:
            self._writer.abort()
            return None
        try:
            self._writer.close()
        except ViewError as exc:
            log.error("video %s not written: %s", self.path, exc)
            return None
        if self.dropped:
            log.warning(
                "video %s: %d frames dropped (drawing fell behind)", self.path, self.dropped
            )
        return self.path
