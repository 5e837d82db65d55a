"""What the importers share: their errors, the intrinsics and mount asked for on the
command line, the report (the summary printed at the end) and the sink that writes the
recording (docs/recording-format.md) through
:class:`~robotapp.drivers.playback.recording.RecordingWriter`.

:class:`ImportFailure` is bad input (the command exits 2 with its message): a missing
source, topic or folder, no intrinsics, no mount. :class:`FrameSkipped` is one frame that
cannot be decoded: the importer names it, skips it and counts it by its short ``reason``.
"""

from __future__ import annotations

import math
import sys
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robotapp.common.types import CameraMount, Intrinsics, Pose2D
from robotapp.tools.importers.camera_presets import PRESETS

#: The frame rate of a folder without --fps or time-stamped file names (frames/s).
DEFAULT_FPS = 15.0
#: Frames buffered before the recording opens when its frame rate is estimated from them.
FPS_FRAMES = 10
#: Skipped frames named one by one per reason; the rest are only counted.
NAMED_PER_REASON = 5


class ImportFailure(ValueError):
    """Bad input: nothing (more) can be imported; the message says why and what to give."""


class FrameSkipped(ValueError):
    """One frame that cannot be imported: ``reason`` (short, for counting) and the message
    (the frame's name and what is wrong)."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class IntrinsicsRequest:
    """``--camera`` and ``--fx --fy --cx --cy``: what the command line says of the
    intrinsics (None: not given)."""

    camera: str | None = None
    fx: float | None = None
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None

    def given(self) -> bool:
        return self.camera is not None or self.fx is not None

    def resolve(
        self, width: int, height: int, found: Intrinsics | None = None, found_from: str = ""
    ) -> tuple[Intrinsics, str]:
        """The intrinsics of ``width`` x ``height`` images and where they come from: all
        four of --fx --fy --cx --cy when given; else the preset, else ``found`` (a
        camera_info), with single values replaced by those given; without either, --fx
        (fy defaults to fx, cx and cy to the image centre). ImportFailure when there is
        nothing, or the sizes disagree."""
        overrides = {k: v for k, v in self._values().items() if v is not None}
        if self.camera is not None:
            if self.camera not in PRESETS:
                raise ImportFailure(
                    f"--camera {self.camera}: no such preset; presets: {', '.join(PRESETS)}"
                )
            found, found_from = PRESETS[self.camera].intrinsics, f"preset {self.camera}"
        if len(overrides) == 4:
            found, found_from = None, ""  # all four given: nothing else counts
        if found is not None:
            if (found.width, found.height) != (width, height):
                raise ImportFailure(
                    f"{found_from} is for {found.width}x{found.height} images, the depth "
                    f"images are {width}x{height}: give all of --fx --fy --cx --cy for them"
                )
            base = self._values(found)
        elif self.fx is None:
            raise ImportFailure(
                "no intrinsics: give --camera NAME (" + ", ".join(PRESETS) + ") or "
                "--fx F [--fy F --cx X --cy Y]"
            )
        else:
            base = {"fx": self.fx, "fy": self.fx, "cx": (width - 1) / 2, "cy": (height - 1) / 2}
        values = {**base, **overrides}
        if (
            not all(math.isfinite(v) for v in values.values())
            or min(values["fx"], values["fy"]) <= 0
        ):
            raise ImportFailure(f"bad intrinsics {values}: fx and fy must be positive")
        intrinsics = Intrinsics(width=width, height=height, **values)
        given = " ".join(f"--{k}" for k in overrides)
        if found is None:
            defaults = [
                d for k, d in (("fy", "fy = fx"), ("cx", "cx"), ("cy", "cy")) if k not in overrides
            ]
            centre = " at the image centre" if {"cx", "cy"} - overrides.keys() else ""
            where = given + (f" ({', '.join(defaults)}{centre})" if defaults else "")
        else:
            where = found_from + (f" with {given}" if given else "")
        return intrinsics, where

    def _values(self, intrinsics: Intrinsics | None = None) -> dict[str, float | None]:
        source = intrinsics or self
        return {k: getattr(source, k) for k in ("fx", "fy", "cx", "cy")}


@dataclass(frozen=True)
class MountRequest:
    """``--mount auto`` or ``--mount-height --pitch --roll`` (degrees, pitch > 0 looks
    down, roll > 0 lifts the camera's left side: a turn about its viewing axis)."""

    auto: bool = False
    height_m: float | None = None
    pitch_deg: float | None = None
    roll_deg: float | None = None
    auto_frames: int = 5

    def given(self) -> bool:
        """Whether the mount is given by value."""
        return self.height_m is not None

    def check(self) -> None:
        """ImportFailure for an incomplete or contradictory request."""
        if self.auto and (self.given() or self.pitch_deg is not None or self.roll_deg is not None):
            raise ImportFailure("--mount auto finds height, pitch and roll: give no --mount-*")
        if not self.given() and (self.pitch_deg is not None or self.roll_deg is not None):
            raise ImportFailure("--pitch and --roll need --mount-height too")
        if self.given() and not (math.isfinite(self.height_m) and self.height_m > 0):
            raise ImportFailure(f"--mount-height {self.height_m}: expected a positive height (m)")
        if self.auto_frames < 1:
            raise ImportFailure(f"--auto-frames {self.auto_frames}: expected at least 1")

    def mount(self) -> CameraMount:
        assert self.height_m is not None
        return CameraMount(
            z=self.height_m,
            pitch=math.radians(self.pitch_deg or 0.0),
            roll=math.radians(self.roll_deg or 0.0),
        )


def describe_mount(mount: CameraMount) -> str:
    """``height 1.270 m, pitch 4.39 deg down, roll -0.60 deg, x 0.000 y 0.000 m, yaw 0.00
    deg`` (degrees as the user gives them)."""
    return (
        f"height {mount.z:.3f} m, pitch {math.degrees(mount.pitch):.2f} deg "
        f"({'down' if mount.pitch >= 0 else 'up'}), roll {math.degrees(mount.roll):.2f} deg, "
        f"x {mount.x:.3f} m, y {mount.y:.3f} m, yaw {math.degrees(mount.yaw):.2f} deg"
    )


def describe_intrinsics(i: Intrinsics) -> str:
    return f"{i.width}x{i.height}, fx {i.fx:.3f}, fy {i.fy:.3f}, cx {i.cx:.3f}, cy {i.cy:.3f}"


@dataclass
class ImportReport:
    """What an import did: the summary printed at its end (:meth:`lines`)."""

    source: str
    kind: str
    output: Path
    frames: int = 0
    skipped: Counter[str] = field(default_factory=Counter)
    named: dict[str, list[str]] = field(default_factory=dict)
    intrinsics: Intrinsics | None = None
    intrinsics_from: str = ""
    mount: CameraMount | None = None
    mount_from: str = ""
    fps: float = 0.0
    fps_from: str = ""
    stamps_from: str = ""
    duration_s: float = 0.0
    odometry_from: str = "none: every frame at the origin"
    notes: list[str] = field(default_factory=list)
    warn: Callable[[str], None] = field(
        default=lambda text: print(f"robotapp import: {text}", file=sys.stderr), repr=False
    )

    def skip(self, problem: FrameSkipped) -> None:
        """Count a skipped frame, naming the first few of each reason."""
        self.skipped[problem.reason] += 1
        named = self.named.setdefault(problem.reason, [])
        if len(named) < NAMED_PER_REASON:
            named.append(str(problem))
            self.warn(f"skipped {problem}")

    def note(self, text: str) -> None:
        if text not in self.notes:
            self.notes.append(text)

    def lines(self) -> list[str]:
        total = sum(self.skipped.values())
        lines = [f"{self.output}: {self.frames} frames imported from {self.kind} {self.source}"]
        if total:
            reasons = ", ".join(f"{reason}: {n}" for reason, n in self.skipped.most_common())
            lines.append(f"  skipped: {total} frames ({reasons})")
            for reason, names in self.named.items():
                more = self.skipped[reason] - len(names)
                lines += [f"    {name}" for name in names]
                if more > 0:
                    lines.append(f"    ... and {more} more ({reason})")
        else:
            lines.append("  skipped: none")
        if self.intrinsics is not None:
            intr = describe_intrinsics(self.intrinsics)
            lines.append(f"  intrinsics: {intr} ({self.intrinsics_from})")
        if self.mount is not None:
            lines.append(f"  mount: {describe_mount(self.mount)}")
            lines.append(f"    from {self.mount_from}")
        lines.append(
            f"  stamps: {self.stamps_from}; {self.duration_s:.2f} s; nominal {self.fps:g} "
            f"frames/s ({self.fps_from})"
        )
        lines.append(f"  odometry: {self.odometry_from}")
        lines += [f"  note: {text}" for text in self.notes]
        return lines


def usable(depth_m: np.ndarray) -> bool:
    """Whether a depth image (metres) has at least one reading."""
    with np.errstate(invalid="ignore"):
        return bool(((depth_m > 0) & np.isfinite(depth_m)).any())


class RecordingSink:
    """Writes the frames of an import into a new recording.

    The recording opens once the frames it needs are in: with ``mount`` None (``--mount
    auto``) the first ``auto_frames`` frames, to find the floor; with ``fps`` None the
    first :data:`FPS_FRAMES`, to estimate the rate from their stamps. ``add`` takes
    stamps in seconds on any clock; the recording's start at the first frame added. A
    frame with no reading, or stamped before the one before it, is skipped and counted.
    """

    def __init__(
        self,
        out: Path,
        intrinsics: Intrinsics,
        mount: CameraMount | None,
        fps: float | None,
        report: ImportReport,
        source: str,
        auto_frames: int = 5,
    ) -> None:
        self.out = out
        self.intrinsics = intrinsics
        self.mount = mount
        self.fps = fps
        self.report = report
        self.source = source
        self.auto_frames = auto_frames
        self._writer = None
        self._buffer: list[tuple[np.ndarray, float, Pose2D]] = []
        self._first: float | None = None
        self._last = -math.inf

    def add(self, depth_m: np.ndarray, stamp: float, odom: Pose2D, name: str) -> None:
        if not usable(depth_m):
            self.report.skip(FrameSkipped("no depth reading", f"{name}: no valid depth reading"))
            return
        if stamp < self._last:
            self.report.skip(
                FrameSkipped(
                    "stamp out of order",
                    f"{name}: stamped {stamp - (self._first or 0):.3f} s, before the frame "
                    f"before it ({self._last - (self._first or 0):.3f} s)",
                )
            )
            return
        if self._first is None:
            self._first = stamp
        self._last = stamp
        relative = stamp - self._first
        if self._writer is None:
            self._buffer.append((depth_m, relative, odom))
            if len(self._buffer) >= self._needed():
                self._open()
        else:
            self._write(depth_m, relative, odom)

    def close(self) -> None:
        """Write what is buffered and finish the recording (none when no frame came)."""
        if self._writer is None and self._buffer:
            self._open()
        if self._writer is not None:
            self._writer.close()

    def __enter__(self) -> RecordingSink:
        return self

    def __exit__(self, kind: object, *rest: object) -> None:
        """Close on success; after an error, close what was written (a recording of the
        frames so far) and drop the buffer (no recording when it never opened)."""
        if kind is None:
            self.close()
            return
        self._buffer.clear()
        if self._writer is not None:
            self._writer.close()

    def _needed(self) -> int:
        needed = 1
        if self.mount is None:
            needed = max(needed, self.auto_frames)
        if self.fps is None:
            needed = max(needed, FPS_FRAMES)
        return needed

    def _open(self) -> None:
        from robotapp.drivers.playback.recording import RecordingWriter

        if self.fps is None:
            self.fps, self.report.fps_from = _estimate_fps([s for _, s, _ in self._buffer])
        if self.mount is None:
            self.mount = self._auto_mount()
        self.report.fps = self.fps
        self.report.mount = self.mount
        self._writer = RecordingWriter(
            self.out, self.intrinsics, self.mount, self.fps, source=self.source
        )
        for frame in self._buffer:
            self._write(*frame)
        self._buffer.clear()

    def _auto_mount(self) -> CameraMount:
        from robotapp.tools.importers.mount_estimate import estimate_mount

        depths = [d for d, _, _ in self._buffer[: self.auto_frames]]
        estimate = estimate_mount(depths, self.intrinsics)
        if estimate is None:
            raise ImportFailure(
                f"--mount auto: no floor plane found in the first {len(depths)} frames; give "
                "the mount: --mount-height M --pitch DEG --roll DEG"
            )
        self.report.mount_from = estimate.describe()
        self.report.warn(f"--mount auto: {describe_mount(estimate.mount)}")
        return estimate.mount

    def _write(self, depth_m: np.ndarray, stamp: float, odom: Pose2D) -> None:
        assert self._writer is not None
        self._writer.write(depth_m, stamp=stamp, odom=odom)
        self.report.frames += 1
        self.report.duration_s = stamp


def _estimate_fps(stamps: list[float]) -> tuple[float, str]:
    """The nominal rate of frames with ``stamps``: 1 / the median gap (rounded to 0.01),
    or :data:`DEFAULT_FPS` with fewer than two distinct stamps."""
    gaps = np.diff(np.asarray(stamps, dtype=np.float64))
    gaps = gaps[gaps > 0]
    if len(gaps) == 0:
        return DEFAULT_FPS, f"default: fewer than two distinct stamps in the first {len(stamps)}"
    return round(1.0 / float(np.median(gaps)), 2), f"median gap of the first {len(stamps)} frames"
