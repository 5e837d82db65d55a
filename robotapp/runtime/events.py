"""The JSON-lines event log: decisions the app takes, one object per line.

Each line is ``{"t": seconds since the log was opened, "event": kind, ...fields}``
on the app's clock (virtual time in ``robotapp simulate``), written and flushed at
once so a crash loses nothing already decided. The app's first event of a run,
``started``, carries the wall-clock time (``wall``, ISO 8601 UTC, :func:`wall_clock`)
so that ``t`` can be placed in the day. ``EventLog(None)`` records nothing (the events still reach
the normal log through their callers).
"""

from __future__ import annotations

import datetime
import json
import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

log = logging.getLogger("robotapp.runtime.events")


class EventLog:
    """Appends events to a JSON-lines file."""

    def __init__(
        self, path: str | Path | None, clock: Any = None, echo: IO[str] | None = None
    ) -> None:
        self.path = Path(path) if path else None
        self.clock = clock
        self.echo = echo
        self._file: IO[str] | None = None
        self.count = 0
        #: called with each event's record (``t``, ``event``, fields) as it is emitted
        self.listeners: list[Callable[[dict[str, Any]], None]] = []
        self.start = self._now()
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = self.path.open("a", buffering=1, encoding="utf-8")

    def _now(self) -> float:
        return self.clock.now() if self.clock is not None else time.monotonic()

    def emit(self, event: str, **fields: Any) -> None:
        self.count += 1
        t = self._now() - self.start
        if self.echo is not None:
            self.echo.write(readable(t, event, fields) + "\n")
            self.echo.flush()
        record = {"t": round(t, 6), "event": event, **fields}
        for listener in self.listeners:
            try:
                listener(record)
            except Exception:  # a listener (the operator view) never breaks the log
                log.exception("event listener %r failed on %s", listener, event)
        if self._file is None:
            return
        try:
            self._file.write(json.dumps(record, default=str) + "\n")
        except (OSError, ValueError) as exc:
            log.error("event log %s not writable: %s", self.path, exc)

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


def wall_clock() -> str:
    """Now in UTC, ISO 8601 with milliseconds (for the ``started`` event)."""
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="milliseconds")


def readable(t: float, event: str, fields: dict[str, Any]) -> str:
    """One event as a line for people: ``  12.4 s  decision  track 3 walker 0.97 -> ...``."""
    f = fields
    if event == "state":
        text = f"{f.get('from')} -> {f.get('to')}"
    elif event == "say":
        text = f'"{f.get("text")}"'
    elif event == "candidate":
        text = f"track {f.get('track_id')}: {f.get('class')} ({f.get('probability', 0):.2f})"
    elif event == "decision":
        text = (
            f"track {f.get('track_id')}: {f.get('class')} ({f.get('probability', 0):.2f}) "
            f"after {f.get('waited_s', 0):.1f} s -> {f.get('goal')} at {f.get('speed_mps')} m/s"
        )
    else:
        text = " ".join(f"{k}={v}" for k, v in f.items())
    return f"{t:8.1f} s  {event:<10} {text}".rstrip()
