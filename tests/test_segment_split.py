"""Segments of their own for people close together or by a wall (our additions to paper
III-A, step 3): the valley split of a segment wider than one person
(robotapp.perception.detection.split) and the tall-structure rule
(robotapp.perception.detection.walls), on profiles, point sets and rendered scenes."""

from __future__ import annotations

import math

import numpy as np
import open3d as o3d
import pytest

from robotapp.common.geometry import backproject
from robotapp.common.types import CameraMount, Intrinsics, Pose2D
from robotapp.perception.detection.clustering import ClusterConfig, cluster, for_camera
from robotapp.perception.detection.ground import remove_ground
from robotapp.perception.detection.split import SplitRule, valley_split
from robotapp.perception.detection.types import Segment
from robotapp.perception.detection.walls import tall_structure_points
from robotapp.tools.realdata_check import FIVE_PEOPLE_PLANE, plane_mount
from robotapp.world.render import DepthRenderer
from robotapp.world.spec import PersonState, SensorSpec, WallSpec
from tests.helpers import REALDATA

RULE = SplitRule()
NO_SPLIT = ClusterConfig(split=SplitRule(max_parts=1))
NO_TALL = ClusterConfig(tall_m=0)


Scene = tuple[np.ndarray, np.ndarray, CameraMount]


def scene(people: list[PersonState], walls: tuple[WallSpec, ...] = ()) -> Scene:
    """The non-ground points and pixels of one rendered Kinect v2 qHD frame (camera 1 m
    high, level), and the mount."""
    spec = SensorSpec(noise="kinect2")
    result = DepthRenderer(spec, walls, (), seed=1, ray_step=2).render(Pose2D(), people, 0)
    pts, pix = backproject(result.depth_m, spec.intrinsics(), 2)
    ground = remove_ground(pts, spec.mount())
    assert ground.accepted, ground.reason
    keep = ground.keep_mask
    return pts[keep], pix[keep], spec.mount()


def segments(frame: Scene, config: ClusterConfig | None = None) -> list[Segment]:
    pts, pix, mount = frame
    return cluster(pts, pix, mount, config or ClusterConfig())


def person(
    i: int, cls: str, x: float, y: float, heading: float = math.pi, height: float = 1.75
) -> PersonState:
    return PersonState(i, cls, x, y, heading, 0.0, 0.0, height, i)


def near(found: list[Segment], xy: tuple[float, float], radius: float = 0.3) -> list[Segment]:
    return [s for s in found if math.dist(s.footprint_base, xy) < radius]


# -- the valley rule on height profiles --------------------------------------------------


def profile(tops: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """Cells one per 0.1 m bin along the axis with these tops."""
    return np.arange(len(tops)) * 0.1, np.asarray(tops, np.float64)


def test_two_heads_split_at_the_shoulders_between_them() -> None:
    # two 1.75 m people shoulder to shoulder, as the renderer's bodies measure
    s, top = profile([1.48, 1.70, 1.76, 1.70, 1.49, 1.49, 1.67, 1.72, 1.68, 1.49])
    after = valley_split(s, top, 0.1, RULE)
    assert after is not None
    assert after.tolist() == [False] * 5 + [True] * 5


@pytest.mark.parametrize(
    "tops",
    [
        # one person: a single head
        [1.45, 1.64, 1.75, 1.73, 1.49, 1.45],
        # a pushed wheelchair side on (pusher 1.95 m; the passenger's head 1.43 m)
        [1.90, 1.91, 1.88, 1.81, 1.34, 1.16, 1.34, 1.43, 1.40, 1.32, 0.98, 0.73, 0.62],
        # a walker side on: the frame's 0.87 m in front of the person
        [1.48, 1.72, 1.74, 1.46, 1.06, 0.95, 0.87, 0.87, 0.87, 0.86],
        # two peaks of standing height but a valley of 0.1 m
        [1.6, 1.75, 1.65, 1.66, 1.76, 1.6],
    ],
)
def test_no_split_without_two_standing_peaks_and_a_deep_valley(tops: list[float]) -> None:
    s, top = profile(tops)
    assert valley_split(s, top, 0.1, RULE) is None


def test_the_peaks_must_be_a_head_apart() -> None:
    s, top = profile([1.7, 1.4, 1.7])
    assert valley_split(s, top, 0.1, RULE) is None  # 0.2 m apart: one head
    assert valley_split(s, top, 0.1, SplitRule(peak_separation_m=0.2)) is not None


@pytest.mark.parametrize("field", ["min_extent_m", "peak_min_m", "valley_m", "peak_separation_m"])
def test_split_rule_refuses_negative_numbers(field: str) -> None:
    with pytest.raises(ValueError, match=field):
        SplitRule(**{field: -0.1})
    with pytest.raises(ValueError, match="max_parts"):
        SplitRule(max_parts=0)


# -- the tall-structure rule on points ------------------------------------------------------


def test_a_wall_goes_down_to_the_floor_and_a_person_in_front_of_it_stays() -> None:
    rng = np.random.default_rng(3)
    n = 20000  # about the density of a qHD frame at step 2 on a wall 5 m away
    y = rng.uniform(-1.0, 1.0, n)
    z = rng.uniform(0.1, 2.2, n)
    wall = np.stack([5.0 + rng.normal(0.0, 0.03, n), y, z], 1)  # 5 m ahead, to 2.2 m
    body = np.stack(
        [
            4.6 + rng.normal(0.0, 0.03, 1500),
            rng.uniform(-0.2, 0.2, 1500),
            rng.uniform(0.1, 1.8, 1500),
        ],
        1,
    )
    pts = np.vstack([wall, body])
    gone = tall_structure_points(pts, (0.0, 0.0), 2.1, 2)
    assert gone[: len(wall)].mean() > 0.99
    assert not gone[len(wall) :].any()
    assert not tall_structure_points(pts, (0.0, 0.0), 0.0, 2).any()  # disabled
    assert not tall_structure_points(body, (0.0, 0.0), 2.1, 2).any()  # nothing tall


# -- rendered scenes -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("x", "dx", "dy"),
    [(3.0, 0.0, 0.5), (3.0, 0.3, 0.45), (4.5, 0.0, 0.5), (4.5, 0.3, 0.4), (2.5, 0.2, 0.5)],
)
def test_two_people_close_together_are_two_segments(x: float, dx: float, dy: float) -> None:
    # side by side (centres dy apart: shoulders touching) or one 0.2-0.3 m behind the other
    people = [person(1, "pedestrian", x, dy / 2), person(2, "pedestrian", x + dx, -dy / 2)]
    frame = scene(people)
    found = segments(frame)
    assert len(found) == 2, [s.footprint_base for s in found]
    for p in people:
        (s,) = near(found, (p.x, p.y), 0.15)
        assert 1.6 < s.height_m < 1.9
    # without the split they are one segment between them
    (merged,) = segments(frame, NO_SPLIT)
    assert math.dist(merged.footprint_base, (x + dx / 2, 0.0)) < 0.15


