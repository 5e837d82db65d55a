"""Random scenarios for training and testing data (``robotapp dataset synth``).

Scene i of a dataset with seed S is drawn from numpy's generator seeded with
(S, i), so any scene can be regenerated alone. Each scene is a short clip in a
room (:func:`_walls`): a corridor (side walls 1.2-3.5 m from the axis, sometimes an end
wall 4-13 m away), a third of the time with a doorway (a 0.8-1.6 m gap) in a side wall;
with 0-6 pieces of clutter (:data:`CLUTTER`: crates, chairs, beds, and coat stands, carts
and drip stands about as tall and narrow as a person), and one to four people:

- the first person's class cycles through the five classes (scene i has class
  i mod 5), so the classes are balanced; the others are drawn uniformly;
- each person walks a straight line at a speed typical of their class, or
  stands, somewhere 0.5-10 m in front of the camera (so distances cover the
  sensor's range, including too close and too far), crossing paths make
  occlusions;
- people near walls: each person after the first stands close to a side wall
  (0.1-0.5 m off it, or in the doorway) with probability :data:`NEAR_WALL`;
- people close together: with probability :data:`CLOSE_PAIR` a second person walks or
  stands beside the first (0.35-0.8 m apart, the same heading and speed);
- a third of the scenes have the robot driving forward at 0.2-0.5 m/s;
- the camera (:func:`random_camera`): one of :data:`CAMERA_WEIGHTS` (Kinect v2 qHD,
  Kinect v1 640x480 fx 525, Femto, RealSense, each with its sensor model,
  :mod:`robotapp.world.sensor_models`), mount height 0.8-1.5 m, pitch 0-15 degrees down,
  roll +-3 degrees.

The scenario (:class:`~robotapp.world.spec.Scenario`) holds the camera's intrinsics and
mount height and pitch; the roll and the sensor model are not scenario keys, so
:class:`RandomScene` carries them beside it and :func:`RandomScene.renderer_options`
gives them to the renderer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from robotapp.common.classes import PERSON_CLASSES
from robotapp.common.types import CameraMount
from robotapp.world.sensor_models import CAMERAS, camera
from robotapp.world.spec import BoxSpec, PersonSpec, RobotSpec, Scenario, WallSpec

#: Revision of the scene distribution below (and of the renderer's ground truth it
#: relies on), written into ``dataset.json``: 1 = the first world; 2 = person-shaped
#: clutter, and no labels for people in the depth camera's blind edge bands; 3 = the
#: cameras and their sensor models, mount 0.8-1.5 m / 0-15 deg / roll +-3 deg, doorways,
#: people near walls and close together, chairs and beds.
GENERATOR_REVISION = 3

#: The cameras drawn and their weights (names of :data:`robotapp.world.sensor_models.CAMERAS`).
CAMERA_WEIGHTS: dict[str, float] = {
    "kinect2_qhd": 0.4,
    "kinect1_vga": 0.25,
    "femto_nfov": 0.15,
    "realsense_d435": 0.2,
}
MOUNT_HEIGHT_M = (0.8, 1.5)
MOUNT_PITCH_DEG = (0.0, 15.0)
MOUNT_ROLL_DEG = (-3.0, 3.0)
NEAR_WALL = 0.3
CLOSE_PAIR = 0.3
DOORWAY = 1 / 3

#: Walking speeds by class (m/s), low and high.
SPEEDS: dict[str, tuple[float, float]] = {
    "pedestrian": (0.6, 1.4),
    "wheelchair": (0.4, 1.0),
    "push_wheelchair": (0.5, 1.1),
    "crutches": (0.3, 0.8),
    "walker": (0.2, 0.6),
}


@dataclass(frozen=True)
class RandomScene:
    """A drawn scene: the scenario, the camera's name and its roll (degrees)."""

    scenario: Scenario
    camera: str
    roll_deg: float

    def mount(self) -> CameraMount:
        """The camera's mount with the roll (what the renderer and the recording take)."""
        return replace(self.scenario.sensor.mount(), roll=math.radians(self.roll_deg))

    def renderer_options(self) -> dict[str, object]:
        """Keyword options of :class:`~robotapp.world.render.DepthRenderer` for this scene:
        the camera's sensor model, ray step and the mount with its roll."""
        cam = camera(self.camera)
        return {"noise": cam.noise, "ray_step": cam.ray_step, "mount": self.mount()}


