"""The clock: the only source of time for drivers, perception stamps and the app.

On the robot it is the monotonic clock; closed-loop simulation uses the
:class:`VirtualClock`, with the same interface, so its runs are faster than real
time and repeatable.
"""

from __future__ import annotations

import asyncio
import contextlib
import heapq
import time
from collections.abc import Callable
from typing import Protocol


class Clock(Protocol):
    """now() in seconds (monotonic, arbitrary origin); sleep(dt) waits dt seconds of this clock."""

    def now(self) -> float: ...

    async def sleep(self, seconds: float) -> None: ...


class MonotonicClock:
    """The real monotonic clock (time.monotonic), slept on with asyncio.sleep."""

    def now(self) -> float:
        return time.monotonic()

    async def sleep(self, seconds: float) -> None:
        await asyncio.sleep(max(0.0, seconds))


async def sleep_unless(clock: Clock, seconds: float, stop: asyncio.Event) -> bool:
    """Sleep ``seconds`` on ``clock`` unless ``stop`` is set first; True if the sleep ran out."""
    sleeper = asyncio.ensure_future(clock.sleep(seconds))
    stopper = asyncio.ensure_future(stop.wait())
    try:
        await asyncio.wait((sleeper, stopper), return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in (sleeper, stopper):
            if not task.done():
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await task
    return not stop.is_set()


class VirtualClock:
    """Virtual time for closed-loop simulation: faster than real time, same every run.

    ``now()`` is virtual seconds. ``sleep(dt)`` parks the caller until virtual time
    reaches now + dt. The advancer task (:meth:`run`, started by the app) moves time
    forward only when the program has nothing left to do at the current instant:
    it lets every runnable task run (``settle_yields`` passes of the event loop),
    waits in real time while any registered busy check is true (a frame being
    rendered or perceived in a worker thread), and then jumps to the earliest
    pending wake-up and releases every sleeper due at that instant, in the order
    they went to sleep. So a closed-loop run takes as long as its computation, not
    as long as its virtual duration, and gives the same decisions every run.
    """

    def __init__(self, start: float = 0.0, settle_yields: int = 20) -> None:
        self._t = float(start)
        self._sleepers: list[tuple[float, int, asyncio.Future[None]]] = []
        self._order = 0
        self._busy: list[Callable[[], bool]] = []
        self._horizons: list[Callable[[], float | None]] = []
        self.settle_yields = settle_yields

    def now(self) -> float:
        return self._t

    async def sleep(self, seconds: float) -> None:
        future: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        self._order += 1
        heapq.heappush(self._sleepers, (self._t + max(0.0, seconds), self._order, future))
        await future

    def add_busy_check(self, check: Callable[[], bool]) -> None:
        """Hold virtual time while ``check()`` is true (work running outside the loop)."""
        self._busy.append(check)

    def add_horizon(self, horizon: Callable[[], float | None]) -> None:
        """Virtual time may not reach ``horizon()`` (when not None) until it moves on:
        work outside the loop whose result is due at that virtual time (a frame being
        perceived, delivered ``latency`` after its stamp) holds the clock only there,
        so other work (the next frame's render) runs meanwhile."""
        self._horizons.append(horizon)

    def _limit(self) -> float:
        limits = [h for h in (f() for f in self._horizons) if h is not None]
        return min(limits) if limits else float("inf")

    async def _settle(self) -> None:
        while True:
            for _ in range(self.settle_yields):
                await asyncio.sleep(0)
            if not any(check() for check in self._busy):
                return
            while any(check() for check in self._busy):
                await asyncio.sleep(0.0002)  # real time: the worker thread is computing

    async def run(self) -> None:
        """Advance virtual time forever (cancel to stop)."""
        while True:
            await self._settle()
            while self._sleepers and self._sleepers[0][2].done():  # cancelled sleepers
                heapq.heappop(self._sleepers)
            if not self._sleepers:
                await asyncio.sleep(0.001)  # nothing scheduled on the clock: real wait
                continue
            due = self._sleepers[0][0]
            if due >= self._limit():  # a result is due first: wait for it in real time
                await asyncio.sleep(0.0002)
                continue
            self._t = max(self._t, due)
            while self._sleepers and self._sleepers[0][0] <= self._t:
                _, _, future = heapq.heappop(self._sleepers)
                if not future.done():
                    future.set_result(None)
