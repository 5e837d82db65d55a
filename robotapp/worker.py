"""The perception worker: one dedicated thread running the pipeline on the latest frame.

The thread takes the newest frame from a :class:`~robotapp.mailbox.LatestMailbox`,
runs ``pipeline.process(frame)`` and hands the estimate to ``on_result`` (called
in the worker thread: the app forwards it to the event loop thread-safely). It
beats a heartbeat at least every ``idle_wake_s`` so the app can tell a live but
idle worker from a stuck one; a pipeline exception is logged and counted, the
frame dropped, and the worker goes on.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass

from drivers.clock import Clock
from drivers.types import DepthFrame
from robotapp.mailbox import LatestMailbox
from robotapp.perception.types import PeopleEstimate, PerceptionPipeline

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
        clock: Clock,
        idle_wake_s: float = 0.2,
    ) -> None:
        self.pipeline = pipeline
        self.mailbox = mailbox
        self.on_result = on_result
        self.clock = clock
        self.idle_wake_s = idle_wake_s
        self.stats = WorkerStats()
        self.heartbeat = clock.now()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="perception", daemon=True)

    def start(self) -> None:
        self.heartbeat = self.clock.now()
        self._thread.start()

    def alive(self, now: float, stall_s: float) -> bool:
        """True while the thread runs and its heartbeat is younger than ``stall_s``."""
        return self._thread.is_alive() and now - self.heartbeat < stall_s

    def stop(self, timeout: float = 0.5) -> bool:
        """Ask the thread to end and wait up to ``timeout`` s; True if it ended."""
        self._stop.set()
        self.mailbox.close()
        if self._thread.is_alive():
            self._thread.join(timeout)
        return not self._thread.is_alive()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.heartbeat = self.clock.now()
            frame = self.mailbox.take(timeout=self.idle_wake_s)
            if frame is None:
                if self.mailbox.closed:
                    break
                continue
            started = self.clock.now()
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
                continue
            latency = self.clock.now() - started
            self.stats.processed += 1
            self.stats.last_latency_s = latency
            self.stats.total_latency_s += latency
            self.on_result(estimate)
