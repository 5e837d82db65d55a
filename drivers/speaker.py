"""The speaker interface.

Contract: ``await say(text)`` returns once the utterance has been spoken (or
written, or logged) or has failed; it never blocks the event loop, and a failing
or hanging engine raises :class:`~robotapp.drivers.errors.DriverError` or
``TimeoutError`` after its configured timeout instead of stalling the caller.
``await close()`` releases the engine.
"""

from __future__ import annotations

import abc


class Speaker(abc.ABC):
    """Speaks prompts to visitors."""

    @abc.abstractmethod
    async def say(self, text: str) -> None:
        """Speak one utterance."""

    async def close(self) -> None:  # noqa: B027 - optional hook
        """Release the engine. Idempotent."""
