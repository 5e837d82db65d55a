"""``robotapp evaluate``: the perception pipeline on labelled data, scored the paper's way.

Inputs, any mix: project recordings with ground truth (``robotapp synth``), the
MobilityAids layout (a folder with ``Images_Depth/``; ``--image-set`` picks the
list), or scenario files (``*.toml``, synthesised first into the cache).

Ground truth per frame (:class:`~robotapp.tools.evaluation.types.GtBox`):

- detector AP: the visible boxes; a person with a visible fraction under 0.25 or a
  box under 20 px high is difficult (neither a hit nor a false positive);
- framework evaluation: the amodal boxes of everyone in the camera's field of
  view, occluded people included (MobilityAids has no amodal boxes: its labelled
  boxes are used);
- distance: the body centre's camera z (MobilityAids: its ``depth``); the MAP by
  distance is the framework MAP of the raw detections within each range, as in the
  paper (whose "all" equals its framework MAP).

Detector MAP is the standard one (PASCAL VOC / Fast R-CNN): every detection the
test-time decision makes, ranked by score, down to ``DETECTOR_MIN_SCORE`` (0.05, Fast
R-CNN's test threshold; the vote gives at most one detection per segment, so this keeps
one per segment). The deployed operating point (``[perception] score_threshold``,
0.9 as the authors' code) truncates the precision-recall curve at its recall; the
result reports that figure too (``detector.map_at_threshold``). Everything downstream
of the detector - the tracker, the framework evaluation, the confusion matrix, MAP by
distance - sees only the detections at the operating threshold, as on the robot:
filtering after the decision is exact, since greedy NMS never lets a detection under
the threshold suppress one above it.

Hypothesis sets, each scored by the framework evaluation:

- ``raw``: the pipeline's detections at the operating threshold
  (``ProposalPipeline.run``: class = the segment's vote, score = that class's
  probability, no track id);
- ``kf`` (the paper's "+KF"): per frame, every track the
  :class:`~robotapp.perception.tracking.tracker.Tracker` reports that has an expected image
  box: box = ``track.box``, class = ``CLASSES[track.last_label]`` and score =
  ``track.last_score`` (the last matched detection's), world = ``track.position``,
  track_id, in_fov = ``track.in_fov``;
- ``kf_hmm`` (the paper's "+KF+HMM"): the same tracks with class = the HMM's most
  likely class (``track.label``) and score = its probability
  (``track.probability``); a track whose most likely class is background is left out.

The detections feed a tracker of collect()'s own, fresh for each source (recording,
scenario, MobilityAids folder), so no track leaks from one source into the next; its
options and parameter file are the ``tracking`` argument (:func:`tracker_config`: by
default the repository's ``config/params/synthetic.toml`` where it exists, else the
tracker's generic defaults).

CLEAR MOT (:func:`~robotapp.tools.evaluation.mot.clear_mot`, radius ``MOT_RADIUS_M`` on the
floor): per frame, ground truth = the people of the amodal ground truth (in the
field of view, with an amodal box) at their true world position, hypotheses = the
reported tracks with ``in_fov`` at ``track.position``. Ids are made unique per source,
so a person of one source never continues in another. Only recordings give MOT (they
have world ground truth); MobilityAids data does not, and with no recording at all
the result's ``mot`` is None.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

from robotapp.common.classes import CLASSES, PERSON_CLASSES
from robotapp.common.geometry import world_to_optical
from robotapp.common.types import CameraMount, DepthFrame, Pose2D
from robotapp.perception.tracking.params import TrackingParams, generic_params
from robotapp.perception.tracking.tracker import Tracker, TrackerConfig
from robotapp.perception.types import TrackedPerson
from robotapp.resources import SHIPPED_PARAMS
from robotapp.tools.evaluation import detection
from robotapp.tools.evaluation.mot import MotFrame, clear_mot
from robotapp.tools.evaluation.types import MIN_HEIGHT_PX, MIN_VISIBLE_FRACTION, GtBox, Hypothesis

DISTANCE_BINS = (3, 4, 5, 6, 7, 10)
#: Lowest score a detection may have to count in the (standard) detector MAP.
DETECTOR_MIN_SCORE = 0.05
#: Hypothesis sets from the tracker (module docstring), as the result's framework keys.
TRACK_SETS: tuple[str, ...] = ("kf", "kf_hmm")
#: CLEAR MOT match radius on the floor, metres.
MOT_RADIUS_M = 0.5
#: The tracking parameters used when none are named: ``robotapp estimate-params`` on the
#: synthetic data (generic defaults while the file does not exist).
DEFAULT_TRACKING_PARAMS = SHIPPED_PARAMS

log = logging.getLogger("robotapp.tools.evaluation")


@dataclasses.dataclass
class Collected:
    """Everything the metrics need from a run over the data."""

    visible: list[GtBox] = dataclasses.field(default_factory=list)
    amodal: list[GtBox] = dataclasses.field(default_factory=list)
    hypotheses: list[Hypothesis] = dataclasses.field(default_factory=list)
    frames: int = 0
    people: set[tuple[str, int]] = dataclasses.field(default_factory=set)
    sources: list[str] = dataclasses.field(default_factory=list)
    skipped: list[str] = dataclasses.field(default_factory=list)  # unreadable frames, why
    #: tracker hypotheses per set of TRACK_SETS ("kf", "kf_hmm"); absent: not tracked
    tracks: dict[str, list[Hypothesis]] = dataclasses.field(default_factory=dict)
    #: CLEAR MOT frames of the sources with world ground truth (recordings)
    mot_frames: list[MotFrame] = dataclasses.field(default_factory=list)
    mot_sources: int = 0  # sources that gave MOT frames
    tracking: dict[str, Any] | None = None  # the tracker's options and parameters used
    #: the deployed score threshold: hypotheses below it count only in the detector MAP
    operating_threshold: float = 0.0

    def operating(self) -> list[Hypothesis]:
        """The raw detections at the operating threshold (what the tracker was given)."""
        return [h for h in self.hypotheses if h.score >= self.operating_threshold]


def scoring_options(options: Any, min_score: float = DETECTOR_MIN_SCORE) -> tuple[Any, float]:
    """(options to run the pipeline with, operating threshold) for an evaluation of the
    ``[perception]`` ``options``: the same options with ``score_threshold`` lowered to
    ``min_score`` (module docstring), and the deployed ``score_threshold``."""
    operating = float(options.score_threshold)
    run = dataclasses.replace(options, score_threshold=min(operating, float(min_score)))
    return run, operating


def _difficult(box: tuple[float, float, float, float], fraction: float | None) -> bool:
    too_small = (box[3] - box[1]) < MIN_HEIGHT_PX
    hidden = fraction is not None and fraction < MIN_VISIBLE_FRACTION
    return too_small or hidden


def depth_frame_of(
    frame: Any, seq: int, mount: CameraMount, description: str, skipped: list[str]
) -> DepthFrame | None:
    """The :class:`DepthFrame` of one dataset frame (sequence number ``seq``), or None
    when its depth cannot be read: then the file is named in the log and in
    ``skipped`` (a RecordingError / DatasetError is a ValueError) and the run goes on."""
    try:
        depth = frame.load_depth()
    except ValueError as exc:
        log.warning("frame %s skipped: %s", frame.name, exc)
        skipped.append(f"{description}: {frame.name}: {exc}")
        return None
    odom = frame.odom or Pose2D()
    stamp = float(frame.stamp or 0.0)
    return DepthFrame(seq, stamp, depth, frame.intrinsics, mount, odom, frame.stamp)


def expand_input(path: Path) -> list[Path]:
    """A folder that is neither a recording nor a MobilityAids layout but holds
    recordings below it (a split of ``robotapp dataset synth --format recording``)
    stands for those recordings, in name order; any other path for itself."""
    layout = (path / "recording.json").exists() or (path / "Images_Depth").is_dir()
    if path.is_dir() and not layout:
        found = sorted(p.parent for p in path.rglob("recording.json"))
        if found:
            return found
    return [path]


def open_source(path: Path, image_set: str | None, cache: Path) -> tuple[Any, CameraMount, str]:
    """(dataset reader, camera mount, description) for one input path."""
    from robotapp.tools.datasets.mobilityaids import MobilityAidsReader
    from robotapp.tools.datasets.recording_dataset import RecordingDataset

    if path.suffix == ".toml":
        from robotapp.tools.datasets.synth import RecordingSink, synthesise
        from robotapp.world.scenario import load_scenario

        scenario = load_scenario(path)
        out = cache / f"eval-{scenario.name}-{scenario.seed}"
        if not (out / "recording.json").exists():
            synthesise(scenario, RecordingSink(out, scenario))
        path = out
        description = f"synthetic world: {scenario.name}"
    else:
        description = ""
    if (path / "recording.json").exists():
        dataset = RecordingDataset(path)
        return dataset, dataset.reader.meta.mount, description or f"synthetic recording: {path}"
    reader = MobilityAidsReader(path, image_set=image_set)
    return reader, CameraMount(z=1.0), f"hospital data: MobilityAids {image_set or 'all'} ({path})"


def tracker_config(params: str | None = None, base: TrackerConfig | None = None) -> TrackerConfig:
    """The evaluation's tracker options: ``base`` (default: the ``[tracking]`` defaults)
    with ``params`` as its parameter file; without ``params``, ``base.params`` where set,
    else :data:`DEFAULT_TRACKING_PARAMS` where that file exists, else "" (the tracker's
    generic defaults). The chosen file is loaded once here, so one that cannot be used
    raises :class:`ParamsError` (a ValueError naming the file and key) before any work."""
    base = base or TrackerConfig()
    if params:
        chosen = str(params)
    elif base.params:
        chosen = base.params
    else:
        chosen = str(DEFAULT_TRACKING_PARAMS) if DEFAULT_TRACKING_PARAMS.is_file() else ""
    if chosen:
        TrackingParams.load(chosen)  # a file that cannot be used: ParamsError naming it, now
    return dataclasses.replace(base, params=chosen)


def _load_params(config: TrackerConfig) -> TrackingParams:
    """``config.params`` loaded (ParamsError, a ValueError, if unusable) or the generic
    defaults when it is empty."""
    return TrackingParams.load(config.params) if config.params else generic_params()


def tracking_description(config: TrackerConfig, params: TrackingParams) -> dict[str, Any]:
    """What the result records of the tracker: its parameter file ("" = generic
    defaults), that file's ``source`` line, and every ``[tracking]`` option."""
    return {
        "params_file": config.params,
        "params_source": params.source,
        "options": dataclasses.asdict(config),
    }


