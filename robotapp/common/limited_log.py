"""One rate-limited logger for a problem that can recur every frame or every tick.

The n-th report (n = 1, 2, ...) is logged when n <= ``first`` or n is a multiple of
``every``: the first few show what happened, then one line in ``every`` says that it goes
on, so a camera delivering broken frames at 30 Hz never floods the journal.
"""

from __future__ import annotations

import logging
from typing import Any


class LimitedLogger:
    """Counts the reports of one recurring problem and logs the ones the rule lets through
    (module docstring); ``count`` is the number of reports so far."""

    def __init__(self, logger: logging.Logger, first: int = 5, every: int = 100) -> None:
        self.logger = logger
        self.first = first
        self.every = every
        self.count = 0

    def reset(self) -> None:
        """Start counting again (the problem went away; its next report is a first one)."""
        self.count = 0

    def log(self, level: int, msg: str, *args: Any, **kwargs: Any) -> bool:
        """Count one report; log it if the rule lets it through. Returns whether it did."""
        self.count += 1
        if self.count <= self.first or self.count % self.every == 0:
            kwargs.setdefault("stacklevel", 3)  # the caller's line, not this module's
            self.logger.log(level, msg, *args, **kwargs)
            return True
        return False

    def warning(self, msg: str, *args: Any, **kwargs: Any) -> bool:
        return self.log(logging.WARNING, msg, *args, **kwargs)

    def error(self, msg: str, *args: Any, **kwargs: Any) -> bool:
        return self.log(logging.ERROR, msg, *args, **kwargs)

    def exception(self, msg: str, *args: Any, **kwargs: Any) -> bool:
        kwargs.setdefault("exc_info", True)
        return self.log(logging.ERROR, msg, *args, **kwargs)
