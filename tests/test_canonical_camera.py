"""One canonical camera: every frame re-projected into the camera the detector was trained
with (robotapp/perception/detection/canonical.py), and the Kinect v2 constants that now
follow from the camera (the tracker's edge bands, the clustering's point counts)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from robotapp.common.classes import CLASSES
from robotapp.common.types import CameraMount, DepthFrame, Intrinsics, Pose2D
from robotapp.perception.detection.canonical import CanonicalMap
from robotapp.perception.detection.clustering import ClusterConfig, for_camera
from robotapp.perception.detection.model_meta import (
    DEFAULT_CAMERA,
    ModelError,
    ModelMeta,
    read_model_meta,
)
from robotapp.perception.detection.types import RoiSet
from robotapp.perception.pipeline import ProposalPipeline, ProposalPipelineConfig
from robotapp.perception.tracking.field_of_view import FieldOfView, empty_side_columns
from robotapp.resources import SCENARIO_DIR, SHIPPED_MODEL
from robotapp.world.motion import PeopleMotion, robot_pose_open_loop
from robotapp.world.noise import Kinect2Noise, edge_band_px
from robotapp.world.render import DepthRenderer
from robotapp.world.scenario import load_scenario
from robotapp.world.spec import SensorSpec

QHD = Intrinsics.kinect2_qhd()
VGA = Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)  # Kinect v1 registered (kinect1)
SD = Intrinsics(512, 424, 365.456, 365.456, 254.878, 205.395)  # Kinect v2 depth camera

needs_model = pytest.mark.skipif(not SHIPPED_MODEL.is_file(), reason="no models/detector.onnx")


# -- the resampling ------------------------------------------------------------------
def test_the_same_camera_is_the_identity_and_costs_nothing() -> None:
    mapping = CanonicalMap(QHD, QHD)
    depth = np.random.default_rng(0).uniform(0.5, 8.0, (540, 960)).astype(np.float32)
    assert mapping.identity
    assert mapping.resample(depth) is depth  # not even a copy


@pytest.mark.parametrize("source", [VGA, SD, dataclasses.replace(QHD, fx=1081.0, fy=1081.0)])
def test_each_canonical_pixel_takes_the_nearest_source_pixel_on_its_ray(
    source: Intrinsics,
) -> None:
    """Depth = a code of the source pixel, so each canonical pixel says where it came from:
    u = cx + fx (u' - cx') / fx' rounded (likewise v), or 0 outside the source."""
    rows, cols = np.mgrid[0 : source.height, 0 : source.width]
    code = (1.0 + cols + 10_000.0 * rows).astype(np.float64)
    out = CanonicalMap(source, QHD).resample(code)
    assert out.shape == (QHD.height, QHD.width)
    j = np.arange(QHD.width)
    i = np.arange(QHD.height)
    u = np.floor(source.cx + source.fx * (j - QHD.cx) / QHD.fx + 0.5).astype(int)
    v = np.floor(source.cy + source.fy * (i - QHD.cy) / QHD.fy + 0.5).astype(int)
    in_u = (u >= 0) & (u < source.width)
    in_v = (v >= 0) & (v < source.height)
    expected = np.where(
        in_v[:, None] & in_u[None, :],
        1.0 + np.clip(u, 0, None)[None, :] + 10_000.0 * np.clip(v, 0, None)[:, None],
        0.0,
    )
    np.testing.assert_array_equal(out, expected)
    # outside the source's field of view: no reading, and only there
    assert (out == 0).sum() == (~(in_v[:, None] & in_u[None, :])).sum()


def test_the_kinect_v1_frame_lies_inside_the_canonical_image_with_no_reading_around() -> None:
    depth = np.full((480, 640), 3.0, np.float32)
    out = CanonicalMap(VGA, QHD).resample(depth)
    # its 62.7 x 49.1 deg view inside the qHD's 83.2 x 53.0 deg: u' in cx' +- fx' 320/525
    half_w = QHD.fx * 320.0 / 525.0
    cols = np.flatnonzero(out.any(axis=0))
    assert abs(cols[0] - (QHD.cx - half_w)) <= 1 and abs(cols[-1] - (QHD.cx + half_w)) <= 1
    assert set(np.unique(out)) == {0.0, 3.0}


