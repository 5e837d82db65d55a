"""The driving corridor's clearance from depth points (robotapp/perception/clearance.py), on
synthetic point sets and through the proposal pipeline on rendered frames."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from robotapp.perception.clearance import corridor_clearance, optical_clearance
from robotapp.perception.pipeline import ProposalPipeline, ProposalPipelineConfig
from robotapp.tools.bench.perception import render_frames
from robotapp.tools.untrained_model import build_untrained_model

CORRIDOR = {"half_width_m": 0.35, "min_height_m": 0.05, "max_height_m": 1.1, "max_range_m": 3.0}


def grid(x: tuple[float, float], y: tuple[float, float], z: tuple[float, float], n: int = 12):
    """Points filling a box (base frame)."""
    xs, ys, zs = (np.linspace(lo, hi, n) for lo, hi in (x, y, z))
    return np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), -1).reshape(-1, 3).astype(np.float32)


WALL = grid((2.5, 2.5), (-2.0, 2.0), (0.0, 2.5))  # across the corridor, 2.5 m ahead
PERSON_ASIDE = grid((1.3, 1.6), (0.7, 1.0), (0.0, 1.75))  # 1.5 m ahead, 0.85 m to the left
FLOOR = grid((0.3, 3.5), (-1.0, 1.0), (0.0, 0.03))  # what ground removal left of the floor
CEILING = grid((0.3, 3.5), (-1.0, 1.0), (2.4, 2.5))
LAMP = grid((1.0, 1.2), (-0.1, 0.1), (1.6, 1.9))  # hangs above the robot
BEHIND = grid((-1.5, -0.5), (-0.2, 0.2), (0.0, 1.8))


def test_a_wall_ahead_is_the_clearance() -> None:
    points = np.concatenate([WALL, PERSON_ASIDE, FLOOR, CEILING, LAMP, BEHIND])
    assert corridor_clearance(points, **CORRIDOR) == pytest.approx(2.5)


def test_a_person_off_to_the_side_counts_only_in_a_wider_corridor() -> None:
    points = np.concatenate([WALL, PERSON_ASIDE])
    assert corridor_clearance(points, **CORRIDOR) == pytest.approx(2.5)
    wide = dict(CORRIDOR, half_width_m=0.8)
    assert corridor_clearance(points, **wide) == pytest.approx(1.3)


def test_floor_ceiling_lamp_and_what_is_behind_are_no_obstacle() -> None:
    points = np.concatenate([FLOOR, CEILING, LAMP, BEHIND])
    assert corridor_clearance(points, **CORRIDOR) is None
    # a box on the floor higher than min_height is one
    step = grid((0.9, 1.1), (-0.1, 0.1), (0.0, 0.08))
    assert corridor_clearance(np.concatenate([points, step]), **CORRIDOR) == pytest.approx(0.9)


def test_nothing_within_range_or_no_points_is_none() -> None:
    assert corridor_clearance(WALL, **dict(CORRIDOR, max_range_m=2.4)) is None
    assert corridor_clearance(np.zeros((0, 3), np.float32), **CORRIDOR) is None
    assert corridor_clearance(np.zeros((0,)), **CORRIDOR) is None


def test_nan_rows_never_count_and_the_edges_are_inside() -> None:
    points = np.array(
        [[np.nan, 0.0, 0.5], [0.7, np.nan, 0.5], [0.8, 0.0, np.nan], [1.5, 0.35, 0.05]],
        np.float64,
    )
    assert corridor_clearance(points, **CORRIDOR) == pytest.approx(1.5)


@settings(max_examples=200, deadline=None)
@given(
    arrays(
        np.float64,
        st.tuples(st.integers(0, 40), st.just(3)),
        elements=st.floats(-4.0, 4.0) | st.just(math.nan),
    )
)
def test_matches_the_definition_point_by_point(points: np.ndarray) -> None:
    inside = [
        x
        for x, y, z in points.tolist()
        if 0 < x <= 3.0 and abs(y) <= 0.35 and 0.05 <= z <= 1.1  # NaN fails every test
    ]
    expected = min(inside) if inside else None
    assert corridor_clearance(points, **CORRIDOR) == expected


# -- through the pipeline --------------------------------------------------------------------


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory: pytest.TempPathFactory) -> ProposalPipeline:
    model = build_untrained_model(tmp_path_factory.mktemp("model") / "m.onnx")
    return ProposalPipeline(ProposalPipelineConfig(model=str(model), threads=1))


def tiny_scenario(
    path: Path, start: tuple[float, float, float], pitch_deg: float, person_ahead: bool = True
) -> Path:
    """A corridor with a person standing 2 m in front of the robot's start, another one
    to the side and a table beside the robot; the end wall is out of the corridor's range."""
    x0, y0, yaw_deg = start
    yaw = math.radians(yaw_deg)

    def at(ahead: float, left: float) -> str:
        x = x0 + math.cos(yaw) * ahead - math.sin(yaw) * left
        y = y0 + math.sin(yaw) * ahead + math.cos(yaw) * left
        return f"[{x:.3f}, {y:.3f}]"

    path.write_text(
        f"""
name = "clearance"
duration_s = 1.0
seed = 4

[sensor]
mount_pitch_deg = {pitch_deg}

[robot]
start = [{x0}, {y0}, {yaw_deg}]

[[walls]]
from = {at(-1.0, 2.0)}
to = {at(9.0, 2.0)}

[[walls]]
from = {at(-1.0, -2.0)}
to = {at(9.0, -2.0)}

[[walls]]
from = {at(6.0, -2.0)}
to = {at(6.0, 2.0)}

[[boxes]]
center = {at(1.2, -1.2)}
size = [0.8, 0.6, 0.75]
yaw_deg = {yaw_deg}

[[people]]
class = "pedestrian"
path = [{at(2.0, 0.0 if person_ahead else -1.0)}, {at(2.0, 0.0 if person_ahead else -1.0)}]
speed_mps = 0.0
height_m = 1.75

[[people]]
class = "walker"
path = [{at(1.8, 1.1)}, {at(1.8, 1.1)}]
speed_mps = 0.0
height_m = 1.7
"""
    )
    return path


