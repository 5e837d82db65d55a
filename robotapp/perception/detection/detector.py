"""Fast R-CNN detector on the colour-encoded depth image (paper III-B).

Pipeline of :meth:`Detector.detect`:

1. :meth:`Detector.encode` - the depth re-projected into the model's canonical camera
   (:mod:`~robotapp.perception.detection.canonical`; skipped when the frame's camera is
   it), nearest-resized to the model's input and jet-encoded; :meth:`Detector.score` -
   the ROIs (the frame's pixels) mapped into the input the same way, the network run in
   chunks, the per-class box deltas decoded in the frame's pixels, clipped.
2. :func:`decide` - the paper's test-time procedure (pure function): class of a
   proposal = argmax of its scores; class of a segment = the class most of its
   5*l proposals voted for; the segment's detection = its best-scoring proposal of
   that class; keep if score >= threshold; NMS across segments.
3. Position of each detection from the regressed box and the segment's distance,
   into the camera optical frame, then the world frame via ``to_world``.

Box-delta decoding (Fast R-CNN parametrisation), for a ROI with width
w = x2 - x1, height h = y2 - y1, centre cx = x1 + w/2, cy = y1 + h/2, and the
network's normalised deltas d_norm for class c:

    d  = d_norm * stds + means                     (bbox_normalization, metadata)
    x  = dx * w + cx,        y  = dy * h + cy
    w' = exp(dw) * w,        h' = exp(dh) * h      (dw, dh clipped at log(1000/16))
    box = (x - w'/2, y - h'/2, x + w'/2, y + h'/2), clipped to [0, W] x [0, H]

Boxes are continuous (x2 - x1 is the width, no "+1" pixel convention). Because the
decoding is linear in the ROI's scale per axis, decoding in depth-image pixels with
the depth-image ROIs gives the same boxes as decoding in network-input pixels and
scaling back.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from robotapp.common.classes import CLASSES
from robotapp.common.geometry import (
    backproject_pixels,
    base_from_optical,
    transform,
    world_from_base,
)
from robotapp.common.types import CameraMount, Intrinsics, Pose2D
from robotapp.perception.detection.canonical import CanonicalMap, InputGeometry, same_camera
from robotapp.perception.detection.encoding import jet_encode
from robotapp.perception.detection.model_meta import ENCODINGS, ModelError, ModelMeta
from robotapp.perception.detection.types import Detection, RoiSet, Segment

N_CLASSES = len(CLASSES)
#: Largest log-scale delta applied (Detectron's clip), so exp() cannot overflow.
DELTA_LOG_CLIP = math.log(1000.0 / 16.0)


@dataclass(frozen=True)
class DetectorConfig:
    """Detector settings.

    ``model_path`` the ONNX model (see :mod:`model_meta`); ``threads`` ONNX Runtime
    intra-op threads; ``score_threshold`` minimum score of the winning class (the
    authors' code: 0.9); ``nms_iou`` IoU above which a lower-scoring detection is
    suppressed (0.3); ``max_rois_per_batch`` ROIs per network run (big sets such as
    DSW are chunked to bound memory; each chunk recomputes the backbone);
    ``expected_encoding`` / ``expected_encoding_range_m`` the depth encoding the
    rest of the pipeline produces (None = accept the model's); ``expected_classes``
    the class order; ``background_votes`` whether background is a class a proposal
    can vote for (False = the paper's eq. 3, the argmax over the person classes
    m = 1..M only; True = argmax over all six, so a segment whose proposals mostly
    look like background is no person). See :func:`decide`.
    """

    model_path: str | Path
    threads: int = 2
    score_threshold: float = 0.9
    nms_iou: float = 0.3
    max_rois_per_batch: int = 8192
    expected_encoding: str | None = None
    expected_encoding_range_m: tuple[float, float] | None = None
    expected_classes: tuple[str, ...] = CLASSES
    background_votes: bool = False

    def __post_init__(self) -> None:
        # Checked types: a trailing comma (0.9,) must not silently disable a threshold.
        for name in ("score_threshold", "nms_iou"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or isinstance(v, bool) or not math.isfinite(v):
                raise ValueError(f"DetectorConfig.{name} must be a number, got {v!r}")
        if not 0.0 <= self.score_threshold <= 1.0:
            raise ValueError(f"score_threshold must be in [0, 1], got {self.score_threshold}")
        if not 0.0 < self.nms_iou <= 1.0:
            raise ValueError(f"nms_iou must be in (0, 1], got {self.nms_iou}")
        for name in ("threads", "max_rois_per_batch"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"DetectorConfig.{name} must be an integer >= 1, got {v!r}")
        if self.expected_encoding is not None and self.expected_encoding not in ENCODINGS:
            raise ValueError(
                f"expected_encoding must be one of {ENCODINGS} or None, got "
                f"{self.expected_encoding!r}"
            )


class SegmentChoice(NamedTuple):
    """One kept detection of :func:`decide`: the ROI whose regressed box it is, the
    winning class, and how many proposals of its segment voted for it (1 for DSW). (Not
    the behaviour's :class:`robotapp.behaviors.behavior.Decision`.)"""

    roi: int
    label: int
    votes: int


# -- pure numpy helpers --------------------------------------------------------------
def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU matrix (len(a), len(b)) of (x1, y1, x2, y2) boxes:
    area(a ∩ b) / (area(a) + area(b) - area(a ∩ b)), 0 where the union is empty."""
    a = np.asarray(a, np.float64).reshape(-1, 4)
    b = np.asarray(b, np.float64).reshape(-1, 4)
    iw = np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0])
    ih = np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1])
    inter = np.clip(iw, 0.0, None) * np.clip(ih, 0.0, None)
    area_a = np.clip(a[:, 2] - a[:, 0], 0, None) * np.clip(a[:, 3] - a[:, 1], 0, None)
    area_b = np.clip(b[:, 2] - b[:, 0], 0, None) * np.clip(b[:, 3] - b[:, 1], 0, None)
    union = area_a[:, None] + area_b[None, :] - inter
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(union > 0, inter / union, 0.0)


def nms(boxes: np.ndarray, scores: np.ndarray, iou: float) -> np.ndarray:
    """Greedy non-maximum suppression: repeatedly keep the highest-scoring remaining
    box (ties: lower index first) and drop every remaining box whose IoU with it is
    > ``iou``. Returns the kept indices (int64), highest score first."""
    boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
    scores = np.asarray(scores, np.float64).reshape(-1)
    if boxes.shape[0] != scores.shape[0]:
        raise ValueError(f"nms: {boxes.shape[0]} boxes but {scores.shape[0]} scores")
    order = np.argsort(-scores, kind="stable")
    keep: list[int] = []
    while order.size:
        i = int(order[0])
        keep.append(i)
        rest = order[1:]
        if rest.size:
            overlap = box_iou(boxes[i : i + 1], boxes[rest])[0]
            rest = rest[overlap <= iou]
        order = rest
    return np.asarray(keep, np.int64)


def decode_deltas(
    rois: np.ndarray,
    deltas: np.ndarray,
    means: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
    stds: Sequence[float] = (1.0, 1.0, 1.0, 1.0),
) -> np.ndarray:
    """Per-class regressed boxes (R, K, 4) from ROIs (R, 4) and normalised deltas
    (R, 4K), Fast R-CNN parametrisation (see the module docstring); not clipped."""
    rois = np.asarray(rois, np.float64).reshape(-1, 4)
    d = np.asarray(deltas, np.float64).reshape(rois.shape[0], -1, 4)
    d = d * np.asarray(stds, np.float64) + np.asarray(means, np.float64)
    w = rois[:, 2] - rois[:, 0]
    h = rois[:, 3] - rois[:, 1]
    cx = rois[:, 0] + 0.5 * w
    cy = rois[:, 1] + 0.5 * h
    px = d[..., 0] * w[:, None] + cx[:, None]
    py = d[..., 1] * h[:, None] + cy[:, None]
    pw = np.exp(np.minimum(d[..., 2], DELTA_LOG_CLIP)) * w[:, None]
    ph = np.exp(np.minimum(d[..., 3], DELTA_LOG_CLIP)) * h[:, None]
    return np.stack([px - 0.5 * pw, py - 0.5 * ph, px + 0.5 * pw, py + 0.5 * ph], axis=-1)


def resize_nearest(image: np.ndarray, height: int, width: int) -> np.ndarray:
    """Nearest-neighbour resize (vectorised): output pixel (i, j) takes source pixel
    (floor((i + 0.5) * H_src / height), floor((j + 0.5) * W_src / width)), i.e. pixel
    centres are aligned. Nearest (not area) on purpose: averaging jet colours gives
    colours that are not on the colour map (false depths at edges)."""
    src_h, src_w = image.shape[:2]
    if (src_h, src_w) == (height, width):
        return image
    rows = np.minimum(((np.arange(height) + 0.5) * (src_h / height)).astype(np.intp), src_h - 1)
    cols = np.minimum(((np.arange(width) + 0.5) * (src_w / width)).astype(np.intp), src_w - 1)
    return image[rows[:, None], cols[None, :]]


def decide(
    scores: np.ndarray,
    boxes: np.ndarray,
    rois: RoiSet,
    threshold: float,
    nms_iou: float,
    background_votes: bool = False,
) -> list[SegmentChoice]:
    """The paper's test-time decision, on already computed network outputs.

    ``scores`` (R, 6) softmax, ``boxes`` (R, 6, 4) regressed per class, ``rois`` for
    the segment index of each row. For each segment s >= 0 with proposals P_s:

    - vote of proposal p = argmax_{m = 1..M} scores[p, m], the paper's eq. 3 over
      the M = 5 person classes (with ``background_votes``: argmax over all six
      classes, background included);
    - winner c* = the class with most votes (ties: lower class index);
      c* = background (only with ``background_votes``) -> the segment is no person;
    - detection = p* = argmax over the proposals that voted c* of scores[p, c*],
      with box boxes[p*, c*]; kept if scores[p*, c*] >= ``threshold``.

    Why the person classes only by default: the paper's eq. 3 takes the argmax over
    m in {1..M}, and its training labels every template whose IoU with the person
    is below 0.4 as background; a segment's 5 l templates of five shapes slid over
    +-4 strides are mostly such boxes, so with background voting the majority of a
    well-seen person's proposals is background (measured: most people missed). The
    score threshold on the winning proposal, not the vote, rejects non-people.
    (Reading the argmax as over all six scores, background included, is what
    ``background_votes`` does; the default follows the paper.)

    ROIs with segment -1 (dense sliding window) are each their own candidate: kept
    if their argmax over all six classes is not background and its score >=
    ``threshold`` (votes = 1).
    Then greedy NMS across all candidates (IoU > ``nms_iou`` suppressed, class
    agnostic: one person, one detection). Returns the kept choices, highest
    score first.
    """
    scores = np.asarray(scores)
    boxes = np.asarray(boxes)
    r = len(rois)
    if scores.shape != (r, N_CLASSES) or boxes.shape != (r, N_CLASSES, 4):
        raise ValueError(
            f"decide: scores {scores.shape} / boxes {boxes.shape} do not match {r} ROIs"
        )
    seg = np.asarray(rois.segment).reshape(-1)
    if not r:
        votes_of = np.zeros(0, np.intp)
    elif background_votes:
        votes_of = np.argmax(scores, axis=1)
    else:
        votes_of = np.argmax(scores[:, 1:], axis=1) + 1
    cands: list[SegmentChoice] = []
    # DSW ROIs: every ROI individually.
    dsw = np.flatnonzero(seg < 0)
    if dsw.size:
        lab = np.argmax(scores[dsw], axis=1)  # no vote: background is a class here
        ok = (lab != 0) & (scores[dsw, lab] >= threshold)
        cands += [SegmentChoice(int(i), int(c), 1) for i, c in zip(dsw[ok], lab[ok], strict=True)]
    # Segment proposals: majority vote per segment.
    for s in np.unique(seg[seg >= 0]):
        idx = np.flatnonzero(seg == s)
        counts = np.bincount(votes_of[idx], minlength=N_CLASSES)
        if not background_votes:
            counts[0] = 0
        winner = int(np.argmax(counts))
        if winner == 0 or counts[winner] == 0:
            continue
        voters = idx[votes_of[idx] == winner]
        best = int(voters[np.argmax(scores[voters, winner])])
        if scores[best, winner] >= threshold:
            cands.append(SegmentChoice(best, winner, int(counts[winner])))
    if not cands:
        return []
    cand_boxes = np.array([boxes[d.roi, d.label] for d in cands])
    cand_scores = np.array([scores[d.roi, d.label] for d in cands])
    return [cands[int(k)] for k in nms(cand_boxes, cand_scores, nms_iou)]


# -- the detector --------------------------------------------------------------------
def session_options(config: DetectorConfig):  # -> onnxruntime.SessionOptions
    """ONNX Runtime options from the config: ``threads`` intra-op threads (not
    spinning when idle), one inter-op thread, sequential execution, all graph
    optimisations."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = config.threads
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    # no busy-waiting of the pool's threads after a run: on a 2-core laptop they would
    # take the CPU from the next frame's proposals (and from the rest of the app)
    opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    return opts


class Detector:
    """A Fast R-CNN model (ONNX Runtime, CPU) plus the paper's decision procedure.

    The constructor loads and validates the model (:class:`ModelMeta`, raising
    :class:`~robotapp.perception.detection.model_meta.ModelError`) and checks it against the
    config's expectations.
    """

    def __init__(self, config: DetectorConfig) -> None:
        import onnxruntime as ort

        self.config = config
        self.session_options = session_options(config)
        try:
            self.session = ort.InferenceSession(
                str(config.model_path),
                sess_options=self.session_options,
                providers=["CPUExecutionProvider"],
            )
        except Exception as exc:  # ONNX Runtime raises its own (non-ValueError) types
            raise ModelError(f"cannot load detector model {config.model_path}: {exc}") from exc
        self.meta = ModelMeta.from_session(self.session)
        self.meta.check_against(config)
        self._mean = np.asarray(self.meta.pixel_mean, np.float32)
        self._scale = np.asarray(self.meta.pixel_scale, np.float32)
        self._map: CanonicalMap | None = None  # the last frame camera's (:meth:`encode`)

    def preprocess(self, image_rgb: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8 -> (1, 3, H_in, W_in) float32: nearest resize to the model
        input, then x = (rgb - pixel_mean) * pixel_scale per channel."""
        if image_rgb.ndim != 3 or image_rgb.shape[2] != 3:
            raise ValueError(f"image must be (H, W, 3), got {image_rgb.shape}")
        small = resize_nearest(image_rgb, self.meta.input_height, self.meta.input_width)
        x = (small.astype(np.float32) - self._mean) * self._scale
        return np.ascontiguousarray(x.transpose(2, 0, 1)[None])

    def encode(
        self, depth: np.ndarray, intrinsics: Intrinsics | None = None
    ) -> tuple[np.ndarray, InputGeometry | tuple[int, int] | None]:
        """The colour-encoded depth image this model scores, as its metadata says, and the
        ``source_size`` to pass to :meth:`score` with it (how ``depth``'s pixels lie in the
        network input).

        ``intrinsics`` (the frame's camera) other than the model's canonical camera
        (:attr:`ModelMeta.canonical_camera`): the depth is first re-projected into the
        canonical camera (:class:`~robotapp.perception.detection.canonical.CanonicalMap`:
        nearest sample, 0 outside the frame's view, never stretched) and ``source_size`` is
        that map's :class:`InputGeometry`. The canonical camera itself, or None (the depth
        taken as already in it, as before the canonical camera): no resampling, the
        depth-image size (or None) as ``source_size``. "jet-minmax": jet over the image's
        own min and max; "jet-fixed": jet over the model's fixed range, of the depth
        already nearest-resized to the model's input (the same pixels as resizing the
        encoded image)."""
        meta = self.meta
        lo, hi = tuple(meta.encoding_range_m or (0.5, 8.0))
        mapping = self._canonical_map(intrinsics)
        if mapping is None:
            if meta.encoding == "jet-minmax":
                return jet_encode(depth, mode="minmax"), None
            small = resize_nearest(depth, meta.input_height, meta.input_width)
            return jet_encode(small, mode="fixed", min_m=lo, max_m=hi), depth.shape[:2]
        geometry = mapping.input_geometry(meta.input_height, meta.input_width)
        if meta.encoding == "jet-minmax":
            return jet_encode(mapping.resample(depth), mode="minmax"), geometry
        small = mapping.resample_to_input(depth, meta.input_height, meta.input_width)
        return jet_encode(small, mode="fixed", min_m=lo, max_m=hi), geometry

    def _canonical_map(self, intrinsics: Intrinsics | None) -> CanonicalMap | None:
        """The map from ``intrinsics`` into the canonical camera; None when there is
        nothing to map (None, or the canonical camera itself). Kept for the last camera."""
        if intrinsics is None or same_camera(intrinsics, self.meta.canonical_camera):
            return None
        if self._map is None or self._map.source != intrinsics:
            self._map = CanonicalMap(intrinsics, self.meta.canonical_camera)
        return self._map

    def score(
        self,
        image_rgb: np.ndarray,
        rois: RoiSet,
        source_size: InputGeometry | tuple[int, int] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Network outputs for ``rois`` on ``image_rgb`` (the colour-encoded depth image,
        uint8 (H, W, 3), nearest-resized to the input if it is not at its size; ROIs in
        pixels of the depth image). ``source_size``: None = the depth image is
        ``image_rgb``'s size; (H, W) = ``image_rgb`` is at the model's input size
        (encoded from the nearest-resized depth, which gives the same pixels as resizing
        the encoded image) and (H, W) is the depth image's size; an
        :class:`InputGeometry` (:meth:`encode` through the canonical camera) = how the
        depth image's pixels lie in the input.

        ROIs go to the input by the geometry (a resize: sx = W_in / W, sy = H_in / H) and
        run in chunks of ``max_rois_per_batch``. Returns ``scores`` (R, 6) float32 and
        ``boxes`` (R, 6, 4) float32 per class, decoded (module docstring) in depth-image
        pixels and clipped to [0, W] x [0, H].
        """
        if isinstance(source_size, InputGeometry):
            geometry = source_size
        else:
            h, w = source_size if source_size is not None else image_rgb.shape[:2]
            geometry = InputGeometry.resize(h, w, self.meta.input_height, self.meta.input_width)
        boxes_px = np.asarray(rois.boxes, np.float32).reshape(-1, 4)
        r = boxes_px.shape[0]
        if r == 0:
            return np.zeros((0, N_CLASSES), np.float32), np.zeros((0, N_CLASSES, 4), np.float32)
        image = self.preprocess(image_rgb)
        net_rois = np.empty((r, 5), np.float32)
        net_rois[:, 0] = 0.0
        net_rois[:, 1:] = geometry.to_input(boxes_px)
        scores = np.empty((r, N_CLASSES), np.float32)
        deltas = np.empty((r, 4 * N_CLASSES), np.float32)
        step = self.config.max_rois_per_batch
        for a in range(0, r, step):
            s, d = self.session.run(
                ["scores", "deltas"], {"image": image, "rois": net_rois[a : a + step]}
            )
            scores[a : a + step] = s
            deltas[a : a + step] = d
        boxes = decode_deltas(boxes_px, deltas, self.meta.bbox_means, self.meta.bbox_stds)
        boxes[..., 0::2] = np.clip(boxes[..., 0::2], 0.0, geometry.width)
        boxes[..., 1::2] = np.clip(boxes[..., 1::2], 0.0, geometry.height)
        return scores, boxes.astype(np.float32)

    def score_depth(
        self, depth: np.ndarray, intrinsics: Intrinsics, rois: RoiSet
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`encode` then :meth:`score`: the network's outputs for ``rois`` (pixels of
        ``depth``, a frame of camera ``intrinsics``) on that depth frame."""
        image, source = self.encode(depth, intrinsics)
        return self.score(image, rois, source)

    def detect(
        self,
        image_rgb: np.ndarray,
        rois: RoiSet,
        segments: Sequence[Segment],
        to_world: Callable[[np.ndarray], np.ndarray],
        intrinsics: Intrinsics,
        distance_for_box: Callable[[np.ndarray], float | None] | None = None,
        source_size: InputGeometry | tuple[int, int] | None = None,
    ) -> list[Detection]:
        """Detections of one frame (paper III-B), highest score first (``source_size``:
        see :meth:`score`).

        See :func:`decide` for the decision and :func:`place` for the position.
        Distance: the segment's centroid z (optical); for DSW ROIs (segment -1)
        ``distance_for_box(box)`` if given, else NaN (the detection is still returned
        for image-space evaluation; its positions are NaN - filter with
        ``math.isfinite(det.distance_m)`` before tracking).
        """
        scores, boxes = self.score(image_rgb, rois, source_size)
        choices = decide(
            scores,
            boxes,
            rois,
            self.config.score_threshold,
            self.config.nms_iou,
            self.config.background_votes,
        )
        return place(choices, scores, boxes, rois, segments, to_world, intrinsics, distance_for_box)


def place(
    choices: Sequence[SegmentChoice],
    scores: np.ndarray,
    boxes: np.ndarray,
    rois: RoiSet,
    segments: Sequence[Segment],
    to_world: Callable[[np.ndarray], np.ndarray],
    intrinsics: Intrinsics,
    distance_for_box: Callable[[np.ndarray], float | None] | None = None,
) -> list[Detection]:
    """Turn segment choices into :class:`Detection`s with positions.

    With distance d, box centre u = (x1 + x2)/2, v = (y1 + y2)/2, the body centre in
    the optical frame is X = (u - cx) d / fx, Y = (v - cy) d / fy, Z = d
    (:func:`~robotapp.common.geometry.backproject_pixels`); ``to_world`` maps (N, 3)
    optical points to (N, 2) world points on the floor (dropping height; a frame's:
    :func:`to_world_floor`).
    """
    by_index = {s.index: s for s in segments}
    dets: list[tuple[SegmentChoice, tuple[float, ...], float]] = []
    for choice in choices:
        box = boxes[choice.roi, choice.label].astype(np.float64)
        seg = int(rois.segment[choice.roi])
        if seg >= 0:
            if seg not in by_index:
                raise ValueError(f"ROI {choice.roi} refers to segment {seg}, which is not given")
            dist = float(by_index[seg].centroid_optical[2])
        else:
            got = distance_for_box(box) if distance_for_box is not None else None
            dist = float(got) if got is not None else math.nan
        dets.append((choice, tuple(float(v) for v in box), dist))
    if not dets:
        return []
    d = np.array([x[2] for x in dets])
    b = np.array([x[1] for x in dets])
    optical = backproject_pixels(
        0.5 * (b[:, 0] + b[:, 2]), 0.5 * (b[:, 1] + b[:, 3]), d, intrinsics
    )
    world = np.full((len(dets), 2), np.nan)
    finite = np.isfinite(d)
    if finite.any():
        world[finite] = np.asarray(to_world(optical[finite]), np.float64).reshape(-1, 2)
    out = []
    for k, (choice, box, dist) in enumerate(dets):
        out.append(
            Detection(
                box=box,  # type: ignore[arg-type]
                label=choice.label,
                scores=np.asarray(scores[choice.roi], np.float64).copy(),
                segment=int(rois.segment[choice.roi]),
                distance_m=dist,
                position_optical=(
                    float(optical[k, 0]),
                    float(optical[k, 1]),
                    float(optical[k, 2]),
                ),
                position_world=(float(world[k, 0]), float(world[k, 1])),
                votes=choice.votes,
            )
        )
    return out


def to_world_floor(mount: CameraMount, odom: Pose2D) -> Callable[[np.ndarray], np.ndarray]:
    """The ``to_world`` of :meth:`Detector.detect` for a frame: (N, 3) optical points ->
    (N, 2) world floor points (x, y), p_world = R_wb (R_bo p_opt + t_bo) + t_wb
    (:func:`~robotapp.common.geometry.base_from_optical`, then
    :func:`~robotapp.common.geometry.world_from_base`), the height dropped."""
    r_bo, t_bo = base_from_optical(mount)
    r_wb, t_wb = world_from_base(odom)

    def to_world(points: np.ndarray) -> np.ndarray:
        return transform(transform(points, r_bo, t_bo), r_wb, t_wb)[:, :2]

    return to_world
