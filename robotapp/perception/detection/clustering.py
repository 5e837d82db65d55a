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

Walls and tall structures ("grid" only; both ours, not the paper's,
:mod:`~robotapp.perception.detection.walls`), so that a person by a wall, a cabinet or
a door frame becomes a segment of their own:

1. straight walls, found on the cells of all the points: a component too long to be a
   person has the cells of up to three straight lines (2-D RANSAC on its cell centres,
   :func:`~robotapp.perception.detection.walls.line_wall_cells`) removed; where the
   component has cells with >= ``tall_min_points`` points above ``tall_m``, the lines
   run through those and only their ends (a wall whose top leaves the view) are removed
   (``wall_min_length_m`` = 0 disables);
2. tall structures: every point on the rays (polar floor cells about the camera) of a
   structure reaching above ``tall_m`` = 2.1 m, at its range +- one cell, is dropped
   (:func:`~robotapp.perception.detection.walls.tall_structure_points`; ``tall_m`` = 0
   disables); the cells are then labelled again.

Then a low cluster (top < ``attach_below_m``) whose footprint mean (x, y) is within
``attach_m`` of a taller cluster's is merged into the nearest one (both methods): a
walker frame or a pushed wheelchair belongs to its person (``attach_m`` = 0 disables).

Then ("grid" only; ours, the paper assumes one person per segment) a label wider than
one person along its principal floor axis is split at the valley of its height profile
between two standing-height peaks (:mod:`~robotapp.perception.detection.split`,
``split``; ``SplitRule(max_parts=1)`` disables): two people side by side or one just
behind the other become two segments, a wheelchair, walker or crutches user, or a
pushed wheelchair with its pusher, stays one.

