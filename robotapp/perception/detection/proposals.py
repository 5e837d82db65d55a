"""Depth region proposals of one frame (paper III-A) and the driving corridor's clearance.

frame -> back-projection of every ``point_step``-th pixel, X = (u - cx) Z / fx,
Y = (v - cy) Z / fy, Z (:func:`~robotapp.common.geometry.backproject`) -> ground removal
(RANSAC plane n . p + d = 0, checked against the mount's calibrated floor,
:mod:`~robotapp.perception.detection.ground`) -> Euclidean clustering of the non-ground
points into segments (:mod:`~robotapp.perception.detection.clustering`; its point counts
scaled to the frame's camera, :func:`~robotapp.perception.detection.clustering.for_camera`;
and, not in the paper but ours, the points of walls and tall structures dropped
(:mod:`~robotapp.perception.detection.walls`) and a segment wider than one person split
at the height valley between two heads (:mod:`~robotapp.perception.detection.split`), so
that each segment holds one person, as the paper's class vote assumes) -> the local
sliding templates T1..T5 of each segment, 5 l ROIs sized by its distance z
(:func:`~robotapp.perception.detection.templates.local_templates`).

The dense sliding window baseline (``rois = "dsw"``) removes no ground and makes no
segments: its ROIs depend on the intrinsics and the mount only.

The clearance c = min { x : p in C } of the corridor C
(:mod:`robotapp.perception.clearance`) is taken from the non-ground points, h_min =
:data:`~robotapp.perception.clearance.CLEARANCE_MIN_HEIGHT_M`; for the DSW baseline from
all points, h_min = :data:`~robotapp.perception.clearance.CLEARANCE_MIN_HEIGHT_NO_GROUND_M`.

:func:`propose` is a plain function: everything it finds is in the :class:`Proposals` it
returns, with the stage timings (``backproject``, ``ground``, ``clustering``,
``clearance``, ``templates``) and notes on what a stage had nothing to work with.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from time import perf_counter  # stage timings only; no decision reads it

import numpy as np

from robotapp.common.geometry import backproject
from robotapp.common.types import CameraMount, Intrinsics
from robotapp.perception.clearance import (
    CLEARANCE_MIN_HEIGHT_M,
    CLEARANCE_MIN_HEIGHT_NO_GROUND_M,
    optical_clearance,
)
from robotapp.perception.detection.clustering import ClusterConfig, cluster, for_camera
from robotapp.perception.detection.ground import GroundConfig, GroundResult, remove_ground
from robotapp.perception.detection.templates import TemplateConfig, dsw_rois, local_templates
from robotapp.perception.detection.types import RoiSet, Segment, StageTimes


@dataclass(frozen=True)
class ProposalConfig:
    """``point_step``: back-project every n-th pixel in both directions; ``rois``:
    "proposals" (local templates) or "dsw" (dense sliding window baseline); the stages'
    configs; the clearance corridor's half width w and range r_max (m)."""

    point_step: int = 2
    rois: str = "proposals"
    ground: GroundConfig = field(default_factory=GroundConfig)
    clustering: ClusterConfig = field(default_factory=ClusterConfig)
    templates: TemplateConfig = field(default_factory=TemplateConfig)
    corridor_half_width_m: float = 0.35
    corridor_max_range_m: float = 3.0


@dataclass
class Proposals:
    """What :func:`propose` found in one frame: the segments and their ROIs (DSW: the
    dense ROIs, no segments), the ground result (None: not run), the corridor's clearance
    (m, None: nothing in it), per-stage milliseconds and notes."""

    segments: list[Segment]
    rois: RoiSet
    ground: GroundResult | None
    clearance_m: float | None
    times: StageTimes = field(default_factory=StageTimes)
    notes: list[str] = field(default_factory=list)


def propose(
    depth: np.ndarray, intrinsics: Intrinsics, mount: CameraMount, config: ProposalConfig
) -> Proposals:
    """Segments, ROIs and clearance of one depth image (module docstring), with the
    frame's intrinsics and camera mount. Never raises on bad depth: NaN and non-positive
    pixels are no reading; an image without any gives no segments and a note."""
    times = StageTimes()
    tick = perf_counter()
    depth = np.where(np.isfinite(depth), depth, 0.0).astype(np.float32)
    points, pixels = backproject(depth, intrinsics, config.point_step)
    times.ms["backproject"] = _ms(tick)
    if config.rois == "dsw":
        return _dense(points, intrinsics, mount, config, times)
    if len(points) == 0:
        rois = local_templates([], intrinsics, mount, config.templates)
        return Proposals([], rois, None, None, times, ["no valid depth pixel"])
    notes: list[str] = []
    tick = perf_counter()
    ground = remove_ground(points, mount, config.ground)
    times.ms["ground"] = _ms(tick)
    if not ground.accepted:
        notes.append(f"ground: {ground.reason}")
    tick = perf_counter()
    keep = ground.keep_mask
    above = points[keep]
    clustering = for_camera(config.clustering, intrinsics.fx, intrinsics.fy)
    segments = cluster(above, pixels[keep], mount, clustering)
    times.ms["clustering"] = _ms(tick)
    tick = perf_counter()
    clearance = _clearance(above, mount, config, CLEARANCE_MIN_HEIGHT_M)
    times.ms["clearance"] = _ms(tick)
    tick = perf_counter()
    rois = local_templates(segments, intrinsics, mount, config.templates)
    times.ms["templates"] = _ms(tick)
    return Proposals(segments, rois, ground, clearance, times, notes)


def _dense(
    points: np.ndarray,
    intrinsics: Intrinsics,
    mount: CameraMount,
    config: ProposalConfig,
    times: StageTimes,
) -> Proposals:
    """The DSW baseline: the clearance from all points above the floor's noise, the
    dense ROIs; no ground removal, no segments."""
    tick = perf_counter()
    clearance = _clearance(points, mount, config, CLEARANCE_MIN_HEIGHT_NO_GROUND_M)
    times.ms["clearance"] = _ms(tick)
    tick = perf_counter()
    rois = dsw_rois(intrinsics, mount, config.templates)
    times.ms["templates"] = _ms(tick)
    return Proposals([], rois, None, clearance, times)


def _clearance(
    points: np.ndarray, mount: CameraMount, config: ProposalConfig, min_height_m: float
) -> float | None:
    return optical_clearance(
        points, mount, config.corridor_half_width_m, config.corridor_max_range_m, min_height_m
    )


def _ms(since: float) -> float:
    return (perf_counter() - since) * 1e3
