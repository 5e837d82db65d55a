"""Colour encoding of depth images for the detector (paper III-B).

The network's input is the depth image mapped to OpenCV's COLORMAP_JET (RGB order):
``jet_encode`` turns metres into a (H, W, 3) uint8 image through a 256-entry table,
``to_network_input`` into the (1, 3, H, W) float32 blob.

Scaling to the 256 colours (index = round(255 (d - lo) / (hi - lo)), clipped):

- ``"fixed"``: lo, hi = ``min_m``, ``max_m`` (default 0.5-8 m): the same depth always
  has the same colour, frame after frame.
- ``"minmax"``: the authors' images (cv2.normalize NORM_MINMAX over all pixels, no
  reading included as 0): lo = min, hi = max of the frame with invalid pixels counted
  as 0, so in a frame with holes lo = 0. A constant frame maps to index 0.

Invalid pixels (0, negative, NaN, inf) get one fixed colour, by default jet's index 0,
dark blue (0, 0, 128): the colour the authors' min-max images give their no-reading
pixels (they are the minimum of the frame), so a model trained on the MobilityAids
DepthJet images sees holes as it did in training. In ``"fixed"`` mode the nearest
depths (<= min_m) share that colour.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from robotapp.perception.detection.colormap import jet_colormap

#: (256, 3) uint8 RGB: OpenCV COLORMAP_JET, index 0 dark blue, 255 dark red.
JET_LUT = jet_colormap()
#: The default colour of pixels without a reading (jet's index 0, dark blue).
INVALID_RGB = tuple(int(c) for c in JET_LUT[0])


def jet_encode(
    depth_m: np.ndarray,
    mode: Literal["fixed", "minmax"] = "fixed",
    min_m: float = 0.5,
    max_m: float = 8.0,
    invalid_rgb: tuple[int, int, int] = INVALID_RGB,
) -> np.ndarray:
    """(H, W) depth in metres -> (H, W, 3) uint8 RGB jet image (module docstring)."""
    depth = np.asarray(depth_m, dtype=np.float32)
    if depth.ndim != 2:
        raise ValueError(f"expected a 2-D depth image, got shape {depth.shape}")
    valid = np.isfinite(depth) & (depth > 0.0)
    if mode == "fixed":
        if not (np.isfinite(min_m) and np.isfinite(max_m) and max_m > min_m):
            raise ValueError(f"need finite min_m < max_m, got {min_m}, {max_m}")
        lo, hi = float(min_m), float(max_m)
        values = depth
    elif mode == "minmax":
        values = np.where(valid, depth, np.float32(0.0))
        if values.size == 0:
            return np.zeros((*depth.shape, 3), np.uint8)
        lo, hi = float(values.min()), float(values.max())
    else:
        raise ValueError(f"mode must be 'fixed' or 'minmax', got {mode!r}")
    scale = np.float32(255.0 / (hi - lo)) if hi > lo else np.float32(0.0)
    with np.errstate(invalid="ignore"):
        scaled = (values - np.float32(lo)) * scale
        index = np.clip(np.rint(np.nan_to_num(scaled)), 0, 255).astype(np.uint8)
    colour = np.asarray(invalid_rgb, dtype=np.uint8).reshape(3)
    if np.array_equal(colour, JET_LUT[0]):
        index[~valid] = 0  # cheaper than a masked 3-channel write
        return JET_LUT.take(index, axis=0)
    out = JET_LUT.take(index, axis=0)
    out[~valid] = colour
    return out


def to_network_input(
    rgb: np.ndarray, mean: float | np.ndarray = 0.0, scale: float = 1.0, *, bgr: bool = False
) -> np.ndarray:
    """(H, W, 3) uint8 image -> (1, 3, H, W) float32 blob, (pixel - mean) * scale.

    ``mean`` is a scalar or one value per channel in the image's (RGB) order; with
    ``bgr`` the channels are reversed first (Caffe-trained models), and ``mean`` is then
    given in BGR order.
    """
    image = np.asarray(rgb)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) image, got shape {image.shape}")
    if bgr:
        image = image[..., ::-1]
    blob = image.astype(np.float32)
    blob -= np.asarray(mean, dtype=np.float32).reshape(-1)[None, None, :]
    blob *= np.float32(scale)
    return np.ascontiguousarray(blob.transpose(2, 0, 1)[None])
