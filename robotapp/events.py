"""The JSON-lines event log: decisions the app takes, one object per line.

Each line is ``{"t": clock time, "event": kind, ...fields}``, written and flushed
at once so a crash loses nothing already decided. ``EventLog(None)`` records
nothing (the events still reach the normal log through their callers).
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import IO, Any

log = logging.getLogger("robotapp.events")


class EventLog:
    """Appends events to a JSON-lines file."""

    def __init__(self, path: str | Path | None, clock: Any = None) -> None:
        self.path = Path(path) if path else None
        self.clock = clock
        self._file: IO[str] | None = None
        self.count = 0
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = self.path.open("a", buffering=1, encoding="utf-8")

    def emit(self, event: str, **fields: Any) -> None:
        self.count += 1
        if self._file is None:
            return
        stamp = self.clock.now() if self.clock is not None else time.monotonic()
        record = {"t": round(stamp, 6), "event": event, **fields}
        try:
            self._file.write(json.dumps(record, default=str) + "\n")
        except (OSError, ValueError) as exc:
            log.error("event log %s not writable: %s", self.path, exc)

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
