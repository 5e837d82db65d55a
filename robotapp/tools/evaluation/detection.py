"""Detection metrics: IoU, PASCAL VOC AP/MAP, distance bins, the paper's framework
evaluation and the detector's confusion matrix.

All functions are pure: they take sequences of :class:`GtBox` and :class:`Hypothesis`
(any frames, any order) and return new values.

Definitions used throughout
---------------------------
* Boxes are continuous ``(x1, y1, x2, y2)``: width ``x2 - x1``, height ``y2 - y1``
  (no "+1" pixel convention). A box with zero area has IoU 0 with everything.
* A ground truth is *difficult* when its ``difficult`` flag is set or its box is lower
  than :data:`MIN_HEIGHT_PX` (see :func:`is_difficult`; the builder sets the flag from
  the visible fraction, :data:`MIN_VISIBLE_FRACTION`, with :func:`difficult_from`).
  Difficult ground truth is neither a hit nor a miss, and a hypothesis on it is neither
  a true nor a false positive (PASCAL VOC).
* A match needs ``IoU >= iou`` (inclusive).
* Ranking: hypotheses are sorted by score, descending; equal scores keep their input
  order (stable sort). Ties therefore matter: an input order that puts a false positive
  before a true positive of the same score gives a lower AP than the reverse.
* AP is PASCAL VOC 2010+ all-point interpolated AP: with ``K`` ranked hypotheses,
  ``precision[k] = TP(k) / (k + 1)``, ``recall[k] = TP(k) / n_gt``; the precision
  envelope ``p_env[k] = max(precision[k:])`` is monotone; ``AP = sum_k (recall[k] -
  recall[k - 1]) * p_env[k]`` with ``recall[-1] = 0``. With no hypotheses AP is 0.
  With ``n_gt == 0`` AP is undefined: ``NaN``, and that class is left out of the MAP.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from robotapp.common.classes import PERSON_CLASSES
from robotapp.tools.evaluation.types import MIN_HEIGHT_PX, MIN_VISIBLE_FRACTION, GtBox, Hypothesis

__all__ = [
    "APResult",
    "FrameworkResult",
    "MapResult",
    "average_precision",
    "by_distance",
    "confusion_matrix",
    "difficult_from",
    "framework_eval",
    "iou_matrix",
    "is_difficult",
    "mean_ap",
    "within_distance",
]

#: Default distance bins (upper bounds, metres) of the paper's "MAP by distance".
DISTANCE_BINS: tuple[float, ...] = (3.0, 4.0, 5.0, 6.0, 7.0, 10.0)


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class APResult:
    """AP of one class and its curve.

    ``precision``, ``recall``, ``scores`` and ``tp`` have one entry per ranked hypothesis
    that counts (hypotheses ignored on difficult ground truth are left out), in rank
    order. ``n_gt`` is the number of non-difficult ground truth of the class. When
    ``n_gt == 0``, ``ap`` and ``recall`` are NaN.
    """

    ap: float
    precision: np.ndarray
    recall: np.ndarray
    scores: np.ndarray
    n_gt: int
    tp: np.ndarray


@dataclass(frozen=True)
class MapResult:
    """MAP over the classes with ground truth, the AP per class (NaN: no ground truth)
    and each class's curve."""

    map: float
    ap: dict[str, float]
    curves: dict[str, APResult]


@dataclass(frozen=True)
class FrameworkResult:
    """The paper's framework evaluation (see :func:`framework_eval`).

    ``map``: MAP over classes with ground truth; ``recall``: true positives / ground
    truth, all classes together; ``ap`` / ``class_recall``: per class (NaN: no ground
    truth); ``curves``: per-class AP curves; ``n_gt`` / ``n_tp``: counts per class.
    """

    map: float
    recall: float
    ap: dict[str, float]
    class_recall: dict[str, float]
    curves: dict[str, APResult]
    n_gt: dict[str, int]
    n_tp: dict[str, int]


