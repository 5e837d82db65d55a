"""CLEAR MOT tracking metrics (MOTA, MOTP) for people on the ground plane.

Definitions follow Bernardin & Stiefelhagen, "Evaluating Multiple Object Tracking
Performance: The CLEAR MOT Metrics", EURASIP J. Image and Video Processing 2008.
For every frame t the ground-truth objects o_i and the tracker's hypotheses h_j are put
into correspondence; a pair may only be matched when its distance is within the
threshold T (here ``radius_m``, Euclidean distance on the floor, metres, ``d <= T``):

1. Correspondences of the previous frames are kept: a ground truth whose last matched
   hypothesis id is present again and still within T is matched to it again.
2. The remaining objects and hypotheses are assigned with the Hungarian algorithm on
   their Euclidean distances (pairs farther than T are not allowed; the most pairs are
   matched first, then the smallest total distance).
3. A match (o, h) made in step 2 is an identity switch (mme_t) when o was matched
   before, at any earlier frame, to a hypothesis id other than h.
4. Unmatched ground truth are misses (m_t), unmatched hypotheses false positives (fp_t).

With c_t the number of matches in frame t, d_t^i the distance of match i and g_t the
number of ground-truth objects in frame t:

    MOTP = sum_{i,t} d_t^i / sum_t c_t                  (metres, lower is better)
    MOTA = 1 - sum_t (m_t + fp_t + mme_t) / sum_t g_t   (at most 1, may be negative)

Agreement with py-motmetrics (``MOTAccumulator`` fed the Euclidean distance matrix with
entries beyond T set to NaN, default ``max_switch_time``): the procedure mirrors its
``update()`` step for step, so MOTA, MOTP, switches, false positives and misses are
identical. Its rules reproduced here:

* step 1 runs only when the frame has both objects and hypotheses; objects are visited
  in the order given and each hypothesis can be re-taken once;
* the "last match" of an object is the last hypothesis id it was ever matched to; it
  is not forgotten while the object is missed or absent, so a person who comes back
  with a new track id counts one switch (there is no time limit on switches);
* a switch is only decided in step 2 (a kept correspondence is never a switch), and a
  switched pair still counts as matched (c_t) and enters MOTP; motmetrics' separate
  ``num_matches`` is our ``matches - id_switches`` (its ``num_detections`` is ours);
* the Hungarian step uses motmetrics' scipy solver convention: forbidden pairs get the
  finite cost ``2 r c + 1`` (r = min(N, M), c = 1 + the largest allowed cost) so that
  ties resolve the same way;
* ``n_gt`` is the total number of ground-truth occurrences over all frames.

Edge cases: empty frames are fine (they count in ``frames``). With no ground truth at all
(``n_gt == 0``) MOTA is NaN (undefined; py-motmetrics would give NaN without false
positives and -inf with some). With no matches MOTP is NaN.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

__all__ = ["MotFrame", "MotResult", "clear_mot"]


@dataclass(frozen=True)
class MotFrame:
    """One frame: ground-truth ids and world-frame positions (N, 2), hypothesis ids and
    positions (M, 2), metres. Ids must be unique within the frame."""

    gt_ids: tuple[int, ...]
    gt_xy: np.ndarray
    hyp_ids: tuple[int, ...]
    hyp_xy: np.ndarray

    def __post_init__(self) -> None:
        for ids, xy, name in ((self.gt_ids, self.gt_xy, "gt"), (self.hyp_ids, self.hyp_xy, "hyp")):
            arr = np.asarray(xy, dtype=float)
            if arr.size == 0:
                arr = arr.reshape(0, 2)
            if arr.ndim != 2 or arr.shape[1] != 2:
                raise ValueError(f"{name}_xy must have shape (n, 2), got {arr.shape}")
            if arr.shape[0] != len(ids):
                raise ValueError(f"{name}_xy has {arr.shape[0]} rows for {len(ids)} {name} ids")
            if len(set(ids)) != len(ids):
                raise ValueError(f"{name}_ids must be unique within a frame: {ids}")
            object.__setattr__(self, f"{name}_ids", tuple(int(i) for i in ids))
            object.__setattr__(self, f"{name}_xy", arr)


@dataclass(frozen=True)
class MotResult:
    """CLEAR MOT over a sequence.

    ``mota``: NaN when ``n_gt == 0``; ``motp``: mean distance of matched pairs, metres
    (NaN without matches); ``matches``: matched pairs including those that were identity
    switches (sum of c_t); ``n_gt``: ground-truth occurrences; ``frames``: frames seen.
    """

    mota: float
    motp: float
    id_switches: int
    false_positives: int
    misses: int
    matches: int
    n_gt: int
    frames: int


def _solve(costs: np.ndarray) -> list[tuple[int, int]]:
    """Minimum-cost assignment with NaN = forbidden, as motmetrics' scipy solver does it:
    forbidden pairs get a cost large enough that the most pairs are matched first."""
    valid = np.isfinite(costs)
    if costs.size == 0 or not valid.any():
        return []
    if valid.all():
        finite = costs
    else:
        c = np.abs(costs[valid]).max() + 1
        large = 2 * min(costs.shape) * c + 1
        finite = np.where(valid, costs, large)
    rows, cols = linear_sum_assignment(finite)
    return [(int(i), int(j)) for i, j in zip(rows, cols, strict=True) if valid[i, j]]


def clear_mot(frames: Sequence[MotFrame], radius_m: float = 0.5) -> MotResult:
    """CLEAR MOT (MOTA, MOTP, identity switches, false positives, misses) of a sequence;
    pairs farther than ``radius_m`` metres (Euclidean, on the floor) never match.
    See the module docstring for the exact rules."""
    if not radius_m > 0:
        raise ValueError(f"radius_m must be positive, got {radius_m}")
    last_hyp: dict[int, int] = {}  # gt id -> hypothesis id it was last matched to
    switches = fps = misses = matches = n_gt = 0
    dist_sum = 0.0
    for frame in frames:
        gt_ids, hyp_ids = frame.gt_ids, frame.hyp_ids
        n, m = len(gt_ids), len(hyp_ids)
        n_gt += n
        gt_used = np.zeros(n, dtype=bool)
        hyp_used = np.zeros(m, dtype=bool)
        if n and m:
            diff = frame.gt_xy[:, None, :] - frame.hyp_xy[None, :, :]
            dists = np.sqrt((diff**2).sum(axis=2))
            dists[dists > radius_m] = np.nan
            hyp_index = {h: j for j, h in enumerate(hyp_ids)}
            # 1. keep the correspondences that are still within the radius
            for i, o in enumerate(gt_ids):
                prev = last_hyp.get(o)
                j = None if prev is None else hyp_index.get(prev)
                if j is None or hyp_used[j] or not np.isfinite(dists[i, j]):
                    continue
                gt_used[i] = hyp_used[j] = True
                matches += 1
                dist_sum += float(dists[i, j])
            # 2. Hungarian on the rest
            dists[gt_used, :] = np.nan
            dists[:, hyp_used] = np.nan
            for i, j in _solve(dists):
                o, h = gt_ids[i], hyp_ids[j]
                if o in last_hyp and last_hyp[o] != h:
                    switches += 1
                last_hyp[o] = h
                gt_used[i] = hyp_used[j] = True
                matches += 1
                dist_sum += float(dists[i, j])
        misses += int(n - gt_used.sum())
        fps += int(m - hyp_used.sum())
    mota = 1.0 - (misses + fps + switches) / n_gt if n_gt else math.nan
    motp = dist_sum / matches if matches else math.nan
    return MotResult(
        mota=mota,
        motp=motp,
        id_switches=switches,
        false_positives=fps,
        misses=misses,
        matches=matches,
        n_gt=n_gt,
        frames=len(frames),
    )
