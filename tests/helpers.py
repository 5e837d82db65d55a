"""Helpers shared by the tests."""

from __future__ import annotations

import asyncio


class ManualClock:
    """A clock the test moves by hand: ``t`` is now; ``sleep`` advances it and yields once."""

    def __init__(self, start: float = 100.0) -> None:
        self.t = start

    def now(self) -> float:
        return self.t

    async def sleep(self, seconds: float) -> None:
        self.t += max(0.0, seconds)
        await asyncio.sleep(0)
