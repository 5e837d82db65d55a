"""Local sliding templates, the DSW baseline and the jet colour encoding (paper III-A/B)."""

from __future__ import annotations

import colorsys
import math

import numpy as np
import pytest

from robotapp.common.types import CameraMount, Intrinsics
from robotapp.perception.detection.encoding import (
    INVALID_RGB,
    JET_LUT,
    jet_encode,
    to_network_input,
)
from robotapp.perception.detection.templates import TemplateConfig, dsw_rois, local_templates
from robotapp.perception.detection.types import RoiSet, Segment

QHD = Intrinsics.kinect2_qhd()
KINECT_IR = Intrinsics(width=512, height=424, fx=365.5, fy=365.5, cx=255.5, cy=211.5)
LEVEL = CameraMount(z=1.0)
PITCHED = CameraMount(z=1.0, pitch=math.radians(10.0))


def to_optical(point_base: np.ndarray, mount: CameraMount) -> np.ndarray:
    """Base -> optical for a mount with only height and pitch (written out by hand)."""
    rel = np.asarray(point_base, dtype=float) - np.array([mount.x, mount.y, mount.z])
    c, s = math.cos(mount.pitch), math.sin(mount.pitch)
    return np.array([-rel[1], -s * rel[0] - c * rel[2], c * rel[0] - s * rel[2]])


def project(point_optical: np.ndarray, intr: Intrinsics) -> tuple[float, float]:
    x, y, z = point_optical
    return intr.cx + intr.fx * x / z, intr.cy + intr.fy * y / z


def person_segment(x: float, y: float, mount: CameraMount, index: int = 0) -> Segment:
    """A segment whose centroid is the middle of a 1.75 m person standing at (x, y)."""
    centre = np.array([x, y, 0.875])
    opt = to_optical(centre, mount)
    return Segment(
        index=index,
        centroid_optical=(float(opt[0]), float(opt[1]), float(opt[2])),
        centroid_base=(x, y, 0.875),
        footprint_base=(x, y),
        height_m=1.75,
        pixel_box=(0.0, 0.0, 1.0, 1.0),
        n_points=500,
    )


def segment_at(u: float, z: float, intr: Intrinsics = QHD, index: int = 0) -> Segment:
    """A segment at distance z whose centroid projects to column u and the centre row."""
    x = (u - intr.cx) * z / intr.fx
    return Segment(index, (x, 0.0, z), (z, -x, 1.0), (z, -x), 1.75, (0, 0, 1, 1), 100)


def true_box(x: float, y: float, mount: CameraMount, intr: Intrinsics) -> np.ndarray:
    corners = [
        project(to_optical(np.array([x, y + dy, h]), mount), intr)
        for dy in (-0.2, 0.2)
        for h in (0.0, 1.75)
    ]
    us, vs = zip(*corners, strict=True)
    box = np.array([min(us), min(vs), max(us), max(vs)])
    box[[0, 2]] = np.clip(box[[0, 2]], 0, intr.width - 1)
    box[[1, 3]] = np.clip(box[[1, 3]], 0, intr.height - 1)
    return box


def iou(a: np.ndarray, b: np.ndarray) -> float:
    w = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    h = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = w * h
    area = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / area


# -- configuration ---------------------------------------------------------------------------


def test_config_defaults_are_the_papers_person() -> None:
    cfg = TemplateConfig()
    assert cfg.person_height_m == 1.75 and cfg.person_width_m == 0.4
    assert isinstance(cfg.stride_px, float) and cfg.stride_px > 0
    assert cfg.stride_scales_with_distance is False  # n_s is in pixels in the paper


@pytest.mark.parametrize("bad", [0, 0.0, -1.0, math.nan, math.inf])
def test_stride_must_be_positive(bad: float) -> None:
    with pytest.raises(ValueError):
        TemplateConfig(stride_px=bad)


def test_fractional_stride_is_kept_not_truncated() -> None:
    assert TemplateConfig(stride_px=0.1).stride_px == pytest.approx(0.1)
    assert TemplateConfig(stride_px=3).stride_px == 3.0


