"""``robotapp bench``: the perception pipeline's speed on synthetic qHD frames.

Frames: ``config/scenarios/five_people.toml`` rendered with Kinect v2 noise (one
person of each class, 2-6 m away), rendered before timing starts. Every frame
runs the proposal pipeline (back-projection, ground, clustering, templates,
encoding, detector); the first ``warmup`` frames are not counted. The DSW
baseline runs the same detector on the ~29,000 dense ROIs of the same frames
(``dsw_frames`` of them: it is slow). Without ``--model`` the shipped model
``models/detector.onnx`` is timed; where it is missing, the untrained reference
model (``robotapp.tools.untrained_model``) is built in the cache (the timing of
a Fast R-CNN of that shape, not of the trained network). ``onnx_ms.rois_450`` is the
network alone (one ONNX Runtime run, image + exactly 450 ROIs taken from the
frames' proposals, repeated where a frame has fewer), median over the timed frames.
The whole perception includes the tracker (``ProposalPipeline.process``: detection,
then the tracker with the committed parameters ``config/params/synthetic.toml``).
``tracker_ms.people_50``: one tracker update with 50 people walking in view (detections
from their true positions plus 5 cm noise, one in five missed each frame, so matched,
unmatched-in-view and hidden tracks all occur), on a rendered frame's depth image,
median over 100 frames after 20 of warm-up.

JSON keys (docs/perception.md, ``robotapp bench``): ``proposals_ms.median``, ``proposals_ms.p95``,
``rois_per_frame.proposals``, ``rois_per_frame.dsw``, ``detector_ms.proposals.median``,
``detector_ms.dsw.median``, ``onnx_ms.rois_450``, ``tracker_ms.people_50``,
``dsw_speedup`` (DSW detector time / proposal detector time, same model, same run),
``perception_ms.median`` (the whole per-frame pipeline, tracker included),
``stages_ms`` (median of each stage), ``clustering_ms.grid`` and ``clustering_ms.dbscan``
(median ms and segments per frame of both clustering methods on the same points),
``threads``, ``frames``, ``model``, ``model_trained``, ``machine``.
"""

from __future__ import annotations

import dataclasses
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from robotapp.resources import SCENARIO_DIR, SHIPPED_MODEL, SHIPPED_PARAMS

PROPOSAL_STAGES = ("backproject", "ground", "clustering", "templates")
SCENARIO = SCENARIO_DIR / "five_people.toml"


def machine() -> str:
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores, Python {platform.python_version()}"


def render_frames(count: int, scenario_path: Path = SCENARIO) -> list[Any]:
    """``count`` frames of the benchmark scenario (Kinect v2 noise), as DepthFrames."""
    from robotapp.common.types import DepthFrame
    from robotapp.world.motion import PeopleMotion, robot_pose_open_loop
    from robotapp.world.render import DepthRenderer
    from robotapp.world.scenario import load_scenario

    scenario = load_scenario(scenario_path)
    motion = PeopleMotion(scenario, open_loop=True)
    renderer = DepthRenderer(scenario.sensor, scenario.walls, scenario.boxes, scenario.seed)
    frames = []
    for k in range(count):
        t = k / scenario.fps
        pose = robot_pose_open_loop(scenario.robot, t)
        result = renderer.render(pose, motion.step(t, pose), k)
        frames.append(
            DepthFrame(
                k, t, result.depth_m, scenario.sensor.intrinsics(), scenario.sensor.mount(), pose, t
            )
        )
    return frames


def _stats(values: list[float]) -> dict[str, float]:
    arr = np.asarray(values, float)
    return {
        "median": round(float(np.median(arr)), 2),
        "p95": round(float(np.percentile(arr, 95)), 2),
        "mean": round(float(arr.mean()), 2),
    }


