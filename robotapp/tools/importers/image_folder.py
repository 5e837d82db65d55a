"""A folder of depth images into a recording (``robotapp import FOLDER -o RECORDING``).

The images are the folder's ``*.png`` (16-bit greyscale) and ``*.pgm`` (binary P5 with
maxval > 255, two bytes a pixel, big-endian as the format says) files, other files
ignored, in natural order (``frame2`` before ``frame10``). A pixel value ``v`` is
``v * scale`` metres (default 0.001: millimetres), 0 = no reading.

Byte order: a PNG stores 16-bit samples big-endian and decoders return their values;
some tools write the bytes of a little-endian array instead, which then come back
swapped. ``byte_order`` "big" takes the values as decoded, "little" swaps the two bytes
of each, and "auto" decides on the first readable image (:func:`bytes_swapped`): depth is
smooth, so the reading whose neighbouring pixels differ less on average is the right one
(swapped, the low byte's noise becomes the high byte: steps of hundreds of units). The
same choice applies to PGM files.

Stamps: ``--fps`` when given (frame k at k / fps, counting skipped files, so gaps stay);
else a time in the file names when every name has one (:func:`name_stamps`: 10 digits of
Unix seconds with an optional fraction, or 13, 16, 19 digits of ms, us, ns), else
:data:`~robotapp.tools.importers.common.DEFAULT_FPS`.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robotapp.common.types import Pose2D
from robotapp.tools.importers.common import (
    DEFAULT_FPS,
    FrameSkipped,
    ImportFailure,
    ImportReport,
    IntrinsicsRequest,
    MountRequest,
    RecordingSink,
)

IMAGE_SUFFIXES = (".png", ".pgm")
BYTE_ORDERS = ("auto", "big", "little")
#: Unix time in a file name: 2000-01-01 to 2100-01-01
_PLAUSIBLE_EPOCH_S = (946684800.0, 4102444800.0)
_STAMP = re.compile(r"(?<!\d)(\d{10}(?:[._]\d{1,9})?|\d{13}|\d{16}|\d{19})(?!\d)")


@dataclass(frozen=True)
class FolderOptions:
    """``byte_order`` (auto, big, little), ``scale`` (metres per unit), ``fps`` (None: from
    the names, else the default)."""

    byte_order: str = "auto"
    scale: float = 0.001
    fps: float | None = None


def natural_key(name: str) -> list[object]:
    """Sort key: digit runs by value, the rest case-insensitively (``f2`` < ``f10``)."""
    return [(0, int(t), t) if t.isdigit() else (1, t.lower(), t) for t in re.split(r"(\d+)", name)]


def list_images(folder: Path) -> list[Path]:
    """The folder's PNG and PGM files, in natural order."""
    files = [p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES]
    return sorted(files, key=lambda p: natural_key(p.name))


def name_stamps(paths: list[Path]) -> list[float] | None:
    """The capture times in the file names (s), when every name has exactly one that is a
    plausible Unix time and they increase; else None."""
    stamps = []
    for path in paths:
        found = _STAMP.findall(path.stem)
        if len(found) != 1:
            return None
        text = found[0]
        if len(text) in (13, 16, 19):
            value = int(text) / 10 ** (len(text) - 10)
        else:
            value = float(text.replace("_", "."))
        if not _PLAUSIBLE_EPOCH_S[0] <= value <= _PLAUSIBLE_EPOCH_S[1]:
            return None
        stamps.append(value)
    if len(stamps) < 2 or any(b <= a for a, b in itertools.pairwise(stamps)):
        return None
    return stamps


def read_pgm(path: Path) -> np.ndarray:
    """The (height, width) uint16 values of a binary 16-bit PGM (P5, maxval > 255,
    big-endian); FrameSkipped naming the file otherwise."""
    data = path.read_bytes()

    def bad(reason: str, message: str) -> FrameSkipped:
        return FrameSkipped(reason, f"{path}: {message}")

    if data[:2] == b"P2":
        raise bad("unsupported image", "an ASCII PGM (P2); convert it to binary P5")
    if data[:2] != b"P5":
        raise bad("unreadable image", "not a binary PGM (no P5 signature)")
    values, pos = [], 2
    while len(values) < 3:
        while pos < len(data) and (data[pos : pos + 1].isspace() or data[pos : pos + 1] == b"#"):
            if data[pos : pos + 1] == b"#":
                end = data.find(b"\n", pos)
                pos = len(data) if end < 0 else end
            pos += 1
        start = pos
        while pos < len(data) and data[pos : pos + 1].isdigit():
            pos += 1
        if start == pos:
            raise bad("unreadable image", "a PGM with a bad header")
        values.append(int(data[start:pos]))
    width, height, maxval = values
    pos += 1  # the one whitespace character after maxval
    if maxval <= 255:
        raise bad(
            "8-bit image",
            f"an 8-bit PGM (maxval {maxval}); depth needs 16 bits (maxval > 255)",
        )
    if maxval > 65535 or width == 0 or height == 0:
        raise bad("unreadable image", f"a PGM of {width}x{height}, maxval {maxval}")
    need = width * height * 2
    if len(data) - pos < need:
        raise bad("unreadable image", f"truncated: {len(data) - pos} of {need} pixel bytes")
    return np.frombuffer(data, ">u2", count=width * height, offset=pos).reshape(height, width)