@pytest.mark.parametrize("bad", [0, -2, 2.5, True])
def test_positions_must_be_a_positive_integer(bad: object) -> None:
    with pytest.raises((ValueError, TypeError)):
        TemplateConfig(positions=bad)  # type: ignore[arg-type]


# -- local sliding templates -----------------------------------------------------------------


@pytest.mark.parametrize("stride", [8.0, 2.5, 0.1])
@pytest.mark.parametrize("positions", [9, 4])
def test_templates_really_slide(stride: float, positions: int) -> None:
    cfg = TemplateConfig(stride_px=stride, positions=positions)
    rois = local_templates([segment_at(480.0, 4.0)], QHD, LEVEL, cfg)
    assert len(rois) == 5 * positions
    boxes = rois.boxes.astype(np.float64).reshape(5, positions, 4)
    assert len({tuple(b) for b in rois.boxes.tolist()}) == 5 * positions  # all distinct
    centres = (boxes[..., 0] + boxes[..., 2]) / 2
    np.testing.assert_allclose(np.diff(centres, axis=1), stride, atol=1e-3)
    # symmetric around the centroid's column
    np.testing.assert_allclose(centres.mean(axis=1), 480.0, atol=1e-3)
    np.testing.assert_array_equal(rois.template, np.repeat(np.arange(1, 6), positions))


def test_stride_scaling_with_distance_is_an_option() -> None:
    cfg = TemplateConfig(stride_px=8.0, stride_scales_with_distance=True, stride_reference_m=2.0)
    rois = local_templates([segment_at(480.0, 4.0)], QHD, LEVEL, cfg)
    b = rois.boxes.astype(np.float64)[: cfg.positions]
    np.testing.assert_allclose(np.diff((b[:, 0] + b[:, 2]) / 2), 4.0, atol=1e-3)


@pytest.mark.parametrize("z", [2.0, 5.0, 8.0])
def test_metric_sizes_project_with_the_pinhole_model(z: float) -> None:
    cfg = TemplateConfig(positions=1)
    # A camera 0.9 m up keeps all five boxes inside the image from 2 to 8 m.
    rois = local_templates([segment_at(480.0, z)], QHD, CameraMount(z=0.9), cfg)
    b = rois.boxes.astype(np.float64)
    w, h = b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]
    w1, h1 = QHD.fx * 0.4 / z, QHD.fy * 1.75 / z
    np.testing.assert_allclose(w, [w1, w1 * 5 / 3, w1 * 7 / 3, w1, w1 * 5 / 3], rtol=1e-4)
    np.testing.assert_allclose(h, [h1, h1, h1, h1 * 3 / 4, h1 * 3 / 4], rtol=1e-4)
    # all five share the floor row as their bottom (T4, T5 lose height at the top)
    np.testing.assert_allclose(b[:, 3], b[0, 3], atol=1e-3)


