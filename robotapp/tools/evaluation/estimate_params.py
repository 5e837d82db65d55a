"""``robotapp estimate-params``: the tracker's parameters from labelled data (paper III-C).

Writes a :class:`~robotapp.perception.tracking.params.TrackingParams` file. Classes are
indexed as :data:`~robotapp.perception.types.CLASSES` (0 = background), K = 6.

**Measurement model and prior** (the detector on validation proposals). Every ROI r
of every frame the detector is run on (``pipeline.proposals``, scored by
``pipeline.detector.score`` on ``pipeline.detector.encode``'s image) gets

- a label y_r: the class of the non-difficult visible ground-truth box of highest
  IoU if that IoU >= ``MATCH_IOU``; otherwise, if it overlaps a *difficult* box
  (visible fraction < 0.25 or under 20 px high, :func:`robotapp.tools.evaluation.run._difficult`)
  with IoU >= ``MATCH_IOU``, it is left out; otherwise background (0);
- a detected class c_r = argmax_{m=1..5} s_r[m] if s_r[c_r] >= tau (the pipeline's
  ``score_threshold``), else background (0).

With counts N[x, c] = #{r : y_r = x, c_r = c} and a pseudo-count e (``PSEUDO_COUNT``)

    M[x, c] = (N[x, c] + e) / sum_c' (N[x, c'] + e)      (so no entry is exactly 0)
    prior[x] = sum_c N[x, c] / sum_{x', c} N[x', c]       (label frequencies)

**Transition model** (ground truth). For every person i present in consecutive
frames t-1, t of a recording, n[x', x] counts (class at t-1 = x', class at t = x).
Possible but unobserved transitions (a person class to any class, background
included) get ``alpha`` pseudo-counts from a Dirichlet prior:

    T[x', x] = (n[x', x] + alpha [n[x', x] = 0]) / sum_x'' (n[x', x''] + alpha [n[x', x''] = 0])

for x' >= 1; the background row is absorbing, T[0] = (1, 0, ..., 0) (the authors'
code). T holds per frame at the data's frame rate (``frame_rate_hz``).

**Observation noise** (detections vs ground truth). Each frame's detections
(``decide`` and ``place`` on the same scores: what ``Detector.detect`` returns) are
paired with the ground-truth people with a visible box by IoU >= ``MATCH_IOU`` of
the boxes (Hungarian on the IoU). For pair j with detected floor position z_j,
true floor position g_j (both in the odometry frame) and camera position o_j,
theta_j = atan2 of g_j - o_j and

    e_j = Rot(theta_j)^T (z_j - g_j)          (radial = along the line of sight, lateral)
    R = (1/N) sum_j e_j e_j^T                 (second moment: a bias counts as noise)

**Process noise**. For every person present in three consecutive frames with
stamps s0 < s1 < s2 and true floor positions p0, p1, p2,

    a = 2 ((p2 - p1)/(s2 - s1) - (p1 - p0)/(s1 - s0)) / (s2 - s0)
    q_raw = (1/(2N)) sum_j (a_jx^2 + a_jy^2)  (mean squared acceleration per axis)
    acceleration_var = max(q_raw, ACCELERATION_VAR_FLOOR)

(the discrete white-noise model the tracker uses has E[a^2] = q per axis; the
floor keeps a world of straight walks from giving a rigid filter).

Sources without world ground truth (MobilityAids folders) give proposals only:
the transition and noise models need recordings (``robotapp dataset synth
--format recording``, ``robotapp synth``).
"""

from __future__ import annotations

import datetime
import hashlib
import logging
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from robotapp.common.classes import CLASSES
from robotapp.common.types import CameraMount, DepthFrame, Pose2D
from robotapp.perception.detection.detector import box_iou, decide, place, to_world_floor
from robotapp.perception.pipeline import ProposalPipeline
from robotapp.perception.tracking.hmm import ClassModel
from robotapp.perception.tracking.params import TrackingParams
from robotapp.tools.evaluation.run import _difficult, depth_frame_of

log = logging.getLogger("robotapp.tools.evaluation")