def track_hypotheses(
    k: int, tracks: Iterable[TrackedPerson], frame: DepthFrame
) -> dict[str, list[Hypothesis]]:
    """Frame ``k``'s hypotheses of the sets ``kf`` and ``kf_hmm`` (module docstring) from
    the reported ``tracks``: only tracks with a box; distance = the track position's
    camera z (None when not in front of the camera)."""
    out: dict[str, list[Hypothesis]] = {name: [] for name in TRACK_SETS}
    for t in tracks:
        if t.box is None:
            continue
        z = float(world_to_optical(np.array([t.position]), frame.odom, frame.mount)[0, 2])
        distance = z if math.isfinite(z) and z > 0 else None
        box = tuple(float(v) for v in t.box)
        world = (float(t.position[0]), float(t.position[1]))
        last = CLASSES[t.last_label]
        if t.last_label != 0:  # detections are never background; kept for safety
            out["kf"].append(
                Hypothesis(k, last, box, t.last_score, distance, t.track_id, world, t.in_fov)
            )
        if t.label_index != 0:
            out["kf_hmm"].append(
                Hypothesis(k, t.label, box, t.probability, distance, t.track_id, world, t.in_fov)
            )
    return out


def collect(
    sources: Iterable[tuple[Any, CameraMount, str]],
    pipeline: Any,
    progress: Callable[[int, int], None] | None = None,
    tracking: TrackerConfig | None = None,
    operating_threshold: float = 0.0,
) -> Collected:
    """Run ``pipeline`` on every frame of every source; gather ground truth, the raw
    detections and, from a :class:`Tracker` fed those scoring at least
    ``operating_threshold`` (``tracking``, default :func:`tracker_config`; reset for
    each source), the ``kf`` / ``kf_hmm`` hypotheses and the CLEAR MOT frames of the
    recordings (module docstring; :func:`scoring_options` gives a pipeline's options
    and threshold for this)."""
    from robotapp.tools.datasets.recording_dataset import RecordingDataset

    config = tracking if tracking is not None else tracker_config()
    params = _load_params(config)
    out = Collected(tracks={name: [] for name in TRACK_SETS})
    out.tracking = tracking_description(config, params)
    out.operating_threshold = float(operating_threshold)
    gt_ids: dict[tuple[int, int], int] = {}  # (source, person id) -> MOT id
    hyp_ids: dict[tuple[int, int], int] = {}  # (source, track id) -> MOT id
    sources = list(sources)
    total = sum(len(ds) for ds, _, _ in sources)
    for source_index, (dataset, mount, description) in enumerate(sources):
        out.sources.append(description)
        tracker = Tracker(config, params)  # fresh: no track and no id from the last source
        with_world = isinstance(dataset, RecordingDataset)
        if with_world:
            out.mot_sources += 1
        for index, frame in enumerate(dataset):
            k = out.frames
            depth_frame = depth_frame_of(frame, k, mount, description, out.skipped)
            if depth_frame is None:
                continue
            for a in frame.annotations:
                out.visible.append(
                    GtBox(
                        k,
                        a.cls,
                        a.box,
                        _difficult(a.box, a.visible_fraction),
                        a.depth_m,
                        a.track_id,
                    )
                )
                out.people.add((description, a.track_id if a.track_id is not None else -1))
            amodal: list[GtBox] = []
            if with_world:
                _, people = dataset.truth(index)
                for p in people:
                    if p.in_fov and p.amodal_box is not None:
                        amodal.append(
                            GtBox(
                                k,
                                p.cls,
                                tuple(map(float, p.amodal_box)),
                                False,
                                p.camera[2],
                                p.id,
                                p.world,
                                True,
                            )
                        )
            else:
                amodal = [
                    dataclasses.replace(g, difficult=False) for g in out.visible if g.frame == k
                ]
            out.amodal.extend(amodal)
            detections = pipeline.run(depth_frame).detections
            for d in detections:
                distance = d.distance_m if math.isfinite(d.distance_m) else None
                world = d.position_world if distance is not None else None
                out.hypotheses.append(
                    Hypothesis(
                        k, CLASSES[d.label], tuple(d.box), d.score, distance, None, world, True
                    )
                )
            operating = [d for d in detections if d.score >= operating_threshold]
            tracks = tracker.update(operating, depth_frame)
            for name, hyps in track_hypotheses(k, tracks, depth_frame).items():
                out.tracks[name].extend(hyps)
            if with_world:
                truth = [g for g in amodal if g.world is not None and g.track_id is not None]
                shown = [t for t in tracks if t.in_fov]
                out.mot_frames.append(
                    MotFrame(
                        tuple(_uid(gt_ids, source_index, g.track_id) for g in truth),
                        np.array([g.world for g in truth], dtype=float).reshape(-1, 2),
                        tuple(_uid(hyp_ids, source_index, t.track_id) for t in shown),
                        np.array([t.position for t in shown], dtype=float).reshape(-1, 2),
                    )
                )
            out.frames += 1
            if progress is not None:
                progress(out.frames, total)
    return out


