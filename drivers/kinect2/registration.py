"""libfreenect2's registration output to depth images in metres, with their intrinsics.

Pure numpy: nothing here imports pylibfreenect2, so all of it is tested without a
device (tests/test_kinect2.py).

Pixel convention (the project's, :class:`~robotapp.common.types.Intrinsics`): integer pixel
centres, a point (X, Y, Z) of the optical frame lands in column u = fx X / Z + cx
and row v = fy Y / Z + cy, pixel u covering [u - 0.5, u + 0.5). libfreenect2's
registration uses the same one: it writes a depth pixel into colour column
round(fx x + cx).

Mirroring: libfreenect2 delivers the colour image, the depth image and the registered
"bigdepth" mirrored left-right, as the sensor sends them; iai_kinect2 flips them
(``cv::flip(..., 1)``) and so does this module: column u of our image is native
column W - 1 - u. The device's camera parameters describe the native image, so after
the flip cx' = W - 1 - cx while fx, fy and cy stay. (iai_kinect2 keeps cx as it is,
which agrees only when cx = (W - 1) / 2; without the flip people would be seen on the
wrong side of the robot.)

qHD from bigdepth (``output = "qhd"``, 960x540, the paper's input):

1. ``bigdepth`` is 1920x1082 float32 millimetres: the colour image with one padding
   row at the top and one at the bottom. Rows 1..1080 are colour rows 0..1079; rows
   0 and 1081 are dropped.
2. The image is flipped left-right (above).
3. Nearest neighbour 2x downscale: qHD pixel (u, v) is the full-HD pixel (2u, 2v).
   So an HD column 2u is exactly qHD column u, and the qHD intrinsics are exactly
   fx / 2, fy / 2, cx' / 2, cy / 2: the matrix iai_kinect2 uses for its qhd images
   (``cameraMatrixLowRes``: the colour matrix with fx, fy, cx, cy halved).

Why nearest neighbour, not a 2x2 reduction: every output value is one measured depth,
so nothing is interpolated across a depth edge (a 2x2 mean at a person's silhouette
invents points in mid-air between the person and the wall behind). The geometry stays
exact with the halved matrix, whereas a 2x2 block is centred on HD 2u + 0.5 and would
need cx_q = (cx' - 0.5) / 2, a quarter pixel off iai_kinect2's matrix. And bigdepth is
already a z-buffer: libfreenect2 paints each depth pixel over a 5x3 window of colour
pixels, keeping the nearest z, so it has no holes inside surfaces for a valid-aware
reduction (the min or the median of the valid pixels of a block) to fill; its holes
are real shadows at depth edges, and a block minimum would only grow the foreground
into them. (iai_kinect2 itself registers the raw depth straight onto the qHD grid with
a z-buffer, without going through full HD; the sampling here gives the same grid and
the same kind of values: one measured depth per pixel, the nearest surface winning.)

SD (``output = "sd"``, 512x424): libfreenect2's undistorted depth image, flipped
left-right, with the depth (IR) camera's parameters, cx' = 511 - cx. Its pixel (x, y)
holds the depth at the ray ((x - cx) / fx, (y - cy) / fy) (libfreenect2's
``distort()``, integer centres); libfreenect2's ``getPointXYZ`` adds half a pixel to
that, an inconsistency of its own that is not followed here.

Validity (:class:`~robotapp.common.types.DepthFrame` contract: no reading = 0, never NaN): a
value is no reading when it is not finite, <= 0, at least ``BIGDEPTH_EMPTY_MM`` (what
libfreenect2 fills bigdepth with where no depth lands), or outside
[min_depth_m, max_depth_m].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from robotapp.common.types import Intrinsics

COLOR_WIDTH, COLOR_HEIGHT = 1920, 1080
#: bigdepth: the colour image plus one padding row at the top and one at the bottom
BIGDEPTH_WIDTH, BIGDEPTH_HEIGHT = 1920, 1082
QHD_WIDTH, QHD_HEIGHT = 960, 540
SD_WIDTH, SD_HEIGHT = 512, 424
#: libfreenect2 initialises bigdepth (its z-buffer) to this many millimetres: no depth here
BIGDEPTH_EMPTY_MM = 65536.0


@dataclass(frozen=True)
class CameraParams:
    """Pinhole parameters of one Kinect camera as the device reports them (pixels of its
    native, mirrored image): ``ColorCameraParams`` (1920x1080) or ``IrCameraParams``
    (512x424)."""

    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        values = (self.fx, self.fy, self.cx, self.cy)
        if not all(isinstance(v, int | float) and math.isfinite(v) for v in values):
            raise ValueError(f"camera parameters must be finite numbers, got {values}")
        if self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"focal lengths must be > 0, got fx={self.fx}, fy={self.fy}")

    @classmethod
    def of(cls, params: Any) -> CameraParams:
        """From any object with ``fx``, ``fy``, ``cx``, ``cy`` (pylibfreenect2's params)."""
        return cls(float(params.fx), float(params.fy), float(params.cx), float(params.cy))


def _flipped(params: CameraParams, width: int, height: int) -> Intrinsics:
    """Intrinsics of the left-right flipped native image: cx' = width - 1 - cx."""
    return Intrinsics(
        width=width,
        height=height,
        fx=params.fx,
        fy=params.fy,
        cx=(width - 1) - params.cx,
        cy=params.cy,
    )


def hd_intrinsics(color: CameraParams) -> Intrinsics:
    """The 1920x1080 colour camera's intrinsics for the flipped image."""
    return _flipped(color, COLOR_WIDTH, COLOR_HEIGHT)


def qhd_intrinsics(color: CameraParams) -> Intrinsics:
    """The 960x540 image of :func:`bigdepth_to_qhd`: the flipped HD intrinsics halved,
    fx / 2, fy / 2, cx' / 2, cy / 2 (exact for qHD pixel (u, v) = HD pixel (2u, 2v))."""
    hd = hd_intrinsics(color)
    return Intrinsics(
        width=QHD_WIDTH,
        height=QHD_HEIGHT,
        fx=hd.fx / 2.0,
        fy=hd.fy / 2.0,
        cx=hd.cx / 2.0,
        cy=hd.cy / 2.0,
    )


def sd_intrinsics(ir: CameraParams) -> Intrinsics:
    """The 512x424 image of :func:`undistorted_to_sd`: the depth camera's parameters,
    flipped (cx' = 511 - cx)."""
    return _flipped(ir, SD_WIDTH, SD_HEIGHT)


def millimetres_to_metres(
    depth_mm: np.ndarray, min_depth_m: float, max_depth_m: float
) -> np.ndarray:
    """float32 metres, 0 where a value is no reading (module docstring: not finite, <= 0,
    >= BIGDEPTH_EMPTY_MM, or outside [min_depth_m, max_depth_m])."""
    mm = np.asarray(depth_mm, dtype=np.float32)
    lo = max(float(min_depth_m) * 1000.0, 0.0)
    hi = min(float(max_depth_m) * 1000.0, BIGDEPTH_EMPTY_MM)
    with np.errstate(invalid="ignore"):
        valid = (mm > 0.0) & (mm >= lo) & (mm <= hi) & (mm < BIGDEPTH_EMPTY_MM)
    return np.where(valid, mm / np.float32(1000.0), np.float32(0.0)).astype(np.float32)


def _check_shape(array: np.ndarray, width: int, height: int, what: str) -> np.ndarray:
    a = np.asarray(array)
    if a.shape != (height, width):
        raise ValueError(
            f"{what} must be {width}x{height} (rows {height}, columns {width}), got shape {a.shape}"
        )
    return a


def bigdepth_to_qhd(bigdepth: np.ndarray, min_depth_m: float, max_depth_m: float) -> np.ndarray:
    """(540, 960) float32 metres from libfreenect2's (1082, 1920) bigdepth in mm: padding
    rows dropped, flipped left-right, qHD (u, v) = HD (2u, 2v), invalid -> 0."""
    big = _check_shape(bigdepth, BIGDEPTH_WIDTH, BIGDEPTH_HEIGHT, "bigdepth")
    hd = big[1 : 1 + COLOR_HEIGHT, ::-1]  # colour rows 0..1079, flipped
    return millimetres_to_metres(hd[::2, ::2], min_depth_m, max_depth_m)


def undistorted_to_sd(
    undistorted: np.ndarray, min_depth_m: float, max_depth_m: float
) -> np.ndarray:
    """(424, 512) float32 metres from libfreenect2's undistorted depth in mm, flipped
    left-right, invalid -> 0."""
    sd = _check_shape(undistorted, SD_WIDTH, SD_HEIGHT, "undistorted depth")
    return millimetres_to_metres(sd[:, ::-1], min_depth_m, max_depth_m)
