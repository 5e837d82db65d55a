"""The perception pipeline of the paper (ECMR 2017): a small facade over detection and
tracking for one depth frame at a time.

Detection (paper III-A and III-B), :meth:`ProposalPipeline.run`: the depth region
proposals and the corridor's clearance
(:func:`~robotapp.perception.detection.proposals.propose`: back-projection, ground
removal, clustering, templates T1..T5 with 5 l ROIs per segment or the dense sliding
window baseline; clearance c = min { x : p in C } of the non-ground points) -> the depth
re-projected into the model's canonical camera (skipped for a frame of that camera,
:mod:`~robotapp.perception.detection.canonical`) and jet colour encoded as the model's
metadata says (:meth:`Detector.encode`) -> Fast R-CNN scoring
with onnxruntime, per-segment vote, threshold, NMS, and each detection's body centre
X = (u - cx) d / fx, Y = (v - cy) d / fy, Z = d in the camera and world frames
(:meth:`Detector.detect`; boxes in the frame's own pixels). No state: a
:class:`PipelineResult` with per-stage timings.

Tracking (paper III-C), :meth:`ProposalPipeline.track`: the result's detections through
the tracker (Kalman filter, Hungarian association and class HMM per person,
:mod:`robotapp.perception.tracking.tracker`, stage ``tracking``) into a
:class:`PeopleEstimate` with the frame's detections, the tracked ``people`` and the
clearance (:mod:`robotapp.perception.clearance`).

:meth:`ProposalPipeline.process` = :meth:`run` then :meth:`track`: the
:class:`PerceptionPipeline` interface for the app's worker; its only state is the
tracker's. Bad input never raises out of it: a frame with no valid pixels, NaNs, no floor
in view or another resolution gives an estimate with no (or correct) detections and the
reason in ``notes``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from time import perf_counter  # stage timings only; no decision reads it

from robotapp.common.options import option
from robotapp.common.types import DepthFrame
from robotapp.perception.detection.clustering import ClusterConfig
from robotapp.perception.detection.detector import Detector, DetectorConfig, to_world_floor
from robotapp.perception.detection.ground import GroundResult
from robotapp.perception.detection.model_meta import model_file_problem
from robotapp.perception.detection.proposals import ProposalConfig, Proposals, propose
from robotapp.perception.detection.templates import TemplateConfig
from robotapp.perception.detection.types import Detection, RoiSet, Segment, StageTimes
from robotapp.perception.tracking.tracker import Tracker, TrackerConfig
from robotapp.perception.types import PeopleEstimate


@dataclass
class ProposalPipelineConfig:
    """``[perception] kind = "proposals"``: the paper's depth proposals + Fast R-CNN."""

    model: str = option(
        "shipped",
        'ONNX Fast R-CNN model; "shipped" = the detector the package ships '
        "(models/detector.onnx, its card models/README.md)",
        path="file",
        shipped="detector",
        required=True,
        check=model_file_problem,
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
    """One frame through detection (:meth:`ProposalPipeline.run`)."""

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
        #: the proposal stages' settings (:func:`propose`)
        self.proposal_config = ProposalConfig(
            point_step=config.point_step,
            rois=config.rois,
            clustering=ClusterConfig(method=config.clustering),
            templates=TemplateConfig(positions=config.positions, stride_px=float(config.stride_px)),
            corridor_half_width_m=config.corridor_half_width_m,
            corridor_max_range_m=config.corridor_max_range_m,
        )

    def process(self, frame: DepthFrame) -> PeopleEstimate:
        """The :class:`PerceptionPipeline` interface: :meth:`run`, then :meth:`track`."""
        return self.track(frame, self.run(frame))

    def proposals(self, frame: DepthFrame) -> Proposals:
        """The frame's segments, ROIs (or the DSW ROIs) and clearance, with the proposal
        stages' timings and notes (:func:`propose`)."""
        return propose(frame.depth, frame.intrinsics, frame.mount, self.proposal_config)

    def run(self, frame: DepthFrame) -> PipelineResult:
        """Detection on one frame (no tracker, no state), with per-stage milliseconds."""
        found = self.proposals(frame)
        times = found.times
        detections: list[Detection] = []
        if len(found.rois):
            tick = perf_counter()
            image, source = self.detector.encode(frame.depth, frame.intrinsics)
            times.ms["encoding"] = _ms(tick)
            tick = perf_counter()
            detections = self.detector.detect(
                image,
                found.rois,
                found.segments,
                to_world_floor(frame.mount, frame.odom),
                frame.intrinsics,
                source_size=source,
            )
            times.ms["detector"] = _ms(tick)
        return PipelineResult(
            detections,
            found.segments,
            found.rois,
            found.ground,
            times,
            found.notes,
            clearance_m=found.clearance_m,
        )

    def track(self, frame: DepthFrame, result: PipelineResult) -> PeopleEstimate:
        """``result`` (:meth:`run` of ``frame``) through the tracker: the estimate, its
        ``stage_ms`` the result's timings plus ``tracking`` (``result`` is not changed)."""
        tick = perf_counter()
        people = self.tracker.update(result.detections, frame)
        tracking_ms = _ms(tick)
        return PeopleEstimate(
            seq=frame.seq,
            stamp=frame.stamp,
            odom=frame.odom,
            people=people,
            detections=tuple(result.detections),
            stage_ms={**result.times.ms, "tracking": tracking_ms},
            notes=tuple(result.notes),
            clearance_m=result.clearance_m,
            proposal_boxes=result.rois.boxes,
        )


def _ms(since: float) -> float:
    return (perf_counter() - since) * 1e3
