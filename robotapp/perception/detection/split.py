"""A segment wider than one person split at the valley of its height profile (ours, III-A).

The paper assumes one person per segment (its class vote, III-B: "this procedure assumes
that each segment contains not more than one person") and takes the Euclidean clusters
as they come. Two people walking side by side or one just behind the other touch in the
clustering's floor grid and make one segment; the local templates, centred on its
centroid, then sit between them and neither is found. This rule is our addition: it
splits such a segment where the heights between two heads fall.

On the "grid" clustering's cells (:mod:`~robotapp.perception.detection.clustering`), per
label with cells i (centre c_i in the floor plane, n_i points, top t_i):

- a = the major axis of the count-weighted covariance of the c_i (its principal floor
  axis); s_i = (c_i - mean c) . a; the label is a candidate if its extent along a,
  E = max s - min s + cell, is at least ``min_extent_m`` (one person, arms included, is
  0.5-0.7 m; a side-on walker, wheelchair or pushed wheelchair 0.9-1.6 m);
- its height profile in bins of one cell along a, k = floor((s_i - min s) / cell):
  h_k = max { t_i : i in bin k } (0 for an empty bin);
- for each interior bin k the peaks on either side, P_L(k) = max_{j<k} h_j and
  P_R(k) = max_{j>k} h_j, at bins j_L, j_R; the valley depth
  D(k) = min(P_L, P_R) - h_k;
- split at k* = argmax D over the bins with min(P_L, P_R) >= ``peak_min_m`` and
  (j_R - j_L) cell >= ``peak_separation_m``, if D(k*) >= ``valley_m`` and both parts
  keep enough points (the clustering's n_min at each part's depth); the cells of bin k*
  go to the side of the nearer peak. The parts are tried again, up to ``max_parts``.

Why ``peak_min_m`` = 1.55 m: both sides must reach a standing person's height (the
training scenes' people are 1.55-1.95 m). A seated person's head is at seat + 0.085 +
0.47 H (:mod:`robotapp.world.bodies`: about 1.40 m for H = 1.75 m, at most 1.53 m for
the tallest passenger of those scenes, seat 0.51 m and H = 1.02 x 1.95 m), a walking
frame's top at 0.49 H (0.85 m) and a crutch's handle lower still: a wheelchair, a pushed
wheelchair with its pusher, a walker or crutches with their person have one peak of a
standing person's height and stay one segment. (Not so a passenger taller than about
2.05 m, and two people are not split when one of them is under 1.55 m: a child.)

Why ``valley_m`` = 0.15 m: two standing adults touching at the arms have a valley at
shoulder height, 0.82 H: D = 0.18 H, 0.32 m for H = 1.75 m, less the shoulders' own
surface (the renderer's bodies, shoulder to shoulder, measure D = 0.23-0.27 m). One
person never has two peaks 0.3 m apart at standing height with a valley between (the
head is one peak, 0.2-0.25 m wide), unless an arm is raised above the shoulder.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SplitRule:
    """Parameters of :func:`split_wide` (module docstring); ``max_parts`` = 1 disables."""

    min_extent_m: float = 0.9
    peak_min_m: float = 1.55
    valley_m: float = 0.15
    peak_separation_m: float = 0.3
    max_parts: int = 4

    def __post_init__(self) -> None:
        if self.max_parts < 1:
            raise ValueError(f"SplitRule.max_parts {self.max_parts}: must be >= 1")
        for name in ("min_extent_m", "peak_min_m", "valley_m", "peak_separation_m"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"SplitRule.{name} {getattr(self, name)}: must be >= 0")


#: ``enough(n_points, mean_z)``: whether a part with that many points at that mean
#: optical depth is big enough to be a segment
Enough = Callable[[float, float], bool]


@dataclass(frozen=True)
class Cells:
    """The occupied cells of the grid: centres (N, 2) in the floor plane (m), point
    counts (N,), top heights (N,) and sums of the points' optical z (N,)."""

    centre: np.ndarray
    count: np.ndarray
    top: np.ndarray
    z_sum: np.ndarray


