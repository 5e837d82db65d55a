"""What perception hands to the behaviour.

Modelled on SPENCER's tracked-person messages: each person carries an id, a
position and velocity with covariance on the ground plane of the world
(odometry) frame, class probabilities, age, and matched / occluded flags.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from robotapp.common.classes import CLASSES
from robotapp.common.types import DepthFrame, Pose2D


@dataclass(frozen=True)
class TrackedPerson:
    """One tracked person (:mod:`robotapp.perception.tracking.tracker`).

    position = (x, y) and velocity = (vx, vy) in the world frame (m, m/s) with
    2x2 covariances; class_probs = p(x_t | c_1:t) over :data:`CLASSES` (the HMM);
    age_frames = frames since the track started (1 on its first frame);
    frames_since_match = frames since a detection last updated it (0: this frame);
    is_matched = a detection updated it this frame; in_fov = the person's floor
    position is inside the camera's field of view this frame (the body may be cut
    by the image's edge); is_occluded = wholly in view, not matched, and something
    nearer hides it in the depth image.
    box = the image box (x1, y1, x2, y2) in depth-image pixels where the person is
    expected (the last detection's box moved to the track's position), or None;
    last_label / last_score = class index and score of the last matched detection.
    """

    track_id: int
    position: tuple[float, float]
    position_cov: np.ndarray
    velocity: tuple[float, float]
    velocity_cov: np.ndarray
    class_probs: np.ndarray
    age_frames: int
    is_matched: bool
    is_occluded: bool
    frames_since_match: int = 0
    in_fov: bool = True
    box: tuple[float, float, float, float] | None = None
    last_label: int = 0
    last_score: float = 0.0

    @property
    def label_index(self) -> int:
        """Index of the most probable class."""
        return int(np.argmax(self.class_probs))

    @property
    def label(self) -> str:
        """The most probable class."""
        return CLASSES[self.label_index]

    @property
    def probability(self) -> float:
        """The probability of the most probable class."""
        return float(np.max(self.class_probs))


@dataclass(frozen=True)
class PeopleEstimate:
    """Perception's output for one frame: the frame's seq, stamp and odometry pose, the
    people believed present (tracks), and this frame's detections and stage timings.

    ``clearance_m``: the free distance ahead of the base in its driving corridor (m, from
    the base's centre to the nearest non-ground point straight ahead within the robot's
    width and height, :mod:`robotapp.perception.clearance`); None when nothing is seen
    within the corridor's range, or the pipeline does not measure it (passthrough).
    """

    seq: int
    stamp: float
    odom: Pose2D
    people: tuple[TrackedPerson, ...] = field(default_factory=tuple)
    detections: tuple[Any, ...] = ()  # this frame's Detection objects (detection_types.py)
    stage_ms: dict[str, float] = field(default_factory=dict)  # milliseconds per stage
    notes: tuple[str, ...] = ()  # why a stage had nothing to work with
    clearance_m: float | None = None  # free distance ahead (m), None: nothing seen
    #: (R, 4) image boxes x1 y1 x2 y2 of the ROIs the detector scored (None: not kept)
    proposal_boxes: np.ndarray | None = None


class PerceptionPipeline(Protocol):
    """Turns one depth frame into a people estimate. Called from one worker thread."""

    def process(self, frame: DepthFrame) -> PeopleEstimate: ...
