"""The shipped detector (models/detector.onnx): its contract, its card, and that it
finds and classifies each class approaching alone in the bundled scenarios."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from robotapp.common.classes import CLASSES
from robotapp.common.types import DepthFrame
from robotapp.perception.pipeline import ProposalPipeline, ProposalPipelineConfig
from robotapp.world.motion import PeopleMotion, robot_pose_open_loop
from robotapp.world.render import DepthRenderer
from robotapp.world.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "models" / "detector.onnx"
#: seconds into each approach scenario: the person 6 m ... 2 m away
TIMES = (2.0, 4.0, 6.0, 8.0, 10.0, 12.0)


@pytest.fixture(scope="module")
def pipeline() -> ProposalPipeline:
    return ProposalPipeline(ProposalPipelineConfig(model=str(MODEL)))


def test_the_shipped_model_is_trained_and_documented(pipeline: ProposalPipeline) -> None:
    meta = pipeline.detector.meta
    assert meta.trained and meta.encoding == "jet-fixed"
    props = pipeline.detector.session.get_modelmeta().custom_metadata_map
    training = json.loads(props["robotapp.training"])
    assert training["iterations"] > 1000 and training["best_validation"]["map"] > 0
    card = (ROOT / "models" / "README.md").read_text()
    assert "robotapp train" in card and "robotapp evaluate" in card
    assert MODEL.stat().st_size < 10 * 2**20  # "a few MB"


def _frames(scenario_path: Path) -> list[DepthFrame]:
    scenario = load_scenario(scenario_path)
    motion = PeopleMotion(scenario, open_loop=True)
    renderer = DepthRenderer(scenario.sensor, scenario.walls, scenario.boxes, scenario.seed)
    out = []
    for k, t in enumerate(TIMES):
        pose = robot_pose_open_loop(scenario.robot, t)
        result = renderer.render(pose, motion.step(t, pose), k)
        out.append(
            DepthFrame(
                k, t, result.depth_m, scenario.sensor.intrinsics(), scenario.sensor.mount(), pose, t
            )
        )
    return out


@pytest.mark.parametrize("cls", CLASSES[1:])
def test_each_class_approaching_alone_is_found_and_mostly_named_right(
    pipeline: ProposalPipeline, cls: str
) -> None:
    frames = _frames(ROOT / "config" / "scenarios" / f"{cls}_approaches.toml")
    labels = [[CLASSES[d.label] for d in pipeline.run(f).detections] for f in frames]
    found = sum(bool(x) for x in labels)
    right = sum(x.count(cls) for x in labels)
    wrong = sum(len(x) - x.count(cls) for x in labels)
    assert found >= len(frames) // 2, labels
    assert right > wrong, labels
