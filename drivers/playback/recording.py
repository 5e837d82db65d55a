"""The project's recording format: a folder of 16-bit depth PNGs with a JSON index.

Layout (documented in full in ``docs/recording-format.md``)::

    recording.json      format, version, fps, intrinsics, camera mount, depth scale,
                        source, frame_count [, app_t0, and what the writer adds]
    frames.jsonl        one JSON object per frame: index, stamp, depth, odom [, truth,
                        and what the writer adds: the app's recorder adds command, source_stamp]
    depth/000000.png    16-bit single-channel PNG, millimetres, 0 = no reading

:class:`RecordingWriter` writes one, :class:`RecordingReader` reads one. Every
problem with a recording raises :class:`RecordingError`, which names the file
(and line) and says what is wrong. Depth PNG encoding and checked decoding live
in :mod:`robotapp.drivers.playback.depth_png`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import math
import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from robotapp.common.types import CameraMount, Intrinsics, Pose2D
from robotapp.drivers.playback.depth_png import (
    DEPTH_SCALE_M,
    MAX_DEPTH_UNITS,
    check_png,
    decode_depth,
    encode_depth_mm,
    read_depth_png,
    write_depth_png,
)
from robotapp.drivers.playback.errors import (
    MALFORMED,
    MISSING_FILE,
    UNREADABLE_PNG,
    WRONG_FORMAT,
    WRONG_SIZE,
    RecordingError,
)

__all__ = [
    "DEPTH_SCALE_M",
    "MALFORMED",
    "MAX_DEPTH_UNITS",
    "MISSING_FILE",
    "UNREADABLE_PNG",
    "WRONG_FORMAT",
    "WRONG_SIZE",
    "FrameEntry",
    "RecordingError",
    "RecordingMeta",
    "RecordingReader",
    "RecordingWriter",
    "check_png",
    "decode_depth",
    "encode_depth_mm",
    "read_depth_png",
    "write_depth_png",
]

FORMAT_NAME = "robotapp-recording"
FORMAT_VERSION = 1
META_FILE = "recording.json"
FRAMES_FILE = "frames.jsonl"
DEPTH_DIR = "depth"

_log = logging.getLogger("robotapp.drivers.playback")


@dataclass(frozen=True, slots=True)
class RecordingMeta:
    """Contents of ``recording.json``.

    ``fps`` is the nominal frame rate (the stamps in ``frames.jsonl`` are what
    counts; fps gives the period used between a loop's last and first frame).
    ``depth_scale_m`` is metres per PNG unit. ``frame_count`` is what the writer
    wrote when it closed (0 if it was interrupted); the reader trusts
    ``frames.jsonl``. ``app_t0`` (optional, None when absent): where the stamps sit on the
    clock of the app's event log that ran alongside (docs/recording-format.md): the frame
    stamped ``s`` was taken at event time ``t = s + app_t0``.
    """

    fps: float
    intrinsics: Intrinsics
    mount: CameraMount
    depth_scale_m: float = DEPTH_SCALE_M
    source: str = ""
    frame_count: int = 0
    version: int = FORMAT_VERSION
    app_t0: float | None = None

    def to_json(self) -> dict[str, Any]:
        i, m = self.intrinsics, self.mount
        obj: dict[str, Any] = {
            "format": FORMAT_NAME,
            "version": self.version,
            "fps": self.fps,
            "intrinsics": {
                "width": i.width,
                "height": i.height,
                "fx": i.fx,
                "fy": i.fy,
                "cx": i.cx,
                "cy": i.cy,
            },
            "mount": {"x": m.x, "y": m.y, "z": m.z, "roll": m.roll, "pitch": m.pitch, "yaw": m.yaw},
            "depth_scale_m": self.depth_scale_m,
            "source": self.source,
            "frame_count": self.frame_count,
        }
        if self.app_t0 is not None:
            obj["app_t0"] = self.app_t0
        return obj

    @classmethod
    def from_json(cls, obj: Any, path: Path | str) -> RecordingMeta:
        """Validate a parsed ``recording.json``; RecordingError names the bad key."""

        def fail(message: str) -> RecordingError:
            return RecordingError(message, path=path)

        if not isinstance(obj, dict):
            raise fail(f"expected a JSON object, got {_json_type(obj)}")
        if obj.get("format") != FORMAT_NAME:
            raise fail(f"'format' is {obj.get('format')!r}, expected {FORMAT_NAME!r}")
        version = obj.get("version")
        if version != FORMAT_VERSION or isinstance(version, bool):
            raise fail(f"'version' is {version!r}; this reader reads version {FORMAT_VERSION}")
        fps = _number(obj, "fps", fail, positive=True)
        intr = _section(obj, "intrinsics", fail)
        width = _integer(intr, "width", fail, prefix="intrinsics.")
        height = _integer(intr, "height", fail, prefix="intrinsics.")
        intrinsics = Intrinsics(
            width=width,
            height=height,
            fx=_number(intr, "fx", fail, positive=True, prefix="intrinsics."),
            fy=_number(intr, "fy", fail, positive=True, prefix="intrinsics."),
            cx=_number(intr, "cx", fail, prefix="intrinsics."),
            cy=_number(intr, "cy", fail, prefix="intrinsics."),
        )
        mount_obj = _section(obj, "mount", fail)
        mount = CameraMount(
            **{k: _number(mount_obj, k, fail, prefix="mount.") for k in _MOUNT_KEYS}
        )
        scale = _number(obj, "depth_scale_m", fail, positive=True)
        source = obj.get("source", "")
        if not isinstance(source, str):
            raise fail(f"'source' is {_json_type(source)}, expected a string")
        frame_count = obj.get("frame_count", 0)
        if isinstance(frame_count, bool) or not isinstance(frame_count, int) or frame_count < 0:
            raise fail(f"'frame_count' is {frame_count!r}, expected an integer >= 0")
        app_t0 = None if obj.get("app_t0") is None else _number(obj, "app_t0", fail)
        return cls(fps, intrinsics, mount, scale, source, frame_count, version, app_t0)


_MOUNT_KEYS = ("x", "y", "z", "roll", "pitch", "yaw")


@dataclass(frozen=True, slots=True)
class FrameEntry:
    """One line of ``frames.jsonl``.

    ``stamp`` is seconds since the recording started; ``depth_file`` the absolute
    path of the frame's PNG (which may be missing or broken: that shows only in
    :meth:`RecordingReader.load_depth`); ``odom`` the robot's odometry pose;
    ``truth`` the line's optional ``truth`` value, passed through untouched
    (None when absent).
    """

    index: int
    stamp: float
    depth_file: Path
    odom: Pose2D
    truth: Any = None


# -- reader -------------------------------------------------------------------------------------


class RecordingReader:
    """A recording folder, opened and validated.

    Opening reads ``recording.json`` and every line of ``frames.jsonl`` and raises
    RecordingError (naming the file and line) for a missing folder or file, bad
    JSON or a bad value; the depth PNGs are read only by :meth:`load_depth`. Blank
    lines are ignored, and so is an unparsable last line without a final newline
    (a write that was interrupted). ``len()`` and iteration give the frames of
    ``frames.jsonl``, in order.
    """

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        self.dropped_partial_line = False
        if not self.path.exists():
            raise RecordingError("the recording folder does not exist", path=self.path)
        if not self.path.is_dir():
            raise RecordingError("not a folder (a recording is a folder)", path=self.path)
        self.meta = RecordingMeta.from_json(
            _load_json_file(self.path / META_FILE), self.path / META_FILE
        )
        self.entries: tuple[FrameEntry, ...] = tuple(self._read_frames(self.path / FRAMES_FILE))

    def __len__(self) -> int:
        return len(self.entries)

    def __iter__(self) -> Iterator[FrameEntry]:
        return iter(self.entries)

    def __getitem__(self, index: int) -> FrameEntry:
        return self.entries[index]

    def load_depth(self, entry: FrameEntry) -> np.ndarray:
        """The frame's depth as a float32 (height, width) array in metres, 0 = no reading.

        Raises RecordingError naming the file, with reason MISSING_FILE,
        UNREADABLE_PNG, WRONG_FORMAT or WRONG_SIZE (size against the intrinsics).
        Thread-safe: meant to run in a worker thread.
        """
        units = read_depth_png(entry.depth_file, self.meta.intrinsics)
        return decode_depth(units, self.meta.depth_scale_m)

    def _read_frames(self, path: Path) -> Iterator[FrameEntry]:
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise RecordingError("missing (every recording has a frame index)", path=path) from None
        except (OSError, UnicodeDecodeError) as exc:
            raise RecordingError(f"cannot be read: {exc}", path=path) from None
        lines = text.split("\n")
        previous = -math.inf
        count = 0
        for number, line in enumerate(lines, start=1):
            if not line.strip():
                continue
            try:
                obj = json.loads(line)
            except json.JSONDecodeError as exc:
                if number == len(lines):  # no newline after it: an interrupted write
                    self.dropped_partial_line = True
                    _log.warning(
                        "%s:%d: ignoring an incomplete last line (an interrupted write)",
                        path,
                        number,
                    )
                    return
                raise RecordingError(
                    f"not valid JSON ({exc.msg})", path=path, line=number
                ) from None
            entry = self._entry(obj, count, previous, path, number)
            previous = entry.stamp
            count += 1
            yield entry

    def _entry(self, obj: Any, count: int, previous: float, path: Path, number: int) -> FrameEntry:
        def fail(message: str) -> RecordingError:
            return RecordingError(message, path=path, line=number)

        if not isinstance(obj, dict):
            raise fail(f"expected a JSON object, got {_json_type(obj)}")
        index = obj.get("index")
        if index != count or isinstance(index, bool):
            raise fail(f"'index' is {index!r}, expected {count} (frames are numbered from 0)")
        stamp = _number(obj, "stamp", fail)
        if stamp < previous:
            raise fail(f"'stamp' {stamp} is earlier than the previous frame's {previous}")
        depth = obj.get("depth")
        if not isinstance(depth, str) or not depth:
            raise fail(f"'depth' is {depth!r}, expected a file name like 'depth/000000.png'")
        relative = Path(depth)
        if relative.is_absolute() or ".." in relative.parts:
            raise fail(f"'depth' {depth!r} must be a path inside the recording folder")
        odom = obj.get("odom")
        if (
            not isinstance(odom, list)
            or len(odom) != 3
            or not all(_is_number(v) and math.isfinite(v) for v in odom)
        ):
            raise fail(f"'odom' is {odom!r}, expected [x, y, yaw] (3 finite numbers)")
        return FrameEntry(
            index=index,
            stamp=stamp,
            depth_file=self.path / relative,
            odom=Pose2D(float(odom[0]), float(odom[1]), float(odom[2])),
            truth=obj.get("truth"),
        )


# -- writer -------------------------------------------------------------------------------------


class RecordingWriter:
    """Writes a recording folder, frame by frame; use it as a context manager.

    The folder is created if needed and must not already hold a recording. Each
    :meth:`write` stores the PNG, then appends and flushes the frame's line of
    ``frames.jsonl``, so a process that dies mid-recording (killed, a full disk) leaves a
    readable recording of the frames written so far: a line is only ever written after its
    PNG is complete, and a line cut short is the last one, which readers ignore.
    ``recording.json`` is written when the writer opens and rewritten (atomically: a
    temporary file renamed over it) with ``frame_count`` on :meth:`close`.

    ``app_t0`` is stored as ``recording.json``'s ``app_t0`` (:class:`RecordingMeta`);
    ``info`` holds more keys for ``recording.json`` (JSON-serialisable, none of the
    format's own keys), :meth:`close` may add to them. Not thread-safe: one writer per
    thread.
    """

    def __init__(
        self,
        path: Path | str,
        intrinsics: Intrinsics,
        mount: CameraMount,
        fps: float,
        source: str = "",
        *,
        app_t0: float | None = None,
        info: Mapping[str, Any] | None = None,
    ) -> None:
        if not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be a positive number, got {fps!r}")
        if app_t0 is not None and not math.isfinite(app_t0):
            raise ValueError(f"app_t0 must be a finite number, got {app_t0!r}")
        self.path = Path(path)
        self.meta = RecordingMeta(
            fps=float(fps),
            intrinsics=intrinsics,
            mount=mount,
            source=source,
            app_t0=None if app_t0 is None else float(app_t0),
        )
        self._info = _extra_keys(info, self.meta.to_json().keys() | {"app_t0"}, "info")
        if (self.path / META_FILE).exists() or (self.path / FRAMES_FILE).exists():
            raise RecordingError("already holds a recording; not overwriting it", path=self.path)
        (self.path / DEPTH_DIR).mkdir(parents=True, exist_ok=True)
        self._write_meta()
        self._frames = (self.path / FRAMES_FILE).open("x", encoding="utf-8")
        self._count = 0
        self._last_stamp = -math.inf

    @property
    def frame_count(self) -> int:
        """Frames written so far."""
        return self._count

    def write(
        self,
        depth_m: np.ndarray,
        stamp: float,
        odom: Pose2D | None = None,
        truth: Any = None,
        extra: Mapping[str, Any] | None = None,
    ) -> FrameEntry:
        """Append one frame and return its entry.

        ``depth_m`` is a (height, width) array in metres (0 = no reading; NaN,
        infinite, negative and > 65.535 m are stored as 0; see
        :func:`encode_depth_mm`). ``stamp`` is seconds since the recording
        started, never earlier than the previous frame's. ``odom`` defaults to the
        origin. ``truth``, if not None, is stored under the line's ``truth`` key; it
        must be JSON-serialisable with finite numbers. ``extra``: more keys for the line
        (JSON-serialisable, finite numbers, none of the format's own keys). Raises
        ValueError (bad arguments, closed writer), RecordingError (the PNG could not be
        written) or OSError (the line could not be written). Nothing of a frame that
        raised is in ``frames.jsonl`` except, after an OSError, possibly a line cut short.
        """
        if self._frames.closed:
            raise ValueError("the recording writer is closed")
        intr = self.meta.intrinsics
        depth = np.asarray(depth_m)
        if depth.shape != (intr.height, intr.width):
            raise ValueError(
                f"depth has shape {depth.shape}, the intrinsics say ({intr.height}, {intr.width})"
            )
        stamp = float(stamp)
        if not math.isfinite(stamp) or stamp < self._last_stamp:
            raise ValueError(
                f"stamp {stamp} must be finite and not earlier than the previous {self._last_stamp}"
            )
        odom = odom or Pose2D()
        pose = [float(odom.x), float(odom.y), float(odom.yaw)]
        if not all(math.isfinite(v) for v in pose):
            raise ValueError(f"odom {odom} must be finite")
        name = f"{DEPTH_DIR}/{self._count:06d}.png"
        line: dict[str, Any] = {"index": self._count, "stamp": stamp, "depth": name, "odom": pose}
        if truth is not None:
            line["truth"] = truth
        line.update(_extra_keys(extra, _LINE_KEYS, "extra"))
        text = json.dumps(line, allow_nan=False, separators=(",", ":")) + "\n"
        write_depth_png(self.path / name, encode_depth_mm(depth))
        self._frames.write(text)
        self._frames.flush()
        entry = FrameEntry(self._count, stamp, self.path / name, Pose2D(*pose), truth)
        self._count += 1
        self._last_stamp = stamp
        return entry

    def close(self, info: Mapping[str, Any] | None = None, fps: float | None = None) -> None:
        """Finish the recording: close ``frames.jsonl`` and rewrite ``recording.json``
        with the frame count, ``info``'s keys added to the writer's (a summary) and, when
        given, ``fps`` in place of the nominal rate the writer opened with. Idempotent: a
        second call does nothing. An OSError (a full disk) leaves the previous
        ``recording.json`` in place and no temporary file."""
        if self._frames.closed:
            return
        self._info.update(_extra_keys(info, self.meta.to_json().keys() | {"app_t0"}, "info"))
        if fps is not None and not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be a positive number, got {fps!r}")
        try:
            self._frames.close()
        finally:
            self.meta = dataclasses.replace(
                self.meta,
                fps=float(fps) if fps is not None else self.meta.fps,
                frame_count=self._count,
            )
            self._write_meta()

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _write_meta(self) -> None:
        target = self.path / META_FILE
        tmp = target.with_name(META_FILE + ".tmp")
        text = json.dumps({**self.meta.to_json(), **self._info}, indent=2, allow_nan=False)
        try:
            tmp.write_text(text + "\n", encoding="utf-8")
            os.replace(tmp, target)
        except BaseException:
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise


#: the keys of a frames.jsonl line the format defines (RecordingWriter.write's ``extra``
#: may not use them)
_LINE_KEYS = frozenset({"index", "stamp", "depth", "odom", "truth"})


def _extra_keys(extra: Mapping[str, Any] | None, reserved: Any, what: str) -> dict[str, Any]:
    """``extra`` as a dict; ValueError for a key the format defines."""
    extra = dict(extra or {})
    taken = sorted(k for k in extra if k in reserved)
    if taken:
        raise ValueError(f"{what} may not set the format's own keys {taken}")
    return extra


# -- helpers ------------------------------------------------------------------------------------


def _load_json_file(path: Path) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RecordingError("missing (not a recording folder?)", path=path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RecordingError(f"cannot be read: {exc}", path=path) from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise RecordingError(
            f"not valid JSON ({exc.msg}, column {exc.colno})", path=path, line=exc.lineno
        ) from None


def _json_type(value: Any) -> str:
    return {dict: "an object", list: "an array", str: "a string", bool: "a boolean"}.get(
        type(value), "null" if value is None else "a number"
    )


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _number(
    obj: dict[str, Any], key: str, fail: Any, *, positive: bool = False, prefix: str = ""
) -> float:
    value = obj.get(key)
    if not _is_number(value) or not math.isfinite(value) or (positive and value <= 0):
        what = "a positive number" if positive else "a finite number"
        raise fail(f"'{prefix}{key}' is {value!r}, expected {what}")
    return float(value)


def _integer(obj: dict[str, Any], key: str, fail: Any, *, prefix: str = "") -> int:
    value = obj.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
        raise fail(f"'{prefix}{key}' is {value!r}, expected a positive integer")
    return value


def _section(obj: dict[str, Any], key: str, fail: Any) -> dict[str, Any]:
    value = obj.get(key)
    if not isinstance(value, dict):
        raise fail(f"'{key}' is {value!r}, expected an object")
    return value
