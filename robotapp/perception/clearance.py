"""Free distance ahead of the robot, from the depth frame's non-ground points.

The driving corridor is the box in the base frame (x forward, y left, z up, floor at
z = 0) that the robot sweeps when it drives straight ahead:

    C = { p : 0 < x <= r_max, |y| <= w, h_min <= z <= h_max }

with w the corridor's half width (the robot's radius plus a margin), h_min above the
floor (what ground removal left of it, and bumps the base rolls over) and h_max the
robot's height (a lamp or a door frame above it is no obstacle). The clearance is

    c = min { x : p in C }    (None when C holds no point)

the distance from the base's centre to the nearest point in the corridor: what the
navigator slows and stops for (:mod:`behaviors.navigation`). One vectorised pass over
the points; no state.
"""

from __future__ import annotations

import numpy as np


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
