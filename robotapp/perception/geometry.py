"""Camera geometry for the region proposals: depth image -> points, frame changes, floor.

Frames (REP 103): base and world x forward, y left, z up (floor z = 0); camera optical
frame x right, y down, z forward. With the axes change (columns = optical axes in the
base frame)

    B = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]

and a mount (x, y, z, roll, pitch, yaw) on the base, the same convention as the
simulator (:func:`drivers.sim.camera_model.camera_pose`):

    R_bo = Rz(yaw) Ry(pitch) Rx(roll) B,   t_bo = (x, y, z)
    p_base = R_bo p_opt + t_bo

and with the odometry pose (x_r, y_r, yaw_r):

    R_wb = Rz(yaw_r),   t_wb = (x_r, y_r, 0),   p_world = R_wb p_base + t_wb.

Pinhole (:class:`drivers.types.Intrinsics`): a pixel (u, v) with depth Z (optical z,
not ray length) is the point X = (u - cx) Z / fx, Y = (v - cy) Z / fy, Z; and a point
projects to u = fx X / Z + cx, v = fy Y / Z + cy.

All functions are vectorised over (N, 3) row-vector arrays.
"""

from __future__ import annotations

import numpy as np

from drivers.frames import base_from_optical, rot_z
from drivers.types import CameraMount, Intrinsics, Pose2D


def backproject(
    depth: np.ndarray, intrinsics: Intrinsics, step: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Valid pixels of a depth image as optical-frame points.

    Samples pixels (u, v) with u = 0, step, 2 step, ... and v likewise; a pixel is valid
    if its depth Z is finite and Z > 0 (NaN, inf, 0 and negative values are no reading).
    Returns ``points`` (N, 3) float32 with X = (u - cx) Z / fx, Y = (v - cy) Z / fy, Z,
    and ``pixels`` (N, 2) int32 (u, v), in row-major order. A non-2-D input or an
    empty image gives N = 0.
    """
    step = max(1, int(step))
    empty = np.zeros((0, 3), np.float32), np.zeros((0, 2), np.int32)
    d = np.asarray(depth)
    if d.ndim != 2 or d.size == 0:
        return empty
    sub = d[::step, ::step].astype(np.float32, copy=False)
    flat = sub.ravel()
    with np.errstate(invalid="ignore"):
        idx = np.flatnonzero((flat > 0) & (flat < np.inf))  # NaN compares False
    if idx.size == 0:
        return empty
    width = sub.shape[1]
    rows = idx // width
    cols = idx - rows * width
    z = flat[idx]
    # per-column and per-row normalised coordinates, looked up instead of recomputed
    xn = ((np.arange(width) * step - intrinsics.cx) / intrinsics.fx).astype(np.float32)
    yn = ((np.arange(sub.shape[0]) * step - intrinsics.cy) / intrinsics.fy).astype(np.float32)
    points = np.empty((idx.size, 3), np.float32)
    points[:, 0] = xn[cols] * z
    points[:, 1] = yn[rows] * z
    points[:, 2] = z
    pixels = np.empty((idx.size, 2), np.int32)
    pixels[:, 0] = cols * step
    pixels[:, 1] = rows * step
    return points, pixels


def optical_to_base_matrix(mount: CameraMount) -> tuple[np.ndarray, np.ndarray]:
    """(R_bo (3, 3), t_bo (3,)) with p_base = R_bo p_opt + t_bo,
    R_bo = Rz(yaw) Ry(pitch) Rx(roll) B, t_bo = (x, y, z) of the mount."""
    return base_from_optical(mount)


def base_to_world_matrix(odom: Pose2D) -> tuple[np.ndarray, np.ndarray]:
    """(R_wb, t_wb) with p_world = R_wb p_base + t_wb, R_wb = Rz(yaw_r), t_wb = (x_r, y_r, 0)."""
    return rot_z(odom.yaw), np.array([odom.x, odom.y, 0.0], dtype=np.float64)


def transform(points: np.ndarray, rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """q = R p + t for each row p of (N, 3) ``points`` (row form: q = p R^T + t).

    float32 input stays float32, anything else becomes float64."""
    p = np.asarray(points)
    dtype = np.float32 if p.dtype == np.float32 else np.float64
    p = p.reshape(-1, 3).astype(dtype, copy=False)
    return p @ np.asarray(rotation, dtype).T + np.asarray(translation, dtype)


def project(points_optical: np.ndarray, intrinsics: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """(u, v) float arrays with u = fx X / Z + cx, v = fy Y / Z + cy; NaN where Z <= 0."""
    p = np.asarray(points_optical, dtype=np.float64).reshape(-1, 3)
    z = p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(z > 0, 1.0 / z, np.nan)
    return intrinsics.fx * p[:, 0] * inv + intrinsics.cx, intrinsics.fy * p[
        :, 1
    ] * inv + intrinsics.cy


def floor_plane_from_mount(mount: CameraMount) -> tuple[np.ndarray, float]:
    """The calibrated floor z_base = 0 in the optical frame: (n (3,), d) with n . p + d = 0.

    z_base = r3 . p_opt + t_z where r3 is the third row of R_bo, so n = r3 (a unit
    vector pointing up, away from the floor) and d = t_z = mount height. Then
    h(p) = n . p + d is a point's height above the floor.
    """
    rot, t = optical_to_base_matrix(mount)
    return rot[2].copy(), float(t[2])


def height_above_plane(points_optical: np.ndarray, plane: tuple[np.ndarray, float]) -> np.ndarray:
    """h = n . p + d for each point: signed distance to the plane (n unit), > 0 above it."""
    n, d = plane
    p = np.asarray(points_optical).reshape(-1, 3)
    return p @ np.asarray(n, p.dtype if p.dtype == np.float32 else np.float64) + d


def finite_rows(points: np.ndarray) -> np.ndarray:
    """(N,) bool: the rows of an (N, 3) array whose three values are all finite.

    np.isfinite(points @ 1): a non-finite value makes the row's sum non-finite (inf -
    inf is NaN), and the product runs as one BLAS call, far quicker than
    ``np.isfinite(points).all(axis=1)``'s reduction along the short axis.
    """
    with np.errstate(invalid="ignore", over="ignore"):
        return np.isfinite(points @ np.ones(points.shape[1], dtype=points.dtype))
