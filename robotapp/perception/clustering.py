"""Euclidean clustering of the non-ground points into segments (paper III-A, step 3).

Input: non-ground points in the optical frame with their pixels (u, v). Every point is
also put into the base frame, p_base = R_bo p_opt + t_bo (:mod:`~robotapp.perception.
geometry`), and labelled by one of two methods:

- "grid": cell (i, j) = (floor(x_b / c), floor(y_b / c)) with c = ``cell_m``; a cell is
  occupied if it holds >= ``min_cell_points`` points; occupied cells are labelled by
  connected components with 8-connectivity (``scipy.ndimage.label``) and each point
  takes its cell's label. Two objects merge when their footprints come within about one
  cell of each other.
- "dbscan": points averaged per ``voxel_m`` voxel (optical frame), open3d
  ``cluster_dbscan(eps, min_points)`` on the voxel centres, each point takes its
  voxel's label (DBSCAN noise = no segment).

Then a low cluster (top < ``attach_below_m``) whose footprint mean (x, y) is within
``attach_m`` of a taller cluster's is merged into the nearest one (both methods): a
walker frame or a pushed wheelchair belongs to its person (``attach_m`` = 0 disables).

Per label L with point set P_L (n = |P_L|, base-frame points q, pixels (u, v)):
centroid_optical = mean p, centroid_base = mean q, footprint_base = mean (q_x, q_y),
height_m = max q_z (the floor being z_base = 0), pixel_box = (min u - 0.5,
min v - 0.5, max u + 0.5, max v + 0.5) (pixel u covers [u - 0.5, u + 0.5)),
n_points = n. Kept if n >= ``min_points``, ``min_height_m`` <= height_m <=
``max_height_m`` and the footprint extent (the longest side of the footprint's
bounding rectangle along its principal axes, from the 2nd to the 98th percentile) is
between ``min_extent_m`` and ``max_extent_m`` (a much longer segment is a wall or a
furniture row). Segments are returned nearest first (by centroid_optical z), with
index = position in the list.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d
from scipy import ndimage

from drivers.types import CameraMount
from robotapp.perception.detection_types import Segment
from robotapp.perception.geometry import optical_to_base_matrix, transform

METHODS = ("grid", "dbscan")


@dataclass(frozen=True)
class ClusterConfig:
    """Parameters of :func:`cluster` (module docstring)."""

    method: str = "grid"
    cell_m: float = 0.1
    min_cell_points: int = 6  # sparse flying pixels between a person and a wall stay below it
    voxel_m: float = 0.05
    eps_m: float = 0.15
    dbscan_min_points: int = 4
    min_points: int = 100
    min_height_m: float = 0.5
    max_height_m: float = 2.3
    min_extent_m: float = 0.1
    max_extent_m: float = 2.0
    attach_m: float = 0.5
    attach_below_m: float = 1.1

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method {self.method!r}: expected one of {METHODS}")


def _grid_labels(base: np.ndarray, config: ClusterConfig) -> np.ndarray:
    """Connected occupied floor cells (8-connectivity) -> label per point (-1 = none)."""
    ij = np.floor(base[:, :2] / config.cell_m).astype(np.int64)
    lo = ij.min(axis=0)
    ij -= lo
    shape = tuple(ij.max(axis=0) + 1)
    flat = ij[:, 0] * shape[1] + ij[:, 1]
    counts = np.bincount(flat, minlength=shape[0] * shape[1]).reshape(shape)
    occupied = counts >= config.min_cell_points
    labels_img, _ = ndimage.label(occupied, structure=np.ones((3, 3), dtype=bool))
    return labels_img[ij[:, 0], ij[:, 1]].astype(np.int64) - 1


def _dbscan_labels(points: np.ndarray, config: ClusterConfig) -> np.ndarray:
    """DBSCAN on voxel means -> label per point (-1 = noise)."""
    keys = np.floor(points / config.voxel_m).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = np.zeros((len(counts), 3))
    np.add.at(sums, inverse, points.astype(np.float64))
    centres = sums / counts[:, None]
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(centres))
    vox_labels = np.asarray(pcd.cluster_dbscan(config.eps_m, config.dbscan_min_points))
    return vox_labels[inverse].astype(np.int64)


def _attach_low_parts(labels: np.ndarray, base: np.ndarray, config: ClusterConfig) -> np.ndarray:
    """Relabel each low cluster (top < ``attach_below_m``: a walker frame, a pushed
    wheelchair) whose footprint mean lies within ``attach_m`` of a tall cluster's
    footprint mean into the nearest such tall cluster."""
    uniq, inv = np.unique(labels, return_inverse=True)
    inv = inv.reshape(-1)
    cnt = np.bincount(inv).astype(np.float64)
    fx = np.bincount(inv, base[:, 0]) / cnt
    fy = np.bincount(inv, base[:, 1]) / cnt
    top = np.full(len(uniq), -np.inf)
    np.maximum.at(top, inv, base[:, 2])
    tall = np.flatnonzero(top >= config.attach_below_m)
    low = np.flatnonzero(top < config.attach_below_m)
    if len(tall) == 0 or len(low) == 0:
        return labels
    dist = np.hypot(fx[low, None] - fx[None, tall], fy[low, None] - fy[None, tall])
    nearest = dist.argmin(axis=1)
    target = np.arange(len(uniq))
    close = dist[np.arange(len(low)), nearest] <= config.attach_m
    target[low[close]] = tall[nearest[close]]
    return uniq[target][inv]


def _extent(xy: np.ndarray) -> float:
    """Longest side of the 2-98 % footprint rectangle along the principal axes."""
    if len(xy) < 3:
        return 0.0
    c = xy - xy.mean(axis=0)
    _, vecs = np.linalg.eigh(c.T @ c)
    proj = c @ vecs
    lo, hi = np.percentile(proj, [2.0, 98.0], axis=0)
    return float((hi - lo).max())


def cluster(
    points_optical: np.ndarray,
    pixels: np.ndarray,
    mount: CameraMount,
    config: ClusterConfig | None = None,
) -> list[Segment]:
    """Segments of the non-ground points (module docstring). Empty input -> []."""
    config = config or ClusterConfig()
    pts = np.asarray(points_optical, dtype=np.float32).reshape(-1, 3)
    pix = np.asarray(pixels).reshape(-1, 2)
    if len(pts) != len(pix):
        raise ValueError(f"{len(pts)} points but {len(pix)} pixels")
    ok = np.isfinite(pts).all(axis=1)
    if not ok.all():
        pts, pix = pts[ok], pix[ok]
    if len(pts) < max(1, config.min_points):
        return []
    rot, t = optical_to_base_matrix(mount)
    base = transform(pts, rot, t)
    grid = config.method == "grid"
    labels = _grid_labels(base, config) if grid else _dbscan_labels(pts, config)

    sel = labels >= 0
    if not sel.any():
        return []
    labels, pts, base, pix = labels[sel], pts[sel], base[sel], pix[sel]
    if config.attach_m > 0:
        labels = _attach_low_parts(labels, base, config)
    order = np.argsort(labels, kind="stable")
    labels, pts, base, pix = labels[order], pts[order], base[order], pix[order]
    starts = np.flatnonzero(np.r_[True, labels[1:] != labels[:-1]])
    counts = np.diff(np.r_[starts, len(labels)])
    # vectorised per-segment statistics over the label-sorted runs (all runs: reduceat
    # sums from one start to the next)
    mean_opt = np.add.reduceat(pts.astype(np.float64), starts, axis=0) / counts[:, None]
    mean_base = np.add.reduceat(base.astype(np.float64), starts, axis=0) / counts[:, None]
    top = np.maximum.reduceat(base[:, 2], starts)
    pmin = np.minimum.reduceat(pix, starts, axis=0)
    pmax = np.maximum.reduceat(pix, starts, axis=0)

    keep = (
        (counts >= config.min_points) & (top >= config.min_height_m) & (top <= config.max_height_m)
    )
    candidates = []
    for k in np.flatnonzero(keep):
        s, n = starts[k], counts[k]
        ext = _extent(base[s : s + n, :2].astype(np.float64))
        if config.min_extent_m <= ext <= config.max_extent_m:
            candidates.append(k)
    candidates.sort(key=lambda k: (mean_opt[k, 2], mean_opt[k, 0]))
    return [
        Segment(
            index=i,
            centroid_optical=tuple(float(v) for v in mean_opt[k]),
            centroid_base=tuple(float(v) for v in mean_base[k]),
            footprint_base=(float(mean_base[k, 0]), float(mean_base[k, 1])),
            height_m=float(top[k]),
            pixel_box=(
                float(pmin[k, 0]) - 0.5,
                float(pmin[k, 1]) - 0.5,
                float(pmax[k, 0]) + 0.5,
                float(pmax[k, 1]) + 0.5,
            ),
            n_points=int(counts[k]),
        )
        for i, k in enumerate(candidates)
    ]