K = len(CLASSES)
#: IoU of a proposal (or detection) with a ground-truth visible box that makes a match.
MATCH_IOU = 0.5
#: Additive pseudo-count per cell of the confusion counts (Laplace smoothing): no
#: entry of M is exactly 0, so no single observation can rule a class out for good.
PSEUDO_COUNT = 1.0
#: Lower bound on acceleration_var, (m/s^2)^2: a standard deviation of ~0.22 m/s^2.
ACCELERATION_VAR_FLOOR = 0.05
#: Label "left out" of :func:`label_proposals` (overlaps only difficult people).
LEFT_OUT = -1


class EstimateError(ValueError):
    """The data cannot give a parameter (says which and why)."""


# -- the estimators (pure functions) ------------------------------------------------------------
def label_proposals(
    rois: np.ndarray,
    gt_boxes: np.ndarray,
    gt_labels: Sequence[int],
    gt_difficult: Sequence[bool],
    iou: float = MATCH_IOU,
) -> np.ndarray:
    """y_r per ROI (R,): the class index of the non-difficult box of highest IoU when
    that IoU >= ``iou``; else :data:`LEFT_OUT` if a difficult box has IoU >= ``iou``;
    else 0 (background)."""
    rois = np.asarray(rois, np.float64).reshape(-1, 4)
    labels = np.zeros(len(rois), np.int64)
    gt = np.asarray(gt_boxes, np.float64).reshape(-1, 4)
    if not len(rois) or not len(gt):
        return labels
    overlap = box_iou(rois, gt)  # (R, G)
    cls = np.asarray(gt_labels, np.int64).reshape(-1)
    hard = np.asarray(gt_difficult, bool).reshape(-1)
    easy = np.where(hard[None, :], -1.0, overlap)
    best = np.argmax(easy, axis=1)
    hit = easy[np.arange(len(rois)), best] >= iou
    labels[hit] = cls[best[hit]]
    if hard.any():
        near_hard = np.max(np.where(hard[None, :], overlap, -1.0), axis=1) >= iou
        labels[~hit & near_hard] = LEFT_OUT
    return labels


def classify_proposals(scores: np.ndarray, threshold: float) -> np.ndarray:
    """c_r per ROI (R,): argmax_{m=1..5} scores[r, m] if that score >= ``threshold``,
    else 0 (background) - the pipeline's per-proposal vote and score threshold."""
    scores = np.asarray(scores, np.float64).reshape(-1, K)
    best = np.argmax(scores[:, 1:], axis=1) + 1
    ok = scores[np.arange(len(scores)), best] >= threshold
    return np.where(ok, best, 0).astype(np.int64)


def confusion_counts(labels: np.ndarray, detected: np.ndarray) -> np.ndarray:
    """N[x, c] (K, K) int: how many ROIs of label x were detected as c; ROIs labelled
    :data:`LEFT_OUT` are not counted."""
    labels = np.asarray(labels, np.int64).reshape(-1)
    detected = np.asarray(detected, np.int64).reshape(-1)
    keep = labels >= 0
    flat = labels[keep] * K + detected[keep]
    return np.bincount(flat, minlength=K * K).reshape(K, K)


def measurement_model(counts: np.ndarray, pseudo_count: float = PSEUDO_COUNT) -> np.ndarray:
    """M[x, c] = (N[x, c] + e) / sum_c' (N[x, c'] + e), e = ``pseudo_count`` > 0."""
    if pseudo_count <= 0:
        raise ValueError(f"pseudo_count must be > 0, got {pseudo_count}")
    n = np.asarray(counts, np.float64) + pseudo_count
    return n / n.sum(axis=1, keepdims=True)


def class_prior(counts: np.ndarray) -> np.ndarray:
    """prior[x] = sum_c N[x, c] / sum N: the label frequencies (background included)."""
    rows = np.asarray(counts, np.float64).sum(axis=1)
    if rows.sum() <= 0:
        raise EstimateError("prior: no labelled proposal")
    return rows / rows.sum()


