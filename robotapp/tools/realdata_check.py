"""The real-depth check (``robotapp check-real DIR``): the shipped detector and the tracker on
real depth frames that the project does not ship, frame by frame, against the goals of
docs/perception.md ("Real depth check").

``DIR`` holds any of three folders (each is checked when it is there):

- ``five_people/depth_mm.png``: one Kinect v1 frame (640x480, mm, preset ``kinect1``) of five
  people walking away down a corridor; the mount is the source's own floor plane
  :data:`FIVE_PEOPLE_PLANE` (a x + b y + c z + d = 0 in the optical frame, y down):
  height = |d| / |n|, and with the floor's upward normal n_up = -(a, b, c) / |n| =
  (-cos p sin r, -cos p cos r, -sin p): pitch p = asin(-n_up_z), roll r = atan2(-n_up_x,
  -n_up_y). Goals: at least 4 of the 5 people detected as ``pedestrian``; no detection on a
  wall or the doorway (a detection whose segment reaches :data:`WALL_HEIGHT_M`: the walls
  and the doorway are the segments cut at the 2.2 m ceiling, a person is 1.6-1.9 m).
- ``urfd_fall01_cam0/NNN.png``: UR Fall Detection sequence fall-01, camera 0, Kinect v1
  frames (mm) at 15 frames/s, imported as ``robotapp import DIR -o OUT --camera kinect1
  --mount auto --fps 15`` does. One man walks towards the camera (frames 002-084), bends and
  falls (086 on). Goals: the man detected (a ``pedestrian`` detection: he is the only
  person, and the scene's furniture is no mobility aid) in at least 13 of the
  15 frames 054-082 and in at least half of the frames 002-052; the number of track ids
  while he walks (002-084, ideally 1); tracks not on him lasting more than 1 s (none). A
  track is *on him* when in at least half of the frames it is reported a pedestrian
  detection lies within :data:`ON_PERSON_M` of it (he is the only person in the scene).
- ``nicr_kinect2_patches/``: real Kinect v2 person crops (depth camera, 512x424 scale:
  preset ``kinect2-sd``). Each crop is put into an otherwise blank 512x424 frame -
  ``orientation_examples`` at its recorded place (``ROI_x``/``ROI_y`` "small" of its JSON;
  the person box = the bounding box of its mask; once as recorded, with its floor and
  wall, and once masked to the person, group ``walking-masked``, reported, not judged),
  ``multitask_samples`` (segmented on 0) centred - and the detector scores that one box
  in that frame, as it scores a proposal
  (:meth:`~robotapp.perception.detection.detector.Detector.score_depth`: the frame's
  encoding, and the camera the model was trained with). Goals: standing and walking
  patches called ``pedestrian`` (the best of the six classes, score at the operating point
  0.9) in at least 90 %; negatives with every person class below the operating point.
  Sitting and squatting are not among the five classes: reported, not judged.

:func:`check_real` runs what is there and returns a :class:`RealReport` (``frames``:
every frame's or patch's line; ``summary``: the figures and the goals);
:func:`report_lines` is its text.
"""

from __future__ import annotations

import json
import math
import tempfile
from collections import defaultdict
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robotapp.common.classes import CLASSES
from robotapp.common.types import DepthFrame, Intrinsics
from robotapp.perception.detection.types import RoiSet
from robotapp.perception.pipeline import ProposalPipeline
from robotapp.tools.detect import base_position, recording_frames

#: five_people's floor in its optical frame (a, b, c, d), from the source's own test (PCL).
FIVE_PEOPLE_PLANE = (-0.0103586, 0.997011, 0.0765573, -1.26614)
FIVE_PEOPLE_COUNT = 5
#: A segment at least this tall reaches the 2.2 m height cut: a wall or a doorway.
WALL_HEIGHT_M = 2.1
#: A track is on the man when a person detection lies within this distance of it (m).
ON_PERSON_M = 1.0
URFD_FPS = 15.0
URFD_UPRIGHT = (54, 82)  # frame numbers: he walks upright, about 4 m away
URFD_FAR = (2, 52)  # frame numbers: 4-5 m away, by the back wall
URFD_WALKS = (2, 84)  # frame numbers: while he walks
NICR_SD = Intrinsics(512, 424, 365.456, 365.456, 254.878, 205.395)  # preset kinect2-sd
OPERATING_POINT = 0.9

Detect = Callable[[DepthFrame], tuple[Any, Any]]


@dataclass
class RealReport:
    """Every frame's (or patch's) line, by set, and the summary with the goals."""

    frames: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    summary: dict[str, dict[str, Any]] = field(default_factory=dict)
    missing: list[str] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        return {"summary": self.summary, "frames": self.frames, "missing": self.missing}


