"""What detection hands on (paper III-A and III-B): segments, ROIs, detections.

Frames: camera optical (x right, y down, z forward), base (x forward, y left, z up,
floor z = 0), world = odometry frame. Boxes are (x1, y1, x2, y2) in pixels of the
depth image, float, x2 > x1, y2 > y1.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Segment:
    """One Euclidean cluster of non-ground points (paper III-A, step 3).

    ``centroid_optical`` (x, y, z) of the cluster's points in the optical frame
    (z = the segment's distance used to size its templates); ``centroid_base`` the
    same point in the base frame; ``footprint_base`` (x, y) of the cluster on the
    floor (mean of the points' x, y in the base frame); ``height_m`` the top of the
    cluster above the floor; ``pixel_box`` the bounding box of its points' pixels;
    ``n_points`` how many (downsampled) points it has.
    """

    index: int
    centroid_optical: tuple[float, float, float]
    centroid_base: tuple[float, float, float]
    footprint_base: tuple[float, float]
    height_m: float
    pixel_box: tuple[float, float, float, float]
    n_points: int


@dataclass(frozen=True)
class RoiSet:
    """Regions of interest for the detector: ``boxes`` (R, 4) float32 pixel boxes,
    ``segment`` (R,) int32 index of the segment each came from (-1 for DSW),
    ``template`` (R,) int8 template number 1..5."""

    boxes: np.ndarray
    segment: np.ndarray
    template: np.ndarray

    def __len__(self) -> int:
        return int(self.boxes.shape[0])


@dataclass(frozen=True)
class Detection:
    """One detected person (paper III-B): box after regression, the winning class
    (index into ``CLASSES``, never 0 = background), the score vector over all
    classes (softmax, background first), the segment it came from and its distance,
    and the position of the body centre on the floor in the camera optical and the
    world frames."""

    box: tuple[float, float, float, float]
    label: int
    scores: np.ndarray
    segment: int
    distance_m: float
    position_optical: tuple[float, float, float]
    position_world: tuple[float, float]
    votes: int = 0

    @property
    def score(self) -> float:
        return float(self.scores[self.label])


@dataclass
class StageTimes:
    """Milliseconds per stage of one frame (wall clock, perf_counter)."""

    ms: dict[str, float] = field(default_factory=dict)

    @property
    def total_ms(self) -> float:
        return float(sum(self.ms.values()))
