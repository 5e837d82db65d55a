"""The sensor models (robotapp/world/sensor_tof.py, sensor_structured_light.py, the cameras
of sensor_models.py) and the training scenes' randomisation (random_scenes.py)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from robotapp.common.types import Pose2D
from robotapp.tools.datasets.random_scenes import (
    CAMERA_WEIGHTS,
    MOUNT_HEIGHT_M,
    MOUNT_PITCH_DEG,
    MOUNT_ROLL_DEG,
    random_scene,
)
from robotapp.world.render import DepthRenderer, person_albedo
from robotapp.world.sensor_geometry import SampleGeometry
from robotapp.world.sensor_models import CAMERAS, camera
from robotapp.world.sensor_structured_light import (
    StructuredLightNoise,
    apply_structured_light,
    shadow_mask,
)
from robotapp.world.sensor_tof import KINECT2_FITTED, ToFNoise, apply_tof
from robotapp.world.spec import BoxSpec

QUIET_TOF = ToFNoise(dropout=0.0, flying=0.0, holes=0.0, multipath_m=0.0, materials=True)
VGA = CAMERAS["kinect1_vga"].sensor(1.0, 0.0)


def flat(z: float, shape: tuple[int, int] = (200, 200)) -> tuple[np.ndarray, SampleGeometry]:
    return np.full(shape, z, np.float32), SampleGeometry(np.ones(shape, np.float32))


@pytest.mark.parametrize("z", [1.0, 2.0, 4.0])
def test_tof_noise_std_grows_with_z_squared(z: float) -> None:
    depth, geo = flat(z)
    out = apply_tof(depth, geo, np.random.default_rng(1), QUIET_TOF)
    assert out.std() == pytest.approx(QUIET_TOF.sigma_1m * z * z, rel=0.05)
    assert float(out.mean()) == pytest.approx(z, abs=4 * float(out.std()) / 200)


@pytest.mark.parametrize("z", [1.5, 3.0, 6.0])
def test_structured_light_steps_grow_with_z_squared(z: float) -> None:
    params = StructuredLightNoise(dropout=0.0, flying=0.0, holes=0.0)
    depth, geo = flat(z)
    out = apply_structured_light(depth, geo, np.random.default_rng(2), params)
    levels = np.unique(out)
    assert len(levels) >= 3  # the noise spreads the readings over several disparity steps
    step = np.median(np.diff(levels))
    assert step == pytest.approx(params.step_inv * z * z, rel=0.03)
    assert out.std() == pytest.approx(
        math.hypot(params.noise_inv, params.step_inv / 12**0.5) * z * z, rel=0.15
    )


def box_in_front_of_wall(
    noise: StructuredLightNoise | ToFNoise | None, seed: int = 0
) -> np.ndarray:
    """A 0.6 m wide box 2 m away in front of a wall 4 m away, seen level by VGA."""
    sensor = VGA if noise is not None else replace(VGA, noise="none")
    boxes = (BoxSpec((2.1, 0.0), (0.2, 0.6, 3.0)), BoxSpec((4.05, 0.0), (0.1, 40.0, 6.0)))
    renderer = DepthRenderer(sensor, (), boxes, seed, noise=noise, ray_step=1)
    return renderer.render(Pose2D(), [], 0).depth_m


@pytest.mark.parametrize("baseline", [0.075, -0.075])
def test_shadow_holes_lie_on_the_side_away_from_the_projector(baseline: float) -> None:
    params = StructuredLightNoise(projector_x_m=baseline, dropout=0.0, flying=0.0, holes=0.0)
    row = box_in_front_of_wall(params)[150]  # above the floor, through box and wall
    box = np.flatnonzero((row > 1.5) & (row < 2.5))
    left, right = row[box[0] - 12 : box[0]], row[box[-1] + 1 : box[-1] + 13]
    expected = 525.0 * abs(baseline) * (1 / 2.0 - 1 / 4.0)  # 9.8 px
    shadowed, lit = (left, right) if baseline > 0 else (right[::-1], left[::-1])
    assert (shadowed == 0).sum() == pytest.approx(expected, abs=1.5)
    assert (shadowed[-int(expected) + 1 :] == 0).all()  # the hole touches the box
    assert (lit > 3.5).all()


def test_shadow_mask_is_empty_without_a_baseline_or_a_step() -> None:
    z = np.full((4, 50), 3.0, np.float32)
    u = np.arange(50, dtype=np.float64)
    assert not shadow_mask(z, u, 525.0, 0.075).any()
    z[:, 20:30] = 1.5
    assert shadow_mask(z, u, 525.0, 0.075)[:, 10:20].any()
    assert not shadow_mask(z, u, 525.0, 0.0).any()


def between(depth: np.ndarray) -> int:
    rows = depth[:200]  # above the horizon: box and wall only
    return int(((rows > 2.3) & (rows < 3.7)).sum())


def test_flying_pixels_at_edges_for_time_of_flight_not_for_an_ideal_sensor() -> None:
    assert between(box_in_front_of_wall(None)) == 0
    assert between(box_in_front_of_wall(replace(QUIET_TOF, band_fraction=0.0, flying=0.3))) > 20
    assert between(box_in_front_of_wall(replace(ToFNoise(), band_fraction=0.0))) > 20
    assert between(box_in_front_of_wall(replace(KINECT2_FITTED, band_fraction=0.0))) > 0


def test_multipath_lengthens_depth_near_the_floor_wall_corner() -> None:
    sensor = replace(VGA, noise="none")
    wall = (BoxSpec((3.05, 0.0), (0.1, 40.0, 6.0)),)
    exact = DepthRenderer(sensor, (), wall, 0, ray_step=1).render(Pose2D(), [], 0).depth_m
    only_mp = replace(QUIET_TOF, sigma_1m=0.0, band_fraction=0.0, multipath_m=0.02)
    depth = DepthRenderer(VGA, (), wall, 0, noise=only_mp, ray_step=1).render(Pose2D(), [], 0)
    bias = np.where(exact > 0, depth.depth_m - exact, 0.0)
    wall_rows = np.flatnonzero(np.abs(exact[:, 320] - 3.0) < 1e-4)
    lowest = wall_rows.max()  # the wall meets the floor below this row (v = 414.5)
    assert lowest == pytest.approx(239.5 + 525.0 / 3.0, abs=1.5)
    assert bias[lowest - 2, 300:340].mean() > 0.8 * only_mp.multipath_m  # 1 cm from the corner
    assert bias[lowest + 3, 300:340].mean() > 0.5 * only_mp.multipath_m  # the floor beside it
    assert np.abs(bias[: lowest - 100]).max() < 1e-5  # > 3 decay lengths away: none
    assert (bias >= -1e-5).all()


def test_the_default_model_is_the_one_the_shipped_detector_was_trained_on() -> None:
    """ToFNoise() renders the bytes of before the fitted models (no materials, no
    multipath): dark clothing changes nothing with it, and it differs from the fitted one."""
    depth, _ = flat(2.0)
    cos = np.full(depth.shape, 0.7, np.float32)
    dark = SampleGeometry(cos, albedo=np.full(depth.shape, 0.2, np.float32))
    plain = apply_tof(depth, SampleGeometry(cos), np.random.default_rng(5), ToFNoise())
    assert apply_tof(depth, dark, np.random.default_rng(5), ToFNoise()).tobytes() == plain.tobytes()
    assert (ToFNoise().multipath_m, ToFNoise().flying) == (0.0, 0.35)
    assert KINECT2_FITTED.materials and KINECT2_FITTED.multipath_m > 0
    assert CAMERAS["kinect2_qhd"].noise is KINECT2_FITTED


def test_dark_materials_lose_readings() -> None:
    depth, _ = flat(2.0)
    cos = np.full(depth.shape, 0.7, np.float32)  # 45 degrees
    bright = apply_tof(depth, SampleGeometry(cos), np.random.default_rng(3), QUIET_TOF)
    dark_geo = SampleGeometry(cos, albedo=np.full(depth.shape, 0.2, np.float32))
    dark = apply_tof(depth, dark_geo, np.random.default_rng(3), QUIET_TOF)
    assert (bright == 0).mean() == 0.0
    assert (dark == 0).mean() > 0.5
    assert person_albedo(1, 7) == person_albedo(1, 7)
    albedos = [person_albedo(1, i) for i in range(300)]
    assert 0.1 < np.mean(np.array(albedos) < 0.4) < 0.3  # about DARK_CLOTHING are dark


@pytest.mark.parametrize("name", sorted(CAMERAS))
def test_every_camera_renders_deterministically_with_a_seed(name: str) -> None:
    cam = camera(name)
    sensor = cam.sensor(1.2, 5.0)
    boxes = (BoxSpec((2.1, 0.3), (0.2, 0.6, 2.0)), BoxSpec((3.55, 0.0), (0.1, 40.0, 6.0)))

    def depth(seed: int) -> np.ndarray:
        r = DepthRenderer(sensor, (), boxes, seed, noise=cam.noise, ray_step=cam.ray_step)
        return r.render(Pose2D(), [], 4).depth_m

    a, b, c = depth(1), depth(1), depth(2)
    assert a.shape == (cam.height, cam.width)
    assert a.tobytes() == b.tobytes() and a.tobytes() != c.tobytes()
    assert 0.3 < (a > 0).mean() < 1.0


def test_an_unknown_camera_is_named() -> None:
    with pytest.raises(ValueError, match=r"'kinect3'.*kinect2_qhd"):
        camera("kinect3")


# -- the training scenes -------------------------------------------------------------------


def test_randomisation_ranges() -> None:
    scenes = [random_scene(4, i, 10) for i in range(300)]
    heights = np.array([s.scenario.sensor.mount_height_m for s in scenes])
    pitches = np.array([s.scenario.sensor.mount_pitch_deg for s in scenes])
    rolls = np.array([s.roll_deg for s in scenes])
    for values, (lo, hi) in (
        (heights, MOUNT_HEIGHT_M),
        (pitches, MOUNT_PITCH_DEG),
        (rolls, MOUNT_ROLL_DEG),
    ):
        assert values.min() >= lo and values.max() <= hi
        assert values.min() < lo + 0.05 * (hi - lo) and values.max() > hi - 0.05 * (hi - lo)
    assert {s.camera for s in scenes} == set(CAMERA_WEIGHTS)
    for s in scenes[:20]:
        cam = CAMERAS[s.camera]
        assert (s.scenario.sensor.width, s.scenario.sensor.fx) == (cam.width, cam.fx)
        assert s.mount().roll == pytest.approx(math.radians(s.roll_deg))
        assert s.renderer_options()["noise"] is cam.noise
    assert random_scene(4, 17, 10) == scenes[17]  # any scene regenerates alone
    only = {random_scene(4, i, 10, cameras=("kinect1_vga",)).camera for i in range(20)}
    assert only == {"kinect1_vga"}


def test_scenes_have_doorways_people_near_walls_and_close_together() -> None:
    scenes = [random_scene(5, i, 10).scenario for i in range(300)]
    doorways = near_wall = pairs = 0
    for sc in scenes:
        side_y = {w.start[1] for w in sc.walls if w.start[1] == w.end[1]}
        half = min(abs(y) for y in side_y)
        doorways += sum(1 for w in sc.walls if w.start[1] == w.end[1] and w.start[0] > -2.0) > 0
        starts = [p.path[0] for p in sc.people]
        near_wall += any(half - abs(y) < 0.55 for _, y in starts)
        pairs += any(math.dist(a, b) < 0.85 for i, a in enumerate(starts) for b in starts[i + 1 :])
        for _, y in starts:
            assert abs(y) < half + 0.5  # never behind a wall (at most in the doorway)
    assert 60 < doorways < 140  # about a third
    assert near_wall > 30 and pairs > 40


def test_rendering_a_random_scene_with_its_camera_roll_and_model() -> None:
    drawn = random_scene(2, 3, 1, cameras=("kinect1_vga",))
    sc = drawn.scenario
    options = drawn.renderer_options()
    renderer = DepthRenderer(sc.sensor, sc.walls, sc.boxes, sc.seed, **options)  # type: ignore[arg-type]
    assert renderer.mount.roll == pytest.approx(math.radians(drawn.roll_deg))
    depth = renderer.render(Pose2D(), [], 0).depth_m
    assert depth.shape == (480, 640)
    levels = np.unique(depth[(depth > 2.9) & (depth < 3.1)])
    assert np.median(np.diff(levels)) > 0.02  # disparity steps, not ToF's continuous depth
