"""What the metrics consume: ground-truth boxes and hypotheses, frame by frame.

Boxes are (x1, y1, x2, y2) pixels of the depth image. Classes are the project's
names (pedestrian, wheelchair, push_wheelchair, crutches, walker). ``world`` is the
body centre on the floor in the world (odometry) frame, metres.
"""

from __future__ import annotations

from dataclasses import dataclass

#: Ground truth with a visible fraction under this, or a box under MIN_HEIGHT_PX high,
#: is "difficult": neither a hit nor a false positive (docs/evaluation.md).
MIN_VISIBLE_FRACTION = 0.25
MIN_HEIGHT_PX = 20.0


@dataclass(frozen=True)
class GtBox:
    """One ground-truth person in one frame.

    ``box``: the visible box for detector AP, or the amodal box for the framework
    evaluation (the builder says which); ``difficult``: see MIN_VISIBLE_FRACTION;
    ``distance_m``: the person's distance from the camera (optical z) or None;
    ``track_id``: the person's id across frames or None; ``in_fov``: inside the
    camera's field of view.
    """

    frame: int
    cls: str
    box: tuple[float, float, float, float]
    difficult: bool = False
    distance_m: float | None = None
    track_id: int | None = None
    world: tuple[float, float] | None = None
    in_fov: bool = True


@dataclass(frozen=True)
class Hypothesis:
    """One detection or track in one frame: class, box, score in [0, 1], and what is
    known of its position and identity."""

    frame: int
    cls: str
    box: tuple[float, float, float, float]
    score: float
    distance_m: float | None = None
    track_id: int | None = None
    world: tuple[float, float] | None = None
    in_fov: bool = True