@pytest.mark.parametrize("source", [VGA, SD, dataclasses.replace(QHD, fx=1081.0, fy=1081.0)])
def test_depth_is_never_averaged_across_an_edge(source: Intrinsics) -> None:
    """A person (2 m) in front of a wall (5 m): every canonical pixel is 2, 5 or 0."""
    depth = np.full((source.height, source.width), 5.0, np.float32)
    depth[:, source.width // 3 : source.width // 2] = 2.0
    depth[::7, ::5] = 0.0  # holes
    out = CanonicalMap(source, QHD).resample(depth)
    assert set(np.unique(out)) <= {0.0, 2.0, 5.0}
    assert (out == 2.0).any() and (out == 5.0).any()


def test_a_hole_in_a_finer_source_takes_a_valid_neighbour_not_a_mean() -> None:
    fine = dataclasses.replace(QHD, width=1920, height=1080, fx=1081.372, fy=1081.372)
    fine = dataclasses.replace(fine, cx=959.5, cy=539.5)
    depth = np.full((1080, 1920), 4.0, np.float32)
    depth[:, 1000:] = 2.0
    depth[::2, ::2] = 0.0  # every nearest sample of a 2:1 downsampling is a hole
    out = CanonicalMap(fine, QHD).resample(depth)
    assert (out > 0).mean() > 0.99
    assert set(np.unique(out)) <= {0.0, 2.0, 4.0}
    # a coarser source has no fill: its holes stay holes
    coarse = np.ones((480, 640), np.float32)
    coarse[240, 320] = 0.0
    assert (
        CanonicalMap(VGA, QHD).resample(coarse)[QHD.height // 2 - 1 : QHD.height // 2 + 2] == 0
    ).any()


def test_boxes_round_trip_and_follow_the_rays() -> None:
    mapping = CanonicalMap(VGA, QHD)
    rng = np.random.default_rng(1)
    boxes = np.sort(rng.uniform(0, 640, (20, 4)), axis=1)
    np.testing.assert_allclose(mapping.to_source(mapping.to_canonical(boxes)), boxes, atol=1e-9)
    # a 3D point's pixel in the source maps to its pixel in the canonical camera
    points = rng.uniform([-1.5, -1.0, 1.0], [1.5, 1.0, 8.0], (50, 3))
    u = VGA.fx * points[:, 0] / points[:, 2] + VGA.cx
    v = VGA.fy * points[:, 1] / points[:, 2] + VGA.cy
    uc = QHD.fx * points[:, 0] / points[:, 2] + QHD.cx
    vc = QHD.fy * points[:, 1] / points[:, 2] + QHD.cy
    mapped = mapping.to_canonical(np.stack([u, v, u, v], axis=1))
    np.testing.assert_allclose(mapped, np.stack([uc, vc, uc, vc], axis=1), atol=1e-9)


def test_a_depth_image_of_another_size_than_its_camera_is_refused() -> None:
    with pytest.raises(ValueError, match="source camera 640x480"):
        CanonicalMap(VGA, QHD).resample(np.ones((540, 960), np.float32))
    with pytest.raises(ValueError, match="fx"):
        CanonicalMap(dataclasses.replace(VGA, fx=0.0), QHD)


# -- the model's canonical camera ------------------------------------------------------
@needs_model
def test_the_shipped_model_sees_through_the_training_worlds_sensor() -> None:
    meta = read_model_meta(SHIPPED_MODEL)
    # the exporter writes the key since stage 3 (the same camera); earlier models had none
    assert meta.camera in (None, DEFAULT_CAMERA)
    assert meta.canonical_camera == DEFAULT_CAMERA == SensorSpec().intrinsics()
    # its 270 x 480 input is the training renders' 540 x 960 halved
    assert (meta.input_height * 2, meta.input_width * 2) == (QHD.height, QHD.width)


@needs_model
def test_the_camera_key_round_trips_and_a_bad_one_is_refused() -> None:
    meta = dataclasses.replace(read_model_meta(SHIPPED_MODEL), camera=VGA)
    props = meta.to_props()
    assert json.loads(props["camera"])["fx"] == 525.0
    assert ModelMeta.from_props(props).canonical_camera == VGA
    for bad, match in [
        ('{"width": 640}', "exactly"),
        ('{"width": 640, "height": 0, "fx": 1, "fy": 1, "cx": 0, "cy": 0}', "positive"),
        ('{"width": 640, "height": 480, "fx": -1, "fy": 1, "cx": 0, "cy": 0}', "fx and fy"),
        ("not json", "not valid JSON"),
    ]:
        with pytest.raises(ModelError, match=match):
            ModelMeta.from_props({**props, "camera": bad})


@pytest.fixture(scope="module")
def pipeline() -> ProposalPipeline:
    if not SHIPPED_MODEL.is_file():
        pytest.skip("no models/detector.onnx")
    return ProposalPipeline(ProposalPipelineConfig(model=str(SHIPPED_MODEL), threads=2))


@needs_model
def test_scoring_a_frame_is_scoring_its_canonical_image(pipeline: ProposalPipeline) -> None:
    """The detector on a 640x480 frame = the detector on that frame re-projected into the
    canonical camera, with the ROIs mapped there and the boxes mapped back."""
    rng = np.random.default_rng(2)
    depth = rng.uniform(1.0, 7.0, (480, 640)).astype(np.float32)
    depth[100:400, 250:330] = 2.5
    boxes = np.array([[240, 90, 340, 410], [10, 10, 200, 300], [500, 50, 639, 479]], np.float32)
    rois = RoiSet(boxes, np.zeros(3, np.int32), np.ones(3, np.int8))
    detector = pipeline.detector
    s_src, b_src = detector.score_depth(depth, VGA, rois)
    mapping = CanonicalMap(VGA, QHD)
    canon = mapping.resample(depth)
    canon_rois = RoiSet(mapping.to_canonical(boxes).astype(np.float32), rois.segment, rois.template)
    s_can, b_can = detector.score_depth(canon, QHD, canon_rois)
    np.testing.assert_allclose(s_src, s_can, atol=1e-4)
    back = mapping.to_source(b_can.reshape(-1, 4)).reshape(b_can.shape)
    back[..., 0::2] = np.clip(back[..., 0::2], 0, 640)
    back[..., 1::2] = np.clip(back[..., 1::2], 0, 480)
    np.testing.assert_allclose(b_src, back, atol=0.05)


# -- one scene through two cameras -----------------------------------------------------
def _render(sensor, noise: Kinect2Noise | None, k: int) -> DepthFrame:
    scenario = load_scenario(SCENARIO_DIR / "five_people.toml")
    t = k / scenario.fps
    pose = robot_pose_open_loop(scenario.robot, t)
    people = PeopleMotion(scenario, open_loop=True).step(t, pose)
    renderer = DepthRenderer(sensor, scenario.walls, scenario.boxes, scenario.seed, noise=noise)
    result = renderer.render(pose, people, k)
    return DepthFrame(k, t, result.depth_m, sensor.intrinsics(), sensor.mount(), pose, t)


@needs_model
def test_one_scene_through_kinect_v2_qhd_and_a_640x480_camera_gives_the_same_people(
    pipeline: ProposalPipeline,
) -> None:
    """The five_people scene (one person of each class, 2.5-6 m, all inside both views) with
    the same mount, rendered at Kinect v2 qHD (its bands) and through a 640x480 fx = fy = 525
    camera (Kinect v2 depth noise, no bands): the same people, classes and positions.

    Tolerance 0.3 m on the floor position: each position is the box centre at its segment's
    depth, and the segments are different point samples (the 640x480 camera has 0.94 of
    the qHD's pixels per square metre, different noise draws, different pixels cut at the
    body's edges); measured differences are at most 0.13 m, and the tracker's gate is 1 m.
    """
    scenario = load_scenario(SCENARIO_DIR / "five_people.toml")
    vga_sensor = dataclasses.replace(
        scenario.sensor, width=640, height=480, fx=525.0, fy=525.0, cx=319.5, cy=239.5
    )
    for k in (0, 30):
        qhd = pipeline.run(_render(scenario.sensor, None, k))
        vga_frame = _render(vga_sensor, Kinect2Noise(band_fraction=0.0), k)
        vga = pipeline.run(vga_frame)
        assert len(qhd.detections) == len(vga.detections) == 5
        assert sorted(d.label for d in qhd.detections) == sorted(d.label for d in vga.detections)
        for d in qhd.detections:
            same = [e for e in vga.detections if e.label == d.label]
            assert len(same) == 1, CLASSES[d.label]
            gap = np.hypot(*np.subtract(d.position_world, same[0].position_world))
            assert gap < 0.3, f"{CLASSES[d.label]} {d.position_world} {same[0].position_world}"
            # the box comes back in the 640x480 frame's pixels, on the same rays (to a fifth
            # of its width: the winning proposals differ, and a box is cut at the edges)
            x1, _, x2, _ = same[0].box
            u_qhd = 0.5 * (d.box[0] + d.box[2])
            assert 0 <= x1 < x2 <= 640
            assert abs(0.5 * (x1 + x2) - (VGA.cx + VGA.fx * (u_qhd - QHD.cx) / QHD.fx)) < 0.2 * (
                x2 - x1
            )


@needs_model
def test_the_network_sees_the_same_image_through_both_cameras(pipeline: ProposalPipeline) -> None:
    """Noise-free renders: the 640x480 frame's input image is the qHD frame's where both
    have depth (a stretched 640x480 frame would put other depths on most pixels)."""
    scenario = load_scenario(SCENARIO_DIR / "five_people.toml")
    exact = dataclasses.replace(scenario.sensor, noise="none")
    vga_sensor = dataclasses.replace(
        exact, width=640, height=480, fx=525.0, fy=525.0, cx=319.5, cy=239.5
    )
    meta = pipeline.detector.meta
    qhd = _render(exact, None, 0)
    vga = _render(vga_sensor, None, 0)
    a = CanonicalMap(QHD, QHD).resample_to_input(qhd.depth, meta.input_height, meta.input_width)
    b = CanonicalMap(VGA, QHD).resample_to_input(vga.depth, meta.input_height, meta.input_width)
    both = (a > 0) & (b > 0)
    assert both.mean() > 0.3  # the 640x480 view covers 0.39 of the canonical image
    close = np.abs(a[both] - b[both]) < 0.05 * a[both]  # measured: 0.98; stretched: 0.06
    assert close.mean() > 0.95


# -- the Kinect v2 constants that follow from the camera ------------------------------
def test_the_edge_bands_are_measured_from_the_frame() -> None:
    scenario = load_scenario(SCENARIO_DIR / "five_people.toml")
    qhd = _render(scenario.sensor, None, 0)
    assert empty_side_columns(qhd.depth) == (edge_band_px(960), edge_band_px(960))
    vga_sensor = dataclasses.replace(
        scenario.sensor, width=640, height=480, fx=525.0, fy=525.0, cx=319.5, cy=239.5
    )
    vga = _render(vga_sensor, Kinect2Noise(band_fraction=0.0), 0)
    left, right = empty_side_columns(vga.depth)
    assert left <= 2 and right <= 2  # no band: at most a dropped pixel column at the edge
    assert empty_side_columns(np.zeros((4, 6))) == (0, 0)


def test_the_clustering_point_counts_scale_with_the_pixels_per_square_metre() -> None:
    config = ClusterConfig()
    assert for_camera(config, QHD.fx, QHD.fy) is config
    sd = for_camera(config, SD.fx, SD.fy)
    k = SD.fx * SD.fy / QHD.fx**2
    assert sd.min_points == round(config.min_points * k)
    assert sd.min_cell_points == max(1, round(config.min_cell_points * k))


def test_a_person_in_a_measured_band_is_out_of_view_and_without_bands_in_view() -> None:
    # 3 m ahead, at column u = 80 of the qHD image: in its measured 100 px band
    u, z = 80.0, 3.0
    where = np.array([[z, -(u - QHD.cx) * z / QHD.fx]])
    mount = CameraMount(z=1.0)
    assert not FieldOfView(QHD, mount, Pose2D(), band_px=(100.0, 100.0)).contains(where)[0]
    assert FieldOfView(QHD, mount, Pose2D(), band_px=(0.0, 0.0)).contains(where)[0]
    # the configured fraction stays a floor under the measured bands
    fov = FieldOfView(QHD, mount, Pose2D(), edge_band_fraction=0.104, band_px=(0.0, 0.0))
    assert not fov.contains(where)[0]
