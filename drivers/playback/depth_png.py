"""Depth images as 16-bit PNGs: metres <-> millimetre units, and checked PNG I/O.

PNGs are decoded with open3d, but only after :func:`check_png` has verified the
file's structure: open3d returns a partly decoded image, with nothing but a
console warning, for a PNG that is cut short or corrupt inside its compressed
data. Every problem raises :class:`~robotapp.drivers.playback.errors.RecordingError`
naming the file.
"""

from __future__ import annotations

import functools
import struct
import zlib
from pathlib import Path
from types import ModuleType

import numpy as np

from robotapp.common.types import Intrinsics
from robotapp.drivers.playback.errors import (
    MISSING_FILE,
    UNREADABLE_PNG,
    WRONG_FORMAT,
    WRONG_SIZE,
    RecordingError,
)

DEPTH_SCALE_M = 0.001  # what the writer uses: one PNG unit is one millimetre
MAX_DEPTH_UNITS = 65535
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# open3d's PNG quality 0-2 selects libpng's fast compression: about 4x quicker than
# the default on noisy depth (25 ms instead of 110 ms for a qHD frame), and the
# files come out no larger. A live recorder has to keep up with 15-30 frames/s.
_PNG_WRITE_QUALITY = 1


# -- depth encoding -----------------------------------------------------------------------------


def encode_depth_mm(depth_m: np.ndarray) -> np.ndarray:
    """Metres to PNG units (uint16 millimetres), rounding to the nearest millimetre.

    No reading (0), NaN, infinite, negative values and anything above 65.535 m
    become 0.
    """
    d = np.asarray(depth_m, dtype=np.float64)
    with np.errstate(invalid="ignore", over="ignore"):
        mm = np.rint(d * 1000.0)
        valid = np.isfinite(mm) & (mm > 0) & (mm <= MAX_DEPTH_UNITS)
    return np.where(valid, mm, 0).astype(np.uint16)


def decode_depth(units: np.ndarray, depth_scale_m: float = DEPTH_SCALE_M) -> np.ndarray:
    """PNG units to float32 metres (0 stays 0 = no reading)."""
    if depth_scale_m == DEPTH_SCALE_M:
        # Dividing by 1000 rounds correctly; multiplying by 0.001 (inexact) can be 1 ulp off.
        return units.astype(np.float32) / np.float32(1000.0)
    return (units.astype(np.float64) * depth_scale_m).astype(np.float32)


# -- PNG files ----------------------------------------------------------------------------------


@functools.cache
def _open3d() -> ModuleType:
    """open3d, imported on first use (about 1 s), with its console warnings silenced:
    every failure it would print is detected and reported here instead."""
    import open3d

    open3d.utility.set_verbosity_level(open3d.utility.VerbosityLevel.Error)
    return open3d


_COLOUR_TYPES = {0: "greyscale", 2: "RGB", 3: "palette", 4: "greyscale+alpha", 6: "RGBA"}