def _uid(ids: dict[tuple[int, int], int], source: int, local: int) -> int:
    """A MOT id unique over all sources for ``local`` of source ``source``."""
    return ids.setdefault((source, int(local)), len(ids) + 1)


def _nan_to_none(value: float) -> float | None:
    return None if value is None or (isinstance(value, float) and math.isnan(value)) else value


def _mot(collected: Collected) -> dict[str, Any] | None:
    """CLEAR MOT of the collected MOT frames, or None when no source had world truth."""
    if not collected.mot_sources:
        return None
    r = clear_mot(collected.mot_frames, MOT_RADIUS_M)
    motp = _nan_to_none(float(r.motp))
    return {
        "mota": _nan_to_none(float(r.mota)),
        "motp": motp,
        "motp_m": motp,
        "id_switches": r.id_switches,
        "false_positives": r.false_positives,
        "misses": r.misses,
        "matches": r.matches,
        "n_gt": r.n_gt,
        "frames": r.frames,
        "radius_m": MOT_RADIUS_M,
    }


def score(
    collected: Collected, model: str, model_trained: bool, params: dict[str, Any]
) -> dict[str, Any]:
    """The evaluation result (docs/evaluation.md): rates as fractions, None where missing.

    ``framework.<raw|kf|kf_hmm>`` = {map, recall} of :func:`detection.framework_eval` on
    the amodal ground truth and that hypothesis set (None: the set was not collected);
    ``mot`` = CLEAR MOT of the recordings' frames ({mota, motp (= motp_m, metres),
    id_switches, false_positives, misses, matches, n_gt, frames}; None without world
    ground truth); ``params.tracking`` = the tracker's parameters (None: no tracker).
    """
    operating = collected.operating()
    det = detection.mean_ap(collected.visible, collected.hypotheses, PERSON_CLASSES)
    det_at = detection.mean_ap(collected.visible, operating, PERSON_CLASSES)
    framework = detection.framework_eval(collected.amodal, operating, PERSON_CLASSES)
    tracked: dict[str, dict[str, float | None] | None] = {}
    for name in TRACK_SETS:
        hyps = collected.tracks.get(name)
        if hyps is None:
            tracked[name] = None
            continue
        res = detection.framework_eval(collected.amodal, hyps, PERSON_CLASSES)
        tracked[name] = {
            "map": _nan_to_none(float(res.map)),
            "recall": _nan_to_none(float(res.recall)),
        }
    mot = _mot(collected)
    if collected.tracking is not None:
        params = {**params, "tracking": collected.tracking}
    # as the paper's distance figure (its "all" equals its framework MAP): framework MAP
    bins = detection.by_distance(collected.amodal, operating, DISTANCE_BINS, framework=True)
    confusion = detection.confusion_matrix(collected.visible, operating, PERSON_CLASSES)
    curves = {
        cls: {"precision": [float(v) for v in c.precision], "recall": [float(v) for v in c.recall]}
        for cls, c in det.curves.items()
    }
    return {
        "detector": {
            "map": _nan_to_none(float(det.map)),
            "ap": {cls: _nan_to_none(float(v)) for cls, v in det.ap.items()},
            "curves": curves,
            "operating_threshold": collected.operating_threshold,
            "map_at_threshold": _nan_to_none(float(det_at.map)),
            "ap_at_threshold": {cls: _nan_to_none(float(v)) for cls, v in det_at.ap.items()},
        },
        "mot": mot,
        "framework": {
            "raw": {
                "map": _nan_to_none(float(framework.map)),
                "recall": _nan_to_none(float(framework.recall)),
            },
            **tracked,
        },
        "by_distance": {str(k): _nan_to_none(float(bins[f"<{k}"])) for k in DISTANCE_BINS},
        "confusion": {
            "classes": ["background", *PERSON_CLASSES],
            "matrix": np.asarray(confusion).astype(int).tolist(),
        },
        "frames": collected.frames,
        "skipped_frames": collected.skipped,
        "people": len(collected.people),
        "data": "; ".join(collected.sources),
        "model": model,
        "model_trained": model_trained,
        "params": params,
    }
