"""Random scenarios for training and testing data (``robotapp dataset synth``).

Scene i of a dataset with seed S is drawn from numpy's generator seeded with
(S, i), so any scene can be regenerated alone. Each scene is a short clip in a
corridor-like room (side walls 2-3.5 m from the axis, sometimes an end wall),
with 0-5 pieces of clutter (:data:`CLUTTER`: crates, and coat stands, carts and drip
stands about as tall and narrow as a person), and one to four people:

- the first person's class cycles through the five classes (scene i has class
  i mod 5), so the classes are balanced; the others are drawn uniformly;
- each person walks a straight line at a speed typical of their class, or
  stands, somewhere 0.5-10 m in front of the camera (so distances cover the
  sensor's range, including too close and too far), crossing paths make
  occlusions;
- a third of the scenes have the robot driving forward at 0.2-0.5 m/s;
- mount height 0.9-1.2 m and pitch 0-10 degrees (the paper's 1.0 m and the
  authors' launch files' 1.1 m with a small pitch), Kinect v2 qHD otherwise.
"""

from __future__ import annotations

import math

import numpy as np

from robotapp.common.classes import PERSON_CLASSES
from robotapp.world.spec import BoxSpec, PersonSpec, RobotSpec, Scenario, SensorSpec, WallSpec

#: Revision of the scene distribution below (and of the renderer's ground truth it
#: relies on), written into ``dataset.json``: 1 = the first world; 2 = person-shaped
#: clutter, and no labels for people in the depth camera's blind edge bands.
GENERATOR_REVISION = 2

#: Walking speeds by class (m/s), low and high.
SPEEDS: dict[str, tuple[float, float]] = {
    "pedestrian": (0.6, 1.4),
    "wheelchair": (0.4, 1.0),
    "push_wheelchair": (0.5, 1.1),
    "crutches": (0.3, 0.8),
    "walker": (0.2, 0.6),
}


def _person(rng: np.random.Generator, pid: int, cls: str, duration: float) -> PersonSpec:
    x0 = float(rng.uniform(0.5, 10.0))
    y0 = float(rng.uniform(-2.0, 2.0))
    standing = rng.random() < 0.25
    if standing:
        path = ((x0, y0), (x0, y0))
        speed = 0.0
    else:
        speed = float(rng.uniform(*SPEEDS[cls]))
        heading = float(rng.uniform(-math.pi, math.pi))
        length = speed * duration
        x1 = min(11.0, max(0.3, x0 + length * math.cos(heading)))
        y1 = max(-2.2, min(2.2, y0 + length * math.sin(heading)))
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


#: Clutter kinds, (width, depth, height) ranges in metres: low crates, and objects
#: about as tall and narrow as a person (coat stands, carts, drip stands), so the
#: detector must learn more than "a tall blob is a person".
CLUTTER: dict[str, tuple[tuple[float, float], tuple[float, float], tuple[float, float]]] = {
    "crate": ((0.3, 1.0), (0.3, 1.0), (0.4, 1.3)),
    "coat_stand": ((0.25, 0.5), (0.25, 0.5), (1.6, 1.95)),
    "cart": ((0.5, 0.8), (0.8, 1.3), (0.85, 1.15)),
    "drip_stand": ((0.08, 0.2), (0.08, 0.2), (1.5, 2.0)),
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


def random_scenario(seed: int, index: int, frames: int, fps: float = 5.0) -> Scenario:
    """Scene ``index`` of a dataset with ``seed``: ``frames`` frames at ``fps``."""
    rng = np.random.default_rng([seed, index])
    duration = frames / fps
    half_width = float(rng.uniform(2.0, 3.5))
    walls = [
        WallSpec((-2.0, half_width), (14.0, half_width), 2.5),
        WallSpec((-2.0, -half_width), (14.0, -half_width), 2.5),
    ]
    if rng.random() < 0.5:
        end = float(rng.uniform(8.0, 13.0))
        walls.append(WallSpec((end, -half_width), (end, half_width), 2.5))
    boxes = tuple(_clutter(rng, half_width) for _ in range(int(rng.integers(0, 6))))
    classes = [PERSON_CLASSES[index % len(PERSON_CLASSES)]]
    classes += [str(rng.choice(PERSON_CLASSES)) for _ in range(int(rng.integers(0, 4)))]
    people = tuple(_person(rng, pid + 1, cls, duration) for pid, cls in enumerate(classes))
    robot = RobotSpec()
    if rng.random() < 1 / 3:
        speed = float(rng.uniform(0.2, 0.5))
        robot = RobotSpec(path=((speed * duration + 0.01, 0.0),), speed_mps=speed)
    sensor = SensorSpec(
        mount_height_m=float(rng.uniform(0.9, 1.2)),
        mount_pitch_deg=float(rng.uniform(0.0, 10.0)),
    )
    return Scenario(
        name=f"random_{seed}_{index:06d}",
        duration_s=duration,
        fps=fps,
        seed=int(rng.integers(0, 2**31 - 1)),
        sensor=sensor,
        robot=robot,
        walls=tuple(walls),
        boxes=boxes,
        people=people,
        source=f"robotapp dataset synth seed {seed} scene {index}",
    )


def split_of(index: int, seed: int, fractions: tuple[float, float] = (0.7, 0.15)) -> str:
    """ "train", "val" or "test" for scene ``index`` (deterministic; by scene, never by
    frame, so a scene's near-duplicate frames never straddle two splits)."""
    u = np.random.default_rng([seed, index, 7]).random()
    if u < fractions[0]:
        return "train"
    return "val" if u < fractions[0] + fractions[1] else "test"