@pytest.mark.parametrize(
    ("start", "pitch_deg"), [((0.0, 0.0, 0.0), 0.0), ((1.5, -0.5, 120.0), 12.0)]
)
def test_the_pipeline_reports_the_person_in_the_corridor(
    pipeline: ProposalPipeline,
    tmp_path: Path,
    start: tuple[float, float, float],
    pitch_deg: float,
) -> None:
    """Independent of where the robot is in the world (the clearance is in the base
    frame) and of the camera's pitch (the mount is taken into account)."""
    frame = render_frames(1, tiny_scenario(tmp_path / "s.toml", start, pitch_deg))[0]
    result = pipeline.run(frame)
    assert result.clearance_m is not None
    # the person's front, a little short of the 2 m to their centre
    assert 1.7 < result.clearance_m < 2.0
    assert "clearance" in result.times.ms
    estimate = pipeline.process(frame)
    assert estimate.clearance_m == result.clearance_m


def test_the_pipeline_sees_the_end_wall_only_within_range(
    pipeline: ProposalPipeline, tmp_path: Path
) -> None:
    scenario = tiny_scenario(tmp_path / "s.toml", (0.0, 0.0, 0.0), 0.0, person_ahead=False)
    frame = render_frames(1, scenario)[0]
    assert pipeline.run(frame).clearance_m is None  # the end wall is 6 m away
    far = ProposalPipeline(
        ProposalPipelineConfig(model=pipeline.config.model, threads=1, corridor_max_range_m=7.0),
        detector=pipeline.detector,
    )
    # the nearest of many noisy points (Kinect v2: sigma = 1.5 mm z^2, 5 cm at 6 m)
    assert far.run(frame).clearance_m == pytest.approx(6.0, abs=0.3)
    assert optical_clearance(np.zeros((0, 3), np.float32), frame.mount, 0.35, 3.0, 0.05) is None


def test_five_people_and_no_one_in_the_corridor_within_range(
    pipeline: ProposalPipeline,
) -> None:
    """The benchmark frame: the nearest person in the corridor (the wheelchair, at
    x = 5 m, |y| = 0.3 m) is beyond the 3 m range; with a 6 m range it is reported."""
    frame = render_frames(1)[0]
    assert pipeline.run(frame).clearance_m is None
    far = ProposalPipeline(
        ProposalPipelineConfig(model=pipeline.config.model, threads=1, corridor_max_range_m=6.0),
        detector=pipeline.detector,
    )
    clearance = far.run(frame).clearance_m
    assert clearance is not None and 4.3 < clearance < 5.0


def test_the_dsw_baseline_reports_it_too(pipeline: ProposalPipeline, tmp_path: Path) -> None:
    """No ground removal there: the floor is left out by height alone."""
    frame = render_frames(1, tiny_scenario(tmp_path / "s.toml", (0.0, 0.0, 0.0), 0.0))[0]
    dsw = ProposalPipeline(
        ProposalPipelineConfig(model=pipeline.config.model, threads=1, rois="dsw"),
        detector=pipeline.detector,
    )
    clearance = dsw.proposals(frame).clearance_m
    assert clearance is not None and 1.7 < clearance < 2.0