@pytest.mark.parametrize("mount", [LEVEL, PITCHED], ids=["pitch0", "pitch10"])
@pytest.mark.parametrize("distance", [2.0, 5.0, 8.0])
@pytest.mark.parametrize("lateral", [0.0, 0.6])
def test_t1_covers_a_person_standing_there(
    mount: CameraMount, distance: float, lateral: float
) -> None:
    cfg = TemplateConfig()
    rois = local_templates([person_segment(distance, lateral, mount)], QHD, mount, cfg)
    centre_t1 = rois.boxes[cfg.positions // 2].astype(np.float64)  # T1, k = (l - 1) / 2
    assert rois.template[cfg.positions // 2] == 1
    assert iou(centre_t1, true_box(distance, lateral, mount, QHD)) >= 0.7


def test_proposals_per_segment_and_indices() -> None:
    cfg = TemplateConfig(positions=9)
    segs = [person_segment(2.0 + i, 0.3 * i - 1.0, PITCHED, index=10 + i) for i in range(10)]
    rois = local_templates(segs, QHD, PITCHED, cfg)
    assert isinstance(rois, RoiSet) and len(rois) == 10 * 5 * 9
    assert rois.boxes.dtype == np.float32 and rois.boxes.shape == (450, 4)
    assert rois.segment.dtype == np.int32 and rois.template.dtype == np.int8
    np.testing.assert_array_equal(np.bincount(rois.segment - 10), [45] * 10)
    assert set(rois.template.tolist()) == {1, 2, 3, 4, 5}


def test_boxes_outside_are_clipped_but_kept() -> None:
    cfg = TemplateConfig(positions=9, stride_px=40.0)
    segs = [segment_at(2.0, 1.5), segment_at(955.0, 3.0, index=1), segment_at(-400.0, 3.0, index=2)]
    rois = local_templates(segs, QHD, LEVEL, cfg)
    assert len(rois) == 3 * 45
    b = rois.boxes
    assert np.all(b[:, 0] >= 0) and np.all(b[:, 2] <= QHD.width - 1)
    assert np.all(b[:, 1] >= 0) and np.all(b[:, 3] <= QHD.height - 1)
    assert np.all(b[:, 2] > b[:, 0]) and np.all(b[:, 3] > b[:, 1])


def test_no_segments_no_boxes() -> None:
    rois = local_templates([], QHD, LEVEL)
    assert len(rois) == 0 and rois.boxes.shape == (0, 4)


def test_bad_distance_is_refused() -> None:
    with pytest.raises(ValueError):
        local_templates(
            [Segment(0, (0.0, 0.0, 0.0), (0, 0, 0), (0, 0), 1.0, (0, 0, 1, 1), 9)], QHD, LEVEL
        )


def test_other_frame_size_with_its_own_intrinsics() -> None:
    cfg = TemplateConfig()
    for distance in (2.0, 5.0):
        seg = person_segment(distance, 0.2, PITCHED)
        rois = local_templates([seg], KINECT_IR, PITCHED, cfg)
        assert len(rois) == 5 * cfg.positions
        assert np.all(rois.boxes[:, 2] <= KINECT_IR.width - 1)
        assert np.all(rois.boxes[:, 3] <= KINECT_IR.height - 1)
        t1 = rois.boxes[cfg.positions // 2].astype(np.float64)
        assert iou(t1, true_box(distance, 0.2, PITCHED, KINECT_IR)) >= 0.7
    dsw = dsw_rois(KINECT_IR, PITCHED, cfg)
    assert 0 < len(dsw) < len(dsw_rois(QHD, PITCHED, cfg))
    assert np.all(dsw.boxes[:, 2] <= KINECT_IR.width - 1)


# -- dense sliding window --------------------------------------------------------------------


@pytest.mark.parametrize("mount", [LEVEL, PITCHED, CameraMount(z=1.1, pitch=0.05)])
def test_dsw_count_is_about_the_papers(mount: CameraMount) -> None:
    rois = dsw_rois(QHD, mount)
    assert 29_000 * 0.85 <= len(rois) <= 29_000 * 1.15
    assert np.all(rois.segment == -1)
    assert set(rois.template.tolist()) == {1, 2, 3, 4, 5}
    b = rois.boxes
    assert np.all(b[:, 2] > b[:, 0]) and np.all(b[:, 3] > b[:, 1])
    assert np.all(b >= 0) and np.all(b[:, 2] <= 959) and np.all(b[:, 3] <= 539)


def test_dsw_is_cached_and_read_only() -> None:
    a = dsw_rois(QHD, LEVEL, TemplateConfig())
    assert dsw_rois(QHD, LEVEL, TemplateConfig()) is a
    with pytest.raises(ValueError):
        a.boxes[0, 0] = 1.0


def test_dsw_bottoms_sit_on_the_floor_line() -> None:
    cfg = TemplateConfig(dsw_distances_m=(4.0,), dsw_vertical_positions=1)
    rois = dsw_rois(QHD, LEVEL, cfg)
    expected = QHD.cy + QHD.fy * 1.0 / 4.0  # floor 1 m below a level camera at 4 m
    np.testing.assert_allclose(rois.boxes[:, 3], expected, atol=1e-3)
    t1 = rois.boxes[rois.template == 1].astype(np.float64)
    np.testing.assert_allclose(t1[:, 2] - t1[:, 0], QHD.fx * 0.4 / 4.0, rtol=1e-4)


# -- jet encoding ----------------------------------------------------------------------------


def test_lut_is_the_dataset_writers_opencv_jet() -> None:
    from robotapp.tools.datasets.mobilityaids import jet_colormap

    np.testing.assert_array_equal(JET_LUT, jet_colormap())
    assert tuple(JET_LUT[0]) == (0, 0, 128) and tuple(JET_LUT[255]) == (128, 0, 0)


def test_hue_runs_from_blue_to_red_with_depth() -> None:
    ramp = np.linspace(0.5, 8.0, 400, dtype=np.float32)[None, :]
    rgb = jet_encode(ramp, mode="fixed").reshape(-1, 3) / 255.0
    hues = np.array([colorsys.rgb_to_hsv(*px)[0] for px in rgb]) * 360.0
    assert hues[0] == pytest.approx(240.0) and hues[-1] == pytest.approx(0.0)
    assert np.all(np.diff(hues) <= 1e-6)
    assert len(np.unique(rgb, axis=0)) > 200


def test_invalid_pixels_get_the_fixed_colour() -> None:
    depth = np.full((4, 5), 3.0, dtype=np.float32)
    depth[0, 0], depth[1, 1], depth[2, 2] = 0.0, np.nan, -1.0
    for mode in ("fixed", "minmax"):
        out = jet_encode(depth, mode=mode)
        assert out.dtype == np.uint8 and out.shape == (4, 5, 3)
        for r, c in ((0, 0), (1, 1), (2, 2)):
            assert tuple(out[r, c]) == INVALID_RGB == (0, 0, 128)
    custom = jet_encode(depth, invalid_rgb=(1, 2, 3))
    assert tuple(custom[0, 0]) == (1, 2, 3)


def test_fixed_and_minmax_differ_on_a_small_range() -> None:
    depth = np.tile(np.linspace(2.0, 2.5, 64, dtype=np.float32), (8, 1))
    fixed, minmax = jet_encode(depth, "fixed"), jet_encode(depth, "minmax")
    assert len(np.unique(fixed.reshape(-1, 3), axis=0)) <= 18  # 0.5 m of 7.5 m: 18 of 256
    assert len(np.unique(minmax.reshape(-1, 3), axis=0)) == 64  # the whole jet
    assert tuple(minmax[0, 0]) == tuple(JET_LUT[0]) and tuple(minmax[0, -1]) == tuple(JET_LUT[255])
    # the same depth keeps its colour in fixed mode whatever else is in the frame
    wider = depth.copy()
    wider[0, 0] = 7.0
    np.testing.assert_array_equal(jet_encode(wider, "fixed")[1:], fixed[1:])


def test_bad_encoding_arguments() -> None:
    with pytest.raises(ValueError):
        jet_encode(np.ones((2, 2)), mode="log")  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        jet_encode(np.ones((2, 2)), min_m=3.0, max_m=1.0)
    with pytest.raises(ValueError):
        jet_encode(np.ones((2, 2, 2)))


def test_network_input_layout() -> None:
    rgb = np.zeros((2, 3, 3), dtype=np.uint8)
    rgb[..., 0], rgb[..., 1], rgb[..., 2] = 10, 20, 30
    blob = to_network_input(rgb, mean=np.array([1.0, 2.0, 3.0]), scale=0.5)
    assert blob.dtype == np.float32 and blob.shape == (1, 3, 2, 3)
    np.testing.assert_allclose(blob[0, :, 0, 0], [4.5, 9.0, 13.5])
    bgr = to_network_input(rgb, mean=0.0, scale=1.0, bgr=True)
    np.testing.assert_allclose(bgr[0, :, 1, 2], [30.0, 20.0, 10.0])
