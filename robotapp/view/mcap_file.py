"""``[view] mcap``: the live view's channels kept in an MCAP file (foxglove-sdk's writer).

:class:`McapFile` attaches foxglove-sdk's MCAP writer to a ``foxglove.Context``: every
message logged on a channel of that context goes into the file, with its channel and
schema records (protobuf, the ``foxglove.*`` schemas). As the video does, it writes
under a temporary name in the same folder (``.NAME.PID.partial.mcap``) and renames it
to its name only when the writer has finished the file (summary, footer) in
:meth:`McapFile.close`: a file under its name is always complete. A process killed
without a shutdown (SIGKILL, power) leaves the partial file, whose chunks written so far
``mcap recover`` can save.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Any

from robotapp.view.errors import McapError


class McapFile:
    """The MCAP sink of ``context`` for ``path`` (module docstring)."""

    def __init__(
        self, path: str | Path, context: Any, metadata: dict[str, str] | None = None
    ) -> None:
        import foxglove
        from foxglove.mcap import MCAPWriteOptions

        self.path = Path(path)
        self.temp_path = self.path.with_name(
            f".{self.path.stem}.{os.getpid()}.partial{self.path.suffix or '.mcap'}"
        )
        try:  # compress in the view's own thread: the file never takes a core from perception
            options = MCAPWriteOptions(compression_threads=0)
        except TypeError:  # an SDK without the parameter
            options = MCAPWriteOptions()
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._writer: Any = foxglove.open_mcap(
                self.temp_path, allow_overwrite=True, context=context, writer_options=options
            )
            if metadata:
                self._writer.write_metadata("robotapp", dict(metadata))
        except Exception as exc:  # OSError, the SDK's FoxgloveError
            raise McapError(
                f"{self.path}: cannot write the MCAP file ([view] mcap): {exc}"
            ) from None

    def close(self) -> Path:
        """Finish the file (summary and footer) and give it its name; returns the path."""
        writer, self._writer = self._writer, None
        if writer is None:
            return self.path
        try:
            writer.close()
            os.replace(self.temp_path, self.path)
        except Exception as exc:
            raise McapError(f"{self.path}: the MCAP file was not finished: {exc}") from None
        return self.path

    def abort(self) -> None:
        """Close the writer and remove the temporary file (nothing under the name)."""
        writer, self._writer = self._writer, None
        if writer is not None:
            with contextlib.suppress(Exception):
                writer.close()
        with contextlib.suppress(OSError):
            self.temp_path.unlink()