def _person(
    rng: np.random.Generator,
    pid: int,
    cls: str,
    duration: float,
    start: tuple[float, float],
    half_width: float,
) -> PersonSpec:
    x0, y0 = start
    standing = rng.random() < 0.25
    if standing:
        path = ((x0, y0), (x0, y0))
        speed = 0.0
    else:
        speed = float(rng.uniform(*SPEEDS[cls]))
        heading = float(rng.uniform(-math.pi, math.pi))
        length = speed * duration
        x1 = min(11.0, max(0.3, x0 + length * math.cos(heading)))
        lim = min(2.2, half_width - 0.3)
        y1 = max(-lim, min(lim, y0 + length * math.sin(heading)))
        if math.hypot(x1 - x0, y1 - y0) < 0.05:
            path, speed = ((x0, y0), (x0, y0)), 0.0
        else:
            path = ((x0, y0), (x1, y1))
    return PersonSpec(
        id=pid,
        cls=cls,
        path=path,
        speed_mps=speed,
        height_m=float(rng.uniform(1.55, 1.95)),
        then="stay",
    )


def _beside(rng: np.random.Generator, first: PersonSpec, pid: int, cls: str) -> PersonSpec:
    """A person 0.35-0.8 m beside ``first`` (perpendicular to its path), same motion."""
    (x0, y0), (x1, y1) = first.path[0], first.path[-1]
    heading = math.atan2(y1 - y0, x1 - x0) if (x1, y1) != (x0, y0) else 0.0
    gap = float(rng.uniform(0.35, 0.8)) * (1 if rng.random() < 0.5 else -1)
    dx, dy = -gap * math.sin(heading), gap * math.cos(heading)
    path = tuple((x + dx, y + dy) for x, y in first.path)
    return replace(first, id=pid, cls=cls, path=path, height_m=float(rng.uniform(1.55, 1.95)))


#: Clutter kinds, (width, depth, height) ranges in metres: low crates, chairs and beds,
#: and objects about as tall and narrow as a person (coat stands, carts, drip stands),
#: so the detector must learn more than "a tall blob is a person".
CLUTTER: dict[str, tuple[tuple[float, float], tuple[float, float], tuple[float, float]]] = {
    "crate": ((0.3, 1.0), (0.3, 1.0), (0.4, 1.3)),
    "coat_stand": ((0.25, 0.5), (0.25, 0.5), (1.6, 1.95)),
    "cart": ((0.5, 0.8), (0.8, 1.3), (0.85, 1.15)),
    "drip_stand": ((0.08, 0.2), (0.08, 0.2), (1.5, 2.0)),
    "chair": ((0.45, 0.6), (0.45, 0.6), (0.8, 1.0)),
    "bed": ((0.9, 1.05), (2.0, 2.2), (0.5, 0.7)),
}


def _clutter(rng: np.random.Generator, half_width: float) -> BoxSpec:
    kind = list(CLUTTER)[int(rng.integers(0, len(CLUTTER)))]
    (w0, w1), (d0, d1), (h0, h1) = CLUTTER[kind]
    return BoxSpec(
        center=(
            float(rng.uniform(1.0, 10.0)),
            float(rng.uniform(-half_width + 0.3, half_width - 0.3)),
        ),
        size=(float(rng.uniform(w0, w1)), float(rng.uniform(d0, d1)), float(rng.uniform(h0, h1))),
        yaw=float(rng.uniform(0, math.pi)),
    )


def _walls(
    rng: np.random.Generator, half_width: float
) -> tuple[list[WallSpec], tuple[float, float] | None]:
    """Side walls at +-half_width (one with a doorway, 0.8-1.6 m wide, at x 2-9 m, a third
    of the time, with a wall 1.5 m behind the gap: its centre is returned), and half the
    time an end wall 4-13 m away."""
    walls, door = [], None
    sides = [half_width, -half_width]
    if rng.random() < DOORWAY:
        y = sides.pop(int(rng.integers(0, 2)))
        x, width = float(rng.uniform(2.0, 9.0)), float(rng.uniform(0.8, 1.6))
        walls += [WallSpec((-2.0, y), (x - width / 2, y)), WallSpec((x + width / 2, y), (14.0, y))]
        walls.append(
            WallSpec(
                (x - width / 2, y + math.copysign(1.5, y)),
                (x + width / 2, y + math.copysign(1.5, y)),
            )
        )
        door = (x, y)
    walls += [WallSpec((-2.0, y), (14.0, y)) for y in sides]
    if rng.random() < 0.5:
        end = float(rng.uniform(4.0, 13.0))
        walls.append(WallSpec((end, -half_width), (end, half_width)))
    return walls, door


