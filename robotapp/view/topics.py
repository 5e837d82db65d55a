"""The Foxglove topics' coordinate frames and the camera's messages, as ROS tools expect.

Frames (REP 103 / REP 105, :mod:`robotapp.common.geometry`):

- ``odom`` (:data:`ODOM_FRAME`): the odometry (world) frame, x forward at home, z up;
- ``base_link`` (:data:`BASE_FRAME`): the robot, x forward, y left, z up, on the floor;
- ``camera_depth_optical_frame`` (:data:`OPTICAL_FRAME`): the depth camera's optical
  frame, x right, y down, z forward (the viewing direction), at the optical centre.

``/tf`` carries ``odom -> base_link`` (the frame's odometry) and ``base_link ->
camera_depth_optical_frame`` (the mount: ``R_bo``, ``t_bo`` of
:func:`~robotapp.common.geometry.base_from_optical`). The camera's images (``/depth``,
``/depth/raw``) and their calibration (``/depth/camera_info``) are in the optical frame.

The builders here take the foxglove-sdk messages module ``m`` (``foxglove.messages``) so
that importing this module needs no optional package.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from robotapp.common.geometry import base_from_optical
from robotapp.common.types import DepthFrame, Intrinsics

ODOM_FRAME = "odom"
BASE_FRAME = "base_link"
OPTICAL_FRAME = "camera_depth_optical_frame"

#: the raw depth's encoding: millimetres as little-endian uint16, 0 = no reading
DEPTH_ENCODING = "16UC1"
#: the calibration's distortion model (a registered depth image: no distortion)
DISTORTION_MODEL = "plumb_bob"

#: topic -> the foxglove schema it carries (what the live view serves and an MCAP holds)
TOPIC_SCHEMAS: dict[str, str] = {
    "/view": "foxglove.CompressedImage",
    "/depth": "foxglove.CompressedImage",
    "/depth/camera_info": "foxglove.CameraCalibration",
    "/depth/raw": "foxglove.RawImage",
    "/depth/annotations": "foxglove.ImageAnnotations",
    "/map": "foxglove.SceneUpdate",
    "/tf": "foxglove.FrameTransforms",
    "/guidance": "foxglove.Log",
}


def quaternion_from_matrix(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a 3x3 rotation matrix (Shepperd's method: the largest of the four
    candidates' squares is taken, so it is stable for every rotation); w >= 0."""
    r = np.asarray(rotation, dtype=np.float64)
    trace = r[0, 0] + r[1, 1] + r[2, 2]
    if trace > 0:
        s = 2.0 * math.sqrt(1.0 + trace)
        w, x = 0.25 * s, (r[2, 1] - r[1, 2]) / s
        y, z = (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        w, x = (r[2, 1] - r[1, 2]) / s, 0.25 * s
        y, z = (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        w, x = (r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s
        y, z = 0.25 * s, (r[1, 2] + r[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        w, x = (r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s
        y, z = (r[1, 2] + r[2, 1]) / s, 0.25 * s
    q = np.array([x, y, z, w])
    q /= np.linalg.norm(q)
    if q[3] < 0:
        q = -q
    return float(q[0]), float(q[1]), float(q[2]), float(q[3])


def depth_millimetres(depth: np.ndarray) -> np.ndarray:
    """Metres (float, 0 / NaN / inf / negative = no reading) -> the ``16UC1`` image:
    rounded millimetres as little-endian uint16, 0 where there is no reading, readings
    clipped to 1..65535 mm (so a reading never becomes "no reading")."""
    d = np.asarray(depth, dtype=np.float32)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(d) & (d > 0)
    mm = np.rint(np.where(valid, d, 0.0) * 1000.0)
    mm = np.where(valid, np.clip(mm, 1, 65535), 0)
    return mm.astype("<u2")


def _quaternion(m: Any, q: tuple[float, float, float, float]) -> Any:
    return m.Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])


def frame_transforms(m: Any, frame: DepthFrame, stamp: Any) -> Any:
    """``/tf``: odom -> base_link (the odometry pose) and base_link -> the optical frame
    (the mount)."""
    pose = frame.odom
    odom_base = m.FrameTransform(
        timestamp=stamp,
        parent_frame_id=ODOM_FRAME,
        child_frame_id=BASE_FRAME,
        translation=m.Vector3(x=float(pose.x), y=float(pose.y), z=0.0),
        rotation=_quaternion(m, (0.0, 0.0, math.sin(pose.yaw / 2), math.cos(pose.yaw / 2))),
    )
    rotation, translation = base_from_optical(frame.mount)
    base_optical = m.FrameTransform(
        timestamp=stamp,
        parent_frame_id=BASE_FRAME,
        child_frame_id=OPTICAL_FRAME,
        translation=m.Vector3(
            x=float(translation[0]), y=float(translation[1]), z=float(translation[2])
        ),
        rotation=_quaternion(m, quaternion_from_matrix(rotation)),
    )
    return m.FrameTransforms(transforms=[odom_base, base_optical])


def camera_calibration(m: Any, intrinsics: Intrinsics, stamp: Any) -> Any:
    """``/depth/camera_info``: the pinhole model of the depth image (row-major K, R, P;
    plumb_bob with zero coefficients: the image is already undistorted)."""
    fx, fy = float(intrinsics.fx), float(intrinsics.fy)
    cx, cy = float(intrinsics.cx), float(intrinsics.cy)
    return m.CameraCalibration(
        timestamp=stamp,
        frame_id=OPTICAL_FRAME,
        width=int(intrinsics.width),
        height=int(intrinsics.height),
        distortion_model=DISTORTION_MODEL,
        D=[0.0] * 5,
        K=[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        R=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        P=[fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    )


def raw_depth(m: Any, frame: DepthFrame, stamp: Any) -> Any | None:
    """``/depth/raw``: the frame's depth as a ``16UC1`` RawImage in the optical frame
    (None for a depth that is not an image)."""
    mm = depth_millimetres(frame.depth)
    if mm.ndim != 2:
        return None
    height, width = mm.shape
    return m.RawImage(
        timestamp=stamp,
        frame_id=OPTICAL_FRAME,
        width=int(width),
        height=int(height),
        encoding=DEPTH_ENCODING,
        step=int(width) * 2,
        data=mm.tobytes(),
    )
