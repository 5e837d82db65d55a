"""Free distance ahead of the robot, from the depth frame's non-ground points.

The driving corridor is the box in the base frame (x forward, y left, z up, floor at
z = 0) that the robot sweeps when it drives straight ahead:

    C = { p : 0 < x <= r_max, |y| <= w, h_min <= z <= h_max }

with w the corridor's half width (the robot's radius plus a margin), h_min above the
floor (what ground removal left of it, and bumps the base rolls over) and h_max the
robot's height (a lamp or a door frame above it is no obstacle). The clearance is

    c = min { x : p in C }    (None when C holds no point)

the distance from the base's centre to the nearest point in the corridor: what the
navigator slows and stops for (:mod:`robotapp.behaviors.navigation`). One vectorised pass over
the points; no state.

:func:`optical_clearance` takes the depth frame's optical-frame points and the camera
mount: p_base = R_bo p_opt + t_bo (:func:`~robotapp.common.geometry.base_from_optical`),
h_max = the camera's height t_z + :data:`CLEARANCE_ABOVE_CAMERA_M`.
"""

from __future__ import annotations

import numpy as np

from robotapp.common.geometry import base_from_optical, transform
from robotapp.common.types import CameraMount

#: Heights of the corridor (m above the floor, base frame). Lower points are floor or
#: what the base rolls over: CLEARANCE_MIN_HEIGHT_M for the non-ground points (ground
#: removal has taken the floor band already), CLEARANCE_MIN_HEIGHT_NO_GROUND_M for the
#: DSW baseline, which removes no ground (above the floor's depth noise at 3 m). Points
#: more than CLEARANCE_ABOVE_CAMERA_M above the camera (the robot's highest part) pass
#: over the robot.
CLEARANCE_MIN_HEIGHT_M = 0.05
CLEARANCE_MIN_HEIGHT_NO_GROUND_M = 0.10
CLEARANCE_ABOVE_CAMERA_M = 0.10


def corridor_clearance(
    points_base: np.ndarray,
    half_width_m: float,
    min_height_m: float,
    max_height_m: float,
    max_range_m: float,
) -> float | None:
    """The smallest x > 0 of the (N, 3) base-frame ``points_base`` inside the corridor
    |y| <= half_width_m, min_height_m <= z <= max_height_m, x <= max_range_m; None if no
    point is inside. Rows with a NaN never count (every comparison with NaN is False)."""
    p = np.asarray(points_base)
    if p.ndim != 2 or p.shape[0] == 0:
        return None
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    inside = (x > 0.0) & (x <= max_range_m)
    inside &= np.abs(y) <= half_width_m
    inside &= (z >= min_height_m) & (z <= max_height_m)
    ahead = x[inside]
    if ahead.size == 0:
        return None
    return float(ahead.min())


def optical_clearance(
    points_optical: np.ndarray,
    mount: CameraMount,
    half_width_m: float,
    max_range_m: float,
    min_height_m: float,
) -> float | None:
    """:func:`corridor_clearance` of (N, 3) optical-frame points moved into the base frame,
    p_base = R_bo p_opt + t_bo, with h_min = ``min_height_m`` and h_max = t_z +
    :data:`CLEARANCE_ABOVE_CAMERA_M`.

    Only the points with 0 < x_base <= r_max and |y_base| <= w (the first two rows of the
    transform, x_base = R_bo[0] . p + t_bo[0] and y_base = R_bo[1] . p + t_bo[1], two
    matrix-vector products) are moved: the corridor's cheap tests, done first because they
    leave a fraction of the points (a qHD frame at point_step 2: 0.1-0.4 ms instead of
    0.3-0.55 ms)."""
    if len(points_optical) == 0:
        return None
    r_bo, t_bo = base_from_optical(mount)
    dtype = points_optical.dtype
    ahead = points_optical @ r_bo[0].astype(dtype) + dtype.type(t_bo[0])
    side = points_optical @ r_bo[1].astype(dtype) + dtype.type(t_bo[1])
    near = (ahead > 0.0) & (ahead <= max_range_m) & (np.abs(side) <= half_width_m)
    candidates = points_optical.take(np.flatnonzero(near), axis=0)
    return corridor_clearance(
        transform(candidates, r_bo, t_bo),
        half_width_m,
        min_height_m,
        mount.z + CLEARANCE_ABOVE_CAMERA_M,
        max_range_m,
    )
