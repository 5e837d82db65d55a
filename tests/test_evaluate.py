"""``robotapp evaluate`` end to end, and the scoring with oracle hypotheses."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from robotapp.perception.pipeline import ProposalPipeline, ProposalPipelineConfig
from robotapp.perception.tracking.params import generic_params
from robotapp.perception.tracking.tracker import TrackerConfig
from robotapp.tools.evaluation import run as evaluation_run
from robotapp.tools.evaluation.run import (
    TRACK_SETS,
    Collected,
    collect,
    open_source,
    score,
    tracker_config,
)
from robotapp.tools.evaluation.types import GtBox, Hypothesis
from robotapp.tools.untrained_model import build_untrained_model
from tests.helpers import SMALL_SENSOR, run_robotapp

ROOT = Path(__file__).resolve().parents[1]
SHIPPED_MODEL = ROOT / "models" / "detector.onnx"
#: the first second of a bundled scenario: 15 frames of five people 2-6 m away
BUNDLED = ROOT / "config" / "scenarios" / "five_people.toml"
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
    for stage in ("raw", "kf", "kf_hmm"):  # numbers (the untrained model finds nothing)
        assert isinstance(data["framework"][stage]["map"], float), stage
        assert isinstance(data["framework"][stage]["recall"], float), stage
    mot = data["mot"]
    assert mot["n_gt"] == 3 and mot["frames"] == 3 and isinstance(mot["mota"], float)
    assert set(mot) >= {"mota", "motp", "id_switches", "false_positives", "misses", "matches"}
    assert data["params"]["tracking"]["params_source"]  # which tracking parameters were used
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
    gone = tmp_path / "gone.onnx"
    no_model = run_robotapp(
        "evaluate", str(scene), "--model", str(gone), "--json", str(tmp_path / "x.json")
    )
    assert no_model.returncode == 2 and f"--model {gone}: no such file" in no_model.stderr


def test_evaluate_takes_the_shipped_model_by_default() -> None:
    from robotapp.cli.evaluate import _perception
    from robotapp.resources import SHIPPED_MODEL

    chosen = _perception(argparse.Namespace(model=None, config=None))
    assert chosen is not None and chosen[0].model == str(SHIPPED_MODEL)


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


# ------------------------------------------------------------------------- the tracker


@pytest.fixture(scope="module")
def shipped_pipeline() -> ProposalPipeline:
    return ProposalPipeline(ProposalPipelineConfig(model=str(SHIPPED_MODEL)))


@pytest.fixture(scope="module")
def bundled_source(tmp_path_factory: pytest.TempPathFactory):
    """The first second of config/scenarios/five_people.toml, synthesised once."""
    tmp = tmp_path_factory.mktemp("bundled")
    text = BUNDLED.read_text()
    assert "duration_s = 10.0" in text
    scene = tmp / "five_people.toml"
    scene.write_text(text.replace("duration_s = 10.0", "duration_s = 1.0"))
    return open_source(scene, None, tmp / "cache")


@pytest.fixture(scope="module")
def tracked_twice(bundled_source, shipped_pipeline) -> tuple[Collected, Collected]:
    """The bundled source evaluated once, and as two sources one after the other."""
    config = TrackerConfig()  # generic parameters: independent of config/params/
    once = collect([bundled_source], shipped_pipeline, tracking=config)
    twice = collect([bundled_source, bundled_source], shipped_pipeline, tracking=config)
    return once, twice


def test_a_bundled_scenario_fills_kf_kf_hmm_and_mot(tracked_twice) -> None:
    once, _ = tracked_twice
    assert once.frames == 15 and set(once.tracks) == set(TRACK_SETS)
    result = score(once, "shipped", True, {})
    for stage in ("raw", "kf", "kf_hmm"):
        figures = result["framework"][stage]
        assert 0.0 < figures["map"] <= 1.0 and 0.0 < figures["recall"] <= 1.0, stage
    mot = result["mot"]
    assert mot["frames"] == 15 and mot["n_gt"] > 15 and mot["matches"] > 0
    assert -1.0 <= mot["mota"] <= 1.0 and 0.0 <= mot["motp"] <= 0.5
    assert mot["motp_m"] == mot["motp"]
    assert mot["matches"] + mot["misses"] == mot["n_gt"]
    tracking = result["params"]["tracking"]
    assert tracking["params_file"] == "" and "generic" in tracking["params_source"]


def test_track_hypotheses_carry_track_ids_and_the_right_classes(tracked_twice) -> None:
    once, _ = tracked_twice
    kf, kf_hmm = once.tracks["kf"], once.tracks["kf_hmm"]
    assert kf and kf_hmm
    assert all(isinstance(h.track_id, int) and h.track_id > 0 for h in kf + kf_hmm)
    assert all(h.world is not None and h.distance_m is not None for h in kf)
    assert all(h.cls != "background" and 0.0 < h.score <= 1.0 for h in kf + kf_hmm)
    assert all(h.track_id is None for h in once.hypotheses)  # raw detections: no ids
    assert min(h.frame for h in kf) >= 1  # reported from 2 frames of age on
    per_frame = [(h.frame, h.track_id) for h in kf]
    assert len(per_frame) == len(set(per_frame))  # one hypothesis per track and frame
    # the KF+HMM set is the same tracks (less any whose most likely class is background)
    assert {(h.frame, h.track_id) for h in kf_hmm} <= set(per_frame)


def test_sources_do_not_leak_tracks_into_each_other(tracked_twice) -> None:
    once, twice = tracked_twice
    assert twice.frames == 2 * once.frames
    second = [h for h in twice.tracks["kf"] if h.frame >= once.frames]
    # a fresh tracker per source: nothing is reported on the second source's first frame
    assert second and min(h.frame for h in second) >= once.frames + 1
    first_ids = {h.track_id for h in once.tracks["kf"]}
    assert {h.track_id for h in second} == first_ids  # ids start again at 1
    a, b = score(once, "m", True, {})["mot"], score(twice, "m", True, {})["mot"]
    assert b["n_gt"] == 2 * a["n_gt"] and b["id_switches"] == 2 * a["id_switches"]
    assert b["mota"] == pytest.approx(a["mota"])  # no switch across the sources


def test_mobilityaids_data_gives_no_mot(tmp_path: Path, shipped_pipeline) -> None:
    from robotapp.tools.datasets.dataset_synth import synth_dataset

    data = tmp_path / "ma"
    synth_dataset(data, frames=3, seed=4, workers=1, frames_per_scene=3, fmt="mobilityaids")
    source = open_source(data, None, tmp_path / "cache")
    collected = collect([source], shipped_pipeline, tracking=TrackerConfig())
    assert collected.frames == 3 and not collected.mot_frames
    result = score(collected, "shipped", True, {})
    assert result["mot"] is None
    assert isinstance(result["framework"]["kf"], dict)
    assert isinstance(result["framework"]["kf_hmm"], dict)
    assert "generic" in result["params"]["tracking"]["params_source"]


def test_tracking_parameters_default_to_the_synthetic_file_where_it_exists(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    default = tmp_path / "synthetic.toml"
    monkeypatch.setattr(evaluation_run, "DEFAULT_TRACKING_PARAMS", default)
    assert tracker_config().params == ""  # not there: the generic defaults
    mine, cfg = tmp_path / "mine.toml", tmp_path / "cfg.toml"
    for path in (default, mine, cfg):  # a TrackerConfig checks its file when made
        generic_params().save(path)
    assert tracker_config().params == str(default)
    assert tracker_config(str(mine)).params == str(mine)
    assert tracker_config(None, TrackerConfig(params=str(cfg))).params == str(cfg)
    assert tracker_config(None, TrackerConfig(gate_chi2=9.21)).gate_chi2 == 9.21


def test_evaluate_refuses_bad_tracking_parameters(tmp_path: Path, model: Path) -> None:
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE)
    bad = tmp_path / "bad.toml"
    bad.write_text("prior = [1.0]\n")
    result = run_robotapp(
        "evaluate",
        str(scene),
        "--model",
        str(model),
        "--tracking-params",
        str(bad),
        "--json",
        str(tmp_path / "x.json"),
    )
    assert result.returncode == 2 and "bad.toml" in result.stderr


def test_detector_map_ranks_every_score_and_the_tracker_sees_the_operating_point(
    bundled_source,
) -> None:
    """A run at score >= 0.05 with operating threshold 0.9: the detector MAP ranks the
    low scores too (never below the 0.9-truncated figure), and everything downstream -
    tracker, framework, confusion - is exactly that of a run at 0.9."""
    deployed = ProposalPipelineConfig(model=str(SHIPPED_MODEL))
    low, operating = evaluation_run.scoring_options(deployed)
    assert operating == 0.9 and low.score_threshold == 0.05
    config = TrackerConfig()
    at_09 = collect([bundled_source], ProposalPipeline(deployed), tracking=config)
    ranked = collect(
        [bundled_source], ProposalPipeline(low), tracking=config, operating_threshold=operating
    )
    assert len(ranked.hypotheses) > len(at_09.hypotheses)  # low scores kept for the AP
    assert min(h.score for h in ranked.hypotheses) < 0.9
    # the detections at the operating point are the same (filtering after NMS is exact);
    # open3d's RANSAC is not repeatable to the last digit (its threads), so the ground plane,
    # and with it a box, may move by a fraction of a pixel: frames and classes exactly,
    # boxes within a pixel
    kept = ranked.operating()
    assert [(h.frame, h.cls) for h in kept] == [(h.frame, h.cls) for h in at_09.hypotheses]
    for h, g in zip(kept, at_09.hypotheses, strict=True):
        assert np.allclose(h.box, g.box, atol=1.0), (h.box, g.box)
    a, b = score(at_09, "m", True, {}), score(ranked, "m", True, {})
    assert b["detector"]["map_at_threshold"] == pytest.approx(a["detector"]["map"], abs=1e-6)
    assert b["detector"]["map"] >= b["detector"]["map_at_threshold"]
    assert b["detector"]["operating_threshold"] == 0.9
    assert b["confusion"] == a["confusion"]
    assert b["framework"]["raw"] == pytest.approx(a["framework"]["raw"])
    assert b["mot"]["mota"] == pytest.approx(a["mot"]["mota"], abs=0.02)