def count_transitions(frames: Iterable[dict[int, int]]) -> np.ndarray:
    """n[x', x] (K, K) int from consecutive frames of one recording, each a mapping
    person id -> class index: a person in frames t-1 and t counts (x_t-1, x_t)."""
    n = np.zeros((K, K), np.int64)
    prev: dict[int, int] | None = None
    for cur in frames:
        if prev is not None:
            for pid, cls in cur.items():
                if pid in prev:
                    n[prev[pid], cls] += 1
        prev = cur
    return n


def transition_model(counts: np.ndarray, alpha: float = 1.0) -> np.ndarray:
    """T (K, K): for x' >= 1, T[x', x] proportional to n[x', x] + alpha [n[x', x] = 0]
    (a Dirichlet prior of ``alpha`` pseudo-counts on every possible, unobserved
    transition: any person class to any class, background included); T[0] = e_0
    (background absorbing). A person row without any count and alpha = 0 cannot be
    estimated (EstimateError)."""
    if not (math.isfinite(alpha) and alpha >= 0):
        raise ValueError(f"alpha must be >= 0, got {alpha}")
    n = np.asarray(counts, np.float64).copy()
    if n.shape != (K, K) or np.any(n < 0):
        raise ValueError(f"transition counts must be a non-negative ({K}, {K}) array")
    n[1:] += np.where(n[1:] == 0, alpha, 0.0)
    n[0] = 0.0
    n[0, 0] = 1.0
    sums = n.sum(axis=1, keepdims=True)
    if np.any(sums <= 0):
        empty = [CLASSES[i] for i in np.flatnonzero(sums[:, 0] <= 0)]
        raise EstimateError(f"transition: no observed transition from {empty} and alpha = 0")
    return n / sums


def stochastic_for_toml(a: np.ndarray) -> np.ndarray:
    """Rows (or a vector) that still sum to 1 within 1e-6 once written with 6
    significant digits (``TrackingParams.to_toml``) and read back: every entry is
    rounded to 6 significant digits, then each row's largest entry (>= 1/K, so
    written to 1e-6) is set to 1 minus the others."""
    a = np.array(a, np.float64)
    rows = a.reshape(-1, a.shape[-1])
    for row in rows:
        row[:] = [float(f"{v:.6g}") for v in row]
        big = int(np.argmax(row))
        row[big] = 1.0 - (row.sum() - row[big])
    return rows.reshape(a.shape)


def camera_xy(odom: Pose2D, mount: CameraMount) -> np.ndarray:
    """The camera's (x, y) in the odometry frame (the tracker's convention)."""
    c, s = math.cos(odom.yaw), math.sin(odom.yaw)
    return np.array([odom.x + c * mount.x - s * mount.y, odom.y + s * mount.x + c * mount.y])


def ground_frame_errors(detected: np.ndarray, truth: np.ndarray, camera: np.ndarray) -> np.ndarray:
    """e_j = Rot(theta_j)^T (z_j - g_j), (N, 2) as (radial, lateral), theta_j the
    bearing of the true position g_j from the camera o_j (rows of ``detected``,
    ``truth``, ``camera``; ``camera`` may be one (2,) point for all)."""
    z = np.asarray(detected, np.float64).reshape(-1, 2)
    g = np.asarray(truth, np.float64).reshape(-1, 2)
    o = np.broadcast_to(np.asarray(camera, np.float64), g.shape)
    theta = np.arctan2(g[:, 1] - o[:, 1], g[:, 0] - o[:, 0])
    c, s = np.cos(theta), np.sin(theta)
    d = z - g
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)


def second_moment(errors: np.ndarray) -> np.ndarray:
    """R = (1/N) sum_j e_j e_j^T (2, 2)."""
    e = np.asarray(errors, np.float64).reshape(-1, 2)
    if not len(e):
        raise EstimateError("observation_cov: no detection was paired with a person")
    return e.T @ e / len(e)


