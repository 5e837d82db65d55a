"""The perception worker: one dedicated thread running the pipeline on the latest frame.

The thread takes the newest frame from a :class:`~robotapp.runtime.mailbox.LatestMailbox`,
runs ``pipeline.process(frame)`` and hands the estimate to ``on_result`` (called
in the worker thread: the app forwards it to the event loop thread-safely), then the
frame and the estimate to each of ``observers`` (the operator view). It
beats a heartbeat at least every ``idle_wake_s`` so the app can tell a live but
idle worker from a stuck one; a pipeline exception is logged and counted, the
frame dropped, and the worker goes on.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from robotapp.common.types import DepthFrame
from robotapp.perception.types import PeopleEstimate, PerceptionPipeline
from robotapp.runtime.mailbox import LatestMailbox

log = logging.getLogger("robotapp.perception")


@dataclass
class WorkerStats:
    processed: int = 0
    errors: int = 0
    last_latency_s: float = 0.0
    total_latency_s: float = 0.0

    @property
    def mean_latency_s(self) -> float:
        return self.total_latency_s / self.processed if self.processed else 0.0


class PerceptionWorker:
    """Owns the perception thread."""

    def __init__(
        self,
        pipeline: PerceptionPipeline,
        mailbox: LatestMailbox[DepthFrame],
        on_result: Callable[[PeopleEstimate], None],
        idle_wake_s: float = 0.2,
        observers: list[Callable[[DepthFrame, PeopleEstimate], None]] | None = None,
    ) -> None:
        self.pipeline = pipeline
        self.mailbox = mailbox
        self.on_result = on_result
        #: called in this thread with each frame and its estimate after ``on_result``
        #: (the operator view); each must return at once, and a failing one is logged
        self.observers = list(observers or [])
        self.idle_wake_s = idle_wake_s
        self.stats = WorkerStats()
        self.heartbeat = time.monotonic()  # liveness is real time, as systemd's watchdog is
        self.busy = False  # a frame taken and not yet handed on (a virtual clock waits for it)
        self.busy_stamp: float | None = None  # that frame's stamp
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="perception", daemon=True)

    def start(self) -> None:
        self.heartbeat = time.monotonic()
        self._thread.start()

    def alive(self, stall_s: float) -> bool:
        """True while the thread runs and its heartbeat is younger than ``stall_s`` real
        seconds (time.monotonic: liveness is real time, whatever the app's clock)."""
        return self._thread.is_alive() and time.monotonic() - self.heartbeat < stall_s

    def stop(self, timeout: float = 0.5) -> bool:
        """Ask the thread to end and wait up to ``timeout`` s; True if it ended."""
        self._stop.set()
        self.mailbox.close()
        if self._thread.is_alive():
            self._thread.join(timeout)
        return not self._thread.is_alive()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.heartbeat = time.monotonic()
            frame = self.mailbox.take(timeout=self.idle_wake_s)
            if frame is None:
                if self.mailbox.closed:
                    break
                continue
            self.busy_stamp = frame.stamp
            self.busy = True
            try:
                self._process(frame)
            finally:
                self.busy = False
                self.busy_stamp = None

    def _process(self, frame: DepthFrame) -> None:
        """Run the pipeline on one frame and hand the estimate on; failures are counted."""
        started = time.perf_counter()  # compute cost, real time even under a virtual clock
        try:
            estimate = self.pipeline.process(frame)
        except Exception:
            self.stats.errors += 1
            if self.stats.errors <= 3 or self.stats.errors % 100 == 0:
                log.exception(
                    "perception failed on frame %d (%d failures so far); frame dropped",
                    frame.seq,
                    self.stats.errors,
                )
            return
        latency = time.perf_counter() - started
        self.stats.processed += 1
        self.stats.last_latency_s = latency
        self.stats.total_latency_s += latency
        self.on_result(estimate)
        for observer in self.observers:
            try:
                observer(frame, estimate)
            except Exception:
                log.exception("perception observer %r failed on frame %d", observer, frame.seq)
