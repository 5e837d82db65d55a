"""The camera mount from the floor in the depth (``robotapp import ... --mount auto``).

For each of the first frames:

1. Back-project every ``step``-th pixel (:func:`robotapp.common.geometry.backproject`),
   keeping depths of 0.3-10 m, at most ``max_points`` points.
2. RANSAC (open3d ``segment_plane``, inlier distance ``distance_m``) finds the largest
   plane; it is refit by least squares on its inliers (n = the smallest principal axis,
   turned to point up, towards optical -y; d = -n . mean, so that h(p) = n . p + d is the
   height above the plane and d the camera's height above it). A plane is a floor
   candidate when its normal is within ``max_tilt_deg`` of optical -y (the camera roughly
   level) and the camera is above it (d > 0.1 m); otherwise (a wall, a ceiling) its inliers
   are removed and RANSAC runs again, up to ``attempts`` planes. The candidate with the
   most inliers is the floor.
3. The floor's normal n in the optical frame is the third row of R_bo
   (:func:`~robotapp.common.geometry.floor_plane_from_mount`); with yaw 0,
   n = (-cos(pitch) sin(roll), -cos(pitch) cos(roll), -sin(pitch)), so
   pitch = asin(-n_z), roll = atan2(-n_x, -n_y), and the height is d.

The mount is the median of the frames' heights, pitches and rolls; x, y and yaw stay 0
(the floor does not show them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robotapp.common.geometry import backproject
from robotapp.common.types import CameraMount, Intrinsics

UP_OPTICAL = np.array([0.0, -1.0, 0.0])


@dataclass(frozen=True)
class FloorConfig:
    """Parameters of :func:`floor_plane` (module docstring)."""

    step: int = 4
    max_points: int = 40000
    min_depth_m: float = 0.3
    max_depth_m: float = 10.0
    distance_m: float = 0.03
    iterations: int = 500
    max_tilt_deg: float = 45.0
    min_inliers: int = 200
    attempts: int = 4
    seed: int = 0


@dataclass(frozen=True)
class FloorPlane:
    """A floor found in one frame: ``normal`` (3,) optical frame, pointing up, ``height_m``
    (d), ``inliers``."""

    normal: np.ndarray
    height_m: float
    inliers: int

    def mount(self) -> CameraMount:
        return mount_from_floor(self.normal, self.height_m)


@dataclass(frozen=True)
class MountEstimate:
    """The mount found on ``frames`` frames (of ``tried``) and the spread of the frames'
    values (max - min): ``height_spread_m``, ``pitch_spread_deg``, ``roll_spread_deg``."""

    mount: CameraMount
    frames: int
    tried: int
    inliers: int
    height_spread_m: float
    pitch_spread_deg: float
    roll_spread_deg: float

    def describe(self) -> str:
        return (
            f"RANSAC floor in {self.frames} of the first {self.tried} frames "
            f"(median {self.inliers} inliers; spread height {self.height_spread_m * 100:.1f} cm,"
            f" pitch {self.pitch_spread_deg:.2f} deg, roll {self.roll_spread_deg:.2f} deg)"
        )


def mount_from_floor(normal: np.ndarray, height_m: float) -> CameraMount:
    """The mount (z, pitch, roll; x = y = yaw = 0) of a camera that sees the floor with the
    up-pointing unit ``normal`` (optical frame) at ``height_m`` below it."""
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    pitch = math.asin(max(-1.0, min(1.0, -float(n[2]))))
    roll = math.atan2(-float(n[0]), -float(n[1]))
    return CameraMount(z=float(height_m), pitch=pitch, roll=roll)


def _refit(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares plane through ``points``: (n up, towards optical -y; d = -n . mean)."""
    mean = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - mean, full_matrices=False)
    n = vt[-1]
    if np.dot(n, UP_OPTICAL) < 0:
        n = -n
    return n, float(-np.dot(n, mean))


def _points(depth: np.ndarray, intrinsics: Intrinsics, config: FloorConfig) -> np.ndarray:
    points, _ = backproject(depth, intrinsics, config.step)
    z = points[:, 2]
    points = points[(z >= config.min_depth_m) & (z <= config.max_depth_m)]
    if len(points) > config.max_points:
        points = points[:: math.ceil(len(points) / config.max_points)]
    return np.ascontiguousarray(points, dtype=np.float64)


def floor_plane(
    depth: np.ndarray, intrinsics: Intrinsics, config: FloorConfig | None = None
) -> FloorPlane | None:
    """The floor of one depth image (metres, 0 = no reading), or None when no plane of it
    qualifies (module docstring, steps 1-2)."""
    import open3d as o3d

    config = config or FloorConfig()
    points = _points(depth, intrinsics, config)
    o3d.utility.random.seed(int(config.seed))
    cos_tilt = math.cos(math.radians(config.max_tilt_deg))
    best: FloorPlane | None = None
    for _ in range(config.attempts):
        if len(points) < max(3, config.min_inliers):
            break
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
        _, found = cloud.segment_plane(config.distance_m, 3, config.iterations)
        index = np.asarray(found, dtype=np.int64)
        if len(index) < config.min_inliers:
            break
        n, d = _refit(points[index])
        if np.dot(n, UP_OPTICAL) >= cos_tilt and d > 0.1:
            inliers = points[np.abs(points @ n + d) <= config.distance_m]
            n, d = _refit(inliers)
            if best is None or len(inliers) > best.inliers:
                best = FloorPlane(n, d, len(inliers))
        points = np.delete(points, index, axis=0)
    return best


def estimate_mount(
    depths: list[np.ndarray], intrinsics: Intrinsics, config: FloorConfig | None = None
) -> MountEstimate | None:
    """The mount from the floor of ``depths`` (module docstring), None when no frame shows
    a floor."""
    planes = [p for p in (floor_plane(d, intrinsics, config) for d in depths) if p is not None]
    if not planes:
        return None
    mounts = [p.mount() for p in planes]
    heights = np.array([m.z for m in mounts])
    pitches = np.array([m.pitch for m in mounts])
    rolls = np.array([m.roll for m in mounts])
    mount = CameraMount(
        z=float(np.median(heights)), pitch=float(np.median(pitches)), roll=float(np.median(rolls))
    )
    return MountEstimate(
        mount=mount,
        frames=len(planes),
        tried=len(depths),
        inliers=int(np.median([p.inliers for p in planes])),
        height_spread_m=float(np.ptp(heights)),
        pitch_spread_deg=math.degrees(float(np.ptp(pitches))),
        roll_spread_deg=math.degrees(float(np.ptp(rolls))),
    )
