"""The first half of the paper's pipeline on one depth frame (paper III-A and III-B).

frame -> back-projection (every ``point_step``-th pixel) -> ground removal (RANSAC,
checked against the mount) -> Euclidean clustering into segments -> local sliding
templates T1..T5 (5 l ROIs per segment), or the dense sliding window baseline ->
jet colour encoding (as the model's metadata says) -> Fast R-CNN scoring with
onnxruntime -> per-segment vote, threshold, NMS -> detections with 3D positions in
the camera and world frames -> the tracker (Kalman filter, Hungarian association
and HMM per person, :mod:`robotapp.perception.tracking.tracker`) -> tracked people.

:meth:`ProposalPipeline.run` returns the first half (no state) with per-stage
timings; :meth:`ProposalPipeline.process` is the :class:`PerceptionPipeline`
interface for the app's worker: :meth:`run`, then the tracker (stage
``tracking``), a :class:`PeopleEstimate` with the frame's detections, the tracked
``people`` and the driving corridor's clearance (the nearest non-ground point ahead of
the base, :mod:`robotapp.perception.clearance`). Bad input never raises out of
:meth:`process`: a frame with no valid pixels, NaNs, no floor in view or another
resolution gives an estimate with no (or correct) detections and the reason in
``notes``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from time import perf_counter  # stage timings only; no decision reads it

import numpy as np

from robotapp.common.geometry import (
    backproject,
    base_from_optical,
    transform,
    world_from_base,
)
from robotapp.common.options import option
from robotapp.common.types import DepthFrame
from robotapp.perception.clearance import corridor_clearance
from robotapp.perception.detection.clustering import ClusterConfig, cluster
from robotapp.perception.detection.detector import Detector, DetectorConfig, resize_nearest
from robotapp.perception.detection.encoding import jet_encode
from robotapp.perception.detection.ground import GroundConfig, GroundResult, remove_ground
from robotapp.perception.detection.templates import TemplateConfig, dsw_rois, local_templates
from robotapp.perception.detection.types import Detection, RoiSet, Segment, StageTimes
from robotapp.perception.tracking.tracker import Tracker, TrackerConfig
from robotapp.perception.types import PeopleEstimate

#: Heights of the clearance's corridor (m above the floor, base frame). Lower points are
#: floor or what the base rolls over: CLEARANCE_MIN_HEIGHT_M for the non-ground points
#: (ground removal has taken the floor band already), CLEARANCE_MIN_HEIGHT_NO_GROUND_M for
#: the DSW baseline, which removes no ground (above the floor's depth noise at 3 m).
#: Points more than CLEARANCE_ABOVE_CAMERA_M above the camera (the robot's highest part)
#: pass over the robot.
CLEARANCE_MIN_HEIGHT_M = 0.05
CLEARANCE_MIN_HEIGHT_NO_GROUND_M = 0.10
CLEARANCE_ABOVE_CAMERA_M = 0.10


@dataclass
class ProposalPipelineConfig:
    """``[perception] kind = "proposals"``: the paper's depth proposals + Fast R-CNN."""

    model: str = option(
        "", "ONNX Fast R-CNN model (docs/detector-model.md); required", path="file", required=True
    )
    threads: int = option(2, "onnxruntime intra-op threads", min=1, max=64)
    score_threshold: float = option(0.9, "keep detections scoring at least this", min=0, max=1)
    nms_iou: float = option(0.3, "non-maximum suppression IoU across segments", min=0, max=1)
    rois: str = option(
        "proposals",
        "'proposals' (local templates) or 'dsw' (dense sliding window baseline)",
        choices=("proposals", "dsw"),
    )
    positions: int = option(
        9, "template positions l per template (5 l ROIs per segment)", min=1, max=100
    )
    stride_px: float = option(8.0, "template stride n_s in pixels", min=0.1, max=200.0)
    point_step: int = option(2, "back-project every n-th pixel in both directions", min=1, max=8)
    clustering: str = option(
        "grid", "'grid' (floor-grid connected components) or 'dbscan'", choices=("grid", "dbscan")
    )
    corridor_half_width_m: float = option(
        0.35,
        "half width of the driving corridor whose clearance is reported (the Robotino's "
        "radius plus a margin)",
        min=0.05,
        max=2.0,
    )
    corridor_max_range_m: float = option(
        3.0,
        "farthest obstacle the clearance reports (farther: none seen)",
        min=0.3,
        max=10.0,
    )


