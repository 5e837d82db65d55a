"""The clock: the only source of time for drivers, perception stamps and the app.

On the robot it is the monotonic clock; the simulator (a later issue) supplies a
virtual clock with the same interface so closed-loop runs are faster than real
time and repeatable.
"""

from __future__ import annotations

import asyncio
import time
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
