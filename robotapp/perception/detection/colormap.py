"""The jet colour map, shared by the dataset writer (DepthJet images) and the
detector's input encoding (robotapp.perception.detection.encoding)."""

from __future__ import annotations

import functools

import numpy as np


@functools.cache
def _table() -> np.ndarray:
    f32 = np.float32
    x = np.arange(256, dtype=f32) * (f32(1.0) / f32(255))  # OpenCV's linspace(0, 1, 256)
    dx = x[1:] - x[:-1]
    channels = []
    for centre in (3.0, 2.0, 1.0):
        y = np.clip(1.5 - np.abs(4.0 * (np.arange(256) / 255.0) - centre), 0.0, 1.0).astype(f32)
        lut = y.copy()
        lut[1:] = y[:-1] + (dx * (y[1:] - y[:-1])) / dx  # interp1 at the points themselves
        channels.append(np.rint(lut * f32(255)))
    table = np.clip(np.stack(channels, axis=1), 0, 255).astype(np.uint8)
    table.setflags(write=False)
    return table


def jet_colormap() -> np.ndarray:
    """OpenCV's COLORMAP_JET as a (256, 3) uint8 RGB table (read-only).

    The piecewise-linear jet (GNU Octave's, which OpenCV copies): for x = i / 255,
    r = clip(1.5 - |4x - 3|), g = clip(1.5 - |4x - 2|), b = clip(1.5 - |4x - 1|),
    computed in float32 the way OpenCV builds its table (a linear interpolation of
    the 256 points at themselves, then x 255 and rounding half to even), so that
    the entries that land on .5 round as OpenCV's do: equal to cv2.applyColorMap.
    """
    return _table()