Per label L with point set P_L (n = |P_L|, base-frame points q, pixels (u, v)):
centroid_optical = mean p, centroid_base = mean q, footprint_base = mean (q_x, q_y),
height_m = max q_z (the floor being z_base = 0), pixel_box = (min u - 0.5,
min v - 0.5, max u + 0.5, max v + 0.5) (pixel u covers [u - 0.5, u + 0.5)),
n_points = n. Kept if n >= :func:`min_points` at the centroid's depth (the counts are
stated for the Kinect v2 qHD's focal length and scaled to the frame's camera by
:func:`for_camera`),
``min_height_m`` <= height_m <= ``max_height_m`` and the footprint extent (the
longest side of the footprint's bounding rectangle along its principal axes: for
"dbscan" over the points from the 2nd to the 98th percentile, for "grid" over the
label's cell centres, full range plus one cell) is between ``min_extent_m`` and
``max_extent_m`` (a much longer segment is
a wall or a furniture row). The "grid" method computes every statistic per cell
first and then per label over its cells (no per-point sort: about 4 ms for 28,000
points of a qHD frame on the 2-core machine, against about 11 ms per point).
Segments are returned nearest first (by centroid_optical z), with
index = position in the list.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import open3d as o3d
from scipy import ndimage

from robotapp.common.geometry import base_from_optical, finite_rows, transform
from robotapp.common.types import CameraMount
from robotapp.perception.detection.split import Cells, SplitRule, split_wide
from robotapp.perception.detection.types import Segment
from robotapp.perception.detection.walls import line_wall_cells, tall_structure_points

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
    min_points_range_m: float = 6.0  # beyond it the minimum falls as 1/z^2 (module docstring)
    min_height_m: float = 0.5
    max_height_m: float = 2.3
    min_extent_m: float = 0.1
    max_extent_m: float = 2.0
    attach_m: float = 0.5
    attach_below_m: float = 1.1
    wall_min_length_m: float = 1.5
    #: the focal length (px) ``min_points`` and ``min_cell_points`` are stated for: the
    #: Kinect v2 registered qHD's; :func:`for_camera` scales them to another camera
    counts_focal_px: float = 540.686
    wall_band_m: float = 0.15
    #: tall structures (:func:`~robotapp.perception.detection.walls.tall_structure_points`):
    #: polar cells with >= ``tall_min_points`` points above ``tall_m``; ``tall_m`` = 0
    #: disables
    tall_m: float = 2.1
    tall_min_points: int = 2
    #: the valley split of segments wider than one person (:mod:`~robotapp.perception.
    #: detection.split`); ``SplitRule(max_parts=1)`` disables
    split: SplitRule = field(default_factory=SplitRule)

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method {self.method!r}: expected one of {METHODS}")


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


def _group_max(values: np.ndarray, labels: np.ndarray, size: int) -> np.ndarray:
    """max of ``values`` per label (contiguous float64 and intp: numpy's fast ufunc.at path)."""
    out = np.full(size, -np.inf)
    np.maximum.at(out, labels.astype(np.intp), np.ascontiguousarray(values, np.float64))
    return out


def _group_min(values: np.ndarray, labels: np.ndarray, size: int) -> np.ndarray:
    out = np.full(size, np.inf)
    np.minimum.at(out, labels.astype(np.intp), np.ascontiguousarray(values, np.float64))
    return out


def _attach_low_parts(labels: np.ndarray, base: np.ndarray, config: ClusterConfig) -> np.ndarray:
    """Relabel each low cluster (top < ``attach_below_m``: a walker frame, a pushed
    wheelchair) whose footprint mean lies within ``attach_m`` of a tall cluster's
    footprint mean into the nearest such tall cluster. ``labels`` >= 0 (small ints)."""
    cnt = np.bincount(labels).astype(np.float64)
    ids = np.flatnonzero(cnt)
    if len(ids) < 2:
        return labels
    fx = np.bincount(labels, base[:, 0])[ids] / cnt[ids]
    fy = np.bincount(labels, base[:, 1])[ids] / cnt[ids]
    top = _group_max(base[:, 2], labels, len(cnt))[ids]
    tall = np.flatnonzero(top >= config.attach_below_m)
    low = np.flatnonzero(top < config.attach_below_m)
    if len(tall) == 0 or len(low) == 0:
        return labels
    dist = np.hypot(fx[low, None] - fx[None, tall], fy[low, None] - fy[None, tall])
    nearest = dist.argmin(axis=1)
    close = dist[np.arange(len(low)), nearest] <= config.attach_m
    target = np.arange(len(cnt))
    target[ids[low[close]]] = ids[tall[nearest[close]]]
    return target[labels]


def _extent(xy: np.ndarray) -> float:
    """Longest side of the 2-98 % footprint rectangle along the principal axes (order
    statistics by partition: the nearest-rank 2nd and 98th percentiles)."""
    n = len(xy)
    if n < 3:
        return 0.0
    c = xy - xy.mean(axis=0)
    _, vecs = np.linalg.eigh(c.T @ c)
    proj = c @ vecs
    lo, hi = int(0.02 * (n - 1)), int(np.ceil(0.98 * (n - 1)))
    part = np.partition(proj, (lo, hi), axis=0)
    return float((part[hi] - part[lo]).max())


def for_camera(config: ClusterConfig, fx: float, fy: float) -> ClusterConfig:
    """``config`` with its point counts for a camera of focal lengths fx, fy (px): a
    surface at depth z covers fx fy A / z^2 pixels, so each count scales by
    k = fx fy / counts_focal_px^2 (``min_points`` k, ``min_cell_points`` max(1, round(6 k)),
    ``tall_min_points`` max(1, round(2 k))); ``config`` itself when k = 1 (the Kinect v2
    qHD)."""
    k = fx * fy / config.counts_focal_px**2
    if abs(k - 1.0) < 1e-9:
        return config
    return replace(
        config,
        min_points=max(1, round(config.min_points * k)),
        min_cell_points=max(1, round(config.min_cell_points * k)),
        tall_min_points=max(1, round(config.tall_min_points * k)),
    )


def min_points(config: ClusterConfig, z: np.ndarray) -> np.ndarray:
    """Fewest points a segment at optical depth z needs:
    n_min(z) = min_points min(1, (min_points_range_m / z)^2), since a body's points
    fall as 1/z^2 (a person at 8 m keeps 60-80 points at step 2)."""
    z = np.maximum(np.asarray(z, np.float64), 1e-3)
    return config.min_points * np.minimum(1.0, (config.min_points_range_m / z) ** 2)


@dataclass
class _Stats:
    """Per-label statistics: label ids, point counts, means, top, pixel bounds, extent."""

    counts: np.ndarray
    mean_opt: np.ndarray
    mean_base: np.ndarray
    top: np.ndarray
    pmin: np.ndarray
    pmax: np.ndarray
    extent: np.ndarray


_EIGHT = np.ones((3, 3), bool)


def _line_walls(
    flat: np.ndarray, z: np.ndarray, shape: np.ndarray, config: ClusterConfig
) -> np.ndarray:
    """Wall cells (flat bool) of the straight-wall rule on the grid of all the points
    (:func:`~robotapp.perception.detection.walls.line_wall_cells`), its lines drawn
    through the cells holding >= ``tall_min_points`` points above ``tall_m`` where a
    component has them."""
    ncell = int(shape[0] * shape[1])
    if config.wall_min_length_m <= 0:
        return np.zeros(ncell, bool)
    occupied = np.bincount(flat, minlength=ncell) >= config.min_cell_points
    lab_img, nlab = ndimage.label(occupied.reshape(shape), structure=_EIGHT)
    if nlab == 0:
        return np.zeros(ncell, bool)
    seeds = None
    if config.tall_m > 0:
        high = np.bincount(flat[z > config.tall_m], minlength=ncell)
        seeds = (occupied & (high >= max(1, config.tall_min_points))).reshape(shape)
    walls = line_wall_cells(
        lab_img,
        config.cell_m,
        config.max_extent_m,
        config.wall_min_length_m,
        config.wall_band_m,
        seeds,
    )
    return walls.ravel()


def _grid_stats(
    pts: np.ndarray,
    pix: np.ndarray,
    base: np.ndarray,
    config: ClusterConfig,
    structure: np.ndarray,
) -> _Stats | None:
    """The "grid" method at cell level: the straight walls found on all the points'
    cells, the tall ``structure`` points dropped, then every statistic is first reduced
    per occupied cell (bincount, unbuffered min/max) and then per label over its cells,
    so nothing per point is sorted or copied; the extent is taken over the label's cell
    centres (principal axes, full range + one cell)."""
    cell = config.cell_m
    ij = np.floor(base[:, :2] / cell).astype(np.intp)
    lo = ij.min(axis=0)
    ij -= lo
    shape = ij.max(axis=0) + 1
    flat = ij[:, 0] * shape[1] + ij[:, 1]
    ncell = int(shape[0] * shape[1])
    walls = _line_walls(flat, base[:, 2], shape, config)
    if structure.any():
        # a cell that lost most of its points to a structure keeps only its residue
        walls |= np.bincount(flat[structure], minlength=ncell) > np.bincount(
            flat[~structure], minlength=ncell
        )
        keep = ~structure
        pts, pix, base, flat = pts[keep], pix[keep], base[keep], flat[keep]
    cnt = np.bincount(flat, minlength=ncell)
    occupied = (cnt >= config.min_cell_points) & ~walls
    lab_img, nlab = ndimage.label(occupied.reshape(shape), structure=_EIGHT)
    if nlab == 0:
        return None
    occ = np.flatnonzero(occupied)
    lab = lab_img.ravel()[occ] - 1  # label of each occupied cell
    w = cnt[occ].astype(np.float64)
    p64, b64 = pts.astype(np.float64), base.astype(np.float64)
    sum_opt = np.stack([np.bincount(flat, p64[:, c], ncell)[occ] for c in range(3)], 1)
    sum_base = np.stack([np.bincount(flat, b64[:, c], ncell)[occ] for c in range(3)], 1)
    top_c = _group_max(b64[:, 2], flat, ncell)[occ]
    pmin_c = np.stack([_group_min(pix[:, c], flat, ncell)[occ] for c in range(2)], 1)
    pmax_c = np.stack([_group_max(pix[:, c], flat, ncell)[occ] for c in range(2)], 1)
    centre = (np.stack(np.unravel_index(occ, tuple(shape)), 1) + lo + 0.5) * cell

    def per_label(lab: np.ndarray, n: int) -> tuple[np.ndarray, ...]:
        counts = np.bincount(lab, w, n)
        safe = np.maximum(counts, 1.0)[:, None]
        mean_opt = np.stack([np.bincount(lab, sum_opt[:, c], n) for c in range(3)], 1) / safe
        mean_base = np.stack([np.bincount(lab, sum_base[:, c], n) for c in range(3)], 1) / safe
        return counts, mean_opt, mean_base, _group_max(top_c, lab, n)

    counts, _, mean_base, top = per_label(lab, nlab)
    if config.attach_m > 0:  # a low part (walker frame, pushed chair) joins its person
        tall = np.flatnonzero((top >= config.attach_below_m) & (counts > 0))
        low = np.flatnonzero((top < config.attach_below_m) & (counts > 0))
        if len(tall) and len(low):
            dist = np.hypot(
                mean_base[low, None, 0] - mean_base[None, tall, 0],
                mean_base[low, None, 1] - mean_base[None, tall, 1],
            )
            nearest = dist.argmin(axis=1)
            close = dist[np.arange(len(low)), nearest] <= config.attach_m
            target = np.arange(nlab)
            target[low[close]] = tall[nearest[close]]
            lab = target[lab]
    lab, nlab = split_wide(
        lab,
        nlab,
        Cells(centre, w, top_c, sum_opt[:, 2]),
        cell,
        config.split,
        lambda n, z: bool(n >= min_points(config, np.array([z]))[0]),
    )
    counts, mean_opt, mean_base, top = per_label(lab, nlab)
    pmin = np.stack([_group_min(pmin_c[:, c], lab, nlab) for c in range(2)], 1)
    pmax = np.stack([_group_max(pmax_c[:, c], lab, nlab) for c in range(2)], 1)
    extent = np.zeros(nlab)
    worth = (counts >= min_points(config, mean_opt[:, 2])) & (top >= config.min_height_m)
    for k in np.flatnonzero(worth & (top <= config.max_height_m)):
        xy = centre[lab == k]
        if len(xy) >= 2:
            c = xy - xy.mean(axis=0)
            _, vecs = np.linalg.eigh(c.T @ c)
            proj = c @ vecs
            extent[k] = float((proj.max(axis=0) - proj.min(axis=0)).max()) + cell
        else:
            extent[k] = cell
    return _Stats(counts, mean_opt, mean_base, top, pmin, pmax, extent)


def _point_stats(
    labels: np.ndarray, pts: np.ndarray, base: np.ndarray, pix: np.ndarray, config: ClusterConfig
) -> _Stats | None:
    """Per-label statistics over points (the "dbscan" method's labels)."""
    sel = labels >= 0
    if not sel.any():
        return None
    labels, pts, base, pix = labels[sel], pts[sel], base[sel], pix[sel]
    if config.attach_m > 0:
        labels = _attach_low_parts(labels, base, config)
    size = int(labels.max()) + 1
    counts = np.bincount(labels, minlength=size).astype(np.float64)
    safe = np.maximum(counts, 1.0)[:, None]
    p64, b64 = pts.astype(np.float64), base.astype(np.float64)
    mean_opt = np.stack([np.bincount(labels, p64[:, c], size) for c in range(3)], 1) / safe
    mean_base = np.stack([np.bincount(labels, b64[:, c], size) for c in range(3)], 1) / safe
    top = _group_max(b64[:, 2], labels, size)
    pmin = np.stack([_group_min(pix[:, c], labels, size) for c in range(2)], 1)
    pmax = np.stack([_group_max(pix[:, c], labels, size) for c in range(2)], 1)
    extent = np.zeros(size)
    worth = (counts >= min_points(config, mean_opt[:, 2])) & (top >= config.min_height_m)
    for k in np.flatnonzero(worth):
        extent[k] = _extent(b64[labels == k, :2])
    return _Stats(counts, mean_opt, mean_base, top, pmin, pmax, extent)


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
    ok = finite_rows(pts)
    if not ok.all():
        pts, pix = pts[ok], pix[ok]
    if len(pts) < max(1.0, float(min_points(config, np.array([np.inf]))[0])):
        return []
    rot, t = base_from_optical(mount)
    base = transform(pts, rot, t)
    if config.method == "grid":
        structure = tall_structure_points(
            base, (float(t[0]), float(t[1])), config.tall_m, config.tall_min_points
        )
        stats = _grid_stats(pts, pix, base, config, structure)
    else:
        stats = _point_stats(_dbscan_labels(pts, config), pts, base, pix, config)
    if stats is None:
        return []
    counts, mean_opt, mean_base, top = stats.counts, stats.mean_opt, stats.mean_base, stats.top
    pmin, pmax = stats.pmin, stats.pmax
    keep = (
        (counts >= min_points(config, mean_opt[:, 2]))
        & (top >= config.min_height_m)
        & (top <= config.max_height_m)
        & (stats.extent >= config.min_extent_m)
        & (stats.extent <= config.max_extent_m)
    )
    candidates = [int(k) for k in np.flatnonzero(keep)]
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
