"""Walls and tall structures among the non-ground points (paper III-A, step 3).

Both rules mark what is not people for the "grid" clustering
(:mod:`~robotapp.perception.detection.clustering`): the points of tall structures, the
floor cells of straight walls. So a person near a wall, a cabinet or a door frame
becomes a segment of their own instead of one with it. Neither is in the paper, which
clusters all non-ground points; both are ours, for the real depth of rooms (a person half
a metre in front of a wall shares grid cells with the wall's depth noise and its mixed
edge pixels, and the over-long merged segment is then dropped as a whole).

- :func:`tall_structure_points`, taller than a person: the points are put into polar
  floor cells about the camera's floor position, the azimuth theta by tan theta = y / x in
  cells of ``angle_rad`` (0.01: 0.01 rad straight ahead, 5 px at 525 px focal length,
  0.0055 rad at the 42 deg edge of the widest camera; no arctangent, which costs a
  millisecond a frame) and the range rho = hypot(x, y) in cells of ``range_m`` (0.1 m)
  (x, y relative to the camera; points less than 5 cm ahead of it or more than 60 deg
  aside are never structure); a polar cell is *tall* when at least ``min_points`` of its
  points lie higher than ``tall_m`` above the floor,
  n_tall(a, r) = |{p in (a, r) : z_base(p) > tall_m}| >= min_points,
  and a point p in (a, r) belongs to a structure when a cell (a', r') with |a' - a| <= 1
  and |r' - r| <= 1 is tall (the range neighbours for the depth noise; the azimuth
  neighbours, 4-5 cm at 4.5 m, for the cells at a structure's edges and where its top
  leaves the view, which hold too few of its tall points). A vertical surface's points
  all lie on the rays of its top, at its range (give or take the depth noise, which runs
  along the ray): the whole wall, cabinet or door frame goes, down to the floor, while a
  person 0.3 m or more in front of it, or beside it on other rays, keeps every point.
  People are at most about 2 m tall (the man of the real URFD frames measures up to
  2.06 m at 4-5 m, with a mount fitted to the floor, on a Kinect v1), and the walls,
  cabinets and door frames of a room reach the ground stage's 2.2 m cut wherever the
  camera sees that high (beyond 3-3.5 m for a level camera 1 m high): hence ``tall_m`` =
  2.1 m. It fails for a person standing in a doorway under a lintel lower than 2.2 m
  (the lintel's rays are his for the moment he is in the wall's plane), and it leaves a
  wall whose top is out of view to the next rule.
- :func:`line_wall_cells`, long and straight: inside a component too long to be a person,
  the cells of up to three straight lines (2-D RANSAC on its cell centres). This catches
  a wall whose top is out of view (a near wall under a camera pitched down, the near end
  of a corridor's wall).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage


def tall_structure_points(
    base: np.ndarray,
    origin_xy: tuple[float, float],
    tall_m: float,
    min_points: int,
    angle_rad: float = 0.01,
    range_m: float = 0.1,
    angle_reach: bool = True,
) -> np.ndarray:
    """Points of tall vertical structures (module docstring): (N,) bool, True for the
    points of ``base`` (base frame, z up) in a polar floor cell (about ``origin_xy``, the
    camera's floor position) within one range cell (and, with ``angle_reach``, one
    azimuth cell) of a cell holding at least ``min_points`` points above ``tall_m``.
    ``tall_m`` <= 0 marks nothing."""
    n = len(base)
    if tall_m <= 0 or n == 0:
        return np.zeros(n, bool)
    high = base[:, 2] > tall_m
    if int(high.sum()) < max(1, int(min_points)):
        return np.zeros(n, bool)
    dx = base[:, 0].astype(np.float32) - np.float32(origin_xy[0])
    dy = base[:, 1].astype(np.float32) - np.float32(origin_xy[1])
    ahead = (dx > 0.05) & (np.abs(dy) < 1.75 * dx)  # a camera's view: |azimuth| < 60 deg
    dx = np.where(ahead, dx, np.float32(1.0))
    dy = np.where(ahead, dy, np.float32(0.0))
    ti = np.floor(dy / dx / np.float32(angle_rad)).astype(np.intp)
    ri = np.floor(np.hypot(dx, dy) / np.float32(range_m)).astype(np.intp)
    high &= ahead
    ti -= ti.min()
    nr = int(ri.max()) + 3  # one empty range cell on either side of the last
    flat = ti * nr + ri + 1
    ncell = (int(ti.max()) + 1) * nr
    grid = np.bincount(flat[high], minlength=ncell) >= max(1, int(min_points))
    near = grid.copy()
    near[1:] |= grid[:-1]  # one range cell nearer or farther (a row never wraps:
    near[:-1] |= grid[1:]  # its first and last cells are empty)
    if angle_reach:  # and the azimuth cells beside (a row is nr cells)
        side = near.copy()
        side[nr:] |= near[:-nr]
        side[:-nr] |= near[nr:]
        near = side
    return near[flat] & ahead


def line_wall_cells(
    lab_img: np.ndarray,
    cell: float,
    max_extent_m: float,
    min_length_m: float,
    band_m: float,
    seeds: np.ndarray | None = None,
    end_margin_m: float = 0.3,
) -> np.ndarray:
    """Cells of straight walls inside components too long to be a person.

    For each component of ``lab_img`` (labels 1..n) whose bounding diagonal exceeds
    ``max_extent_m``: a 2-D line RANSAC on its cell centres (64 deterministic trials,
    inliers within ``band_m``); the line's inliers are wall cells if they span at least
    ``min_length_m``; repeated up to three times on the remaining cells (a corner).
    Removing them splits a person standing by a wall from it (the two would otherwise
    be one over-long segment, which is dropped). ``seeds`` (bool, ``lab_img``'s shape):
    the cells holding a tall structure's points; in a component with at least two of
    them the lines are drawn through seed cells and scored by their seed inliers only
    (a line through a person and a wall never wins), and only the inliers that continue
    the span of the line's seed inliers without a gap over 1.5 cells (not a person in a
    doorway of the wall's line), or lie within ``end_margin_m`` of its ends, are wall
    cells: the part of a wall whose top is out of view (near the camera, at the image's
    upper corner), where :func:`tall_structure_points` does not reach or reaches only
    some rays; inside that span it has already taken the wall's points, ray by ray, and
    a line's band would also take a person standing 0.2-0.3 m in front of a wall that
    is not quite straight. Returns a bool image of ``lab_img``'s shape."""
    walls = np.zeros(lab_img.shape, bool)
    for k, box in enumerate(ndimage.find_objects(lab_img), start=1):
        if box is None:
            continue
        dims = [sl.stop - sl.start for sl in box]
        if np.hypot(*dims) * cell <= max_extent_m:
            continue
        inside = lab_img[box] == k
        ii, jj = np.nonzero(inside)
        xy = np.stack([ii, jj], 1).astype(np.float64) * cell
        cells = np.stack([ii + box[0].start, jj + box[1].start], 1)
        seeded = seeds[box][inside] if seeds is not None else np.zeros(len(xy), bool)
        beyond_only = int(seeded.sum()) >= 2
        if not beyond_only:
            seeded = np.ones(len(xy), bool)
        rng = np.random.default_rng(len(xy))
        for _ in range(3):
            if len(xy) * cell < min_length_m or int(seeded.sum()) < 2:
                break
            mask = _line_inliers(xy, seeded, rng, band_m)
            if mask is None:
                break
            along = xy @ _direction(xy[mask])
            if np.ptp(along[mask]) + cell < min_length_m:
                break
            gone = mask
            if beyond_only:  # within the seeds' span the tall rule has taken the wall
                span = along[mask & seeded]
                lo, hi = _run_ends(along[mask], span.min(), span.max(), 1.5 * cell)
                a0, a1 = span.min() + end_margin_m, span.max() - end_margin_m
                ends = ((along >= lo) & (along < a0)) | ((along <= hi) & (along > a1))
                gone = mask & ends
            walls[cells[gone, 0], cells[gone, 1]] = True
            xy, cells, seeded = xy[~mask], cells[~mask], seeded[~mask]
    return walls


def _line_inliers(
    xy: np.ndarray, seeded: np.ndarray, rng: np.random.Generator, band_m: float
) -> np.ndarray | None:
    """All the inliers (points of ``xy`` within ``band_m``) of the best of 64 lines
    through two ``seeded`` points, the best having the most seeded inliers; None when
    every drawn pair is one point."""
    candidates = np.flatnonzero(seeded)
    pairs = candidates[rng.integers(0, len(candidates), (64, 2))]
    d = xy[pairs[:, 1]] - xy[pairs[:, 0]]
    norm = np.hypot(d[:, 0], d[:, 1])
    ok = norm > 0
    if not ok.any():
        return None
    d, origin = d[ok] / norm[ok, None], xy[pairs[ok, 0]]
    normal = np.stack([-d[:, 1], d[:, 0]], 1)
    rel = xy[None, :, :] - origin[:, None, :]
    inl = np.abs((rel * normal[:, None, :]).sum(-1)) <= band_m
    return inl[int(inl[:, seeded].sum(1).argmax())]


def _run_ends(along: np.ndarray, a0: float, a1: float, gap: float) -> tuple[float, float]:
    """How far the positions ``along`` a line continue without a gap wider than ``gap``
    below ``a0`` and above ``a1`` (the ends of that run)."""
    below = np.sort(along[along < a0])[::-1]
    steps = -np.diff(np.concatenate([[a0], below]))
    lo = below[: int(np.argmax(steps > gap))] if (steps > gap).any() else below
    above = np.sort(along[along > a1])
    steps = np.diff(np.concatenate([[a1], above]))
    hi = above[: int(np.argmax(steps > gap))] if (steps > gap).any() else above
    return (float(lo[-1]) if len(lo) else a0), (float(hi[-1]) if len(hi) else a1)


def _direction(xy: np.ndarray) -> np.ndarray:
    """Unit major axis of the points ``xy`` (their line's direction)."""
    c = xy - xy.mean(axis=0)
    _, vecs = np.linalg.eigh(c.T @ c)
    return vecs[:, -1]
