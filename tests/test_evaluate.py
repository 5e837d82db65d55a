"""``robotapp evaluate`` end to end, and the scoring with oracle hypotheses."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from robotapp.evaluation.run import Collected, score
from robotapp.evaluation.types import GtBox, Hypothesis
from robotapp.perception.untrained_model import build_untrained_model
from tests.helpers import SMALL_SENSOR, run_robotapp

ROOT = Path(__file__).resolve().parents[1]
SCENE = """
name = "eval_small"
duration_s = 0.6
fps = 5.0
seed = 1

{sensor}
[[people]]
class = "crutches"
path = [[3.0, 0.3], [3.0, 0.3]]
speed_mps = 0.0
""".replace("{sensor}", SMALL_SENSOR)


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_untrained_model(tmp_path_factory.mktemp("m") / "untrained.onnx")


def test_evaluate_writes_every_key_and_the_report(tmp_path: Path, model: Path) -> None:
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE)
    out, report = tmp_path / "eval.json", tmp_path / "report"
    result = run_robotapp(
        "evaluate", str(scene), "--model", str(model), "--json", str(out), "--report", str(report)
    )
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    assert data["frames"] == 3 and data["people"] == 1
    assert set(data["detector"]["ap"]) == {
        "pedestrian",
        "wheelchair",
        "push_wheelchair",
        "crutches",
        "walker",
    }
    assert data["mot"] is None and data["framework"]["kf"] is None  # no tracker yet
    assert set(data["by_distance"]) == {"3", "4", "5", "6", "7", "10"}
    assert data["model_trained"] is False and data["data"].startswith("synthetic world")
    assert (report / "report.md").read_text().count("untrained") >= 1


def test_evaluate_refuses_bad_input(tmp_path: Path, model: Path) -> None:
    missing = run_robotapp(
        "evaluate",
        str(tmp_path / "none"),
        "--model",
        str(model),
        "--json",
        str(tmp_path / "x.json"),
    )
    assert missing.returncode == 2 and "no such" in missing.stderr
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE)
    no_model = run_robotapp("evaluate", str(scene), "--json", str(tmp_path / "x.json"))
    assert no_model.returncode == 2 and "model" in no_model.stderr


def test_oracle_hypotheses_score_perfectly() -> None:
    gts = [
        GtBox(f, cls, (10.0 * i, 5.0, 10.0 * i + 8, 60.0), False, 2.0 + i, i, (2.0 + i, 0.0))
        for f in range(4)
        for i, cls in enumerate(("pedestrian", "walker", "crutches"))
    ]
    hyps = [Hypothesis(g.frame, g.cls, g.box, 0.95, g.distance_m, None, g.world) for g in gts]
    collected = Collected(
        visible=gts,
        amodal=gts,
        hypotheses=hyps,
        frames=4,
        people={("s", i) for i in range(3)},
        sources=["oracle"],
    )
    result = score(collected, "oracle", True, {})
    assert result["detector"]["map"] == pytest.approx(1.0)
    assert result["framework"]["raw"]["map"] == pytest.approx(1.0)
    assert result["framework"]["raw"]["recall"] == pytest.approx(1.0)
    assert result["by_distance"]["3"] == pytest.approx(1.0)
    matrix = result["confusion"]["matrix"]
    assert matrix[1][1] == 4 and matrix[5][5] == 4 and matrix[0][0] == 0


def test_bench_report(tmp_path: Path) -> None:
    result = run_robotapp(
        "bench",
        "--frames",
        "2",
        "--report",
        str(tmp_path / "b"),
        "--json",
        str(tmp_path / "b.json"),
    )
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "b" / "bench.md").exists() and (tmp_path / "b" / "runtime.png").exists()
    data = json.loads((tmp_path / "b.json").read_text())
    assert data["rois_per_frame"]["dsw"] > 25000
    assert data["onnx_ms"]["rois_450"]["median"] > 0


def test_an_unreadable_frame_is_skipped_and_named(tmp_path: Path, model: Path) -> None:
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE)
    rec = tmp_path / "rec"
    assert run_robotapp("synth", str(scene), "-o", str(rec)).returncode == 0
    (rec / "depth" / "000001.png").write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    out = tmp_path / "eval.json"
    result = run_robotapp("evaluate", str(rec), "--model", str(model), "--json", str(out))
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    assert data["frames"] == 2
    assert len(data["skipped_frames"]) == 1 and "000001" in data["skipped_frames"][0]


def test_evaluate_takes_a_folder_above_recordings(tmp_path: Path, model: Path) -> None:
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE)
    for name in ("a", "b"):
        done = run_robotapp("synth", str(scene), "-o", str(tmp_path / "split" / name))
        assert done.returncode == 0, done.stderr
    out = tmp_path / "eval.json"
    result = run_robotapp(
        "evaluate", str(tmp_path / "split"), "--model", str(model), "--json", str(out)
    )
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    assert data["frames"] == 6 and data["data"].count("synthetic recording") == 2
