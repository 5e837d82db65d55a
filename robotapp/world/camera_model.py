"""The renderer's camera: pose in the world, the grid of cast rays, projection, resampling.

Frames (REP 103): world and base x forward, y left, z up; optical frame x right,
y down, z forward. With B = base_from_optical = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]
(columns: the optical axes in the base frame) and a mount (x, y, z, roll, pitch,
yaw) on a robot at (x_r, y_r, yaw_r):

    R = Rz(yaw_r) Rz(yaw) Ry(pitch) Rx(roll) B     (geometry.world_from_optical)
    c = (x_r, y_r, 0) + Rz(yaw_r) (x, y, z)              (optical centre, world)
    p_opt = R^T (p_world - c)

Ry(pitch) with pitch > 0 turns the optical axis (1, 0, 0) to (cos p, 0, -sin p):
it looks down. Pinhole: u = fx X / Z + cx, v = fy Y / Z + cy; integer (u, v) are
pixel centres, pixel u covers [u - 0.5, u + 0.5).

Ray grid. The Kinect v2 measures 512x424 and its qHD image is that depth
registered and resampled, so the renderer casts one ray per ``step`` x ``step``
output pixels: ``cols = round(width / step)``, ``rows = round(height / step)``;
sample i is the ray through u_i = (i + 0.5) width / cols - 0.5 (the centre of its
block) and output pixel u shows sample floor((u + 0.5) cols / width) (nearest).
Ray directions are (x_n, y_n, 1) in the optical frame, so the hit distance along a
ray is the optical z of the hit point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robotapp.common.types import Intrinsics


@dataclass(frozen=True)
class RayGrid:
    """Cast rays and the nearest-neighbour map from samples to output pixels."""

    intrinsics: Intrinsics
    step: int
    cols: int
    rows: int
    dirs: np.ndarray  # (rows * cols, 3) float32 optical directions with z = 1
    dir_norm: np.ndarray  # (rows * cols,) |dir|
    col_of_px: np.ndarray  # (width,) sample column of each output column
    row_of_px: np.ndarray  # (height,)
    col_first: np.ndarray  # (cols,) first / last output column of each sample column
    col_last: np.ndarray
    row_first: np.ndarray
    row_last: np.ndarray
    weights: np.ndarray  # (rows, cols) output pixels per sample

    @classmethod
    def build(cls, intrinsics: Intrinsics, step: int = 2) -> RayGrid:
        w, h = intrinsics.width, intrinsics.height
        cols, rows = max(1, round(w / step)), max(1, round(h / step))
        u = (np.arange(cols) + 0.5) * w / cols - 0.5
        v = (np.arange(rows) + 0.5) * h / rows - 0.5
        uu, vv = np.meshgrid(
            (u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy
        )
        dirs = np.stack([uu, vv, np.ones_like(uu)], axis=-1).reshape(-1, 3).astype(np.float32)
        col_of_px = np.minimum(((np.arange(w) + 0.5) * cols / w).astype(np.int64), cols - 1)
        row_of_px = np.minimum(((np.arange(h) + 0.5) * rows / h).astype(np.int64), rows - 1)
        ccount = np.bincount(col_of_px, minlength=cols)
        rcount = np.bincount(row_of_px, minlength=rows)
        col_last = np.cumsum(ccount) - 1
        row_last = np.cumsum(rcount) - 1
        return cls(
            intrinsics=intrinsics,
            step=step,
            cols=cols,
            rows=rows,
            dirs=dirs,
            dir_norm=np.linalg.norm(dirs, axis=1),
            col_of_px=col_of_px,
            row_of_px=row_of_px,
            col_first=col_last - ccount + 1,
            col_last=col_last,
            row_first=row_last - rcount + 1,
            row_last=row_last,
            weights=np.outer(rcount, ccount),
        )

    def upsample(self, samples: np.ndarray) -> np.ndarray:
        """(rows, cols) samples -> (height, width) output image, nearest neighbour."""
        return samples.take(self.col_of_px, axis=1).take(self.row_of_px, axis=0)

    def sample_box(self, box: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
        """Sample (c0, r0, c1, r1), inclusive, whose pixels cover an output pixel box."""
        x0, y0, x1, y1 = box
        return (
            int(self.col_of_px[x0]),
            int(self.row_of_px[y0]),
            int(self.col_of_px[x1]),
            int(self.row_of_px[y1]),
        )

    def pixel_box(self, c0: int, r0: int, c1: int, r1: int) -> tuple[int, int, int, int]:
        """Output pixel box (xmin, ymin, xmax, ymax), inclusive, shown by samples c0..c1, r0..r1."""
        return (
            int(self.col_first[c0]),
            int(self.row_first[r0]),
            int(self.col_last[c1]),
            int(self.row_last[r1]),
        )


def projected_box(
    points_opt: np.ndarray, intrinsics: Intrinsics, near: float = 0.01
) -> tuple[int, int, int, int] | None:
    """Inclusive pixel box of the projections of the points with z > ``near``, clipped
    to the image; None if no such point or the box misses the image."""
    front = points_opt[points_opt[:, 2] > near]
    if len(front) == 0:
        return None
    u = intrinsics.fx * front[:, 0] / front[:, 2] + intrinsics.cx
    v = intrinsics.fy * front[:, 1] / front[:, 2] + intrinsics.cy
    x0, x1 = math.floor(u.min() + 0.5), math.floor(u.max() + 0.5)
    y0, y1 = math.floor(v.min() + 0.5), math.floor(v.max() + 0.5)
    w, h = intrinsics.width, intrinsics.height
    if x1 < 0 or y1 < 0 or x0 >= w or y0 >= h:
        return None
    return max(x0, 0), max(y0, 0), min(x1, w - 1), min(y1, h - 1)
