"""Where a floor position lies in the depth camera's view (for the tracker's HMM).

A world (odometry-frame) point p_w on the floor goes to the optical frame by the
inverse of the robot pose (x_r, y_r, yaw_r) and of the camera mount:

    p_b = R_wb^T (p_w - t_wb),   p_o = R_bo^T (p_b - t_bo)

and projects to u = fx X / Z + cx (the intrinsics of the frame, never a fixed image
width). A person standing at p_w is *in the field of view* when

    min_range_m <= Z <= max_range_m   and
    band + fx r / Z <= u <= W - band - fx r / Z

with W the image width, r the body's half width, and band the columns without depth at
that side: the whole body is inside the columns that have depth. The bands follow from
the camera, measured on each frame (:func:`empty_side_columns`: the Kinect v2's
registered qHD depth has none in about 10 % of the width at each side, 100 px of 960; a
Kinect v1 or the depth camera itself has none), at least ``edge_band_fraction`` W
(a configured floor, 0 by default).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robotapp.common.geometry import optical_from_world, project, transform
from robotapp.common.types import CameraMount, Intrinsics, Pose2D


class FloorProjector:
    """World floor points -> image pixels for one frame, the transform computed once:
    p_o = A p_w + b with A = R_bo^T R_wb^T and b = -R_bo^T (R_wb^T t_wb + t_bo)
    (:func:`~robotapp.common.geometry.optical_from_world`), then the pinhole
    (:func:`~robotapp.common.geometry.project`)."""

    def __init__(self, intrinsics: Intrinsics, mount: CameraMount, odom: Pose2D) -> None:
        self.intrinsics = intrinsics
        self.a, self.b = optical_from_world(odom, mount)

    def optical(self, points_world: np.ndarray) -> np.ndarray:
        """(N, 2) floor points (z = 0) or (N, 3) points -> (N, 3) optical points."""
        p = np.asarray(points_world, dtype=np.float64).reshape(len(points_world), -1)
        if p.shape[1] == 2:  # z = 0: the first two columns of A
            return p @ self.a[:, :2].T + self.b
        return transform(p, self.a, self.b)

    def pixels(self, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(u, v, Z) of (N, 2) floor points; u, v NaN where Z <= 0."""
        opt = self.optical(points_world)
        u, v = project(opt, self.intrinsics)
        return u, v, opt[:, 2]


@dataclass(frozen=True)
class FieldOfView:
    """The camera's view of the floor for one frame (module docstring)."""

    intrinsics: Intrinsics
    mount: CameraMount
    odom: Pose2D
    min_range_m: float = 0.5
    max_range_m: float = 8.0
    edge_band_fraction: float = 0.0
    body_half_width_m: float = 0.25
    #: (left, right) columns without depth measured on the frame (:func:`empty_side_columns`)
    band_px: tuple[float, float] = (0.0, 0.0)

    def project(self, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(u (N,), Z (N,)) of floor points: image column and optical depth."""
        u, _, z = FloorProjector(self.intrinsics, self.mount, self.odom).pixels(points_world)
        return u, z

    def contains(self, points_world: np.ndarray) -> np.ndarray:
        """(N,) bool: the person standing at each floor point is in view."""
        if len(points_world) == 0:
            return np.zeros(0, bool)
        return self.contains_pixels(*self.project(points_world))

    def contains_pixels(self, u: np.ndarray, z: np.ndarray) -> np.ndarray:
        """:meth:`contains` from already projected columns ``u`` and depths ``z``."""
        width = float(self.intrinsics.width)
        floor = self.edge_band_fraction * width
        left, right = max(floor, self.band_px[0]), max(floor, self.band_px[1])
        with np.errstate(divide="ignore", invalid="ignore"):
            margin = self.intrinsics.fx * self.body_half_width_m / z
            inside = (
                (z >= self.min_range_m)
                & (z <= self.max_range_m)
                & (u >= left + margin)
                & (u <= width - right - margin)
            )
        return np.asarray(inside & np.isfinite(u))


def empty_side_columns(depth: np.ndarray) -> tuple[int, int]:
    """(left, right): how many columns at each side of ``depth`` hold no reading (> 0) in
    any row: the camera's blind bands (a frame with no reading at all: (0, 0), nothing
    known). Every second row is looked at (a band is a whole column)."""
    cols = np.flatnonzero((depth[::2] > 0).any(axis=0))
    if cols.size == 0:
        return 0, 0
    return int(cols[0]), int(depth.shape[1] - 1 - cols[-1])
