"""H.264 video of RGB frames through imageio-ffmpeg (the ffmpeg binary it ships).

:class:`VideoWriter` is a context manager: frames of one size, (H, W, 3) uint8 RGB with
H and W even, go in with :meth:`VideoWriter.write`; ffmpeg encodes them with libx264
into yuv420p (what players expect), ``-movflags +faststart`` (plays while it loads).
The file is written under a temporary name in the same folder
(``.NAME.PID.partial.mp4``) and renamed to its name only when ffmpeg has finished, so a
crash or an error never leaves a half-written video under the final name: an error in
the ``with`` block removes the temporary file.
"""

from __future__ import annotations

import contextlib
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from robotapp.view.errors import MissingExtraError, ViewError


def _ffmpeg() -> Any:
    """The imageio_ffmpeg module, with its ffmpeg binary found."""
    try:
        import imageio_ffmpeg
    except ImportError as exc:
        raise MissingExtraError("imageio-ffmpeg", "writing the view's video") from exc
    try:
        imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError as exc:
        raise MissingExtraError("imageio-ffmpeg", f"writing the view's video ({exc})") from exc
    return imageio_ffmpeg


class VideoWriter:
    """Writes frames to ``path`` at ``fps`` frames/s (module docstring). ``quality`` is
    imageio-ffmpeg's 1..10 (10 best; libx264 CRF = 51 (1 - quality / 10)).
    ``frames`` counts the frames written."""

    def __init__(self, path: str | Path, fps: float, quality: float = 7.0) -> None:
        if isinstance(fps, bool) or not (isinstance(fps, int | float) and math.isfinite(fps)):
            raise ValueError(f"fps must be a finite number, got {fps!r}")
        if fps <= 0:
            raise ValueError(f"fps must be > 0, got {fps!r}")
        if not 1 <= quality <= 10:
            raise ValueError(f"quality must be in 1..10, got {quality!r}")
        self._ffmpeg = _ffmpeg()
        self.path = Path(path)
        self.fps = float(fps)
        self.quality = float(quality)
        self.frames = 0
        self.size: tuple[int, int] | None = None  # (width, height), from the first frame
        self.temp_path = self.path.with_name(
            f".{self.path.stem}.{os.getpid()}.partial{self.path.suffix or '.mp4'}"
        )
        self._gen: Any = None
        self._closed = False
        if not self.path.parent.is_dir():
            raise ViewError(f"{self.path}: the folder {self.path.parent} does not exist")

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def write(self, frame: np.ndarray) -> None:
        """Append one (H, W, 3) uint8 RGB frame (the size of the first one; even H, W)."""
        if self._closed:
            raise ViewError(f"{self.path}: the video is already closed")
        image = np.asarray(frame)
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ValueError(f"expected an (H, W, 3) uint8 frame, got {image.shape} {image.dtype}")
        height, width = image.shape[:2]
        if self.size is None:
            if width % 2 or height % 2:
                raise ValueError(f"frame size {width}x{height} must be even (H.264, yuv420p)")
            self.size = (width, height)
            self._start()
        elif (width, height) != self.size:
            raise ValueError(
                f"frame {self.frames} is {width}x{height}, the video {self.size[0]}x{self.size[1]}"
            )
        try:
            self._gen.send(np.ascontiguousarray(image))
        except (OSError, StopIteration) as exc:
            self.abort()
            raise ViewError(f"{self.path}: ffmpeg stopped taking frames: {exc}") from None
        self.frames += 1

    def _start(self) -> None:
        assert self.size is not None
        self._gen = self._ffmpeg.write_frames(
            str(self.temp_path),
            self.size,
            pix_fmt_in="rgb24",
            pix_fmt_out="yuv420p",
            fps=self.fps,
            quality=self.quality,
            codec="libx264",
            macro_block_size=2,  # even sizes only; never rescaled
            ffmpeg_log_level="error",
            output_params=["-movflags", "+faststart"],
        )
        try:
            self._gen.send(None)  # starts ffmpeg
        except OSError as exc:
            self._gen = None
            self._remove_temp()
            raise ViewError(f"{self.path}: cannot start ffmpeg: {exc}") from None

    def close(self) -> None:
        """Finish the video and give it its name; a video without frames is an error
        (nothing is written)."""
        if self._closed:
            return
        self._closed = True
        if self._gen is None:
            raise ViewError(f"{self.path}: no frame to write: no video written")
        try:
            self._gen.close()  # waits for ffmpeg to finish the file
        except OSError as exc:
            self._remove_temp()
            raise ViewError(f"{self.path}: ffmpeg failed: {exc}") from None
        finally:
            self._gen = None
        if not self.temp_path.is_file() or self.temp_path.stat().st_size == 0:
            self._remove_temp()
            raise ViewError(f"{self.path}: ffmpeg wrote no file")
        os.replace(self.temp_path, self.path)

    def abort(self) -> None:
        """Stop without a video: ffmpeg ended, the temporary file removed."""
        self._closed = True
        gen, self._gen = self._gen, None
        if gen is not None:
            with contextlib.suppress(Exception):  # ffmpeg may be gone already; the file goes
                gen.close()
        self._remove_temp()

    def _remove_temp(self) -> None:
        with contextlib.suppress(FileNotFoundError):
            self.temp_path.unlink()
