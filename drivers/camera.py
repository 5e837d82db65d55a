"""The depth-camera interface.

Contract: ``await start()`` opens the device; ``async for frame in camera`` yields
:class:`~robotapp.common.types.DepthFrame` objects until the source ends (a recording
without loop) or ``stop()`` is called; ``await stop()`` releases the device and
may be called more than once. A frame the driver cannot decode or that fails
:func:`~robotapp.common.types.depth_problem` is dropped, logged and counted in
``stats`` rather than raised: one bad frame never ends the stream.
"""

from __future__ import annotations

import abc
from collections import Counter
from collections.abc import AsyncIterator
from dataclasses import dataclass, field

from robotapp.common.types import DepthFrame


@dataclass
class CameraStats:
    """Counters a camera keeps: frames delivered, and frames dropped by reason."""

    frames: int = 0
    bad_frames: int = 0
    bad_reasons: Counter[str] = field(default_factory=Counter)

    def count_bad(self, reason: str) -> None:
        self.bad_frames += 1
        self.bad_reasons[reason] += 1


class DepthCamera(abc.ABC):
    """A source of depth frames."""

    def __init__(self) -> None:
        self.stats = CameraStats()

    @abc.abstractmethod
    async def start(self) -> None:
        """Open the device or source."""

    @abc.abstractmethod
    async def stop(self) -> None:
        """Release the device; ends any iteration in progress. Idempotent."""

    @abc.abstractmethod
    def frames(self) -> AsyncIterator[DepthFrame]:
        """The frames, in capture order, until the source ends or stop() is called."""

    def __aiter__(self) -> AsyncIterator[DepthFrame]:
        return self.frames()

    async def __aenter__(self) -> DepthCamera:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()
