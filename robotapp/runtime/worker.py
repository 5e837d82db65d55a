"""Crossing into the perception thread and back: one frame in, one estimate out.

- :class:`LatestMailbox` between the camera task and the thread. It holds at most one
  item: ``put`` replaces an item not yet taken (counted in ``dropped``) and never blocks;
  ``take`` blocks the thread until an item arrives, the timeout passes, or the mailbox is
  closed. So when perception falls behind, old frames are dropped, never queued.
- :class:`PerceptionWorker`, the dedicated thread: it takes the newest frame, runs
  ``pipeline.process(frame)`` and hands the estimate to ``on_result`` (in this thread),
  then the frame and the estimate to each of ``observers`` (the operator view). It beats
  a heartbeat at least every ``idle_wake_s`` so the app can tell a live but idle worker
  from a stuck one; a pipeline exception is logged (rate-limited) and counted, the frame
  dropped, and the worker goes on.
- :class:`EstimateDelivery`, its ``on_result``: the estimate to the event loop. Real
  time: at once (``call_soon_threadsafe``). Under the virtual clock with ``[service]
  virtual_latency_s`` = L > 0, perceiving takes virtual time: the estimate of a frame
  stamped t reaches the behaviour at exactly t + L, the clock does not pass the time the
  frame being perceived is due (:meth:`EstimateDelivery.due`), and the next frame renders
  while this one is perceived; runs still repeat exactly.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Generic, TypeVar

from robotapp.common.limited_log import LimitedLogger
from robotapp.common.types import DepthFrame
from robotapp.drivers.clock import Clock, VirtualClock
from robotapp.perception.types import PeopleEstimate, PerceptionPipeline

log = logging.getLogger("robotapp.perception")

T = TypeVar("T")


class LatestMailbox(Generic[T]):
    """A one-slot, drop-oldest, thread-safe mailbox."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._item: T | None = None
        self._full = False
        self._closed = False
        self.put_count = 0
        self.dropped = 0

    def put(self, item: T) -> None:
        """Leave ``item`` for the consumer, replacing (and counting) any item not yet taken."""
        with self._cond:
            if self._full:
                self.dropped += 1
            self._item = item
            self._full = True
            self.put_count += 1
            self._cond.notify()

    def take(self, timeout: float | None = None) -> T | None:
        """The latest item, waiting up to ``timeout`` s; None on timeout or once closed."""
        with self._cond:
            if not self._full and not self._closed:
                self._cond.wait(timeout)
            if not self._full:
                return None
            item = self._item
            self._item = None
            self._full = False
            return item

    def close(self) -> None:
        """Wake the consumer; later ``take`` calls return what is left, then None."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    @property
    def full(self) -> bool:
        """An item is waiting to be taken."""
        return self._full

    @property
    def closed(self) -> bool:
        return self._closed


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
        self._failures = LimitedLogger(log, first=3)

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
            self._failures.exception(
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


class EstimateDelivery:
    """``hand_over`` (called in the worker thread) -> ``on_estimate`` on the loop."""

    def __init__(
        self,
        clock: Clock,
        latency_s: float,
        on_estimate: Callable[[PeopleEstimate], None],
    ) -> None:
        self.clock = clock
        #: virtual clock only: the latency L; 0 hands an estimate on at once
        self.latency_s = latency_s if isinstance(clock, VirtualClock) else 0.0
        self.on_estimate = on_estimate
        self.loop: asyncio.AbstractEventLoop | None = None
        self.closed = False
        self._pending: set[asyncio.Task[None]] = set()  # estimates not yet due

    def attach(self, loop: asyncio.AbstractEventLoop, worker: PerceptionWorker) -> None:
        """Deliver on ``loop``; a virtual clock waits for ``worker`` (module docstring)."""
        self.loop = loop
        clock = self.clock
        if not isinstance(clock, VirtualClock):
            return
        if self.latency_s > 0:  # perception takes virtual time: due L after a frame
            clock.add_busy_check(lambda: worker.mailbox.full)
            clock.add_horizon(lambda: self.due(worker))
        else:  # time moves once perception is done too
            clock.add_busy_check(lambda: worker.mailbox.full or worker.busy)

    def due(self, worker: PerceptionWorker) -> float | None:
        """The virtual time the frame being perceived is due at (its stamp + L), or None."""
        stamp = worker.busy_stamp
        return stamp + self.latency_s if worker.busy and stamp is not None else None

    def hand_over(self, estimate: PeopleEstimate) -> None:
        """Called in the worker thread: pass ``estimate`` to the event loop."""
        loop = self.loop
        if loop is None or self.closed:
            return
        deliver = self._deliver_later if self.latency_s > 0 else self.on_estimate
        with contextlib.suppress(RuntimeError):  # the loop closed during shutdown
            loop.call_soon_threadsafe(deliver, estimate)

    def _deliver_later(self, estimate: PeopleEstimate) -> None:
        async def deliver() -> None:
            await self.clock.sleep(estimate.stamp + self.latency_s - self.clock.now())
            if not self.closed:
                self.on_estimate(estimate)

        task = asyncio.ensure_future(deliver())
        self._pending.add(task)
        task.add_done_callback(self._pending.discard)

    def close(self) -> list[asyncio.Task[None]]:
        """Stop delivering; the estimates not yet due are cancelled (returned to await)."""
        self.closed = True
        pending = list(self._pending)
        for task in pending:
            task.cancel()
        return pending
