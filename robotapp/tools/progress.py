"""A one-line progress bar on stderr (a terminal gets it redrawn in place; a log gets
a line every 10 %)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """``update(done, total)`` redraws ``label [#####.....] done/total unit rate ETA``."""

    def __init__(
        self, label: str, unit: str = "frames", stream: TextIO | None = None, base: int = 0
    ) -> None:
        """``base``: units already done when timing starts (a resumed run), left out of
        the rate."""
        self.label = label
        self.base = base
        self.unit = unit
        self.stream = stream or sys.stderr
        self.started = time.perf_counter()
        self.tty = self.stream.isatty()
        self._last_decile = -1
        self._last_draw = 0.0

    def update(self, done: int, total: int, extra: str = "") -> None:
        """Redraw with ``done`` of ``total``; ``extra`` (e.g. "loss 0.41") follows the ETA."""
        now = time.perf_counter()
        elapsed = now - self.started
        rate = (done - self.base) / elapsed if elapsed > 0 else 0.0
        eta = (total - done) / rate if rate > 0 else 0.0
        fraction = done / total if total else 1.0
        filled = int(30 * fraction)
        line = (
            f"{self.label} [{'#' * filled}{'.' * (30 - filled)}] {done}/{total} {self.unit} "
            f"{rate:.1f}/s ETA {eta:.0f} s" + (f" {extra}" if extra else "")
        )
        if self.tty:
            if now - self._last_draw > 0.1 or done == total:
                self.stream.write("\r" + line + ("\n" if done == total else ""))
                self.stream.flush()
                self._last_draw = now
        elif int(fraction * 10) != self._last_decile:
            self._last_decile = int(fraction * 10)
            self.stream.write(line + "\n")
            self.stream.flush()
