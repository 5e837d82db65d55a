"""Log lines that reach systemd's journal at their own priority.

Under systemd a service's stdout and stderr are a stream socket to journald, and every
line written to it is one journal entry at the stream's priority, info, whatever it says;
``journalctl -p warning`` would then filter nothing. journald reads a line that starts
with ``<N>`` as one of priority N and drops the prefix (sd-daemon(3); the unit's
``SyslogLevelPrefix=`` is yes by default). This module writes those prefixes, and only
when the stream really is the journal: systemd then sets ``JOURNAL_STREAM`` to
``DEV:INODE`` of that stream (systemd.exec(5)), compared here with ``os.fstat`` of
stdout and stderr, so a terminal, a pipe, a file or a wrapper's redirection gets plain
lines.

- :func:`journal_stream`: ``sys.stdout`` or ``sys.stderr`` when ``JOURNAL_STREAM`` names
  it (stdout first), else None.
- :func:`prefix`: ``<N>`` for a line written to a stream without logging, when that
  stream is the journal; else "".
- :func:`priority`: the syslog priority of a logging level: CRITICAL and above 2
  (crit), ERROR 3 (err), WARNING 4 (warning), INFO (and levels between INFO and
  WARNING) 6 (info), DEBUG and below 7 (debug).
- :class:`JournalFormatter`: formats a record as :class:`logging.Formatter` does, then
  starts *every* line of it with the record's prefix: a traceback, a stack or a message
  with newlines stays at the record's priority line by line (journald makes each line an
  entry of its own); trailing newlines are dropped (no empty entries).
- :func:`log_to_journal`: the root logger's one handler writes to the journal stream
  with that formatter; Python warnings are logged (priority 4) and an uncaught exception,
  in the main thread or another, is logged at CRITICAL with its traceback (priority 2 on
  each line) instead of going to stderr unprefixed, at info.
"""

from __future__ import annotations

import logging
import os
import sys
import threading
from types import TracebackType
from typing import TextIO

#: (lowest level, syslog priority), highest level first.
_PRIORITIES: tuple[tuple[int, int], ...] = (
    (logging.CRITICAL, 2),
    (logging.ERROR, 3),
    (logging.WARNING, 4),
    (logging.INFO, 6),
)
DEBUG_PRIORITY = 7

#: The format of a journal line after its prefix (journald adds the time).
JOURNAL_FORMAT = "%(levelname)s %(name)s: %(message)s"


def priority(levelno: int) -> int:
    """The syslog priority (sd-daemon(3)) of the logging level ``levelno``."""
    for lowest, value in _PRIORITIES:
        if levelno >= lowest:
            return value
    return DEBUG_PRIORITY


def _names(stream: TextIO, journal: tuple[int, int]) -> bool:
    try:
        st = os.fstat(stream.fileno())
    except (AttributeError, OSError, ValueError):  # no file descriptor (a capture), closed
        return False
    return (st.st_dev, st.st_ino) == journal


def journal_stream(environ: dict[str, str] | None = None) -> TextIO | None:
    """``sys.stdout`` when ``JOURNAL_STREAM`` (of ``environ``, default ``os.environ``)
    names its file (``DEV:INODE``, decimal), else ``sys.stderr`` when it names that, else
    None: not set, not of that form, or neither stream is the journal."""
    value = (os.environ if environ is None else environ).get("JOURNAL_STREAM", "")
    dev, colon, ino = value.partition(":")
    if not (colon and dev.isdigit() and ino.isdigit()):
        return None
    journal = (int(dev), int(ino))
    for stream in (sys.stdout, sys.stderr):
        if stream is not None and _names(stream, journal):
            return stream
    return None


def prefix(stream: TextIO, levelno: int) -> str:
    """``<N>``, N the :func:`priority` of ``levelno``, when ``stream`` is the journal
    (``JOURNAL_STREAM`` names its file; under systemd stdout and stderr usually both are),
    else "": for a line written to it without logging
    (``print(prefix(sys.stderr, logging.ERROR) + message, file=sys.stderr)``)."""
    value = os.environ.get("JOURNAL_STREAM", "")
    dev, colon, ino = value.partition(":")
    if not (colon and dev.isdigit() and ino.isdigit()):
        return ""
    return f"<{priority(levelno)}>" if _names(stream, (int(dev), int(ino))) else ""


class JournalFormatter(logging.Formatter):
    """A :class:`logging.Formatter` whose every output line starts with ``<N>``, N the
    record's :func:`priority`."""

    def format(self, record: logging.LogRecord) -> str:
        prefix = f"<{priority(record.levelno)}>"
        text = super().format(record).rstrip("\n")  # a warning's own newline: no empty entry
        return "\n".join(prefix + line for line in text.split("\n"))


def _log_uncaught(
    kind: type[BaseException], value: BaseException, tb: TracebackType | None
) -> None:
    logging.getLogger("robotapp").critical(
        "uncaught %s: %s", kind.__name__, value, exc_info=(kind, value, tb)
    )


def _log_uncaught_in_thread(args: threading.ExceptHookArgs) -> None:
    if args.exc_type is SystemExit:  # what threading's own hook ignores too
        return
    name = args.thread.name if args.thread is not None else "?"
    value = args.exc_value if args.exc_value is not None else args.exc_type()
    logging.getLogger("robotapp").critical(
        "uncaught %s in thread %s: %s",
        args.exc_type.__name__,
        name,
        value,
        exc_info=(args.exc_type, value, args.exc_traceback),
    )


def log_to_journal(stream: TextIO, level: str | int) -> None:
    """Send all logging at ``level`` and above to ``stream`` (the journal, from
    :func:`journal_stream`) as ``<N>LEVEL logger: message`` lines, every line of a
    record prefixed; log Python warnings and uncaught exceptions (``sys.excepthook``,
    ``threading.excepthook``) there too. Replaces any earlier logging setup."""
    handler = logging.StreamHandler(stream)
    handler.setFormatter(JournalFormatter(JOURNAL_FORMAT))
    if isinstance(level, str):
        level = level.upper()
    logging.basicConfig(handlers=[handler], level=level, force=True)
    logging.captureWarnings(True)
    sys.excepthook = _log_uncaught
    threading.excepthook = _log_uncaught_in_thread