def plane_mount(plane: tuple[float, float, float, float]) -> tuple[float, float, float]:
    """(height m, pitch deg, roll deg) of a floor plane a x + b y + c z + d = 0 in the
    optical frame (module docstring)."""
    a, b, c, d = plane
    norm = math.sqrt(a * a + b * b + c * c)
    if norm == 0.0:
        raise ValueError(f"plane {plane}: zero normal")
    sign = 1.0 if b > 0 else -1.0  # (a, b, c) points down (optical +y): n_up = -(a, b, c)
    nx, ny, nz = (-sign * v / norm for v in (a, b, c))
    return abs(d) / norm, math.degrees(math.asin(-nz)), math.degrees(math.atan2(-nx, -ny))


def _import(source: Path, out: Path, args: dict[str, Any]) -> list[DepthFrame]:
    """``robotapp import source -o out`` with ``args``; the recording's good frames."""
    from robotapp.drivers.playback.recording import RecordingReader
    from robotapp.tools.importers.run import run_import

    run_import(source, out, args)
    return [item.frame for item in recording_frames(RecordingReader(out)) if item.frame]


def _detections(result: Any, frame: DepthFrame) -> list[dict[str, Any]]:
    heights = {s.index: s.height_m for s in result.segments}
    return [
        {
            "class": CLASSES[int(d.label)],
            "score": round(d.score, 4),
            "position": [round(v, 3) for v in base_position(d.position_world, frame.odom)],
            "distance_m": round(d.distance_m, 3),
            "segment_height_m": round(heights.get(d.segment, math.nan), 2),
        }
        for d in result.detections
    ]


def check_five_people(folder: Path, pipeline: ProposalPipeline, work: Path) -> dict[str, Any]:
    """The five_people frame through the pipeline: its line (module docstring)."""
    height, pitch, roll = plane_mount(FIVE_PEOPLE_PLANE)
    args = {"camera": "kinect1", "mount_height": height, "pitch": pitch, "roll": roll}
    (frame,) = _import(folder, work / "five_people", args)
    result = pipeline.run(frame)
    dets = _detections(result, frame)
    walls = [d for d in dets if d["segment_height_m"] >= WALL_HEIGHT_M]
    people = [d for d in dets if d["segment_height_m"] < WALL_HEIGHT_M]
    return {
        "frame": "depth_mm.png",
        "segments": len(result.segments),
        "person_height_segments": sum(1 for s in result.segments if s.height_m < WALL_HEIGHT_M),
        "floor_accepted": bool(result.ground is not None and result.ground.accepted),
        "detections": dets,
        "pedestrians": sum(1 for d in people if d["class"] == "pedestrian"),
        "on_walls": len(walls),
    }


def _in(name: int, span: tuple[int, int]) -> bool:
    return span[0] <= name <= span[1]


