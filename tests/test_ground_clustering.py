"""Geometry, ground removal and clustering of the region proposals (paper III-A, steps 1-3),
checked on frames rendered by the simulator (robotapp.world.render) with ground truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robotapp.common.geometry import (
    backproject,
    base_from_optical,
    floor_plane_from_mount,
    height_above_plane,
    project,
    transform,
    world_from_base,
    world_from_optical,
)
from robotapp.common.types import CameraMount, Intrinsics, Pose2D
from robotapp.perception.detection.clustering import ClusterConfig, cluster
from robotapp.perception.detection.ground import GroundConfig, plane_angle_deg, remove_ground
from robotapp.world.render import DepthRenderer, RenderResult
from robotapp.world.spec import PersonState, SensorSpec, WallSpec
from tests.helpers import REALDATA

ORIGIN = Pose2D()
CORRIDOR = (WallSpec((0.0, 2.6), (9.0, 2.6)), WallSpec((0.0, -2.6), (9.0, -2.6)))


def render(
    people: list[PersonState] = (),  # type: ignore[assignment]
    walls: tuple[WallSpec, ...] = (),
    robot: Pose2D = ORIGIN,
    ray_step: int = 2,
    **sensor: object,
) -> tuple[RenderResult, SensorSpec]:
    spec = SensorSpec(**{"noise": "kinect2", **sensor})  # type: ignore[arg-type]
    renderer = DepthRenderer(spec, walls, (), seed=1, ray_step=ray_step)
    return renderer.render(robot, list(people), 0), spec


def five_people() -> list[PersonState]:
    """Five separated people, one per class, 2.5-5.5 m in front of the robot."""
    return [
        PersonState(1, "pedestrian", 2.5, 0.0, math.pi, 0.0, 0.0, 1.75, 1),
        PersonState(2, "wheelchair", 3.0, 1.3, math.pi, 0.0, 0.0, 1.75, 2),
        PersonState(3, "push_wheelchair", 5.5, -0.9, math.pi / 2, 0.0, 0.0, 1.75, 3),
        PersonState(4, "crutches", 3.5, -1.3, math.pi, 0.0, 0.0, 1.75, 4),
        PersonState(5, "walker", 5.5, 1.1, math.pi, 0.0, 0.0, 1.75, 5),
    ]


def segments_of(result: RenderResult, spec: SensorSpec, method: str, step: int = 2):
    pts, pix = backproject(result.depth_m, spec.intrinsics(), step)
    ground = remove_ground(pts, spec.mount())
    keep = ground.keep_mask
    return cluster(pts[keep], pix[keep], spec.mount(), ClusterConfig(method=method)), ground


# -- geometry ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "mount",
    [
        CameraMount(z=1.0),
        CameraMount(z=1.1, pitch=math.radians(10.0)),
        CameraMount(x=0.2, y=-0.05, z=0.9, roll=0.02, pitch=math.radians(4.0), yaw=0.1),
    ],
)
def test_transforms_agree_with_the_simulator(mount: CameraMount) -> None:
    rot, t = base_from_optical(mount)
    sim_rot, sim_c = world_from_optical(ORIGIN, mount)
    np.testing.assert_allclose(rot, sim_rot, atol=1e-12)
    np.testing.assert_allclose(t, sim_c, atol=1e-12)
    odom = Pose2D(1.5, -2.0, 0.7)
    rw, tw = world_from_base(odom)
    sim_rot, sim_c = world_from_optical(odom, mount)
    np.testing.assert_allclose(rw @ rot, sim_rot, atol=1e-12)
    np.testing.assert_allclose(rw @ t + tw, sim_c, atol=1e-12)
    n, d = floor_plane_from_mount(mount)
    assert n @ rot.T @ np.array([0.0, 0.0, 1.0]) == pytest.approx(1.0)  # points up
    assert d == pytest.approx(mount.z)


@pytest.mark.parametrize(("pitch", "x"), [(0.0, 0.0), (10.0, 0.0), (10.0, 0.3)])
def test_rendered_floor_lands_on_z0(pitch: float, x: float) -> None:
    odom = Pose2D(2.0, 1.0, 0.5)
    result, spec = render(
        noise="none", mount_pitch_deg=pitch, mount_x_m=x, robot=odom, ray_step=1
    )  # one ray per pixel: each pixel shows its own ray
    mount, intr = spec.mount(), spec.intrinsics()
    pts, pix = backproject(result.depth_m, intr, step=3)
    assert len(pts) > 1000 and (pix % 3 == 0).all()
    base = transform(pts, *base_from_optical(mount))
    assert np.abs(base[:, 2]).max() < 2e-3
    assert np.abs(height_above_plane(pts, floor_plane_from_mount(mount))).max() < 2e-3
    world = transform(base, *world_from_base(odom))
    rot, c = result.camera_rotation, result.camera_position
    np.testing.assert_allclose(world, pts.astype(np.float64) @ rot.T + c, atol=1e-3)
    u, v = project(pts, intr)
    np.testing.assert_allclose(np.stack([u, v], 1), pix, atol=1e-3)


def test_backproject_skips_invalid_pixels() -> None:
    intr = Intrinsics(4, 3, 2.0, 2.0, 1.5, 1.0)
    depth = np.array([[0, 1, np.nan, 2], [np.inf, -1, 3, 0], [1, 1, 1, 1]], np.float32)
    pts, pix = backproject(depth, intr)
    assert pts.dtype == np.float32 and pix.dtype == np.int32
    assert len(pts) == 7 and np.isfinite(pts).all()
    np.testing.assert_allclose(pts[0], [(1 - 1.5) / 2.0, (0 - 1.0) / 2.0, 1.0])
    assert len(backproject(np.zeros((0, 0)), intr)[0]) == 0


# -- ground -----------------------------------------------------------------------------


def test_ground_found_in_a_corridor_with_an_inexact_mount() -> None:
    result, spec = render(five_people(), CORRIDOR, mount_pitch_deg=5.0)
    truth_n, truth_d = floor_plane_from_mount(spec.mount())
    pts, _ = backproject(result.depth_m, spec.intrinsics(), 2)
    guess = CameraMount(z=1.08, pitch=math.radians(8.0))  # 8 cm and 3 deg off
    g = remove_ground(pts, guess)
    assert g.accepted, g.reason
    n, d = g.plane
    assert plane_angle_deg(n, truth_n) < 2.0
    assert abs(d - truth_d) < 0.02
    h = height_above_plane(pts, (truth_n, truth_d))
    assert not g.keep_mask[h < 0.02].any()  # the floor is gone
    assert g.keep_mask[(h > 0.3) & (h < 2.0)].mean() > 0.99  # people and walls stay


@pytest.mark.parametrize("pitch", [0.0, 25.0])
def test_wall_at_one_metre_is_never_the_floor(pitch: float) -> None:
    wall = (WallSpec((1.0, -4.0), (1.0, 4.0)),)
    result, spec = render([], wall, mount_pitch_deg=pitch)
    mount = spec.mount()
    pts, _ = backproject(result.depth_m, spec.intrinsics(), 2)
    g = remove_ground(pts, mount)
    n_c, _ = floor_plane_from_mount(mount)
    assert plane_angle_deg(g.plane[0], n_c) < 5.0
    if not g.accepted:
        assert "calibrated" in g.reason
    base = transform(pts, *base_from_optical(mount))
    on_wall = (base[:, 0] > 0.9) & (base[:, 2] > 0.15) & (base[:, 2] < 2.0)
    assert on_wall.sum() > 1000
    assert g.keep_mask[on_wall].all()
    if pitch == 0.0:  # the floor is out of view at 0 deg: fallback
        assert not g.accepted and "no floor" in g.reason


def test_ground_config_and_empty_input() -> None:
    g = remove_ground(np.zeros((0, 3), np.float32), CameraMount())
    assert not g.accepted and g.keep_mask.shape == (0,) and "no points" in g.reason
    with pytest.raises(ValueError):
        GroundConfig(downsample="octree")
    result, spec = render(five_people(), CORRIDOR)
    pts, _ = backproject(result.depth_m, spec.intrinsics(), 2)
    assert remove_ground(pts, spec.mount(), GroundConfig(downsample="voxel")).accepted


# -- clustering -------------------------------------------------------------------------


@pytest.mark.parametrize("method", ["grid", "dbscan"])
def test_five_people_five_segments(method: str) -> None:
    people = five_people()
    result, spec = render(people)
    segments, ground = segments_of(result, spec, method)
    assert ground.accepted, ground.reason
    assert len(segments) == 5, [s.footprint_base for s in segments]
    assert [s.index for s in segments] == list(range(5))
    found = set()
    for truth in result.truth:
        dist = [math.dist(s.footprint_base, truth.world) for s in segments]
        k = int(np.argmin(dist))
        assert dist[k] < 0.3, (truth.cls, truth.world, segments[k].footprint_base)
        found.add(k)
        s = segments[k]
        assert 1.0 < s.height_m < 2.0
        x1, y1, x2, y2 = s.pixel_box
        assert x2 > x1 and y2 > y1
        vb = truth.visible_box
        assert abs(x1 - vb[0]) < 30 and abs(x2 - vb[2]) < 30
        np.testing.assert_allclose(
            s.centroid_base,
            transform(np.array([s.centroid_optical]), *base_from_optical(spec.mount()))[0],
            atol=1e-6,
        )
    assert len(found) == 5


@pytest.mark.parametrize("method", ["grid", "dbscan"])
def test_corridor_walls_are_not_segments(method: str) -> None:
    # pitch 5 deg: at 0 deg the grazing floor far away is noisier than the ground band
    # and its remnants can join people standing 1.2 m apart (a known weakness)
    result, spec = render(five_people(), CORRIDOR, mount_pitch_deg=5.0)
    segments, _ = segments_of(result, spec, method)
    people = [t.world for t in result.truth]
    real = [s for s in segments if min(math.dist(s.footprint_base, p) for p in people) < 0.3]
    assert len(real) == 5
    # what is left are small wall fragments, never a long wall
    assert all(s.n_points < 200 for s in segments if s not in real)


# -- bad input --------------------------------------------------------------------------


@pytest.mark.parametrize("method", ["grid", "dbscan"])
def test_bad_frames_give_sensible_results(method: str) -> None:
    intr, mount = Intrinsics.kinect2_qhd(), CameraMount()
    cfg = ClusterConfig(method=method)
    zeros = np.zeros((intr.height, intr.width), np.float32)
    pts, pix = backproject(zeros, intr)
    assert len(pts) == 0
    assert not remove_ground(pts, mount).accepted
    assert cluster(pts, pix, mount, cfg) == []

    result, spec = render([PersonState(1, "pedestrian", 3.0, 0.0, math.pi, 0, 0, 1.75, 1)])
    depth = result.depth_m.copy()
    depth[::7, ::5] = np.nan
    pts, pix = backproject(depth, spec.intrinsics(), 2)
    assert np.isfinite(pts).all()
    g = remove_ground(pts, spec.mount())
    segs = cluster(pts[g.keep_mask], pix[g.keep_mask], spec.mount(), cfg)
    assert g.accepted and len(segs) == 1
    # NaN points handed in directly are dropped, not propagated
    bad = np.vstack([pts, [[np.nan, 0.0, 1.0]]]).astype(np.float32)
    g = remove_ground(bad, spec.mount())
    assert not g.keep_mask[-1]

    # pitched up: only a wall, no floor in view
    result, spec = render([], (WallSpec((3.0, -5.0), (3.0, 5.0)),), mount_pitch_deg=-30.0)
    pts, pix = backproject(result.depth_m, spec.intrinsics(), 2)
    g = remove_ground(pts, spec.mount())
    assert not g.accepted and len(pts) > 1000
    segs = cluster(pts[g.keep_mask], pix[g.keep_mask], spec.mount(), cfg)
    assert all(s.n_points < 200 for s in segs)  # no wall-sized segment


@pytest.mark.parametrize("method", ["grid", "dbscan"])
def test_kinect2_native_resolution(method: str) -> None:
    sensor = {"width": 512, "height": 424, "fx": 365.0, "fy": 365.0, "cx": 256.0, "cy": 212.0}
    person = PersonState(1, "walker", 3.5, 0.4, math.pi, 0, 0, 1.75, 3)
    result, spec = render([person], **sensor)
    assert result.depth_m.shape == (424, 512)
    segs, g = segments_of(result, spec, method, step=1)
    assert g.accepted
    assert len(segs) == 1
    assert math.dist(segs[0].footprint_base, (3.5, 0.4)) < 0.3
    assert segs[0].pixel_box[2] <= 512


def test_cluster_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError):
        ClusterConfig(method="kmeans")
    with pytest.raises(ValueError):
        cluster(np.zeros((3, 3)), np.zeros((2, 2)), CameraMount())


# -- real data (optional) ---------------------------------------------------------------


def test_real_five_people_floor() -> None:
    path = REALDATA / "five_people" / "depth_mm.png"
    if not path.exists():
        pytest.skip(f"{path} absent: real-data check needs ../shared/realdata")
    import open3d as o3d

    depth = np.asarray(o3d.io.read_image(str(path))).astype(np.float32) / 1000.0
    intr = Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)
    pts, _ = backproject(depth, intr, 2)
    g = remove_ground(pts, CameraMount(z=1.27, pitch=math.radians(4.4)))
    assert g.accepted, g.reason
    # README: a x + b y + c z + d = 0 with the normal pointing down (y down); ours points up
    truth_n = -np.array([-0.0103586, 0.997011, 0.0765573])
    truth_d = 1.26614
    assert plane_angle_deg(g.plane[0], truth_n) < 2.0
    assert abs(g.plane[1] - truth_d) < 0.05


@pytest.mark.parametrize("gap", [0.2, 0.3])
def test_a_person_by_a_wall_is_a_segment_of_their_own(gap: float) -> None:
    people = [PersonState(1, "pedestrian", 5.0, 2.6 - gap, math.pi, 0.0, 0.0, 1.75, 1)]
    result, spec = render(people, CORRIDOR)
    pts, pix = backproject(result.depth_m, spec.intrinsics(), 2)
    keep = remove_ground(pts, spec.mount()).keep_mask
    found = cluster(pts[keep], pix[keep], spec.mount(), ClusterConfig())
    near = [s for s in found if math.dist(s.footprint_base, (people[0].x, people[0].y)) < 0.3]
    assert len(near) == 1, [s.footprint_base for s in found]
    assert 1.5 < near[0].height_m < 1.9
    # without the wall rules the person is part of the over-long wall segment (dropped)
    bare = ClusterConfig(wall_min_length_m=0, tall_m=0)
    merged = cluster(pts[keep], pix[keep], spec.mount(), bare)
    assert not [s for s in merged if math.dist(s.footprint_base, (people[0].x, people[0].y)) < 0.3]


def test_far_people_need_fewer_points() -> None:
    from robotapp.perception.detection.clustering import min_points

    cfg = ClusterConfig()
    assert min_points(cfg, np.array([2.0, 6.0]))[0] == cfg.min_points
    assert min_points(cfg, np.array([8.0]))[0] == pytest.approx(cfg.min_points * (6 / 8) ** 2)