def accelerations(positions: np.ndarray, stamps: np.ndarray) -> np.ndarray:
    """Second differences (N - 2, 2) of one person's consecutive positions (N, 2) at
    ``stamps`` (N,): a = 2 ((p2 - p1)/(s2 - s1) - (p1 - p0)/(s1 - s0)) / (s2 - s0)."""
    p = np.asarray(positions, np.float64).reshape(-1, 2)
    s = np.asarray(stamps, np.float64).reshape(-1)
    if len(p) < 3:
        return np.zeros((0, 2))
    ds = np.diff(s)
    if np.any(ds <= 0):
        raise ValueError("stamps must increase")
    v = np.diff(p, axis=0) / ds[:, None]
    return 2.0 * np.diff(v, axis=0) / (s[2:] - s[:-2])[:, None]


def acceleration_variance(
    acc: np.ndarray, floor: float = ACCELERATION_VAR_FLOOR
) -> tuple[float, np.ndarray]:
    """(max(q_raw, ``floor``), per-axis raw (2,)): q_raw = mean of a^2 over samples
    and both axes."""
    a = np.asarray(acc, np.float64).reshape(-1, 2)
    if not len(a):
        raise EstimateError(
            "acceleration_var: no person is in three consecutive frames of a recording"
        )
    per_axis = np.mean(a**2, axis=0)
    return max(float(per_axis.mean()), float(floor)), per_axis


def pair_by_iou(
    det_boxes: np.ndarray, gt_boxes: np.ndarray, iou: float = MATCH_IOU
) -> list[tuple[int, int]]:
    """(detection, ground truth) index pairs, one to one, of greatest total IoU among
    pairs with IoU >= ``iou`` (Hungarian)."""
    d = np.asarray(det_boxes, np.float64).reshape(-1, 4)
    g = np.asarray(gt_boxes, np.float64).reshape(-1, 4)
    if not len(d) or not len(g):
        return []
    overlap = box_iou(d, g)
    ok = overlap >= iou
    if not ok.any():
        return []
    rows, cols = linear_sum_assignment(np.where(ok, -overlap, 1.0))
    return [(int(i), int(j)) for i, j in zip(rows, cols, strict=True) if ok[i, j]]


# -- gathering over data ------------------------------------------------------------------------
@dataclass
class Gathered:
    """What the estimators need, summed over the data (:func:`gather`)."""

    confusion: np.ndarray = field(default_factory=lambda: np.zeros((K, K), np.int64))
    transitions: np.ndarray = field(default_factory=lambda: np.zeros((K, K), np.int64))
    errors: list[np.ndarray] = field(default_factory=list)  # (n, 2) radial, lateral
    accelerations: list[np.ndarray] = field(default_factory=list)  # (n, 2) world x, y
    frames: int = 0  # frames the detector ran on
    frames_total: int = 0  # frames of the data
    proposals: int = 0
    left_out: int = 0  # proposals overlapping only difficult people
    detections: int = 0
    frame_rates: set[float] = field(default_factory=set)
    sources: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)

    @property
    def pairs(self) -> int:
        return int(sum(len(e) for e in self.errors))


def to_odometry_frame(world: np.ndarray, robot: Pose2D, odom: Pose2D) -> np.ndarray:
    """True world points (N, 2) into the odometry frame of a frame whose robot is at
    ``robot`` (truth) and ``odom`` (odometry): odom o robot^-1."""
    p = np.asarray(world, np.float64).reshape(-1, 2) - np.array([robot.x, robot.y])
    c, s = math.cos(robot.yaw), math.sin(robot.yaw)
    base = np.stack([c * p[:, 0] + s * p[:, 1], -s * p[:, 0] + c * p[:, 1]], axis=1)
    c, s = math.cos(odom.yaw), math.sin(odom.yaw)
    return np.stack(
        [odom.x + c * base[:, 0] - s * base[:, 1], odom.y + s * base[:, 0] + c * base[:, 1]],
        axis=1,
    )


def _truth_of(dataset: Any) -> Callable[[int], tuple[Pose2D, list[Any]]] | None:
    truth = getattr(dataset, "truth", None)
    return truth if callable(truth) else None