# --------------------------------------------------------------------------- basics


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Intersection over union of every box in ``a`` (N, 4) with every box in ``b``
    (M, 4); returns (N, M).

    Boxes are continuous ``(x1, y1, x2, y2)``: area ``(x2 - x1) * (y2 - y1)``, negative
    extents clipped to 0. A pair whose union is 0 (two empty boxes) has IoU 0.
    """
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    if a.shape[0] == 0 or b.shape[0] == 0:
        return np.zeros((a.shape[0], b.shape[0]), dtype=np.float64)
    area_a = np.clip(a[:, 2] - a[:, 0], 0, None) * np.clip(a[:, 3] - a[:, 1], 0, None)
    area_b = np.clip(b[:, 2] - b[:, 0], 0, None) * np.clip(b[:, 3] - b[:, 1], 0, None)
    iw = np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0])
    ih = np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1])
    inter = np.clip(iw, 0, None) * np.clip(ih, 0, None)
    union = area_a[:, None] + area_b[None, :] - inter
    out = np.zeros_like(inter)
    np.divide(inter, union, out=out, where=union > 0)
    return out


def difficult_from(visible_fraction: float, box: Sequence[float]) -> bool:
    """The builder's rule: difficult when less than MIN_VISIBLE_FRACTION of the person
    is visible or the box is lower than MIN_HEIGHT_PX."""
    return visible_fraction < MIN_VISIBLE_FRACTION or (box[3] - box[1]) < MIN_HEIGHT_PX


def is_difficult(gt: GtBox) -> bool:
    """``gt.difficult`` or a box lower than MIN_HEIGHT_PX."""
    return bool(gt.difficult) or (gt.box[3] - gt.box[1]) < MIN_HEIGHT_PX


def _boxes(items: Sequence[GtBox] | Sequence[Hypothesis]) -> np.ndarray:
    return np.asarray([it.box for it in items], dtype=np.float64).reshape(-1, 4)


def _ap_from_flags(scores: np.ndarray, tp: np.ndarray, n_gt: int) -> APResult:
    """All-point interpolated AP from hypotheses already in rank order."""
    scores = np.asarray(scores, dtype=np.float64)
    tp = np.asarray(tp, dtype=bool)
    k = np.arange(1, tp.size + 1, dtype=np.float64)
    ctp = np.cumsum(tp).astype(np.float64)
    precision = ctp / k if tp.size else np.zeros(0)
    if n_gt == 0:
        recall = np.full(tp.size, np.nan)
        return APResult(float("nan"), precision, recall, scores, 0, tp)
    recall = ctp / n_gt
    if tp.size == 0:
        return APResult(0.0, precision, recall, scores, n_gt, tp)
    envelope = np.maximum.accumulate(precision[::-1])[::-1]
    d_recall = np.diff(np.concatenate(([0.0], recall)))
    ap = float(np.sum(d_recall * envelope))
    return APResult(ap, precision, recall, scores, n_gt, tp)


def _rank(scores: Sequence[float]) -> np.ndarray:
    """Indices by score descending, ties in input order."""
    return np.argsort(-np.asarray(scores, dtype=np.float64), kind="stable")


def _nanmean(values: Sequence[float]) -> float:
    vals = [v for v in values if not np.isnan(v)]
    return float(np.mean(vals)) if vals else float("nan")


# --------------------------------------------------------------------------- detector AP


def average_precision(
    gts: Sequence[GtBox], hyps: Sequence[Hypothesis], cls: str, iou: float = 0.5
) -> APResult:
    """PASCAL VOC (2010+) all-point interpolated AP of class ``cls``.

    Only ground truth and hypotheses of class ``cls`` take part. Hypotheses are ranked by
    score, descending, ties in input order. In rank order each hypothesis is matched,
    within its frame, to the candidate ground truth with the highest IoU, provided that
    IoU >= ``iou``; candidates are the not-yet-matched non-difficult ground truth and all
    difficult ground truth (on equal IoU a non-difficult one is preferred). Then:

    * matched to non-difficult ground truth: true positive (that ground truth is used up);
    * matched to difficult ground truth: ignored, neither TP nor FP (a difficult ground
      truth may absorb several hypotheses);
    * no candidate: false positive (this includes duplicates on used-up ground truth).

    ``n_gt`` is the number of non-difficult ground truth; with ``n_gt == 0`` the AP is
    NaN. The AP formula is in the module docstring.
    """
    g = [x for x in gts if x.cls == cls]
    h = [x for x in hyps if x.cls == cls]
    frames: dict[int, list[int]] = defaultdict(list)
    for i, x in enumerate(g):
        frames[x.frame].append(i)
    gt_boxes = {f: _boxes([g[i] for i in idx]) for f, idx in frames.items()}
    gt_diff = {f: np.array([is_difficult(g[i]) for i in idx], bool) for f, idx in frames.items()}
    used = {f: np.zeros(len(idx), bool) for f, idx in frames.items()}
    n_gt = int(sum(int((~d).sum()) for d in gt_diff.values()))

    scores: list[float] = []
    flags: list[bool] = []
    for j in _rank([x.score for x in h]):
        hyp = h[j]
        tp = False
        ignored = False
        if hyp.frame in frames:
            ious = iou_matrix(np.asarray([hyp.box]), gt_boxes[hyp.frame])[0]
            diff = gt_diff[hyp.frame]
            cand = (ious >= iou) & (diff | ~used[hyp.frame])
            if cand.any():
                best = ious[cand].max()
                top = np.flatnonzero(cand & (ious == best))
                easy = top[~diff[top]]
                pick = int(easy[0]) if easy.size else int(top[0])
                if diff[pick]:
                    ignored = True
                else:
                    used[hyp.frame][pick] = True
                    tp = True
        if not ignored:
            scores.append(float(hyp.score))
            flags.append(tp)
    return _ap_from_flags(np.asarray(scores), np.asarray(flags, bool), n_gt)


def mean_ap(
    gts: Sequence[GtBox],
    hyps: Sequence[Hypothesis],
    classes: Sequence[str] = PERSON_CLASSES,
    iou: float = 0.5,
) -> MapResult:
    """:func:`average_precision` of every class; MAP is the mean over the classes with
    (non-difficult) ground truth, NaN when none has any."""
    curves = {c: average_precision(gts, hyps, c, iou) for c in classes}
    ap = {c: r.ap for c, r in curves.items()}
    return MapResult(_nanmean(list(ap.values())), ap, curves)


# --------------------------------------------------------------------------- distance


def within_distance(
    gts: Sequence[GtBox], hyps: Sequence[Hypothesis], max_m: float
) -> tuple[list[GtBox], list[Hypothesis]]:
    """Ground truth and hypotheses with ``distance_m <= max_m`` (inclusive).

    Anything without a distance (``distance_m is None``) is dropped, ground truth and
    hypotheses alike. Note that a hypothesis just beyond ``max_m`` whose ground truth is
    just within it becomes a miss; that is the bin's definition, not a bug.
    """
    g = [x for x in gts if x.distance_m is not None and x.distance_m <= max_m]
    h = [x for x in hyps if x.distance_m is not None and x.distance_m <= max_m]
    return g, h


def by_distance(
    gts: Sequence[GtBox],
    hyps: Sequence[Hypothesis],
    bins: Sequence[float] = DISTANCE_BINS,
    classes: Sequence[str] = PERSON_CLASSES,
    iou: float = 0.5,
    framework: bool = False,
) -> dict[str, float]:
    """MAP per cumulative distance bin: key ``"<{b:g}"`` (e.g. ``"<3"``) is the MAP on
    :func:`within_distance` ``(gts, hyps, b)``, and ``"all"`` the MAP on everything
    (nothing dropped, also items without distance). A bin without ground truth is NaN.

    ``framework=False`` uses the detector's :func:`mean_ap`; ``framework=True`` uses
    :func:`framework_eval` (the paper's table "MAP by distance" is framework MAP).
    """
    metric: Callable[[Sequence[GtBox], Sequence[Hypothesis]], float]
    if framework:

        def metric(g: Sequence[GtBox], h: Sequence[Hypothesis]) -> float:
            return framework_eval(g, h, classes, iou).map
    else:

        def metric(g: Sequence[GtBox], h: Sequence[Hypothesis]) -> float:
            return mean_ap(g, h, classes, iou).map

    out = {f"<{b:g}": metric(*within_distance(gts, hyps, b)) for b in bins}
    out["all"] = metric(gts, hyps)
    return out


# --------------------------------------------------------------------------- Hungarian


def _pair(gt_boxes: np.ndarray, hyp_boxes: np.ndarray, iou: float) -> list[tuple[int, int]]:
    """One-to-one pairing of ground truth and hypotheses of one frame by IoU.

    Hungarian algorithm on cost ``1 - IoU``; pairs with IoU below ``iou`` are gated
    (cost larger than any sum of allowed costs, so the assignment first maximises the
    number of allowed pairs, then their total IoU) and rejected afterwards.
    Returns (gt index, hypothesis index) pairs.
    """
    if gt_boxes.shape[0] == 0 or hyp_boxes.shape[0] == 0:
        return []
    m = iou_matrix(gt_boxes, hyp_boxes)
    ok = m >= iou
    cost = np.where(ok, 1.0 - m, float(min(m.shape) + 1))
    rows, cols = linear_sum_assignment(cost)
    return [(int(r), int(c)) for r, c in zip(rows, cols, strict=True) if ok[r, c]]


def _on_difficult(g: Sequence[GtBox], h: Sequence[Hypothesis], iou: float) -> np.ndarray:
    """Per hypothesis: IoU >= ``iou`` with some difficult ground truth of the frame."""
    hard = [x for x in g if is_difficult(x)]
    if not hard or not h:
        return np.zeros(len(h), bool)
    return (iou_matrix(_boxes(h), _boxes(hard)) >= iou).any(axis=1)


def _by_frame(items: Sequence) -> dict[int, list[int]]:
    out: dict[int, list[int]] = defaultdict(list)
    for i, x in enumerate(items):
        out[x.frame].append(i)
    return out


# --------------------------------------------------------------------------- framework


def framework_eval(
    gts: Sequence[GtBox],
    hyps: Sequence[Hypothesis],
    classes: Sequence[str] = PERSON_CLASSES,
    iou: float = 0.5,
    ignore_difficult: bool = False,
) -> FrameworkResult:
    """The paper's framework evaluation (detector + tracker + HMM output).

    Per frame, only ground truth and hypotheses with ``in_fov`` True take part (others
    are not counted at all). Ground truth and hypotheses of the frame are paired one to
    one, class-agnostically, by IoU with the Hungarian algorithm (see ``_pair``: cost
    ``1 - IoU``, pairs with IoU < ``iou`` rejected). Then:

    * a paired hypothesis whose class equals its ground truth's class is a true positive
      of that class;
    * every other hypothesis (unpaired, or paired with a ground truth of another class)
      is a false positive of its own class;
    * every ground truth counts in ``n_gt`` of its class, occluded ones included (the
      builder gives the amodal box); with ``ignore_difficult=True`` difficult ground
      truth (see :func:`is_difficult`) still takes part in the pairing, but is not
      counted and a hypothesis paired with it, or unpaired with IoU >= ``iou`` with it,
      is ignored (neither TP nor FP).

    AP per class: the class's hypotheses ranked by score (descending, ties in input
    order) with the TP flags above, all-point interpolation (module docstring); MAP over
    classes with ground truth. ``recall`` = all true positives / all ground truth of the
    ``classes`` (NaN without ground truth); ``class_recall`` per class. Hypotheses and
    ground truth of classes not in ``classes`` take part in the pairing only.
    """
    g = [x for x in gts if x.in_fov]
    h = [x for x in hyps if x.in_fov]
    gframes, hframes = _by_frame(g), _by_frame(h)
    hyp_tp = np.zeros(len(h), bool)
    hyp_ignored = np.zeros(len(h), bool)
    counted = np.array([not (ignore_difficult and is_difficult(x)) for x in g], bool)
    for f, hidx in hframes.items():
        gidx = gframes.get(f, [])
        pairs = _pair(_boxes([g[i] for i in gidx]), _boxes([h[j] for j in hidx]), iou)
        for gi, hj in pairs:
            gt, j = g[gidx[gi]], hidx[hj]
            if not counted[gidx[gi]]:
                hyp_ignored[j] = True
            elif h[j].cls == gt.cls:
                hyp_tp[j] = True
        if ignore_difficult:
            paired = {hidx[hj] for _, hj in pairs}
            on_difficult = _on_difficult([g[i] for i in gidx], [h[j] for j in hidx], iou)
            for hj, j in enumerate(hidx):
                if j not in paired and on_difficult[hj]:
                    hyp_ignored[j] = True

    curves: dict[str, APResult] = {}
    n_gt: dict[str, int] = {}
    n_tp: dict[str, int] = {}
    for c in classes:
        n_gt[c] = int(sum(1 for i, x in enumerate(g) if x.cls == c and counted[i]))
        idx = [j for j, x in enumerate(h) if x.cls == c and not hyp_ignored[j]]
        order = [idx[k] for k in _rank([h[j].score for j in idx])]
        scores = np.asarray([h[j].score for j in order], dtype=np.float64)
        curves[c] = _ap_from_flags(scores, hyp_tp[order] if order else np.zeros(0, bool), n_gt[c])
        n_tp[c] = int(hyp_tp[order].sum()) if order else 0
    ap = {c: r.ap for c, r in curves.items()}
    class_recall = {c: (n_tp[c] / n_gt[c] if n_gt[c] else float("nan")) for c in classes}
    total = sum(n_gt.values())
    recall = sum(n_tp.values()) / total if total else float("nan")
    return FrameworkResult(
        _nanmean(list(ap.values())), recall, ap, class_recall, curves, n_gt, n_tp
    )


# --------------------------------------------------------------------------- confusion


def confusion_matrix(
    gts: Sequence[GtBox],
    hyps: Sequence[Hypothesis],
    classes: Sequence[str] = PERSON_CLASSES,
    iou: float = 0.5,
    min_score: float = 0.0,
) -> np.ndarray:
    """Counts ``C[true, detected]``, shape ``(len(classes) + 1,) * 2`` (6 x 6 by default);
    index 0 is background, index ``k + 1`` is ``classes[k]``.

    Per frame, ground truth and hypotheses (``in_fov`` True, hypotheses with score >=
    ``min_score``) are paired one to one by IoU with the Hungarian algorithm, class-
    agnostically (``_pair``: cost ``1 - IoU``, IoU < ``iou`` rejected). Then:

    * pair of a non-difficult ground truth of class t and a hypothesis of class d:
      ``C[t, d] += 1``;
    * hypothesis of class d paired with nothing: ``C[0, d] += 1`` (background detected);
    * non-difficult ground truth of class t paired with nothing: ``C[t, 0] += 1`` (missed);
    * difficult ground truth (:func:`is_difficult`) takes part in the pairing, but neither
      it nor a hypothesis paired with it is counted; an unpaired hypothesis with IoU >=
      ``iou`` with a difficult ground truth (a duplicate on it) is not counted either, as
      a difficult box absorbs any number of detections in the detector AP.

    ``C[0, 0]`` is always 0 (true negatives are not enumerable). Row-normalising rows
    1.. gives the measurement model p(detected | true). Unknown classes raise ValueError.
    """
    index = {c: k + 1 for k, c in enumerate(classes)}
    for x in (*gts, *hyps):
        if x.cls not in index:
            raise ValueError(f"class {x.cls!r} not in {tuple(classes)}")
    g = [x for x in gts if x.in_fov]
    h = [x for x in hyps if x.in_fov and x.score >= min_score]
    out = np.zeros((len(classes) + 1, len(classes) + 1), dtype=np.int64)
    gframes, hframes = _by_frame(g), _by_frame(h)
    for f in set(gframes) | set(hframes):
        gidx, hidx = gframes.get(f, []), hframes.get(f, [])
        pairs = _pair(_boxes([g[i] for i in gidx]), _boxes([h[j] for j in hidx]), iou)
        paired_g = {gi for gi, _ in pairs}
        paired_h = {hj for _, hj in pairs}
        for gi, hj in pairs:
            gt = g[gidx[gi]]
            if not is_difficult(gt):
                out[index[gt.cls], index[h[hidx[hj]].cls]] += 1
        on_difficult = _on_difficult([g[i] for i in gidx], [h[j] for j in hidx], iou)
        for hj, j in enumerate(hidx):
            if hj not in paired_h and not on_difficult[hj]:
                out[0, index[h[j].cls]] += 1
        for gi, i in enumerate(gidx):
            if gi not in paired_g and not is_difficult(g[i]):
                out[index[g[i].cls], 0] += 1
    return out
