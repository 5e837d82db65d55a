"""The one definition of the frames' conventions (ROS REP 103), shared by the
simulator's camera and by perception, so the two can never disagree.

Base frame: x forward, y left, z up (floor z = 0 under the base); camera optical
frame: x right, y down, z forward. B = BASE_FROM_OPTICAL maps optical axes to base
axes. The camera mount (:class:`~drivers.types.CameraMount`) gives
p_base = R_bo p_opt + t_bo with R_bo = Rz(yaw) Ry(pitch) Rx(roll) B and
t_bo = (x, y, z); pitch > 0 turns the optical axis down.
"""

from __future__ import annotations

import math

import numpy as np

from drivers.types import CameraMount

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
    """(R_bo (3, 3), t_bo (3,)): p_base = R_bo p_opt + t_bo (module docstring)."""
    rotation = rot_z(mount.yaw) @ rot_y(mount.pitch) @ rot_x(mount.roll) @ BASE_FROM_OPTICAL
    return rotation, np.array([mount.x, mount.y, mount.z], dtype=np.float64)