def check_urfd(
    folder: Path, pipeline: ProposalPipeline, work: Path
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The URFD sequence through the pipeline and the tracker: its lines and summary."""
    frames = _import(folder, work / "urfd", {"camera": "kinect1", "mount": "auto", "fps": URFD_FPS})
    from robotapp.tools.importers.image_folder import list_images

    # the frame numbers of the file names (NNN.png), in the importer's order
    names = [int(p.stem) if p.stem.isdigit() else k for k, p in enumerate(list_images(folder))]
    lines: list[dict[str, Any]] = []
    for frame in frames:  # frame k is stamped k / fps, a skipped file keeping its slot
        name = names[round(frame.stamp * URFD_FPS)]
        result = pipeline.run(frame)
        estimate = pipeline.track(frame, result)
        lines.append(
            {
                "frame": f"{name:03d}",
                "t": round(frame.stamp, 3),
                "detections": _detections(result, frame),
                "tracks": [
                    {
                        "id": p.track_id,
                        "class": p.label,
                        "probability": round(p.probability, 3),
                        "position": [round(v, 3) for v in p.position],
                    }
                    for p in estimate.people
                ],
                "world_detections": [
                    d.position_world for d in result.detections if CLASSES[d.label] == "pedestrian"
                ],
            }
        )
    return [_public(x) for x in lines], urfd_summary(lines)


def _public(line: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in line.items() if k != "world_detections"}


def urfd_summary(lines: list[dict[str, Any]]) -> dict[str, Any]:
    """The goals of the URFD sequence from its lines (module docstring)."""
    seen = {
        int(x["frame"]): any(d["class"] == "pedestrian" for d in x["detections"]) for x in lines
    }
    upright = [n for n in seen if _in(n, URFD_UPRIGHT)]
    far = [n for n in seen if _in(n, URFD_FAR)]
    reported: dict[int, list[float]] = defaultdict(list)
    near: dict[int, int] = defaultdict(int)
    ids_walking: set[int] = set()
    for x in lines:
        for tr in x["tracks"]:
            reported[tr["id"]].append(x["t"])
            if _in(int(x["frame"]), URFD_WALKS):
                ids_walking.add(tr["id"])
            if any(math.dist(tr["position"], p) <= ON_PERSON_M for p in x["world_detections"]):
                near[tr["id"]] += 1
    others = [
        i
        for i, ts in reported.items()
        if near[i] < 0.5 * len(ts) and ts[-1] - ts[0] + 1.0 / URFD_FPS > 1.0
    ]
    return {
        "frames": len(lines),
        "detected_054_082": sum(seen[n] for n in upright),
        "of_054_082": len(upright),
        "detected_002_052": sum(seen[n] for n in far),
        "of_002_052": len(far),
        "track_ids_while_walking": len(ids_walking),
        "non_person_tracks_over_1s": len(others),
        "detections_by_class": _count(d["class"] for x in lines for d in x["detections"]),
        "goal_054_082": sum(seen[n] for n in upright) >= 13,
        "goal_002_052": sum(seen[n] for n in far) >= 0.5 * max(len(far), 1),
    }


def _count(items: Iterable[str]) -> dict[str, int]:
    out: dict[str, int] = defaultdict(int)
    for item in items:
        out[item] += 1
    return dict(sorted(out.items()))


# -- NICR patches ----------------------------------------------------------------------
@dataclass(frozen=True)
class Patch:
    """A crop placed in a blank frame: its name, group, the frame and the person's box."""

    name: str
    group: str
    depth: np.ndarray
    box: tuple[float, float, float, float]


def _units(path: Path) -> np.ndarray:
    from robotapp.tools.importers.image_folder import read_units

    return read_units(path).astype(np.float32) * 0.001


def _place(crop: np.ndarray, x0: int, y0: int) -> np.ndarray:
    frame = np.zeros((NICR_SD.height, NICR_SD.width), np.float32)
    h = min(crop.shape[0], NICR_SD.height - y0)
    w = min(crop.shape[1], NICR_SD.width - x0)
    frame[y0 : y0 + h, x0 : x0 + w] = crop[:h, :w]
    return frame


def _box_of(mask: np.ndarray, x0: int, y0: int) -> tuple[float, float, float, float]:
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    return (
        float(x0 + cols[0]),
        float(y0 + rows[0]),
        float(x0 + cols[-1] + 1),
        float(y0 + rows[-1] + 1),
    )


def nicr_patches(folder: Path) -> list[Patch]:
    """The NICR crops, each in a blank 512x424 Kinect v2 depth frame (module docstring)."""
    from PIL import Image

    patches: list[Patch] = []
    for path in sorted((folder / "multitask_samples").glob("*.pgm")):
        crop = _units(path)
        y0 = (NICR_SD.height - crop.shape[0]) // 2
        x0 = (NICR_SD.width - crop.shape[1]) // 2
        group = path.stem.rstrip("0123456789")
        patches.append(Patch(path.stem, group, _place(crop, x0, y0), _box_of(crop > 0, x0, y0)))
    orient = folder / "orientation_examples"
    for meta_path in sorted((orient / "json").glob("*.json")):
        meta = json.loads(meta_path.read_text())
        stem = orient / "small_patches" / meta_path.stem
        depth_path = stem.with_name(stem.name + "_Depth.pgm")
        mask_path = stem.with_name(stem.name + "_Mask.png")
        if not (depth_path.is_file() and mask_path.is_file()):
            continue
        x0, y0 = int(meta["ROI_x"]["small"][0]), int(meta["ROI_y"]["small"][0])
        mask = np.asarray(Image.open(mask_path)) > 0
        crop = _units(depth_path)
        box = _box_of(mask, x0, y0)
        patches.append(Patch(meta_path.stem, "walking", _place(crop, x0, y0), box))
        masked = np.where(mask[: crop.shape[0], : crop.shape[1]], crop, 0.0)
        patches.append(Patch(meta_path.stem, "walking-masked", _place(masked, x0, y0), box))
    return patches


def check_nicr(
    folder: Path, pipeline: ProposalPipeline
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Each NICR patch's scores at its person box: its lines and the summary."""
    lines = []
    for patch in nicr_patches(folder):
        rois = RoiSet(np.array([patch.box], np.float32), np.zeros(1, np.int32), np.ones(1, np.int8))
        scores = pipeline.detector.score_depth(patch.depth, NICR_SD, rois)[0][0]
        best = int(np.argmax(scores))
        lines.append(
            {
                "patch": patch.name,
                "group": patch.group,
                "box": [round(v, 1) for v in patch.box],
                "class": CLASSES[best],
                "score": round(float(scores[best]), 4),
                "pedestrian": round(float(scores[1]), 4),
                "best_person_score": round(float(scores[1:].max()), 4),
            }
        )
    return lines, nicr_summary(lines)


def _pedestrian(line: dict[str, Any]) -> bool:
    return bool(line["class"] == "pedestrian" and line["score"] >= OPERATING_POINT)


def nicr_summary(lines: list[dict[str, Any]]) -> dict[str, Any]:
    """The NICR goals from its lines (module docstring)."""
    upright = [x for x in lines if x["group"] in ("standing", "walking")]
    called = [x for x in upright if _pedestrian(x)]
    masked = [x for x in lines if x["group"] == "walking-masked"]
    negatives = [x for x in lines if x["group"] == "negative"]
    rejected = [x for x in negatives if x["best_person_score"] < OPERATING_POINT]
    others = {
        g: _count(x["class"] for x in lines if x["group"] == g) for g in ("sitting", "squatting")
    }
    return {
        "upright_pedestrian": len(called),
        "of_upright": len(upright),
        "standing_pedestrian": sum(_pedestrian(x) for x in upright if x["group"] == "standing"),
        "walking_pedestrian": sum(_pedestrian(x) for x in upright if x["group"] == "walking"),
        "walking_masked_pedestrian": sum(_pedestrian(x) for x in masked),
        "of_walking": len(masked),
        "negatives_below_operating_point": len(rejected),
        "of_negatives": len(negatives),
        "sitting_squatting_called": others,
        "goal_upright": bool(upright) and len(called) >= 0.9 * len(upright),
        "goal_negatives": len(rejected) == len(negatives),
    }


def check_real(root: Path, pipeline: ProposalPipeline) -> RealReport:
    """Every set of ``root`` that is there (module docstring) through ``pipeline``."""
    report = RealReport()
    with tempfile.TemporaryDirectory(prefix="robotapp-check-real-") as tmp:
        work = Path(tmp)
        five = root / "five_people"
        if (five / "depth_mm.png").is_file():
            line = check_five_people(five, pipeline, work)
            report.frames["five_people"] = [line]
            report.summary["five_people"] = {
                "pedestrians": line["pedestrians"],
                "of_people": FIVE_PEOPLE_COUNT,
                "on_walls": line["on_walls"],
                "goal_people": line["pedestrians"] >= 4,
                "goal_walls": line["on_walls"] == 0,
            }
        else:
            report.missing.append("five_people/depth_mm.png")
        urfd = root / "urfd_fall01_cam0"
        if urfd.is_dir() and any(urfd.glob("*.png")):
            report.frames["urfd_fall01_cam0"], report.summary["urfd_fall01_cam0"] = check_urfd(
                urfd, pipeline, work
            )
        else:
            report.missing.append("urfd_fall01_cam0/")
    nicr = root / "nicr_kinect2_patches"
    if nicr.is_dir():
        report.frames["nicr_kinect2_patches"], report.summary["nicr_kinect2_patches"] = check_nicr(
            nicr, pipeline
        )
    else:
        report.missing.append("nicr_kinect2_patches/")
    return report


def _det_text(d: dict[str, Any]) -> str:
    x, y = d["position"]
    return f"{d['class']} {d['score']:.2f} at ({x:.2f}, {y:.2f}) m"


def report_lines(report: RealReport) -> list[str]:
    """The report as text: every frame's line, then the summary with the goals."""
    out: list[str] = []
    for line in report.frames.get("five_people", []):
        out.append(
            f"five_people: floor {'accepted' if line['floor_accepted'] else 'REJECTED'}, "
            f"{line['segments']} segments ({line['person_height_segments']} under "
            f"{WALL_HEIGHT_M} m)"
        )
        out += [
            f"  {_det_text(d)}, segment {d['segment_height_m']} m tall" for d in line["detections"]
        ]
    for line in report.frames.get("urfd_fall01_cam0", []):
        dets = "; ".join(_det_text(d) for d in line["detections"]) or "-"
        tracks = ", ".join(
            f"#{t['id']} {t['class']} {t['probability']:.2f}" for t in line["tracks"]
        )
        out.append(f"urfd {line['frame']}: {dets}" + (f" | tracks {tracks}" if tracks else ""))
    for line in report.frames.get("nicr_kinect2_patches", []):
        out.append(
            f"nicr {line['group']:9s} {line['patch']}: {line['class']} {line['score']:.2f} "
            f"(pedestrian {line['pedestrian']:.2f})"
        )
    out.append("summary:")
    for name, figures in report.summary.items():
        out.append(f"  {name}: " + ", ".join(f"{k} {v}" for k, v in figures.items()))
    out += [f"  not found (skipped): {m}" for m in report.missing]
    return out
