"""The proposal pipeline on whole frames: it finds people, and bad input never raises."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from robotapp.common.types import CameraMount, DepthFrame, Intrinsics, Pose2D
from robotapp.perception.pipeline import ProposalPipeline, ProposalPipelineConfig
from robotapp.tools.bench.perception import render_frames
from robotapp.tools.untrained_model import build_untrained_model
from robotapp.world.render import DepthRenderer
from robotapp.world.spec import PersonState, SensorSpec, WallSpec


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory: pytest.TempPathFactory) -> ProposalPipeline:
    model = build_untrained_model(tmp_path_factory.mktemp("model") / "m.onnx")
    return ProposalPipeline(ProposalPipelineConfig(model=str(model), threads=1))


@pytest.fixture(scope="module")
def five_people() -> DepthFrame:
    return render_frames(1)[0]


def test_segments_and_rois_of_the_five_people_frame(
    pipeline: ProposalPipeline, five_people: DepthFrame
) -> None:
    result = pipeline.run(five_people)
    assert result.ground is not None and result.ground.accepted
    assert len(result.segments) >= 3  # close neighbours may merge (see docs)
    assert len(result.rois) == 5 * pipeline.config.positions * len(result.segments)
    assert set(result.times.ms) >= {
        "backproject",
        "ground",
        "clustering",
        "templates",
        "encoding",
        "detector",
    }
    estimate = pipeline.process(five_people)
    assert estimate.seq == five_people.seq and estimate.stage_ms


def test_dsw_baseline_scores_about_29000_rois(
    pipeline: ProposalPipeline, five_people: DepthFrame
) -> None:
    dsw = ProposalPipeline(
        dataclasses.replace(pipeline.config, rois="dsw"), detector=pipeline.detector
    )
    result = dsw.run(five_people)
    assert 25_000 <= len(result.rois) <= 33_000
    assert (result.rois.segment == -1).all()


def frame(
    depth: np.ndarray, intrinsics: Intrinsics, mount: CameraMount | None = None
) -> DepthFrame:
    return DepthFrame(0, 0.0, depth, intrinsics, mount or CameraMount(z=1.0), Pose2D())


QHD = Intrinsics.kinect2_qhd()


@pytest.mark.parametrize("case", ["zeros", "nans", "wall"])
def test_bad_input_gives_an_estimate_never_an_exception(
    pipeline: ProposalPipeline, case: str
) -> None:
    if case == "zeros":
        depth = np.zeros((540, 960), np.float32)
    elif case == "nans":
        depth = np.full((540, 960), np.nan, np.float32)
        depth[::7, ::5] = 3.0
    else:  # the robot faces a wall 1 m away: no floor in view
        renderer = DepthRenderer(SensorSpec(), (WallSpec((1.0, -5.0), (1.0, 5.0), 3.0),), (), 0)
        depth = renderer.render(Pose2D(), [], 0).depth_m
    estimate = pipeline.process(frame(depth, QHD))
    assert estimate.detections == ()
    if case == "zeros":
        assert "no valid depth pixel" in estimate.notes


def test_a_512x424_frame_with_its_own_intrinsics(pipeline: ProposalPipeline) -> None:
    sensor = SensorSpec(width=512, height=424, fx=365.0, fy=365.0, cx=256.0, cy=212.0)
    renderer = DepthRenderer(sensor, (), (), 1)
    person = PersonState(1, "pedestrian", 3.0, 0.0, np.pi, 0.0, 0.0, 1.75, 3)
    depth = renderer.render(Pose2D(), [person], 0).depth_m
    result = pipeline.run(frame(depth, sensor.intrinsics()))
    assert len(result.segments) == 1
    footprint = result.segments[0].footprint_base
    assert abs(footprint[0] - 3.0) < 0.3 and abs(footprint[1]) < 0.3
    boxes = result.rois.boxes
    assert boxes[:, 2].max() <= 512 and boxes[:, 3].max() <= 424


def test_proposals_config_needs_a_model(tmp_path: Path) -> None:
    from robotapp.runtime.config import ConfigError, load_config

    root = Path(__file__).resolve().parents[1]
    with pytest.raises(ConfigError, match="model is required"):
        load_config(
            root / "config/dry-run.toml", ["perception.kind=proposals", 'perception.model=""']
        )


def test_encoding_the_resized_depth_gives_the_same_scores(
    pipeline: ProposalPipeline, five_people: DepthFrame
) -> None:
    from robotapp.perception.detection.detector import resize_nearest
    from robotapp.perception.detection.encoding import jet_encode

    result = pipeline.run(five_people)
    meta = pipeline.detector.meta
    full = jet_encode(five_people.depth, mode="fixed", min_m=0.5, max_m=8.0)
    small = jet_encode(
        resize_nearest(five_people.depth, meta.input_height, meta.input_width),
        mode="fixed",
        min_m=0.5,
        max_m=8.0,
    )
    a = pipeline.detector.score(full, result.rois)
    b = pipeline.detector.score(small, result.rois, source_size=(540, 960))
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
