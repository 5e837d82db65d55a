"""The simulated world as data: what a scenario file (docs/scenario-format.md)
describes, and what the world hands the renderer and the ground truth each frame.

Parsing and validating a scenario file is :mod:`robotapp.world.scenario`; people's
motion over time is :mod:`robotapp.world.motion`; rendering is :mod:`robotapp.world.render`.
Units SI; angles in radians here (the file uses degrees). World frame: x forward
from the robot's start, y left, z up, floor at z = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from robotapp.common.types import CameraMount, Intrinsics

THEN_CHOICES: tuple[str, ...] = ("stay", "leave", "follow_robot")
NOISE_CHOICES: tuple[str, ...] = ("kinect2", "none")


@dataclass(frozen=True)
class SensorSpec:
    """``[sensor]``: the depth camera, defaults = Kinect v2 registered qHD."""

    width: int = 960
    height: int = 540
    fx: float = 540.686
    fy: float = 540.686
    cx: float = 479.75
    cy: float = 269.75
    mount_height_m: float = 1.0
    mount_pitch_deg: float = 0.0  # positive looks down
    mount_x_m: float = 0.0
    min_range_m: float = 0.5
    max_range_m: float = 8.0
    noise: str = "kinect2"

    def intrinsics(self) -> Intrinsics:
        return Intrinsics(self.width, self.height, self.fx, self.fy, self.cx, self.cy)

    def mount(self) -> CameraMount:
        return CameraMount(
            x=self.mount_x_m, z=self.mount_height_m, pitch=math.radians(self.mount_pitch_deg)
        )


@dataclass(frozen=True)
class RobotSpec:
    """``[robot]``: start pose (x, y, yaw rad) and an optional open-loop drive."""

    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    path: tuple[tuple[float, float], ...] = ()
    speed_mps: float = 0.0
    start_s: float = 0.0


@dataclass(frozen=True)
class WallSpec:
    """``[[walls]]``: a vertical wall from ``start`` to ``end`` (x, y), ``height_m`` tall."""

    start: tuple[float, float]
    end: tuple[float, float]
    height_m: float = 2.5


@dataclass(frozen=True)
class BoxSpec:
    """``[[boxes]]``: static clutter standing on the floor."""

    center: tuple[float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0


@dataclass(frozen=True)
class PersonSpec:
    """``[[people]]``: one person, walked along ``path`` at ``speed_mps`` from ``start_s``."""

    id: int
    cls: str
    path: tuple[tuple[float, float], ...]
    speed_mps: float
    start_s: float = 0.0
    end_s: float | None = None
    wait_s: float = 0.0
    height_m: float = 1.75
    then: str = "stay"


@dataclass(frozen=True)
class Scenario:
    """A whole scenario file, validated."""

    name: str
    duration_s: float
    fps: float = 15.0
    seed: int = 0
    sensor: SensorSpec = field(default_factory=SensorSpec)
    robot: RobotSpec = field(default_factory=RobotSpec)
    walls: tuple[WallSpec, ...] = ()
    boxes: tuple[BoxSpec, ...] = ()
    people: tuple[PersonSpec, ...] = ()
    source: str = ""


@dataclass(frozen=True)
class PersonState:
    """A person present in the world at one instant, as the renderer needs it.

    (x, y) is the body centre on the floor (world frame), ``heading`` the direction
    the body faces (rad, world frame), ``speed`` the current walking speed (m/s),
    ``gait_phase`` in [0, 1) the phase of the stride cycle (advances with distance
    walked; constant while standing), ``height_m`` the body height; ``variant`` a
    per-person integer from which body proportions are drawn deterministically.
    """

    id: int
    cls: str
    x: float
    y: float
    heading: float
    speed: float
    gait_phase: float
    height_m: float
    variant: int


@dataclass(frozen=True)
class PersonTruth:
    """Ground truth of one person in one frame.

    Boxes are (xmin, ymin, xmax, ymax) in pixels, inclusive, of the output image:
    ``visible_box`` bounds the pixels whose rays hit this person's meshes (None if
    none), ``amodal_box`` the projection of the whole person (clipped to the image;
    None if the person is entirely outside the field of view).
    ``visible_fraction`` = visible pixels / pixels the person would cover unoccluded.
    ``world`` = body centre on the floor (x, y) in the world frame; ``camera`` the
    same point in the camera optical frame (x right, y down, z forward).
    ``in_fov`` = some part of the person projects into the image within range.
    """

    id: int
    cls: str
    visible_box: tuple[int, int, int, int] | None
    amodal_box: tuple[int, int, int, int] | None
    visible_fraction: float
    world: tuple[float, float]
    camera: tuple[float, float, float]
    in_fov: bool
