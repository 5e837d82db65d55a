"""The synthetic depth renderer: camera geometry, ground truth, noise, the five bodies."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robotapp.common.classes import PERSON_CLASSES
from robotapp.common.types import Pose2D
from robotapp.tools.bench.render import bench_render
from robotapp.world.bodies import person_mesh
from robotapp.world.noise import edge_band_px
from robotapp.world.render import DepthRenderer, RenderResult
from robotapp.world.spec import BoxSpec, PersonState, SensorSpec, WallSpec

ORIGIN = Pose2D(0.0, 0.0, 0.0)
FACING_CAMERA = math.pi  # a person on the +x axis facing the robot at the origin
SIDEWAYS = math.pi / 2


def person(
    cls: str = "pedestrian",
    x: float = 3.0,
    y: float = 0.0,
    *,
    pid: int = 1,
    heading: float = FACING_CAMERA,
    speed: float = 0.0,
    phase: float = 0.0,
    height: float = 1.75,
    variant: int = 7,
) -> PersonState:
    return PersonState(pid, cls, x, y, heading, speed, phase, height, variant)


def render(
    people: list[PersonState],
    *,
    boxes: tuple[BoxSpec, ...] = (),
    walls: tuple[WallSpec, ...] = (),
    seed: int = 0,
    frame: int = 0,
    robot: Pose2D = ORIGIN,
    **sensor: object,
) -> RenderResult:
    spec = SensorSpec(**{"noise": "none", **sensor})  # type: ignore[arg-type]
    return DepthRenderer(spec, walls, boxes, seed).render(robot, people, frame)


def bbox(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    if not mask.any():
        return None
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    return int(cols[0]), int(rows[0]), int(cols[-1]), int(rows[-1])


# -- camera geometry ----------------------------------------------------------------------


def expected_pixels(points: np.ndarray, pitch: float, height: float) -> np.ndarray:
    """Pinhole projection written out for a camera at (0, 0, height) looking along +x,
    pitched down by ``pitch``: optical x = -Y, y = -(X sin p + dZ cos p),
    z = X cos p - dZ sin p with dZ = Z - height."""
    s = SensorSpec()
    x, y, z = points[:, 0], points[:, 1], points[:, 2] - height
    xo = -y
    yo = -(x * math.sin(pitch) + z * math.cos(pitch))
    zo = x * math.cos(pitch) - z * math.sin(pitch)
    return np.stack([s.fx * xo / zo + s.cx, s.fy * yo / zo + s.cy], axis=1)


@pytest.mark.parametrize("pitch_deg", [0.0, 10.0])
def test_box_projects_as_the_pinhole_model_predicts(pitch_deg: float) -> None:
    depth_x, width_y, tall = 0.4, 0.5, 1.75
    box = BoxSpec((3.0, 0.0), (depth_x, width_y, tall))
    with_box = render([], boxes=(box,), mount_pitch_deg=pitch_deg).depth_m
    without = render([], mount_pitch_deg=pitch_deg).depth_m
    silhouette = bbox(np.abs(with_box - without) > 0.005)
    assert silhouette is not None
    corners = np.array(
        [
            (3.0 + sx * depth_x / 2, sy * width_y / 2, z)
            for sx in (-1, 1)
            for sy in (-1, 1)
            for z in (0.0, tall)
        ]
    )
    uv = expected_pixels(corners, math.radians(pitch_deg), 1.0)
    expected = (uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max())
    assert np.allclose(silhouette, expected, atol=2.5), (silhouette, expected)
    if pitch_deg == 0.0:  # the front face: fx W / Z wide, fy H / Z tall
        s = SensorSpec()
        assert silhouette[2] - silhouette[0] + 1 == pytest.approx(s.fx * width_y / 2.8, abs=3)
        assert silhouette[3] - silhouette[1] + 1 == pytest.approx(s.fy * tall / 2.8, abs=3)


def test_depth_is_optical_z_not_ray_length() -> None:
    wall = BoxSpec((3.05, 0.0), (0.1, 20.0, 3.0))  # front face at x = 3
    depth = render([], boxes=(wall,)).depth_m
    face = depth[100:300, 100:860]
    assert np.allclose(face, 3.0, atol=1e-4)  # the same z at the image edges as at the centre


def test_robot_pose_and_mount_offset_move_the_camera() -> None:
    target = person(x=4.0, y=1.0)
    a = render([target], robot=Pose2D(1.0, 1.0, 0.0)).truth[0]
    b = render([target], mount_x_m=1.0, robot=Pose2D(0.0, 1.0, 0.0)).truth[0]
    c = render(
        [target], robot=Pose2D(4.0 - 3.0 / math.sqrt(2), 1.0 - 3.0 / math.sqrt(2), math.pi / 4)
    ).truth[0]
    for t in (a, b, c):
        assert t.camera == pytest.approx((0.0, 1.0, 3.0), abs=1e-6)
    assert a.visible_box == b.visible_box


# -- ground truth -------------------------------------------------------------------------


@pytest.mark.parametrize("cls", PERSON_CLASSES)
def test_visible_box_bounds_the_labelled_pixels(cls: str) -> None:
    target = person(cls, 3.0, 0.3, heading=0.7, speed=0.8, phase=0.3)
    result = render([target])
    truth = result.truth[0]
    labels = result.label_image
    assert labels.shape == result.depth_m.shape
    assert truth.visible_box == bbox(labels == 1)
    assert truth.in_fov and truth.visible_fraction == pytest.approx(1.0)
    # Independently of the labels: exactly the labelled pixels change when the person goes.
    empty = render([]).depth_m
    changed = np.abs(result.depth_m - empty) > 1e-6
    assert np.array_equal(changed, labels == 1)
    # The labelled depth is the person's: within the depth range of its mesh's vertices
    # (camera at the origin looking along +x: optical z = world x), around its centre.
    z = result.depth_m[labels == 1]
    verts = person_mesh(target)[0]
    assert np.all((z >= verts[:, 0].min() - 1e-3) & (z <= verts[:, 0].max() + 1e-3))
    assert np.median(z) == pytest.approx(truth.camera[2], abs=0.6)
    assert truth.camera == pytest.approx((-0.3, 1.0, 3.0), abs=1e-6)
    ax0, ay0, ax1, ay1 = truth.amodal_box
    vx0, vy0, vx1, vy1 = truth.visible_box
    assert ax0 <= vx0 + 1 and ay0 <= vy0 + 1 and ax1 >= vx1 - 1 and ay1 >= vy1 - 1


def test_occluded_person_boxes_and_fraction() -> None:
    front = person("pedestrian", 2.0, 0.15, pid=5)
    back = person("walker", 4.0, 0.0, pid=9, heading=SIDEWAYS)
    result = render([front, back])
    t_front, t_back = result.truth
    labels = result.label_image
    assert set(np.unique(labels)) == {0, 5, 9}
    assert t_front.visible_box == bbox(labels == 5)
    assert t_back.visible_box == bbox(labels == 9)
    assert t_front.visible_fraction == pytest.approx(1.0)
    assert 0.1 < t_back.visible_fraction < 0.9
    alone = render([back]).truth[0]
    assert alone.visible_fraction == pytest.approx(1.0)
    assert t_back.amodal_box == alone.amodal_box
    # The back person's visible pixels are what it covers alone minus the front person.
    assert (labels == 9).sum() < (render([back]).label_image == 9).sum()
    assert np.all(np.abs(result.depth_m[labels == 9] - 4.0) < 1.0)


def test_half_hidden_behind_a_box() -> None:
    # A box 1 m in front of the camera hides the right half of a person at 3 m.
    cover = BoxSpec((1.5, -0.25), (0.2, 0.5, 2.0))
    t = render([person("pedestrian", 3.0, 0.0)], boxes=(cover,)).truth[0]
    assert 0.25 < t.visible_fraction < 0.75
    assert t.visible_box is not None and t.amodal_box is not None
    assert t.visible_box[2] < t.amodal_box[2] - 20  # the right side is cut off


def test_people_out_of_view() -> None:
    behind = person(x=-3.0)
    aside = person(x=1.0, y=5.0)
    far = person(x=12.0)  # beyond max_range_m = 8
    result = render([behind, aside, far])
    for t in result.truth:
        assert not t.in_fov
        assert t.visible_box is None
        assert t.visible_fraction == 0.0
    assert result.truth[0].amodal_box is None
    assert result.truth[1].amodal_box is None
    assert result.truth[2].amodal_box is not None  # projects into the image, out of range
    assert result.truth[0].camera[2] < 0
    assert not result.label_image.any()


def test_person_too_close_straddling_the_camera_plane() -> None:
    t = render([person(x=0.15)]).truth[0]  # partly behind the camera, nearer than 0.5 m
    assert t.visible_box is None and not t.in_fov and t.visible_fraction == 0.0


def test_other_image_sizes_and_ray_steps() -> None:
    odd = SensorSpec(width=321, height=241, fx=180.0, fy=180.0, cx=160.0, cy=120.0, noise="none")
    target = person("wheelchair", 3.0, 0.2, heading=0.4)
    for step in (1, 2, 3):
        result = DepthRenderer(odd, (), (), 0, ray_step=step).render(ORIGIN, [target], 0)
        assert result.depth_m.shape == (241, 321)
        assert result.truth[0].visible_box == bbox(result.label_image == 1)
        assert result.truth[0].visible_fraction == pytest.approx(1.0)


def test_person_cut_by_the_image_border() -> None:
    t = render([person(x=2.5, y=1.9)]).truth[0]
    assert t.in_fov and t.visible_box is not None
    assert t.amodal_box[0] == 0 and t.visible_box[0] == 0


# -- determinism and noise --------------------------------------------------------------------


def scene(seed: int = 3, frame: int = 5) -> RenderResult:
    walls = (WallSpec((-1.0, 2.0), (10.0, 2.0)), WallSpec((-1.0, -2.0), (10.0, -2.0)))
    people = [person("walker", 3.0, 0.5, speed=0.4, phase=0.2), person("crutches", 5.0, -0.8)]
    return render(people, walls=walls, seed=seed, frame=frame, noise="kinect2")


def test_same_inputs_same_bytes_other_seed_other_noise() -> None:
    a, b = scene(), scene()
    assert a.depth_m.dtype == np.float32 and a.depth_m.shape == (540, 960)
    assert a.depth_m.tobytes() == b.depth_m.tobytes()
    assert a.truth == b.truth
    other_seed, other_frame = scene(seed=4), scene(frame=6)
    assert other_seed.depth_m.tobytes() != a.depth_m.tobytes()
    assert other_frame.depth_m.tobytes() != a.depth_m.tobytes()
    assert other_seed.truth == a.truth  # ground truth is geometry: noise does not change it
    exact = render(
        [person("walker", 3.0, 0.5, speed=0.4, phase=0.2), person("crutches", 5.0, -0.8)],
        walls=(WallSpec((-1.0, 2.0), (10.0, 2.0)), WallSpec((-1.0, -2.0), (10.0, -2.0))),
        frame=5,
    )
    assert exact.truth == a.truth  # the same with noise "none", edge bands included


def flat_wall(distance: float, noise: str = "kinect2", **sensor: object) -> np.ndarray:
    wall = BoxSpec((distance + 0.05, 0.0), (0.1, 40.0, 6.0))  # front face at ``distance``
    return render([], boxes=(wall,), noise=noise, **sensor).depth_m


@pytest.mark.parametrize(("distance", "lo", "hi"), [(1.0, 0.0008, 0.004), (4.5, 0.015, 0.06)])
def test_noise_grows_with_distance(distance: float, lo: float, hi: float) -> None:
    depth = flat_wall(distance)
    patch = depth[60:360, 200:760]  # the wall only: the floor shows below row 390 at 4.5 m
    valid = patch[patch > 0]
    assert 0.003 < 1 - valid.size / patch.size < 0.05  # about 1 % dropouts
    assert lo < valid.std() < hi
    assert valid.mean() == pytest.approx(distance, abs=0.01)


def test_edge_bands_have_no_depth() -> None:
    band = edge_band_px(960)
    assert band == 100
    depth = flat_wall(2.0)
    assert not depth[:, :band].any() and not depth[:, -band:].any()
    assert (depth[:, band : band + 20] > 0).mean() > 0.9
    assert (flat_wall(2.0, noise="none")[:, :band] > 0).all()  # "none": no bands


def test_range_limits() -> None:
    beyond = flat_wall(9.0, noise="none")  # beyond max_range_m = 8
    assert not beyond[:330].any()  # the wall (and the floor beyond 8 m, above row 337)
    assert beyond[340:].all()  # the floor nearer than 8 m
    depth = flat_wall(4.5, noise="none", max_range_m=4.0)
    assert not depth[:200].any()  # the wall
    assert depth[412:].all()  # the floor nearer than 4 m (below row 405)
    near = flat_wall(0.4, noise="none")  # closer than min_range_m = 0.5
    assert not near.any()


def test_grazing_floor_has_no_readings() -> None:
    # Camera 0.3 m above the floor: the floor beyond ~3.4 m is seen at > 85 degrees.
    low = {"mount_height_m": 0.3}
    exact = render([], **low).depth_m
    noisy = render([], noise="kinect2", **low).depth_m
    far_rows = (exact > 4.0) & (exact < 7.0)
    assert far_rows.sum() > 1000
    assert not noisy[far_rows].any()
    near_rows = (exact > 0.6) & (exact < 0.9)  # 60-70 degrees
    near_rows[:, :100] = near_rows[:, -100:] = False  # (the edge bands)
    assert (noisy[near_rows] > 0).mean() > 0.9


def test_flying_pixels_between_foreground_and_background() -> None:
    front = BoxSpec((2.0, 0.0), (0.2, 0.6, 2.0))
    back = BoxSpec((4.55, 0.0), (0.1, 40.0, 6.0))
    depth = render([], boxes=(front, back), noise="kinect2").depth_m
    above_floor = depth[:260]  # rows above the horizon see no floor
    between = (above_floor > 2.3) & (above_floor < 4.3)
    assert 10 < between.sum() < 2000


# -- the five classes ----------------------------------------------------------------------


def box_size(cls: str, heading: float) -> tuple[int, int]:
    box = render([person(cls, 3.0, 0.0, heading=heading)]).truth[0].visible_box
    assert box is not None
    return box[2] - box[0] + 1, box[3] - box[1] + 1


def test_classes_differ_as_in_real_depth_images() -> None:
    ped_side_w, ped_h = box_size("pedestrian", SIDEWAYS)
    ped_front_w, _ = box_size("pedestrian", FACING_CAMERA)
    _, chair_h = box_size("wheelchair", SIDEWAYS)
    walker_side_w, _ = box_size("walker", SIDEWAYS)
    push_side_w, push_h = box_size("push_wheelchair", SIDEWAYS)
    crutch_front_w, _ = box_size("crutches", FACING_CAMERA)
    assert ped_h == pytest.approx(540.686 * 1.75 / 3.0, rel=0.08)
    assert chair_h < 0.88 * ped_h  # seated (head top at 0.8 of the standing height)
    assert walker_side_w > 1.5 * ped_side_w  # a frame in front of the person
    assert push_side_w > 2.5 * ped_side_w  # chair plus the pusher behind it
    assert push_h > 0.9 * ped_h  # the pusher stands
    assert crutch_front_w > ped_front_w + 4  # thin sticks out to the sides


def test_bodies_move_and_vary() -> None:
    walking = [person_mesh(person(speed=1.0, phase=p))[0] for p in (0.0, 0.25, 0.5)]
    assert not np.allclose(walking[0], walking[1])
    assert not np.allclose(walking[1], walking[2])
    standing = [person_mesh(person(speed=0.0, phase=p))[0] for p in (0.0, 0.5)]
    assert np.array_equal(standing[0], standing[1])
    wheels = [person_mesh(person("wheelchair", speed=0.8, phase=p))[0] for p in (0.0, 0.1)]
    assert not np.allclose(wheels[0], wheels[1])
    a, b = (person_mesh(person(variant=v))[0] for v in (1, 2))
    assert not np.allclose(a, b)
    assert np.array_equal(person_mesh(person(variant=1))[0], a)  # deterministic


@pytest.mark.parametrize("cls", PERSON_CLASSES)
def test_mesh_sits_on_the_floor_centred_on_its_footprint(cls: str) -> None:
    v, t = person_mesh(person(cls, 2.0, -1.0, heading=0.3, height=1.6))
    assert v.dtype == np.float32 and t.dtype == np.uint32 and t.max() < len(v)
    assert v[:, 2].min() == pytest.approx(0.0, abs=0.01)
    top = v[:, 2].max()
    if cls in ("wheelchair",):
        assert 0.7 * 1.6 < top < 0.88 * 1.6
    else:
        assert top == pytest.approx(1.6, rel=0.05)
    c, s = math.cos(-0.3), math.sin(-0.3)
    local = (v[:, :2] - (2.0, -1.0)) @ np.array([[c, s], [-s, c]])
    centre = (local.min(axis=0) + local.max(axis=0)) / 2
    assert centre == pytest.approx((0.0, 0.0), abs=0.02)


def test_bench_render_runs() -> None:
    result = bench_render(n_frames=2)
    assert result["frames"] == 2 and result["mean_ms"] > 0 and result["rays"] == 480 * 270


def test_a_person_in_the_edge_band_is_not_visible_to_the_depth_camera() -> None:
    band = edge_band_px(960)
    hidden = render([person("pedestrian", 2.0, 1.7)], noise="kinect2").truth[0]
    assert hidden.visible_box is None and not hidden.in_fov
    ideal = render([person("pedestrian", 2.0, 1.7)], noise="none").truth[0]
    assert ideal.visible_box is not None and ideal.in_fov  # no bands without noise
    cut = render([person("pedestrian", 2.0, 1.45)], noise="kinect2").truth[0]
    assert cut.visible_box is not None and cut.visible_box[0] >= band
    # truncated by the band like by the image's edge, not occluded
    assert cut.visible_fraction > 0.95


def test_a_mount_with_roll_tilts_the_horizon_and_mirrors_with_its_sign() -> None:
    """``DepthRenderer(mount=...)`` (the training scenes' roll, which a scenario cannot
    give): the floor's far edge is tilted by the roll, and -roll mirrors the image."""
    from robotapp.common.types import CameraMount

    sensor = SensorSpec(noise="none", max_range_m=20.0)

    def floor_rows(roll_deg: float) -> np.ndarray:
        mount = CameraMount(z=1.0, roll=math.radians(roll_deg))
        depth = DepthRenderer(sensor, mount=mount).render(Pose2D(), [], 0).depth_m
        return (depth > 0).sum(axis=0)  # floor pixels per column

    level, right, left = floor_rows(0.0), floor_rows(3.0), floor_rows(-3.0)
    assert level.max() - level.min() <= 1
    # the horizon drops by fx tan(3 deg) = 28 px per 540 px across the image
    tilt = (right[900] - right[60]) / 840
    assert abs(tilt) == pytest.approx(math.tan(math.radians(3.0)), rel=0.1)
    assert np.abs(right - left[::-1]).max() <= 2