def check_png(data: bytes, path: Path | str, expected: Intrinsics | None = None) -> tuple[int, int]:
    """Verify that ``data`` is a complete, intact 16-bit greyscale PNG; return (width, height).

    Checks the signature, every chunk's length and CRC, that IHDR comes first and
    IEND last, and that the compressed image data inflate to exactly the expected
    number of bytes with valid row filters. With ``expected``, the image must be
    ``expected.width`` x ``expected.height`` (checked before inflating anything).
    Raises RecordingError with reason UNREADABLE_PNG (truncated, corrupt, not a
    PNG), WRONG_FORMAT (another bit depth or colour type) or WRONG_SIZE.
    """

    def bad(message: str, reason: str = UNREADABLE_PNG) -> RecordingError:
        return RecordingError(message, path=path, reason=reason)

    if not data:
        raise bad("unreadable PNG: the file is empty")
    if not data.startswith(_PNG_SIGNATURE):
        raise bad("unreadable PNG: not a PNG file (bad signature)")
    pos = len(_PNG_SIGNATURE)
    header: tuple[int, ...] | None = None
    idat: list[bytes] = []
    ended = False
    while pos < len(data):
        if pos + 8 > len(data):
            raise bad("unreadable PNG: truncated (the file ends inside a chunk header)")
        (length,) = struct.unpack_from(">I", data, pos)
        ctype = data[pos + 4 : pos + 8]
        end = pos + 12 + length
        if end > len(data):
            name = ctype.decode("latin-1")
            raise bad(f"unreadable PNG: truncated (the file ends inside a {name!r} chunk)")
        body = data[pos + 8 : pos + 8 + length]
        (crc,) = struct.unpack_from(">I", data, pos + 8 + length)
        if zlib.crc32(ctype + body) != crc:
            raise bad(f"unreadable PNG: corrupt (CRC mismatch in a {ctype!r} chunk)")
        if header is None:
            if ctype != b"IHDR" or length != 13:
                raise bad("unreadable PNG: the first chunk is not a valid IHDR")
            header = struct.unpack(">IIBBBBB", body)
        elif ctype == b"IDAT":
            idat.append(body)
        elif ctype == b"IEND":
            ended = True
            break
        pos = end
    if header is None:
        raise bad("unreadable PNG: no IHDR chunk")
    if not ended:
        raise bad("unreadable PNG: truncated (no IEND chunk)")
    width, height, bit_depth, colour, _compression, _filter, interlace = header
    if bit_depth != 16 or colour != 0:
        kind = _COLOUR_TYPES.get(colour, f"colour type {colour}")
        raise bad(
            f"{WRONG_FORMAT}: the image is {bit_depth}-bit {kind}, expected 16-bit greyscale "
            "millimetres",
            WRONG_FORMAT,
        )
    if width == 0 or height == 0:
        raise bad("unreadable PNG: the image is empty (0 pixels)")
    if expected is not None and (width, height) != (expected.width, expected.height):
        raise bad(
            f"{WRONG_SIZE}: the image is {width}x{height}, the recording's intrinsics say "
            f"{expected.width}x{expected.height}",
            WRONG_SIZE,
        )
    stride = 1 + 2 * width
    if interlace:
        expected = sum(
            h * (1 + 2 * w) for w, h in _adam7_pass_sizes(width, height) if w > 0 and h > 0
        )
    else:
        expected = height * stride
    inflater = zlib.decompressobj()
    try:
        raw = inflater.decompress(b"".join(idat), expected + 1)
    except zlib.error as exc:
        raise bad(f"unreadable PNG: corrupt image data ({exc})") from None
    if len(raw) != expected or not inflater.eof:
        raise bad(
            f"unreadable PNG: corrupt image data ({len(raw)} bytes inflated, expected {expected})"
        )
    if not interlace:
        filters = np.frombuffer(raw, dtype=np.uint8)[::stride]
        if (filters > 4).any():
            raise bad("unreadable PNG: corrupt image data (invalid row filter)")
    return width, height


def _adam7_pass_sizes(width: int, height: int) -> list[tuple[int, int]]:
    passes = ((0, 0, 8, 8), (4, 0, 8, 8), (0, 4, 4, 8), (2, 0, 4, 4), (0, 2, 2, 4), (1, 0, 2, 2))
    sizes = [
        ((width - x0 + dx - 1) // dx, (height - y0 + dy - 1) // dy) for x0, y0, dx, dy in passes
    ]
    sizes.append((width, height // 2))
    return sizes


def read_depth_png(path: Path | str, expected: Intrinsics | None = None) -> np.ndarray:
    """The (height, width) uint16 array of a 16-bit greyscale PNG.

    With ``expected``, the image must be ``expected.width`` x ``expected.height``.
    Raises RecordingError naming the file: MISSING_FILE, UNREADABLE_PNG (also for
    truncated or corrupt files), WRONG_FORMAT or WRONG_SIZE. Thread-safe.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise RecordingError(
            f"{MISSING_FILE}: no such file", path=path, reason=MISSING_FILE
        ) from None
    except OSError as exc:
        raise RecordingError(
            f"unreadable PNG: {exc.strerror or exc}", path=path, reason=UNREADABLE_PNG
        ) from None
    width, height = check_png(data, path, expected)
    image = _open3d().io.read_image(str(path))
    units = np.asarray(image)
    if image.is_empty() or units.dtype != np.uint16 or units.shape != (height, width):
        raise RecordingError(
            f"unreadable PNG: open3d decoded it as {units.dtype} {units.shape}",
            path=path,
            reason=UNREADABLE_PNG,
        )
    return units.copy()


def write_depth_png(path: Path | str, units: np.ndarray) -> None:
    """Write a (height, width) uint16 array as a 16-bit greyscale PNG; RecordingError on failure."""
    if units.dtype != np.uint16 or units.ndim != 2:
        raise ValueError(f"expected a 2-D uint16 array, got {units.dtype} {units.shape}")
    o3d = _open3d()
    image = o3d.geometry.Image(np.ascontiguousarray(units))
    if not o3d.io.write_image(str(path), image, quality=_PNG_WRITE_QUALITY):
        raise RecordingError("could not write the PNG (open3d failed)", path=path)
