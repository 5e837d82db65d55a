"""What the soak benchmark measures of the app's process and of the commands it sends.

- :func:`sample_process`: one reading of ``/proc/PID``: resident memory (``VmRSS`` of
  ``/proc/PID/status``, MiB), ``Threads`` and the number of open file descriptors (the
  entries of ``/proc/PID/fd``).
- :func:`rss_slope_mib_per_h`: the least-squares line through the RSS samples taken after
  the warm-up, rss(t) = a + b t; ``b`` is reported in MiB per hour, with its standard
  error:

      b = sum((t_i - t_mean)(r_i - r_mean)) / sum((t_i - t_mean)^2)   (MiB/s, x 3600)

- :class:`CommandGaps`: the intervals between consecutive omnidrive commands the fake robot
  received, read incrementally (only the commands that arrived since the last call are
  looked at); max, p99 and median, over the whole run and outside the fault windows.
- :func:`parse_status`: the app's ``STATUS=`` line (``App.status_line``): frames, dropped,
  bad frames, perception frames done and the motion state.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

MIB = 1024.0 * 1024.0


@dataclass(frozen=True)
class ProcessSample:
    """One reading of the app's process at ``t`` (seconds since the app started)."""

    t: float
    rss_mib: float
    threads: int
    fds: int

    def to_json(self) -> dict[str, float | int]:
        return {
            "t": round(self.t, 2),
            "rss_mib": round(self.rss_mib, 2),
            "threads": self.threads,
            "fds": self.fds,
        }


def sample_process(pid: int, t: float, proc: Path = Path("/proc")) -> ProcessSample | None:
    """``pid``'s VmRSS, Threads and open descriptors now; None once the process is gone.

    Raises ValueError naming the file when ``/proc/PID/status`` lacks VmRSS or Threads
    (not a Linux procfs)."""
    status_file = proc / str(pid) / "status"
    try:
        text = status_file.read_text()
        fds = len(os.listdir(proc / str(pid) / "fd"))
    except (FileNotFoundError, ProcessLookupError):
        return None
    fields = dict(line.split(":", 1) for line in text.splitlines() if ":" in line)
    try:
        rss_kib = int(fields["VmRSS"].split()[0])
        threads = int(fields["Threads"])
    except (KeyError, ValueError, IndexError):
        if "State" in fields and fields["State"].strip().startswith("Z"):
            return None  # a zombie: exited, not yet reaped
        raise ValueError(f"{status_file}: no VmRSS or Threads line (not a Linux /proc?)") from None
    return ProcessSample(t, rss_kib / 1024.0, threads, fds)


def rss_slope_mib_per_h(
    samples: list[ProcessSample], warmup_s: float
) -> tuple[float, float] | None:
    """The least-squares slope of RSS over time after ``warmup_s`` (module docstring) and
    its standard error, sqrt(sum(residual^2) / (n - 2) / sum((t_i - t_mean)^2)), both in
    MiB per hour (the error assumes independent samples: successive RSS samples are not
    quite, so read it as a lower bound); None with fewer than 3 samples after the warm-up."""
    points = [(s.t, s.rss_mib) for s in samples if s.t >= warmup_s]
    if len(points) < 3:
        return None
    t = np.array([p[0] for p in points])
    r = np.array([p[1] for p in points])
    dt = t - t.mean()
    sxx = float(np.sum(dt * dt))
    if sxx <= 0.0:
        return None
    slope = float(np.sum(dt * (r - r.mean())) / sxx)
    residual = r - (r.mean() + slope * dt)
    error = math.sqrt(float(np.sum(residual * residual)) / (len(points) - 2) / sxx)
    return slope * 3600.0, error * 3600.0


def min_max(samples: list[ProcessSample], field: str, after_s: float = 0.0) -> list[float]:
    """[min, max] of one field of the samples at or after ``after_s`` ([] when none)."""
    values = [getattr(s, field) for s in samples if s.t >= after_s]
    return [round(min(values), 2), round(max(values), 2)] if values else []


