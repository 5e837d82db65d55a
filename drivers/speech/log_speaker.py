"""The log speaker: logs every utterance and optionally records it as JSON lines.

Used for dry runs, the simulator and tests: nothing is synthesised. Each
``say(text)`` logs ``say: <text>`` at INFO on the ``robotapp.drivers.speech`` logger,
appends ``(clock.now(), text)`` to :attr:`LogSpeaker.utterances` and, when
``config.record`` is set, appends ``{"t": stamp, "text": text}`` as one JSON line
to that file, flushed at once so a crash loses nothing. Writing one short line
is the only I/O done on the event loop's thread.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import TextIO

from robotapp.drivers.clock import Clock
from robotapp.drivers.errors import DriverError
from robotapp.drivers.speaker import Speaker
from robotapp.drivers.speech.config import LogSpeakerConfig

log = logging.getLogger("robotapp.drivers.speech")


class LogSpeaker(Speaker):
    """A speaker that only logs and records what it is asked to say."""

    def __init__(self, config: LogSpeakerConfig, clock: Clock) -> None:
        self.config = config
        self.clock = clock
        self.utterances: list[tuple[float, str]] = []
        self._file: TextIO | None = None
        self._closed = False

    async def say(self, text: str) -> None:
        """Log, keep and (when ``config.record`` is set) record one utterance."""
        stamp = self.clock.now()
        log.info("say: %s", text)
        self.utterances.append((stamp, text))
        if self.config.record and not self._closed:
            self._write({"t": stamp, "text": text})

    def _write(self, entry: dict[str, object]) -> None:
        try:
            if self._file is None:
                path = Path(self.config.record)
                path.parent.mkdir(parents=True, exist_ok=True)
                self._file = path.open("a", encoding="utf-8")
            self._file.write(json.dumps(entry, ensure_ascii=False) + "\n")
            self._file.flush()
        except OSError as exc:
            raise DriverError(f"cannot record utterance to {self.config.record}: {exc}") from exc

    async def close(self) -> None:
        """Close the record file. Idempotent."""
        self._closed = True
        if self._file is not None:
            self._file.close()
            self._file = None