def read_units(path: Path) -> np.ndarray:
    """The uint16 values of a 16-bit PNG or PGM, as decoded (big-endian); FrameSkipped
    naming the file and the problem."""
    from robotapp.drivers.playback.recording import RecordingError, read_depth_png

    try:
        if path.suffix.lower() == ".pgm":
            return read_pgm(path).astype(np.uint16)
        return read_depth_png(path)
    except RecordingError as exc:
        reason = "8-bit or colour image" if "bit" in exc.detail else exc.reason
        raise FrameSkipped(reason, str(exc)) from None
    except OSError as exc:
        raise FrameSkipped("unreadable image", f"{path}: {exc.strerror or exc}") from None


def roughness(units: np.ndarray) -> float:
    """The mean step between horizontally neighbouring readings (units), inf when no two
    readings are neighbours."""
    a = units.astype(np.int64)
    both = (a[:, 1:] > 0) & (a[:, :-1] > 0)
    if not both.any():
        return float("inf")
    return float(np.mean(np.abs(a[:, 1:] - a[:, :-1])[both]))


def bytes_swapped(units: np.ndarray) -> tuple[bool, str]:
    """Whether the image's bytes are swapped (module docstring), with the evidence."""
    as_is, swapped = roughness(units), roughness(units.byteswap())
    text = f"mean neighbour step {as_is:.0f} units as decoded, {swapped:.0f} swapped"
    return swapped < as_is, text


def _first_readable(paths: list[Path], report: ImportReport) -> tuple[int, np.ndarray]:
    for index, path in enumerate(paths):
        try:
            return index, read_units(path)
        except FrameSkipped as problem:
            report.skip(problem)
    first = next(iter(report.named.values()))[0]
    raise ImportFailure(f"none of the {len(paths)} images could be read (first: {first})")


def _stamps(
    paths: list[Path], options: FolderOptions, report: ImportReport
) -> tuple[list[float], float | None]:
    """The frames' stamps (s) and the nominal rate (None: estimate it from the stamps)."""
    if options.fps is not None:
        report.stamps_from = f"frame k at k / {options.fps:g} s (--fps)"
        report.fps_from = "--fps"
        return [k / options.fps for k in range(len(paths))], options.fps
    stamps = name_stamps(paths)
    if stamps is not None:
        report.stamps_from = "the times in the file names"
        return stamps, None
    report.stamps_from = f"frame k at k / {DEFAULT_FPS:g} s (the default; give --fps)"
    report.fps_from = "default"
    return [k / DEFAULT_FPS for k in range(len(paths))], DEFAULT_FPS


def import_folder(
    folder: Path,
    out: Path,
    options: FolderOptions,
    intrinsics: IntrinsicsRequest,
    mount: MountRequest,
    report: ImportReport,
    progress: Callable[[int, int], None] | None = None,
) -> ImportReport:
    """Import the images of ``folder`` into the new recording ``out`` (module docstring);
    ImportFailure for bad input, the report filled in."""
    if options.byte_order not in BYTE_ORDERS:
        raise ImportFailure(f"--byte-order {options.byte_order}: expected one of {BYTE_ORDERS}")
    if not options.scale > 0:
        raise ImportFailure(f"--scale {options.scale}: expected metres per unit, > 0")
    mount.check()
    paths = list_images(folder)
    if not paths:
        raise ImportFailure(f"{folder}: no PNG or PGM images in the folder")
    if not mount.auto and not mount.given():
        raise ImportFailure(
            "an image folder has no mount: give --mount-height M [--pitch DEG --roll DEG] "
            "or --mount auto"
        )
    first, units = _first_readable(paths, report)
    height, width = units.shape
    report.intrinsics, report.intrinsics_from = intrinsics.resolve(width, height)
    swap = options.byte_order == "little"
    if options.byte_order == "auto":
        swap, evidence = bytes_swapped(units)
        order = "little-endian (bytes swapped)" if swap else "big-endian (as decoded)"
        report.note(f"byte order auto: {order}, from {paths[first].name}: {evidence}")
    stamps, fps = _stamps(paths, options, report)
    fixed = None if mount.auto else mount.mount()
    if fixed is not None:
        report.mount_from = "--mount-height, --pitch, --roll"
    with RecordingSink(
        out,
        report.intrinsics,
        fixed,
        fps,
        report,
        source=f"robotapp import: image folder {folder.resolve()}",
        auto_frames=mount.auto_frames,
    ) as sink:
        for index in range(first, len(paths)):
            path = paths[index]
            try:
                values = units if index == first else read_units(path)
                if values.shape != (height, width):
                    raise FrameSkipped(
                        "wrong image size",
                        f"{path}: {values.shape[1]}x{values.shape[0]}, the first image is "
                        f"{width}x{height}",
                    )
            except FrameSkipped as problem:
                report.skip(problem)
                continue
            if swap:
                values = values.byteswap()
            depth = (values.astype(np.float64) * options.scale).astype(np.float32)
            sink.add(depth, stamps[index], Pose2D(), str(path))
            if progress is not None:
                progress(index + 1, len(paths))
    return report