class CommandGaps:
    """The gaps between the commands a :class:`FakeRobotino` received, read incrementally.

    :meth:`update` takes the robot's command list and looks only at the entries past the
    ones already seen (the list itself is the fake's: it keeps every command), keeping
    each command's time and whether it was zero (two floats and a bool per command)."""

    def __init__(self) -> None:
        self.seen = 0
        self.times: list[float] = []
        self.zero: list[bool] = []

    def update(self, commands: list[Any]) -> int:
        """Take the commands past the ones seen; returns how many were new."""
        new = commands[self.seen :]
        for command in new:
            self.times.append(float(command.t))
            self.zero.append(bool(command.is_zero()))
        self.seen = len(commands)
        return len(new)

    def between(self, start: float, end: float) -> tuple[int, int]:
        """(commands, non-zero commands) received in [start, end)."""
        t = np.asarray(self.times)
        inside = (t >= start) & (t < end)
        nonzero = inside & ~np.asarray(self.zero, dtype=bool)
        return int(inside.sum()), int(nonzero.sum())

    def motion_starts(self, start: float, end: float, min_pause_s: float) -> int:
        """How many motions began in [start, end): a non-zero command after zero commands
        that lasted at least ``min_pause_s`` (a motion under way at ``start``, e.g. a ramp
        down to a stop, is not one; nor is one resumed after a shorter stop)."""
        starts = 0
        zero_since: float | None = None
        for t, zero in zip(self.times, self.zero, strict=True):
            if zero:
                zero_since = t if zero_since is None else zero_since
                continue
            if start <= t < end and zero_since is not None and t - zero_since >= min_pause_s:
                starts += 1
            zero_since = None
        return starts

    def first_motion_after(self, t0: float) -> float | None:
        """The time of the first non-zero command at or after ``t0`` (None: none yet)."""
        for t, zero in zip(self.times, self.zero, strict=True):
            if t >= t0 and not zero:
                return t
        return None

    def statistics(
        self, excluded: list[tuple[float, float]] = (), t0: float = 0.0, largest: int = 5
    ) -> dict[str, Any]:
        """max, p99 and median (ms) of the intervals between consecutive commands, their
        count, and the ``largest`` ones as [end time - ``t0`` (s), gap (ms)]; ``excluded``:
        windows (start, end) whose intervals (one overlapping them) are left out."""
        empty = {"intervals": 0, "max_ms": None, "p99_ms": None, "median_ms": None, "largest": []}
        t = np.asarray(self.times)
        if len(t) < 2:
            return empty
        starts, ends = t[:-1], t[1:]
        keep = np.ones(len(starts), dtype=bool)
        for a, b in excluded:
            keep &= (ends <= a) | (starts >= b)
        gaps, at = (ends - starts)[keep] * 1e3, ends[keep]
        if len(gaps) == 0:
            return empty
        top = np.argsort(gaps)[::-1][:largest]
        return {
            "intervals": len(gaps),
            "max_ms": round(float(gaps.max()), 1),
            "p99_ms": round(float(np.percentile(gaps, 99)), 1),
            "median_ms": round(float(np.median(gaps)), 1),
            "largest": [[round(float(at[i] - t0), 2), round(float(gaps[i]), 1)] for i in top],
        }


_STATUS = re.compile(
    r"(?P<frames>\d+) frames, (?P<dropped>\d+) dropped, (?P<bad>\d+) bad \| "
    r"perception (?P<processed>\d+) done, (?P<ms>[\d.]+) ms, (?P<errors>\d+) errors"
    r".*\| motion (?P<motion>[a-z_]+)"
)


def parse_status(text: str) -> dict[str, Any] | None:
    """The counters of an app ``STATUS=`` line (module docstring); None if it has none."""
    match = _STATUS.search(text)
    if match is None:
        return None
    out: dict[str, Any] = {
        k: int(v) for k, v in match.groupdict().items() if k not in ("ms", "motion")
    }
    out["perception_ms"] = float(match["ms"])
    out["motion"] = match["motion"]
    return out


def finite_or_none(value: float | None, digits: int = 2) -> float | None:
    """``value`` rounded, or None when it is None or not finite (for the JSON report)."""
    if value is None or not math.isfinite(value):
        return None
    return round(value, digits)