@dataclass
class PipelineResult:
    """One frame through the pipeline."""

    detections: list[Detection]
    segments: list[Segment]
    rois: RoiSet
    ground: GroundResult | None
    times: StageTimes
    notes: list[str] = field(default_factory=list)
    #: free distance ahead of the base in the driving corridor (m), None: nothing seen
    clearance_m: float | None = None


class ProposalPipeline:
    """Depth frame in, detections and tracked people out (see the module docstring)."""

    tracks = True  # takes the [tracking] options (robotapp.runtime.app.build_pipeline)

    def __init__(
        self,
        config: ProposalPipelineConfig,
        detector: Detector | None = None,
        tracking: TrackerConfig | None = None,
    ) -> None:
        self.config = config
        self.tracker = Tracker(tracking or TrackerConfig())
        self.detector = detector or Detector(
            DetectorConfig(
                model_path=Path(config.model),
                threads=config.threads,
                score_threshold=config.score_threshold,
                nms_iou=config.nms_iou,
            )
        )
        meta = self.detector.meta
        self.encoding = meta.encoding
        self.encoding_range = tuple(meta.encoding_range_m or (0.5, 8.0))
        self.ground_config = GroundConfig()
        self.cluster_config = ClusterConfig(method=config.clustering)
        self.template_config = TemplateConfig(
            positions=config.positions, stride_px=float(config.stride_px)
        )
        #: the clearance of the frame last through :meth:`proposals` (:meth:`run` puts it
        #: in its result); one worker thread calls the pipeline
        self.last_clearance_m: float | None = None

    # -- the PerceptionPipeline interface ---------------------------------------------------
    def process(self, frame: DepthFrame) -> PeopleEstimate:
        result = self.run(frame)
        tick = perf_counter()
        people = self.tracker.update(result.detections, frame)
        result.times.ms["tracking"] = _ms(tick)
        return PeopleEstimate(
            seq=frame.seq,
            stamp=frame.stamp,
            odom=frame.odom,
            people=people,
            detections=tuple(result.detections),
            stage_ms=dict(result.times.ms),
            notes=tuple(result.notes),
            clearance_m=result.clearance_m,
            proposal_boxes=result.rois.boxes,
        )

    # -- the stages ---------------------------------------------------------------------------
    def proposals(
        self, frame: DepthFrame, times: StageTimes, notes: list[str]
    ) -> tuple[list[Segment], RoiSet, GroundResult | None]:
        """Segments and their ROIs (or the DSW ROIs) of one frame; sets
        :attr:`last_clearance_m` (from the non-ground points, or for the DSW baseline from
        all points above :data:`CLEARANCE_MIN_HEIGHT_NO_GROUND_M`)."""
        self.last_clearance_m = None
        tick = perf_counter()
        depth = np.where(np.isfinite(frame.depth), frame.depth, 0.0).astype(np.float32)
        points, pixels = backproject(depth, frame.intrinsics, self.config.point_step)
        times.ms["backproject"] = _ms(tick)
        if self.config.rois == "dsw":
            tick = perf_counter()
            self.last_clearance_m = self.clearance(points, frame, CLEARANCE_MIN_HEIGHT_NO_GROUND_M)
            times.ms["clearance"] = _ms(tick)
            tick = perf_counter()
            rois = dsw_rois(frame.intrinsics, frame.mount, self.template_config)
            times.ms["templates"] = _ms(tick)
            return [], rois, None
        if len(points) == 0:
            notes.append("no valid depth pixel")
            return (
                [],
                local_templates([], frame.intrinsics, frame.mount, self.template_config),
                None,
            )
        tick = perf_counter()
        ground = remove_ground(points, frame.mount, self.ground_config)
        times.ms["ground"] = _ms(tick)
        if not ground.accepted:
            notes.append(f"ground: {ground.reason}")
        tick = perf_counter()
        keep = ground.keep_mask
        above = points[keep]
        segments = cluster(above, pixels[keep], frame.mount, self.cluster_config)
        times.ms["clustering"] = _ms(tick)
        tick = perf_counter()
        self.last_clearance_m = self.clearance(above, frame, CLEARANCE_MIN_HEIGHT_M)
        times.ms["clearance"] = _ms(tick)
        tick = perf_counter()
        rois = local_templates(segments, frame.intrinsics, frame.mount, self.template_config)
        times.ms["templates"] = _ms(tick)
        return segments, rois, ground

    def clearance(
        self, points_optical: np.ndarray, frame: DepthFrame, min_height_m: float
    ) -> float | None:
        """:func:`corridor_clearance` of optical-frame points, moved into the base frame
        (p_base = R_bo p_opt + t_bo), between ``min_height_m`` and the camera's height plus
        :data:`CLEARANCE_ABOVE_CAMERA_M`, in the configured corridor.

        Only the points with 0 < x_base <= range and |y_base| <= half width (the first two
        rows of the transform, two matrix-vector products) are moved: the tests the
        corridor makes, done first because they are cheap and leave a fraction of the
        points (a qHD frame at point_step 2: 0.1-0.4 ms instead of 0.3-0.55 ms)."""
        if len(points_optical) == 0:
            return None
        r_bo, t_bo = base_from_optical(frame.mount)
        max_range = self.config.corridor_max_range_m
        half_width = self.config.corridor_half_width_m
        dtype = points_optical.dtype
        ahead = points_optical @ r_bo[0].astype(dtype) + dtype.type(t_bo[0])
        side = points_optical @ r_bo[1].astype(dtype) + dtype.type(t_bo[1])
        near = (ahead > 0.0) & (ahead <= max_range) & (np.abs(side) <= half_width)
        candidates = points_optical.take(np.flatnonzero(near), axis=0)
        return corridor_clearance(
            transform(candidates, r_bo, t_bo),
            half_width,
            min_height_m,
            frame.mount.z + CLEARANCE_ABOVE_CAMERA_M,
            max_range,
        )

    def encode(self, frame: DepthFrame) -> tuple[np.ndarray, tuple[int, int] | None]:
        """The colour-encoded depth image the detector scores, as the model's metadata
        says, and the ``source_size`` to pass to :meth:`Detector.score` with it (None:
        the image is at depth-image resolution)."""
        if self.encoding == "jet-minmax":  # min and max over the whole image
            return jet_encode(frame.depth, mode="minmax"), None
        # a fixed range: encode the depth already resized to the model's input
        lo, hi = self.encoding_range
        meta = self.detector.meta
        small = resize_nearest(frame.depth, meta.input_height, meta.input_width)
        return jet_encode(small, mode="fixed", min_m=lo, max_m=hi), frame.depth.shape[:2]

    def run(self, frame: DepthFrame) -> PipelineResult:
        """The whole first half on one frame, with per-stage milliseconds."""
        times = StageTimes()
        notes: list[str] = []
        segments, rois, ground = self.proposals(frame, times, notes)
        detections: list[Detection] = []
        if len(rois):
            tick = perf_counter()
            image, source = self.encode(frame)
            times.ms["encoding"] = _ms(tick)
            tick = perf_counter()
            detections = self.detector.detect(
                image, rois, segments, _to_world(frame), frame.intrinsics, source_size=source
            )
            times.ms["detector"] = _ms(tick)
        return PipelineResult(
            detections, segments, rois, ground, times, notes, clearance_m=self.last_clearance_m
        )


def _to_world(frame: DepthFrame) -> Callable[[np.ndarray], np.ndarray]:
    """optical (N, 3) -> world (N, 2): camera mount, then the frame's odometry pose."""
    r_ob, t_ob = base_from_optical(frame.mount)
    r_bw, t_bw = world_from_base(frame.odom)

    def to_world(points: np.ndarray) -> np.ndarray:
        return transform(transform(points, r_ob, t_ob), r_bw, t_bw)[:, :2]

    return to_world


def _ms(since: float) -> float:
    return (perf_counter() - since) * 1e3
