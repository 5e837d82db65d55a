"""Training ROIs and their targets (paper III-B, Fast R-CNN), plain numpy.

Candidates of one image: the dense multi-scale sliding templates T1..T5
(:func:`~robotapp.perception.detection.templates.dsw_rois`, > 29,000 boxes at qHD), plus every
ground-truth box and ``jitter`` random perturbations of each (Fast R-CNN adds the
ground truth to the ROI set; the jitter gives positives at the offsets the local
proposals produce at test time). Each candidate gets the ground truth it overlaps
most (IoU, :func:`~robotapp.perception.detection.detector.box_iou`):

- IoU > ``fg_iou`` (0.6): positive, label = that box's class (1..5);
- IoU < ``bg_iou`` (0.4): background, label 0;
- in between: not used.

A minibatch of N images and R ROIs takes R/N ROIs of each image: at most
``fg_fraction`` R/N positives (0.25, Fast R-CNN), the rest background, of which half
(where there are enough) from the near misses with IoU in [0.1, bg_iou) and the rest
from all background ROIs - a uniform draw would be almost only empty floor and wall,
and the near misses teach where a person ends.

Box-regression targets of a positive ROI (w = x2 - x1, h = y2 - y1, centres cx, cy)
toward its ground truth g, normalised by the model's ``bbox_normalization``::

    t = ((g_cx - cx) / w, (g_cy - cy) / h, log(g_w / w), log(g_h / h))
    t_norm = (t - means) / stds

the inverse of :func:`~robotapp.perception.detection.detector.decode_deltas`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robotapp.perception.detection.detector import box_iou


@dataclass(frozen=True)
class SamplingConfig:
    """ROI sampling parameters (module docstring)."""

    fg_iou: float = 0.6
    bg_iou: float = 0.4
    hard_bg_iou: float = 0.1
    fg_fraction: float = 0.25
    jitter: int = 16
    jitter_scale: float = 0.15

    def __post_init__(self) -> None:
        if not 0.0 <= self.hard_bg_iou < self.bg_iou <= self.fg_iou < 1.0:
            raise ValueError(
                "need 0 <= hard_bg_iou < bg_iou <= fg_iou < 1, got "
                f"{self.hard_bg_iou}, {self.bg_iou}, {self.fg_iou}"
            )
        if not 0.0 < self.fg_fraction <= 1.0:
            raise ValueError(f"fg_fraction must be in (0, 1], got {self.fg_fraction}")


@dataclass(frozen=True)
class RoiBatch:
    """The sampled ROIs of one image: ``boxes`` (K, 4) float32, ``labels`` (K,) int64
    in 0..5, ``targets`` (K, 4) float32 normalised deltas (zeros for background)."""

    boxes: np.ndarray
    labels: np.ndarray
    targets: np.ndarray


def box_targets(
    rois: np.ndarray, gt: np.ndarray, means: np.ndarray, stds: np.ndarray
) -> np.ndarray:
    """Normalised regression targets (K, 4) of ``rois`` toward ``gt`` (both (K, 4))."""
    rois = np.asarray(rois, np.float64)
    gt = np.asarray(gt, np.float64)
    w = np.maximum(rois[:, 2] - rois[:, 0], 1e-3)
    h = np.maximum(rois[:, 3] - rois[:, 1], 1e-3)
    gw = np.maximum(gt[:, 2] - gt[:, 0], 1e-3)
    gh = np.maximum(gt[:, 3] - gt[:, 1], 1e-3)
    t = np.stack(
        [
            (gt[:, 0] + 0.5 * gw - rois[:, 0] - 0.5 * w) / w,
            (gt[:, 1] + 0.5 * gh - rois[:, 1] - 0.5 * h) / h,
            np.log(gw / w),
            np.log(gh / h),
        ],
        axis=1,
    )
    return ((t - means) / stds).astype(np.float32)


def jittered(gt: np.ndarray, n: int, scale: float, rng: np.random.Generator) -> np.ndarray:
    """``n`` random perturbations of each box: centre moved by N(0, scale) of the box
    size, width and height scaled by exp(N(0, scale))."""
    gt = np.asarray(gt, np.float64).reshape(-1, 4)
    if n == 0 or len(gt) == 0:
        return np.zeros((0, 4))
    boxes = np.repeat(gt, n, axis=0)
    w = boxes[:, 2] - boxes[:, 0]
    h = boxes[:, 3] - boxes[:, 1]
    cx = boxes[:, 0] + 0.5 * w + rng.normal(0.0, scale, len(boxes)) * w
    cy = boxes[:, 1] + 0.5 * h + rng.normal(0.0, scale, len(boxes)) * h
    w = w * np.exp(rng.normal(0.0, scale, len(boxes)))
    h = h * np.exp(rng.normal(0.0, scale, len(boxes)))
    return np.stack([cx - 0.5 * w, cy - 0.5 * h, cx + 0.5 * w, cy + 0.5 * h], axis=1)


def sample_rois(
    candidates: np.ndarray,
    gt_boxes: np.ndarray,
    gt_labels: np.ndarray,
    count: int,
    rng: np.random.Generator,
    means: np.ndarray,
    stds: np.ndarray,
    config: SamplingConfig | None = None,
    image_size: tuple[int, int] | None = None,
) -> RoiBatch:
    """Sample ``count`` ROIs of one image (module docstring). ``candidates`` (M, 4)
    template boxes; ``gt_boxes`` (G, 4) with classes ``gt_labels`` (G,) in 1..5;
    ``image_size`` (H, W) clips the jittered boxes. Fewer than ``count`` ROIs only
    when the image has too few candidates."""
    cfg = config or SamplingConfig()
    gt_boxes = np.asarray(gt_boxes, np.float64).reshape(-1, 4)
    gt_labels = np.asarray(gt_labels, np.int64).reshape(-1)
    pool = [np.asarray(candidates, np.float64).reshape(-1, 4)]
    if len(gt_boxes):
        pool += [gt_boxes, jittered(gt_boxes, cfg.jitter, cfg.jitter_scale, rng)]
    boxes = np.concatenate(pool)
    if image_size is not None:
        h, w = image_size
        boxes[:, 0::2] = np.clip(boxes[:, 0::2], 0.0, w)
        boxes[:, 1::2] = np.clip(boxes[:, 1::2], 0.0, h)
    keep = (boxes[:, 2] - boxes[:, 0] >= 2.0) & (boxes[:, 3] - boxes[:, 1] >= 2.0)
    boxes = boxes[keep]
    if len(gt_boxes):
        iou = box_iou(boxes, gt_boxes)
        best = iou.argmax(axis=1)
        overlap = iou[np.arange(len(boxes)), best]
    else:
        best = np.zeros(len(boxes), np.int64)
        overlap = np.zeros(len(boxes))
    fg = np.flatnonzero(overlap > cfg.fg_iou)
    n_fg = min(len(fg), round(cfg.fg_fraction * count))
    fg = rng.choice(fg, n_fg, replace=False) if n_fg else fg[:0]
    bg_all = np.flatnonzero(overlap < cfg.bg_iou)
    hard = bg_all[overlap[bg_all] >= cfg.hard_bg_iou]
    n_bg = min(count - n_fg, len(bg_all))
    n_hard = min(len(hard), n_bg // 2)
    chosen_hard = rng.choice(hard, n_hard, replace=False) if n_hard else hard[:0]
    rest = np.setdiff1d(bg_all, chosen_hard, assume_unique=True)
    n_rest = min(len(rest), n_bg - n_hard)
    bg = np.concatenate([chosen_hard, rng.choice(rest, n_rest, replace=False)])
    index = np.concatenate([fg, bg]).astype(np.int64)
    labels = np.zeros(len(index), np.int64)
    labels[: len(fg)] = gt_labels[best[fg]] if len(fg) else labels[:0]
    targets = np.zeros((len(index), 4), np.float32)
    if len(fg):
        targets[: len(fg)] = box_targets(boxes[fg], gt_boxes[best[fg]], means, stds)
    return RoiBatch(boxes[index].astype(np.float32), labels, targets)
