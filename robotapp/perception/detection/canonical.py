"""The canonical camera: any depth frame re-projected into the camera the detector was
trained with (its intrinsics in the model's metadata), never stretched.

Both cameras are pinholes with the same optical centre and axes (no rotation), so a pixel's
ray maps exactly, one axis at a time (u = fx X / Z + cx in each camera):

    u' = cx' + fx' (u - cx) / fx,      v' = cy' + fy' (v - cy) / fy

(primed: canonical) and back, u = cx + fx (u' - cx') / fx'. Pixel j's centre is u = j (the
convention of ``cx = (W - 1) / 2``).

The canonical image is built by inverse mapping: canonical pixel (i, j) takes the depth of
the source pixel nearest to its centre's ray, (round(v(i)), round(u(j))); it is 0 ("no
reading") where that ray leaves the source's field of view (the nearest pixel is outside
the source image). Depth is never averaged: a pixel keeps one measured depth, so no false
depth appears across a depth edge. Where the source is finer than the canonical image
(fx > fx': several source pixels per canonical pixel) and the nearest sample is a hole,
the nearest valid one of the (up to) four source pixels around the ray is taken instead.

Boxes map with the same per-axis affine map (:meth:`CanonicalMap.to_canonical`,
:meth:`CanonicalMap.to_source`), exactly invertible. Fast R-CNN's box decoding is
covariant with a per-axis scale and shift, so decoding a ROI in the source's pixels gives
the box that decoding its canonical image gives, mapped back.

The maps are separable, so the image is one gather with a row and a column index vector;
:meth:`CanonicalMap.input_indices` composes them with the nearest resize to the network's
input (canonical pixel floor((k + 0.5) W' / W_in)), so the canonical image itself is never
built at full size.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from robotapp.common.types import Intrinsics

#: Two cameras whose intrinsics differ by less than this (pixels) are the same camera.
SAME_CAMERA_PX = 1e-6


def same_camera(a: Intrinsics, b: Intrinsics) -> bool:
    """Same size and intrinsics (to :data:`SAME_CAMERA_PX`): no resampling needed."""
    return (a.width, a.height) == (b.width, b.height) and all(
        abs(x - y) <= SAME_CAMERA_PX for x, y in zip(_k(a), _k(b), strict=True)
    )


def _k(i: Intrinsics) -> tuple[float, float, float, float]:
    return (i.fx, i.fy, i.cx, i.cy)


def _check(name: str, i: Intrinsics) -> None:
    if i.width < 1 or i.height < 1:
        raise ValueError(f"{name} camera: size {i.width}x{i.height} must be positive")
    if not (i.fx > 0 and i.fy > 0) or not all(np.isfinite(_k(i))):
        raise ValueError(f"{name} camera: fx {i.fx}, fy {i.fy} must be finite and > 0")


@dataclass(frozen=True)
class CanonicalMap:
    """The re-projection from ``source`` to ``canonical`` (module docstring)."""

    source: Intrinsics
    canonical: Intrinsics

    def __post_init__(self) -> None:
        _check("source", self.source)
        _check("canonical", self.canonical)

    @property
    def identity(self) -> bool:
        """The source is the canonical camera: nothing to resample."""
        return same_camera(self.source, self.canonical)

    # -- coordinates ---------------------------------------------------------------
    def axis_maps(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """((a_u, b_u), (a_v, b_v)) with u' = a_u u + b_u, v' = a_v v + b_v."""
        s, c = self.source, self.canonical
        a_u, a_v = c.fx / s.fx, c.fy / s.fy
        return (a_u, c.cx - a_u * s.cx), (a_v, c.cy - a_v * s.cy)

    def to_canonical(self, boxes: np.ndarray) -> np.ndarray:
        """(N, 4) boxes (x1, y1, x2, y2) in source pixels -> canonical pixels."""
        (au, bu), (av, bv) = self.axis_maps()
        b = np.asarray(boxes, np.float64).reshape(-1, 4)
        return b * np.array([au, av, au, av]) + np.array([bu, bv, bu, bv])

    def to_source(self, boxes: np.ndarray) -> np.ndarray:
        """(N, 4) boxes in canonical pixels -> source pixels (the inverse of
        :meth:`to_canonical`)."""
        (au, bu), (av, bv) = self.axis_maps()
        b = np.asarray(boxes, np.float64).reshape(-1, 4)
        return (b - np.array([bu, bv, bu, bv])) / np.array([au, av, au, av])

    # -- sampling ------------------------------------------------------------------
    @staticmethod
    def _source_axis(
        canon_px: np.ndarray, a: float, b: float, size: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """(nearest, other) source indices of canonical pixel centres ``canon_px``
        (u = (u' - b) / a), -1 outside [0, size): ``other`` is the neighbour on the other
        side of the ray (for the hole fill)."""
        u = (np.asarray(canon_px, np.float64) - b) / a
        near = np.floor(u + 0.5).astype(np.intp)
        other = np.where(u >= near, near + 1, near - 1)
        near = np.where((near >= 0) & (near < size), near, -1)
        other = np.where((other >= 0) & (other < size), other, near)
        return near, np.where(near < 0, -1, other)

    def indices(self, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, ...]:
        """Source (row, other row, col, other col) indices of canonical pixels at rows
        ``rows`` and columns ``cols`` (canonical pixel indices, may be fractional), -1
        where the ray leaves the source image."""
        (au, bu), (av, bv) = self.axis_maps()
        r, r2 = self._source_axis(rows, av, bv, self.source.height)
        c, c2 = self._source_axis(cols, au, bu, self.source.width)
        return r, r2, c, c2

    @cached_property
    def fills_holes(self) -> bool:
        """Several source pixels per canonical pixel on an axis (the hole fill is on)."""
        return self.source.fx > self.canonical.fx or self.source.fy > self.canonical.fy

    def sample(self, depth: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """The depth of the canonical pixels on the grid ``rows`` x ``cols`` (module
        docstring: nearest sample, 0 outside the source's view, hole fill when finer)."""
        if depth.shape[:2] != (self.source.height, self.source.width):
            raise ValueError(
                f"depth is {depth.shape[1]}x{depth.shape[0]}, the source camera "
                f"{self.source.width}x{self.source.height}"
            )
        r, r2, c, c2 = self.indices(rows, cols)
        inside = (r >= 0)[:, None] & (c >= 0)[None, :]
        out = depth[np.maximum(r, 0)[:, None], np.maximum(c, 0)[None, :]]
        if self.fills_holes:
            for rr, cc in ((r, c2), (r2, c), (r2, c2)):
                hole = out == 0
                if not hole.any():
                    break
                alt = depth[np.maximum(rr, 0)[:, None], np.maximum(cc, 0)[None, :]]
                out = np.where(hole, alt, out)
        return np.where(inside, out, np.zeros((), depth.dtype))

    def resample(self, depth: np.ndarray) -> np.ndarray:
        """The full canonical depth image (H', W') of ``depth`` (the source's)."""
        if self.identity:
            return depth
        c = self.canonical
        return self.sample(depth, np.arange(c.height), np.arange(c.width))

    def resample_to_input(self, depth: np.ndarray, height: int, width: int) -> np.ndarray:
        """The canonical image nearest-resized to (height, width) in one gather: input
        pixel (k, l) is canonical pixel (floor((k + 0.5) H' / height), floor((l + 0.5)
        W' / width)) (:func:`~robotapp.perception.detection.detector.resize_nearest`)."""
        c = self.canonical
        rows = np.minimum(
            ((np.arange(height) + 0.5) * (c.height / height)).astype(np.intp), c.height - 1
        )
        cols = np.minimum(
            ((np.arange(width) + 0.5) * (c.width / width)).astype(np.intp), c.width - 1
        )
        return self.sample(depth, rows, cols)

    def input_geometry(self, height: int, width: int) -> InputGeometry:
        """Where source pixels lie in a (height, width) network input made from the
        canonical image by the nearest resize: u_in = (W_in / W') u'(u), likewise v."""
        (au, bu), (av, bv) = self.axis_maps()
        su, sv = width / self.canonical.width, height / self.canonical.height
        return InputGeometry(
            self.source.height, self.source.width, au * su, bu * su, av * sv, bv * sv
        )


@dataclass(frozen=True)
class InputGeometry:
    """How the pixels of a depth image of ``height`` x ``width`` lie in the network's
    input: u_in = a_u u + b_u, v_in = a_v v + b_v (a plain resize: b = 0; through the
    canonical camera: :meth:`CanonicalMap.input_geometry`)."""

    height: int
    width: int
    a_u: float
    b_u: float
    a_v: float
    b_v: float

    @classmethod
    def resize(cls, height: int, width: int, in_height: int, in_width: int) -> InputGeometry:
        """A (height, width) image resized to (in_height, in_width): a = W_in / W, b = 0."""
        return cls(height, width, in_width / width, 0.0, in_height / height, 0.0)

    def to_input(self, boxes: np.ndarray) -> np.ndarray:
        """(N, 4) float32 boxes in the image's pixels -> the input's pixels."""
        a = np.array([self.a_u, self.a_v, self.a_u, self.a_v], np.float32)
        b = np.array([self.b_u, self.b_v, self.b_u, self.b_v], np.float32)
        return np.asarray(boxes, np.float32).reshape(-1, 4) * a + b