def _start(
    rng: np.random.Generator, half_width: float, door: tuple[float, float] | None, near_wall: bool
) -> tuple[float, float]:
    """Where a person starts: anywhere 0.5-10 m ahead, or near a wall / in the doorway."""
    if near_wall and door is not None and rng.random() < 0.5:
        return door[0] + float(rng.uniform(-0.2, 0.2)), door[1] + float(
            rng.uniform(-0.1, 0.3)
        ) * math.copysign(1, door[1])
    if near_wall:
        side = 1 if rng.random() < 0.5 else -1
        return float(rng.uniform(0.5, 10.0)), side * (half_width - float(rng.uniform(0.1, 0.5)))
    lim = min(2.0, half_width - 0.35)
    return float(rng.uniform(0.5, 10.0)), float(rng.uniform(-lim, lim))


def random_camera(
    rng: np.random.Generator, cameras: tuple[str, ...] | None = None
) -> tuple[str, float, float, float]:
    """A camera name (weighted by :data:`CAMERA_WEIGHTS`, among ``cameras`` if given) and
    its mount: height (m), pitch (deg, > 0 down), roll (deg)."""
    names = tuple(cameras or CAMERA_WEIGHTS)
    for name in names:
        camera(name)  # a clear error for an unknown name
    weights = np.array([CAMERA_WEIGHTS.get(n, 1.0) for n in names])
    name = names[int(rng.choice(len(names), p=weights / weights.sum()))]
    return (
        name,
        float(rng.uniform(*MOUNT_HEIGHT_M)),
        float(rng.uniform(*MOUNT_PITCH_DEG)),
        float(rng.uniform(*MOUNT_ROLL_DEG)),
    )


def random_scene(
    seed: int, index: int, frames: int, fps: float = 5.0, cameras: tuple[str, ...] | None = None
) -> RandomScene:
    """Scene ``index`` of a dataset with ``seed``: ``frames`` frames at ``fps``, its camera
    drawn among ``cameras`` (default: all of :data:`CAMERA_WEIGHTS`)."""
    rng = np.random.default_rng([seed, index])
    duration = frames / fps
    half_width = float(rng.uniform(1.2, 3.5))
    walls, door = _walls(rng, half_width)
    boxes = tuple(_clutter(rng, half_width) for _ in range(int(rng.integers(0, 7))))
    classes = [PERSON_CLASSES[index % len(PERSON_CLASSES)]]
    classes += [str(rng.choice(PERSON_CLASSES)) for _ in range(int(rng.integers(0, 4)))]
    people = [
        _person(rng, 1, classes[0], duration, _start(rng, half_width, door, False), half_width)
    ]
    pair = rng.random() < CLOSE_PAIR
    for pid, cls in enumerate(classes[1:], start=2):
        if pair and pid == 2:
            people.append(_beside(rng, people[0], pid, cls))
            continue
        start = _start(rng, half_width, door, bool(rng.random() < NEAR_WALL))
        people.append(_person(rng, pid, cls, duration, start, half_width))
    robot = RobotSpec()
    if rng.random() < 1 / 3:
        speed = float(rng.uniform(0.2, 0.5))
        robot = RobotSpec(path=((speed * duration + 0.01, 0.0),), speed_mps=speed)
    name, height, pitch, roll = random_camera(np.random.default_rng([seed, index, 11]), cameras)
    scenario = Scenario(
        name=f"random_{seed}_{index:06d}",
        duration_s=duration,
        fps=fps,
        seed=int(rng.integers(0, 2**31 - 1)),
        sensor=CAMERAS[name].sensor(height, pitch),
        robot=robot,
        walls=tuple(walls),
        boxes=boxes,
        people=tuple(people),
        source=f"robotapp dataset synth seed {seed} scene {index}, {name}, roll {roll:.2f} deg",
    )
    return RandomScene(scenario, name, roll)


def random_scenario(seed: int, index: int, frames: int, fps: float = 5.0) -> Scenario:
    """The scenario of :func:`random_scene` (without the roll and the sensor model)."""
    return random_scene(seed, index, frames, fps).scenario


def split_of(index: int, seed: int, fractions: tuple[float, float] = (0.7, 0.15)) -> str:
    """ "train", "val" or "test" for scene ``index`` (deterministic; by scene, never by
    frame, so a scene's near-duplicate frames never straddle two splits)."""
    u = np.random.default_rng([seed, index, 7]).random()
    if u < fractions[0]:
        return "train"
    return "val" if u < fractions[0] + fractions[1] else "test"