def gather_truth(dataset: Any, out: Gathered) -> None:
    """Transitions and accelerations of one recording's ground truth (all frames)."""
    truth = _truth_of(dataset)
    if truth is None:
        return
    classes: list[dict[int, int]] = []
    tracks: dict[int, list[tuple[int, float, tuple[float, float]]]] = {}
    for index in range(len(dataset)):
        _, people = truth(index)
        stamp = dataset[index].stamp
        stamp = float(index) if stamp is None else float(stamp)
        classes.append({p.id: CLASSES.index(p.cls) for p in people})
        for p in people:
            tracks.setdefault(p.id, []).append((index, stamp, p.world))
    out.transitions += count_transitions(classes)
    for samples in tracks.values():
        run: list[tuple[int, float, tuple[float, float]]] = []
        for sample in [*samples, None]:  # split into runs of consecutive frames
            if sample is not None and (not run or sample[0] == run[-1][0] + 1):
                run.append(sample)
                continue
            if len(run) >= 3:
                acc = accelerations(np.array([r[2] for r in run]), np.array([r[1] for r in run]))
                out.accelerations.append(acc)
            run = [sample] if sample is not None else []


def gather_frame(
    pipeline: ProposalPipeline,
    frame: DepthFrame,
    annotations: Sequence[Any],
    truth: tuple[Pose2D, list[Any]] | None,
    out: Gathered,
) -> None:
    """One frame: label and classify its proposals, pair its detections with the truth."""
    found = pipeline.proposals(frame)
    segments, rois = found.segments, found.rois
    out.frames += 1
    if not len(rois):
        return
    image, source = pipeline.detector.encode(frame.depth, frame.intrinsics)
    scores, boxes = pipeline.detector.score(image, rois, source)
    gt_boxes = np.array([a.box for a in annotations], np.float64).reshape(-1, 4)
    labels = label_proposals(
        rois.boxes,
        gt_boxes,
        [CLASSES.index(a.cls) for a in annotations],
        [_difficult(a.box, a.visible_fraction) for a in annotations],
    )
    cfg = pipeline.detector.config
    out.confusion += confusion_counts(labels, classify_proposals(scores, cfg.score_threshold))
    out.proposals += len(rois)
    out.left_out += int(np.count_nonzero(labels == LEFT_OUT))
    # the detections exactly as Detector.detect makes them, from the same scores
    choices = decide(scores, boxes, rois, cfg.score_threshold, cfg.nms_iou, cfg.background_votes)
    to_world = to_world_floor(frame.mount, frame.odom)
    dets = place(choices, scores, boxes, rois, segments, to_world, frame.intrinsics)
    dets = [d for d in dets if np.all(np.isfinite(d.position_world))]
    out.detections += len(dets)
    if truth is None or not dets:
        return
    robot, people = truth
    people = [p for p in people if p.visible_box is not None]
    pairs = pair_by_iou(
        np.array([d.box for d in dets]), np.array([p.visible_box for p in people], float)
    )
    if not pairs:
        return
    z = np.array([dets[i].position_world for i, _ in pairs])
    g = to_odometry_frame(np.array([people[j].world for _, j in pairs]), robot, frame.odom)
    out.errors.append(ground_frame_errors(z, g, camera_xy(frame.odom, frame.mount)))


