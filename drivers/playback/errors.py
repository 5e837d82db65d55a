"""Errors of recordings and depth PNGs: RecordingError and its short reasons."""

from __future__ import annotations

from pathlib import Path

# Short, stable reasons (RecordingError.reason), fit to count bad frames by.
MALFORMED = "malformed recording"
MISSING_FILE = "missing depth file"
UNREADABLE_PNG = "unreadable PNG"
WRONG_FORMAT = "not a 16-bit single-channel PNG"
WRONG_SIZE = "wrong image size"


class RecordingError(ValueError):
    """A recording cannot be read or written.

    ``str(error)`` names the file (and, for JSON files, the line) and the problem;
    ``path`` and ``line`` hold them, and ``reason`` is one of the short constants
    of this module (``UNREADABLE_PNG``, ``WRONG_SIZE``, ...) for counting.
    """

    def __init__(
        self,
        message: str,
        *,
        path: Path | str | None = None,
        line: int | None = None,
        reason: str = MALFORMED,
    ) -> None:
        where = ""
        if path is not None:
            where = f"{path}:{line}: " if line is not None else f"{path}: "
        super().__init__(where + message)
        self.path = Path(path) if path is not None else None
        self.line = line
        self.reason = reason
        self.detail = message