def run_bench(
    frames: int = 30,
    threads: int = 2,
    model: Path | None = None,
    dsw_frames: int = 3,
    warmup: int = 3,
) -> dict[str, Any]:
    """Time the pipeline; returns the JSON-able result (module docstring)."""
    from robotapp.perception.pipeline import ProposalPipeline, ProposalPipelineConfig
    from robotapp.perception.tracking.tracker import TrackerConfig
    from robotapp.tools.untrained_model import build_untrained_model
    from robotapp.world.sample import default_cache_dir

    if model is None and SHIPPED_MODEL.is_file():
        model = SHIPPED_MODEL
    if model is None:
        model = default_cache_dir() / "untrained-fast-rcnn-v1.onnx"
        if not model.exists():
            model.parent.mkdir(parents=True, exist_ok=True)
            build_untrained_model(model)
    rendered = render_frames(frames + warmup)
    config = ProposalPipelineConfig(model=str(model), threads=threads)
    tracking = TrackerConfig(params=str(SHIPPED_PARAMS) if SHIPPED_PARAMS.is_file() else "")
    pipeline = ProposalPipeline(config, tracking=tracking)
    dsw = ProposalPipeline(dataclasses.replace(config, rois="dsw"), detector=pipeline.detector)
    total, proposals, detector, rois, onnx_450 = [], [], [], [], []
    stages: dict[str, list[float]] = {}
    for k, frame in enumerate(rendered):
        started = time.perf_counter()
        result = pipeline.run(frame)  # then the tracker: what process() does
        stage_ms = pipeline.track(frame, result).stage_ms
        elapsed = (time.perf_counter() - started) * 1e3
        if k < warmup:
            continue
        total.append(elapsed)
        proposals.append(sum(result.times.ms.get(s, 0.0) for s in PROPOSAL_STAGES))
        detector.append(result.times.ms.get("detector", 0.0))
        rois.append(len(result.rois))
        for name, ms in stage_ms.items():
            stages.setdefault(name, []).append(ms)
        onnx_450.append(_network_ms(pipeline, frame, result.rois.boxes, 450))
    dsw_detector, dsw_rois = [], 0
    for frame in rendered[warmup : warmup + dsw_frames]:
        result = dsw.run(frame)
        dsw_detector.append(result.times.ms.get("detector", 0.0))
        dsw_rois = len(result.rois)
    clustering = _clustering_methods(rendered[warmup:], pipeline)
    det_median = float(np.median(detector))
    dsw_median = float(np.median(dsw_detector))
    return {
        "proposals_ms": _stats(proposals),
        "rois_per_frame": {"proposals": round(float(np.mean(rois)), 1), "dsw": dsw_rois},
        "detector_ms": {"proposals": _stats(detector), "dsw": _stats(dsw_detector)},
        "onnx_ms": {"rois_450": _stats(onnx_450)},
        "tracker_ms": {"people_50": _stats(_tracker_ms(rendered[0], tracking, 50))},
        "dsw_speedup": round(dsw_median / det_median, 1) if det_median > 0 else None,
        "perception_ms": _stats(total),
        "stages_ms": {name: round(float(np.median(v)), 2) for name, v in stages.items()},
        "clustering_ms": clustering,
        "threads": threads,
        "frames": len(total),
        "model": str(model),
        "model_trained": pipeline.detector.meta.trained,
        "machine": machine(),
    }


def _network_ms(pipeline: Any, frame: Any, boxes: np.ndarray, count: int) -> float:
    """ms of one ONNX Runtime run on ``frame``'s image with ``count`` ROIs (module
    docstring)."""
    from robotapp.perception.detection.encoding import jet_encode

    detector = pipeline.detector
    meta = detector.meta
    image = detector.preprocess(jet_encode(frame.depth))
    boxes = np.asarray(boxes, np.float32).reshape(-1, 4)
    if len(boxes) == 0:
        boxes = np.array([[0.0, 0.0, 40.0, 120.0]], np.float32)
    boxes = np.resize(boxes, (count, 4))
    h, w = frame.depth.shape
    rois = np.zeros((count, 5), np.float32)
    rois[:, 1:] = boxes * np.array([meta.input_width / w, meta.input_height / h] * 2, np.float32)
    started = time.perf_counter()
    detector.session.run(["scores", "deltas"], {"image": image, "rois": rois})
    return (time.perf_counter() - started) * 1e3


