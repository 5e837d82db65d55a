"""Ground plane removal (paper III-A, step 2): RANSAC checked against the calibrated mount.

Planes are (n, d) in the camera optical frame with n . p + d = 0, |n| = 1 and n
pointing up (away from the floor), so h(p) = n . p + d is the height above the floor
and d the camera's height above it.

1. Calibrated plane (n_c, d_c) from the mount (:func:`~robotapp.common.geometry.
   floor_plane_from_mount`).
2. Seed set: points with |h_c(p)| <= max_offset_m + band_m (a plausible floor band),
   downsampled (every ``step``-th point, or one per ``voxel_m`` voxel), at most
   ``max_ransac_points``.
3. RANSAC (open3d ``segment_plane``, threshold ``distance_m``) on the seed set; the
   plane is refit by least squares on its inliers (n = the smallest principal axis of
   the inliers, oriented so n . n_c > 0, d = -n . mean).
4. Accepted only if angle(n, n_c) <= max_tilt_deg, |d - d_c| <= max_offset_m and it has
   at least ``min_inliers`` inliers (a wall has a horizontal normal, so it is never
   taken for the floor). A rejected plane's inliers are removed from the seed set and
   RANSAC tried again, up to ``attempts`` times; then the calibrated plane is used.
5. Removed (keep_mask False): h(p) <= band_m + band_per_m2 z^2 (the floor band, as
   wide as 3 sigma of the Kinect's depth noise at the point's depth z, and everything below it) and
   h(p) > max_height_m (ceilings, lamps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import open3d as o3d

from robotapp.common.geometry import finite_rows, floor_plane_from_mount, height_above_plane
from robotapp.common.types import CameraMount


@dataclass(frozen=True)
class GroundConfig:
    """Parameters of :func:`remove_ground` (module docstring).

    ``downsample``: "step" (every ``step``-th seed point) or "voxel" (``voxel_m``
    voxels, open3d); ``max_ransac_points`` caps the seed set after that.
    ``distance_m``: RANSAC inlier distance; ``iterations``: RANSAC iterations;
    ``max_tilt_deg`` / ``max_offset_m``: agreement with the calibrated plane;
    ``min_inliers``: fewest RANSAC inliers for a plane; ``band_m``: points up to this
    height above the plane (and all below it) are ground; ``max_height_m``: points
    above are removed too; ``attempts``: RANSAC tries; ``seed``: open3d's random seed
    (None leaves it alone; set, it makes results repeatable but sets open3d's global
    generator).
    """

    downsample: str = "step"
    step: int = 4
    voxel_m: float = 0.05
    max_ransac_points: int = 6000
    distance_m: float = 0.04
    iterations: int = 200
    max_tilt_deg: float = 10.0
    max_offset_m: float = 0.15
    min_inliers: int = 200
    band_m: float = 0.06
    # the floor band grows with the depth noise, sigma(z) = 1.5 mm z^2 (3 sigma): without
    # it, far floor points survive and link people to each other and to walls
    band_per_m2: float = 0.0045
    max_height_m: float = 2.2
    attempts: int = 2
    seed: int | None = 0

    def __post_init__(self) -> None:
        if self.downsample not in ("step", "voxel"):
            raise ValueError(f"downsample {self.downsample!r}: expected 'step' or 'voxel'")


@dataclass(frozen=True)
class GroundResult:
    """``plane`` (n, d) used for removal (optical frame, n up); ``accepted``: the RANSAC
    plane agreed with the mount and was used (False: the calibrated plane was used);
    ``reason``: why; ``keep_mask`` (N,) bool, True for the non-ground points;
    ``calibrated`` the mount's plane; ``inliers`` RANSAC inliers of the accepted plane."""

    plane: tuple[np.ndarray, float]
    accepted: bool
    reason: str
    keep_mask: np.ndarray
    calibrated: tuple[np.ndarray, float]
    inliers: int = 0


def plane_angle_deg(n1: np.ndarray, n2: np.ndarray) -> float:
    """Angle between two plane normals in degrees, acos(|n1 . n2| / (|n1| |n2|))."""
    c = abs(float(np.dot(n1, n2))) / (float(np.linalg.norm(n1) * np.linalg.norm(n2)) or 1.0)
    return math.degrees(math.acos(min(1.0, c)))