def valley_split(s: np.ndarray, top: np.ndarray, cell: float, rule: SplitRule) -> np.ndarray | None:
    """The side of each cell (False: before, True: after) for the split along the
    projections ``s`` of cells with tops ``top`` (module docstring), or None when the
    profile has no valley deep enough between two peaks of standing height."""
    k = np.floor((s - s.min()) / cell + 1e-9).astype(np.intp)
    nb = int(k.max()) + 1
    if nb < 3:
        return None
    h = np.zeros(nb)
    np.maximum.at(h, k, np.asarray(top, np.float64))
    at = np.arange(nb)
    # running maxima from the left and from the right, and where they are
    left = np.maximum.accumulate(h)
    left_at = np.maximum.accumulate(np.where(h == left, at, 0))
    right = np.maximum.accumulate(h[::-1])[::-1]
    right_at = np.minimum.accumulate(np.where(h == right, at, nb - 1)[::-1])[::-1]
    b = at[1:-1]  # interior bins; their peaks are at left_at[b - 1] and right_at[b + 1]
    jl, jr = left_at[b - 1], right_at[b + 1]
    low_peak = np.minimum(left[b - 1], right[b + 1])
    depth = np.where(
        (low_peak >= rule.peak_min_m) & ((jr - jl) * cell >= rule.peak_separation_m),
        low_peak - h[b],
        -np.inf,
    )
    i = int(np.argmax(depth))
    if not depth[i] >= rule.valley_m:
        return None
    best, jl, jr = int(b[i]), int(jl[i]), int(jr[i])
    after = k > best
    if jr - best < best - jl:  # the valley's own bin joins the side of the nearer peak
        after |= k == best
    return after


def _principal(centre: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Projections of the cells on the count-weighted major axis."""
    mean = (centre * weight[:, None]).sum(0) / weight.sum()
    c = centre - mean
    cov = (c * weight[:, None]).T @ c
    _, vecs = np.linalg.eigh(cov)
    return c @ vecs[:, -1]


def _split_one(
    idx: np.ndarray, cells: Cells, cell: float, rule: SplitRule, enough: Enough
) -> list[np.ndarray]:
    """The cell indices ``idx`` of one label as a list of parts (itself if unsplit)."""
    if len(idx) < 3:
        return [idx]
    s = _principal(cells.centre[idx], cells.count[idx])
    if s.max() - s.min() + cell < rule.min_extent_m:
        return [idx]
    after = valley_split(s, cells.top[idx], cell, rule)
    if after is None:
        return [idx]
    parts = [idx[~after], idx[after]]
    for part in parts:
        n = float(cells.count[part].sum())
        if not enough(n, float(cells.z_sum[part].sum()) / max(n, 1.0)):
            return [idx]
    return parts


def split_wide(
    lab: np.ndarray, nlab: int, cells: Cells, cell: float, rule: SplitRule, enough: Enough
) -> tuple[np.ndarray, int]:
    """``lab`` (label 0..nlab-1 of each occupied cell) with every label wider than one
    person split at its height valley (module docstring); new parts take new labels
    nlab, nlab + 1, ... Returns the labels and their number."""
    if rule.max_parts <= 1 or nlab == 0 or len(lab) == 0:
        return lab, nlab
    lab = np.asarray(lab, np.intp)
    span = []
    for c in range(2):  # bounding box per label (1-D ufunc.at: numpy's fast path)
        v = np.ascontiguousarray(cells.centre[:, c], np.float64)
        lo, hi = np.full(nlab, np.inf), np.full(nlab, -np.inf)
        np.minimum.at(lo, lab, v)
        np.maximum.at(hi, lab, v)
        span.append(hi - lo)  # inf - inf = nan for a label left without cells
    size = np.hypot(span[0], span[1])
    top = np.full(nlab, -np.inf)
    np.maximum.at(top, lab, np.ascontiguousarray(cells.top, np.float64))
    wide = np.flatnonzero(
        np.isfinite(size) & (size + cell >= rule.min_extent_m) & (top >= rule.peak_min_m)
    )
    if len(wide) == 0:
        return lab, nlab
    lab = lab.copy()
    for k in wide:
        parts = [np.flatnonzero(lab == k)]
        done: list[np.ndarray] = []
        while parts and len(done) + len(parts) < rule.max_parts:
            pieces = _split_one(parts.pop(0), cells, cell, rule, enough)
            (done if len(pieces) == 1 else parts).extend(pieces)
        for part in (done + parts)[1:]:
            lab[part] = nlab
            nlab += 1
    return lab, nlab