@pytest.mark.parametrize("gap", [0.3, 0.5])
@pytest.mark.parametrize("side", [False, True])
def test_a_person_in_front_of_a_cabinet_is_a_segment_of_his_own(gap: float, side: bool) -> None:
    # a 1.2 m wide, 2.5 m tall cabinet (too short for the straight-wall rule), with its side
    cabinet = (WallSpec((5.5, -0.3), (5.5, 0.9)),)
    if side:
        cabinet += (WallSpec((5.5, 0.9), (6.2, 0.9)),)
    man = person(1, "pedestrian", 5.5 - gap - 0.1, 0.3)
    frame = scene([man], cabinet)
    found = segments(frame)
    assert len(found) == 1, [(s.footprint_base, s.height_m) for s in found]
    assert math.dist(found[0].footprint_base, (man.x, man.y)) < 0.15
    assert 1.6 < found[0].height_m < 1.9
    # without the tall-structure rule he is one segment with the cabinet, cut at 2.2 m
    (merged,) = segments(frame, NO_TALL)
    assert merged.height_m > 2.1
    assert merged.footprint_base[0] > man.x + 0.2


@pytest.mark.parametrize(
    "cls", ["pedestrian", "wheelchair", "push_wheelchair", "crutches", "walker"]
)
@pytest.mark.parametrize("heading", [math.pi, math.pi / 2, 3 * math.pi / 4])
def test_one_person_of_every_class_is_never_split(cls: str, heading: float) -> None:
    # side on (pi/2) a pushed wheelchair is 1.4 m long and a walker 1 m: wider than one
    # person, so the split looks at them; the tallest pusher makes the passenger tallest
    for x, height in ((3.0, 1.95), (5.0, 1.6)):
        frame = scene([person(1, cls, x, 0.0, heading, height)])
        found = segments(frame)
        assert found == segments(frame, NO_SPLIT)
        if cls != "crutches":  # a crutch's tip far out can be a (low) segment of its own
            assert len(found) == 1, (x, [(s.footprint_base, s.height_m) for s in found])
            assert math.dist(found[0].footprint_base, (x, 0.0)) < 0.5


# -- real data (optional) ---------------------------------------------------------------


def test_real_five_people_are_five_segments() -> None:
    """The five people of the real Kinect v1 frame, two pairs of them close together, are
    five person-height segments (before the split: three, two of them pairs)."""
    path = REALDATA / "five_people"
    if not (path / "depth_mm.png").exists():
        pytest.skip(f"{path} absent: real-data check needs ../shared/realdata")
    depth = np.asarray(o3d.io.read_image(str(path / "depth_mm.png"))).astype(np.float32) / 1e3
    height, pitch, roll = plane_mount(FIVE_PEOPLE_PLANE)
    mount = CameraMount(z=height, pitch=math.radians(pitch), roll=math.radians(roll))
    intr = Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)
    pts, pix = backproject(depth, intr, 2)
    keep = remove_ground(pts, mount).keep_mask
    frame = (pts[keep], pix[keep], mount)
    people = [
        s
        for s in segments(frame, for_camera(ClusterConfig(), 525.0, 525.0))
        if 1.6 < s.height_m < 1.9 and s.n_points > 2000
    ]
    assert len(people) == 5, [(s.footprint_base, s.height_m, s.n_points) for s in people]
    columns = sorted((s.pixel_box[0] + s.pixel_box[2]) / 2 for s in people)
    assert min(np.diff(columns)) > 60  # five bodies side by side in the image
    merged = segments(frame, for_camera(NO_SPLIT, 525.0, 525.0))
    assert len([s for s in merged if 1.6 < s.height_m < 1.9 and s.n_points > 2000]) == 3