def _refit(points: np.ndarray, n_ref: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares plane through points: n = smallest principal axis, n . n_ref > 0,
    d = -n . mean."""
    mean = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - mean, full_matrices=False)
    n = vt[-1]
    if np.dot(n, n_ref) < 0:
        n = -n
    return n, float(-np.dot(n, mean))


def _downsample(points: np.ndarray, config: GroundConfig) -> np.ndarray:
    if config.downsample == "voxel" and len(points):
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points.astype(np.float64)))
        points = np.asarray(pcd.voxel_down_sample(config.voxel_m).points)
    else:
        points = points[:: max(1, config.step)]
    if len(points) > config.max_ransac_points:
        stride = math.ceil(len(points) / config.max_ransac_points)
        points = points[::stride]
    return np.asarray(points, dtype=np.float64)


def remove_ground(
    points_optical: np.ndarray, mount: CameraMount, config: GroundConfig | None = None
) -> GroundResult:
    """Find the floor by RANSAC, check it against the mount, mark non-ground points.

    See the module docstring for the steps. Never raises on empty or degenerate input:
    with too few floor-band points the calibrated plane is used (accepted False).
    """
    config = config or GroundConfig()
    pts = np.asarray(points_optical, dtype=np.float32).reshape(-1, 3)
    finite = finite_rows(pts)
    calibrated = floor_plane_from_mount(mount)
    n_c, d_c = calibrated

    def result(plane: tuple[np.ndarray, float], accepted: bool, reason: str, inl: int = 0):
        with np.errstate(invalid="ignore"):
            h = height_above_plane(pts, plane)
            band = config.band_m + config.band_per_m2 * np.square(pts[:, 2])
            keep = finite & (h > band) & (h <= config.max_height_m)
        return GroundResult(plane, accepted, reason, keep, calibrated, inl)

    if len(pts) == 0:
        return result(calibrated, False, "no points: calibrated plane used")
    with np.errstate(invalid="ignore"):
        h_c = height_above_plane(pts, calibrated)
        in_band = finite & (np.abs(h_c) <= config.max_offset_m + config.band_m)
    seed = _downsample(pts[in_band], config)
    if len(seed) < max(3, config.min_inliers):
        return result(
            calibrated,
            False,
            f"no floor in view: {len(seed)} seed points in the floor band "
            f"(< {config.min_inliers}); calibrated plane used",
        )
    if config.seed is not None:
        o3d.utility.random.seed(int(config.seed))
    reasons = []
    for _ in range(max(1, config.attempts)):
        if len(seed) < max(3, config.min_inliers):
            reasons.append(f"{len(seed)} seed points left")
            break
        # float64, contiguous: open3d converts float32 element by element (2.6 ms for 6000)
        pcd = o3d.geometry.PointCloud(
            o3d.utility.Vector3dVector(np.ascontiguousarray(seed, dtype=np.float64))
        )
        _, idx = pcd.segment_plane(config.distance_m, 3, config.iterations)
        idx = np.asarray(idx, dtype=np.int64)
        if len(idx) < 3:
            reasons.append("RANSAC found no plane")
            break
        n, d = _refit(seed[idx], n_c)
        tilt = plane_angle_deg(n, n_c)
        offset = abs(d - d_c)
        agrees = tilt <= config.max_tilt_deg and offset <= config.max_offset_m
        if len(idx) >= config.min_inliers and agrees:
            return result(
                (n, d),
                True,
                f"RANSAC plane accepted: tilt {tilt:.1f} deg, height {d:.3f} m "
                f"(calibrated {d_c:.3f} m), {len(idx)} inliers",
                len(idx),
            )
        reasons.append(
            f"plane rejected (tilt {tilt:.1f} deg, height offset {offset:.2f} m, "
            f"{len(idx)} inliers)"
        )
        seed = np.delete(seed, idx, axis=0)
    return result(calibrated, False, "; ".join(reasons) + "; calibrated plane used")