def _tracker_ms(frame: Any, tracking: Any, people: int, frames: int = 120) -> list[float]:
    """ms of each tracker update with ``people`` walking in view (module docstring)."""
    from robotapp.common.geometry import world_to_optical
    from robotapp.perception.detection.types import Detection
    from robotapp.perception.tracking.tracker import Tracker

    rng = np.random.default_rng(0)
    cols = int(np.ceil(np.sqrt(people)))
    start = np.array([[2.0 + 0.8 * (k // cols), -2.4 + 0.8 * (k % cols)] for k in range(people)])
    velocity = rng.normal(0.0, 0.3, (people, 2))
    labels = rng.integers(1, 6, people)
    tracker = Tracker(tracking)
    intr, dt = frame.intrinsics, 1 / 15
    times = []
    for t in range(frames):
        xy = start + velocity * t * dt
        dets = []
        for k in np.flatnonzero(rng.random(people) > 0.2):
            z = xy[k] + rng.normal(0.0, 0.05, 2)
            opt = world_to_optical(np.array([[*z, 0.0], [*z, 1.7]]), frame.odom, frame.mount)
            u = intr.fx * opt[:, 0] / opt[:, 2] + intr.cx
            v = intr.fy * opt[:, 1] / opt[:, 2] + intr.cy
            half = 0.25 * intr.fx / opt[0, 2]
            scores = np.full(6, 0.01)
            scores[labels[k]] = 0.95
            box = (float(u[0] - half), float(v[1]), float(u[0] + half), float(v[0]))
            dets.append(
                Detection(box, int(labels[k]), scores, k, float(opt[0, 2]), tuple(opt[0]), tuple(z))
            )
        moved = dataclasses.replace(frame, stamp=t * dt)
        started = time.perf_counter()
        tracker.update(dets, moved)
        if t >= 20:
            times.append((time.perf_counter() - started) * 1e3)
    return times


def _clustering_methods(frames: list[Any], pipeline: Any, count: int = 10) -> dict[str, Any]:
    """Both clustering methods on the same non-ground points: median ms and segments."""
    from robotapp.common.geometry import backproject
    from robotapp.perception.detection.clustering import cluster
    from robotapp.perception.detection.ground import remove_ground

    out: dict[str, Any] = {}
    for method in ("grid", "dbscan"):
        config = dataclasses.replace(pipeline.proposal_config.clustering, method=method)
        times, segments = [], []
        for frame in frames[:count]:
            step = pipeline.proposal_config.point_step
            points, pixels = backproject(frame.depth, frame.intrinsics, step)
            keep = remove_ground(points, frame.mount, pipeline.proposal_config.ground).keep_mask
            started = time.perf_counter()
            found = cluster(points[keep], pixels[keep], frame.mount, config)
            times.append((time.perf_counter() - started) * 1e3)
            segments.append(len(found))
        out[method] = {
            "median": round(float(np.median(times)), 2),
            "segments_per_frame": round(float(np.mean(segments)), 1),
        }
    return out


def format_table(result: dict[str, Any]) -> str:
    """The bench result as a small table for the terminal."""
    rows = [
        (
            "proposals (ms, median / p95)",
            f"{result['proposals_ms']['median']} / {result['proposals_ms']['p95']}",
            "<= 8",
        ),
        (
            "ROIs per frame, proposals / DSW",
            f"{result['rois_per_frame']['proposals']} / {result['rois_per_frame']['dsw']}",
            "~450 / ~29,000",
        ),
        (
            "detector on proposals (ms, median)",
            str(result["detector_ms"]["proposals"]["median"]),
            "",
        ),
        ("detector on DSW (ms, median)", str(result["detector_ms"]["dsw"]["median"]), ""),
        ("network alone, 450 ROIs (ms, median)", str(result["onnx_ms"]["rois_450"]["median"]), ""),
        ("DSW speedup", str(result["dsw_speedup"]), ">= 10"),
        (
            "tracker update, 50 people (ms, median)",
            str(result["tracker_ms"]["people_50"]["median"]),
            "< 2",
        ),
        (
            "whole perception (ms, median / p95)",
            f"{result['perception_ms']['median']} / {result['perception_ms']['p95']}",
            "<= 25",
        ),
    ]
    stages = ", ".join(f"{k} {v}" for k, v in result["stages_ms"].items())
    methods = ", ".join(
        f"{k} {v['median']} ms ({v['segments_per_frame']} segments)"
        for k, v in result["clustering_ms"].items()
    )
    width = max(len(r[0]) for r in rows)
    lines = [f"{name:<{width}}  {value:>18}  {goal}" for name, value, goal in rows]
    lines.append(f"stages (median ms): {stages}")
    lines.append(f"clustering methods (median): {methods}")
    lines.append(
        f"{result['frames']} frames, {result['threads']} threads, model "
        f"{'trained' if result['model_trained'] else 'UNTRAINED (timing only)'}, "
        f"{result['machine']}"
    )
    return "\n".join(lines)
