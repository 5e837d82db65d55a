"""VelocityTrace: the base's ``trace`` option, one JSON line per velocity command.

Every base (``robotino_rest``, ``robotino_serial``, ``kinematic``, ``sim``) writes its
``[base] trace`` file through this class, in one format: a JSON-lines file, opened for
append (its folder created), line-buffered, so each command is on disk as one whole
line when the write returns. Each line is one object with exactly these keys::

    {"t": 12.345678, "vx": 0.2, "vy": 0.0, "omega": 0.1, "source": "command", "ok": true}

- ``t``: the base's clock (``robotapp.drivers.clock``) when the command was given or posted,
  in seconds, rounded to the microsecond;
- ``vx``, ``vy``, ``omega``: the command, m/s, m/s, rad/s in the body frame (floats; a
  non-finite command, which a driver refuses, is written as Python's json writes it:
  ``NaN`` / ``Infinity``);
- ``source``: why it was sent: ``"command"`` (the app's ``set_velocity`` or ``stop``),
  ``"close"`` (the zero sent by ``close()``), and, from ``robotino_rest`` only, which
  traces each POST to the robot, ``"resend"`` (the last command again after
  ``command_period_s``), ``"hold"`` (the zero the driver sends ``hold_s`` after the app's
  last command) and ``"connect"`` (the zero posted at each (re)connection);
- ``ok``: whether the base took it: for ``robotino_rest`` the robot answered the POST
  with 2xx; for ``robotino_serial`` the driver kept it (false: refused, the link being
  down or the command not finite); the simulated bases always take it.

A write that fails (a full disk, a lost mount) is logged once and stops the tracing;
it never raises, so the base goes on driving. Not thread-safe: one thread writes.
"""

from __future__ import annotations

import contextlib
import json
import logging
from pathlib import Path
from typing import IO

from robotapp.common.types import Velocity
from robotapp.drivers.errors import DriverError

log = logging.getLogger("robotapp.drivers.velocity_trace")

#: The ``source`` values a line may carry (module docstring).
SOURCES = ("command", "close", "resend", "hold", "connect")


class VelocityTrace:
    """An open trace file; see the module docstring for the line format."""

    def __init__(self, path: str | Path) -> None:
        """Open ``path`` for append (creating its folder); DriverError naming the path
        when that fails. Blocking file I/O: a driver's own thread, or the event loop
        where the driver already writes there."""
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file: IO[str] | None = self.path.open("a", buffering=1, encoding="utf-8")
        except OSError as exc:
            raise DriverError(f"cannot open base.trace {self.path}: {exc}") from exc
        self.lines = 0  # lines written

    @property
    def active(self) -> bool:
        """True until :meth:`close` or a failed write."""
        return self._file is not None

    def write(self, t: float, velocity: Velocity, source: str = "command", ok: bool = True) -> None:
        """Append one line (module docstring). Never raises: after a failed write (logged
        once) and after :meth:`close` it does nothing."""
        if self._file is None:
            return
        line = {"t": round(t, 6), "vx": velocity.vx, "vy": velocity.vy, "omega": velocity.omega}
        line |= {"source": source, "ok": ok}
        try:
            self._file.write(json.dumps(line) + "\n")
        except (OSError, ValueError) as exc:  # ValueError: the file was closed under us
            log.error("base.trace %s: write failed (%s): tracing stopped", self.path, exc)
            self.close()
            return
        self.lines += 1

    def close(self) -> None:
        """Close the file. Idempotent; never raises."""
        file, self._file = self._file, None
        if file is not None:
            with contextlib.suppress(OSError, ValueError):
                file.close()