def gather(
    sources: Sequence[tuple[Any, CameraMount, str]],
    pipeline: ProposalPipeline,
    frames: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Gathered:
    """Everything the estimators need from ``sources`` (as ``open_source`` gives).

    The ground truth of every frame gives the transitions and accelerations; the
    detector runs on ``frames`` of them (None: all), spread evenly over the data
    (frame round(i (F - 1) / (frames - 1)) of F, i = 0..frames-1)."""
    out = Gathered()
    total = sum(len(ds) for ds, _, _ in sources)
    out.frames_total = total
    if frames is None or frames >= total:
        chosen = set(range(total))
    else:
        chosen = set(np.rint(np.linspace(0, total - 1, max(frames, 1))).astype(int).tolist())
    todo = len(chosen)
    k = 0
    for dataset, mount, description in sources:
        out.sources.append(description)
        reader = getattr(dataset, "reader", None)
        if reader is not None:
            out.frame_rates.add(float(reader.meta.fps))
        gather_truth(dataset, out)
        truth = _truth_of(dataset)
        for index in range(len(dataset)):
            k += 1
            if k - 1 not in chosen:
                continue
            frame = dataset[index]
            depth_frame = depth_frame_of(frame, out.frames, mount, description, out.skipped)
            if depth_frame is None:
                continue
            gather_frame(
                pipeline,
                depth_frame,
                frame.annotations,
                truth(index) if truth is not None else None,
                out,
            )
            if progress is not None:
                progress(out.frames, todo)
    return out


def estimate(
    gathered: Gathered,
    alpha: float = 1.0,
    source: str = "",
    pseudo_count: float = PSEUDO_COUNT,
    acceleration_floor: float = ACCELERATION_VAR_FLOOR,
    score_threshold: float | None = None,
) -> TrackingParams:
    """The parameters (module docstring) from :func:`gather`'s sums; EstimateError
    names what the data cannot give."""
    if not gathered.frame_rates:
        raise EstimateError(
            "no frame rate: the transition model needs recordings (with recording.json)"
        )
    if len(gathered.frame_rates) > 1:
        raise EstimateError(
            f"the recordings have different frame rates {sorted(gathered.frame_rates)}: "
            "estimate from data of one rate"
        )
    if gathered.transitions.sum() == 0:
        raise EstimateError("transition: no person is in two consecutive frames of a recording")
    frame_rate = next(iter(gathered.frame_rates))
    prior = stochastic_for_toml(class_prior(gathered.confusion))
    m = stochastic_for_toml(measurement_model(gathered.confusion, pseudo_count))
    t = stochastic_for_toml(transition_model(gathered.transitions, alpha))
    errors = np.concatenate(gathered.errors) if gathered.errors else np.zeros((0, 2))
    r = second_moment(errors)
    if np.any(np.linalg.eigvalsh(r) <= 0):
        raise EstimateError(f"observation_cov {r.tolist()} is singular: too few pairs")
    acc = np.concatenate(gathered.accelerations) if gathered.accelerations else np.zeros((0, 2))
    q, q_axes = acceleration_variance(acc, acceleration_floor)
    extra: dict[str, Any] = {
        "frames": gathered.frames,
        "frames_total": gathered.frames_total,
        "skipped_frames": len(gathered.skipped),
        "proposals": gathered.proposals,
        "proposals_labelled": int(gathered.confusion.sum()),
        "proposals_left_out": gathered.left_out,
        "label_counts": [int(v) for v in gathered.confusion.sum(axis=1)],
        "confusion_counts": [[int(v) for v in row] for row in gathered.confusion],
        "measurement_pseudo_count": float(pseudo_count),
        "match_iou": MATCH_IOU,
        "detections": gathered.detections,
        "pairs": len(errors),
        "observation_mean_error_m": [float(v) for v in errors.mean(axis=0)],
        "observation_rms_error_m": [float(v) for v in np.sqrt(np.diag(r))],
        "observation_median_abs_error_m": [float(v) for v in np.median(np.abs(errors), axis=0)],
        "transitions": int(gathered.transitions.sum()),
        "transition_counts": [[int(v) for v in row] for row in gathered.transitions],
        "alpha": float(alpha),
        "acceleration_samples": len(acc),
        "acceleration_var_raw": float(q_axes.mean()),
        "acceleration_var_raw_xy": [float(v) for v in q_axes],
        "acceleration_var_floor": float(acceleration_floor),
    }
    if score_threshold is not None:
        extra["score_threshold"] = float(score_threshold)
    return TrackingParams(ClassModel(prior, m, t), q, r, frame_rate, source, extra)


def describe_source(
    command: str, data: Sequence[str], model: str | Path, gathered: Gathered
) -> str:
    """The ``source`` text: command, data, model (with its SHA-256) and the date."""
    path = Path(model)
    try:
        digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    except OSError:
        digest = "unreadable"
    date = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    return (
        f"{command} | data: {', '.join(data)} ({len(gathered.sources)} sources, "
        f"{gathered.frames_total} frames, detector on {gathered.frames}) | "
        f"model: {path} (sha256 {digest}) | {date}"
    )
