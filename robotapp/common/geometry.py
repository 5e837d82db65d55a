"""The one home of the coordinate frames and their geometry (ROS REP 103), shared by the
simulated world's camera, perception, the tracker and guidance, so none can disagree.

Frames: base and world x forward, y left, z up (floor z = 0 under the base); camera
optical frame x right, y down, z forward. With the axes change (columns = optical axes in
the base frame)

    B = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]

and a mount (x, y, z, roll, pitch, yaw) on the base (:class:`~robotapp.common.types.CameraMount`;
pitch > 0 turns the optical axis down):

    R_bo = Rz(yaw) Ry(pitch) Rx(roll) B,   t_bo = (x, y, z)
    p_base = R_bo p_opt + t_bo

and with the odometry pose (x_r, y_r, yaw_r):

    R_wb = Rz(yaw_r),   t_wb = (x_r, y_r, 0),   p_world = R_wb p_base + t_wb.

Pinhole (:class:`~robotapp.common.types.Intrinsics`): a pixel (u, v) with depth Z (optical z,
not ray length) is the point X = (u - cx) Z / fx, Y = (v - cy) Z / fy, Z; and a point
projects to u = fx X / Z + cx, v = fy Y / Z + cy.

All functions are vectorised over (N, 3) row-vector arrays.
"""

from __future__ import annotations

import math

import numpy as np

from robotapp.common.types import CameraMount, Intrinsics, Pose2D

#: Columns: the optical x, y, z axes expressed in the base frame.
BASE_FROM_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def base_from_optical(mount: CameraMount) -> tuple[np.ndarray, np.ndarray]:
    """(R_bo (3, 3), t_bo (3,)) with p_base = R_bo p_opt + t_bo,
    R_bo = Rz(yaw) Ry(pitch) Rx(roll) B, t_bo = (x, y, z) of the mount."""
    rotation = rot_z(mount.yaw) @ rot_y(mount.pitch) @ rot_x(mount.roll) @ BASE_FROM_OPTICAL
    return rotation, np.array([mount.x, mount.y, mount.z], dtype=np.float64)


def world_from_base(odom: Pose2D) -> tuple[np.ndarray, np.ndarray]:
    """(R_wb, t_wb) with p_world = R_wb p_base + t_wb, R_wb = Rz(yaw_r), t_wb = (x_r, y_r, 0)."""
    return rot_z(odom.yaw), np.array([odom.x, odom.y, 0.0], dtype=np.float64)


def world_from_optical(odom: Pose2D, mount: CameraMount) -> tuple[np.ndarray, np.ndarray]:
    """(R_wo (3, 3), c (3,)): p_world = R_wo p_opt + c with R_wo = R_wb R_bo and the optical
    centre c = R_wb t_bo + t_wb in the world frame."""
    r_wb, t_wb = world_from_base(odom)
    r_bo, t_bo = base_from_optical(mount)
    return r_wb @ r_bo, r_wb @ t_bo + t_wb


def world_to_optical(points_world: np.ndarray, odom: Pose2D, mount: CameraMount) -> np.ndarray:
    """(N, 2) or (N, 3) world points (z = 0 when 2-D) -> (N, 3) optical points:
    p_opt = R_wo^T (p_world - c) (:func:`world_from_optical`)."""
    p = np.asarray(points_world, dtype=np.float64).reshape(len(points_world), -1)
    if p.shape[1] == 2:
        p = np.column_stack([p, np.zeros(len(p))])
    rotation, centre = world_from_optical(odom, mount)
    return inverse_transform(p, rotation, centre)


def optical_from_world(odom: Pose2D, mount: CameraMount) -> tuple[np.ndarray, np.ndarray]:
    """(R_ow (3, 3), t_ow (3,)): p_opt = R_ow p_world + t_ow, the inverse of
    :func:`world_from_optical` composed once (for many points per frame):
    R_ow = R_bo^T R_wb^T, t_ow = -R_bo^T (R_wb^T t_wb + t_bo)."""
    r_wb, t_wb = world_from_base(odom)
    r_bo, t_bo = base_from_optical(mount)
    return r_bo.T @ r_wb.T, -r_bo.T @ (r_wb.T @ t_wb + t_bo)


def rot_2d(angles: np.ndarray) -> np.ndarray:
    """(..., 2, 2) rotations of the plane by ``angles`` (radians, any shape):
    Rot(theta) = [[cos theta, -sin theta], [sin theta, cos theta]]."""
    c, s = np.cos(angles), np.sin(angles)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def relative_to(pose: Pose2D, position: tuple[float, float]) -> tuple[float, float]:
    """(distance m, bearing degrees) of a world ``position`` from ``pose``; bearing 0 is
    straight ahead (the heading), positive to the left: (forward, left) = Rz(yaw)^T (p - t)."""
    dx, dy = position[0] - pose.x, position[1] - pose.y
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    forward, left = c * dx + s * dy, -s * dx + c * dy
    return math.hypot(forward, left), math.degrees(math.atan2(left, forward))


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


def backproject_pixels(
    u: np.ndarray, v: np.ndarray, depth: np.ndarray, intrinsics: Intrinsics
) -> np.ndarray:
    """(N, 3) optical points of image points (u, v) (any pixel coordinates, not only a
    depth image's grid) with depths Z: X = (u - cx) Z / fx, Y = (v - cy) Z / fy, Z."""
    return np.stack(
        [
            (u - intrinsics.cx) * depth / intrinsics.fx,
            (v - intrinsics.cy) * depth / intrinsics.fy,
            depth,
        ],
        axis=1,
    )


def transform(points: np.ndarray, rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """q = R p + t for each row p of (N, 3) ``points`` (row form: q = p R^T + t).

    float32 input stays float32, anything else becomes float64."""
    p = np.asarray(points)
    dtype = np.float32 if p.dtype == np.float32 else np.float64
    p = p.reshape(-1, 3).astype(dtype, copy=False)
    return p @ np.asarray(rotation, dtype).T + np.asarray(translation, dtype)


def inverse_transform(
    points: np.ndarray, rotation: np.ndarray, translation: np.ndarray
) -> np.ndarray:
    """p = R^T (q - t) for each row q of (N, 3) ``points``: the inverse of :func:`transform`
    (row form: (q - t) R), in float64."""
    return (np.asarray(points, dtype=np.float64) - translation) @ rotation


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
    rot, t = base_from_optical(mount)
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
