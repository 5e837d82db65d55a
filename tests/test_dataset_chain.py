"""The README's dataset chain as written, on a tiny dataset: ``robotapp dataset synth --out
DIR`` (default format), then ``robotapp train --data DIR/train --val DIR/val`` and
``robotapp estimate-params --data DIR/val`` read its splits as they are."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from robotapp import cli
from robotapp.perception.detection.detector import Detector, DetectorConfig
from robotapp.perception.tracking.params import TrackingParams
from tests.helpers import ROOT

pytest.importorskip("torch", reason="the 'train' extra (torch) is not installed")


def test_dataset_synth_then_train_and_estimate_params_on_its_splits(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(cli.train, "setup_logging", lambda level: None)  # keep pytest's
    data = tmp_path / "runs" / "dataset"
    # seed 1: of its first two scenes one is in train, one in val (6 frames each: fewer
    # leave estimate-params too few detection pairs for a covariance)
    synth = ["dataset", "synth", "--out", str(data), "--frames", "12", "--seed", "1"]
    assert cli.main([*synth, "--frames-per-scene", "6"]) == 0
    manifest = json.loads((data / "dataset.json").read_text())
    assert manifest["format"] == "recording"
    assert manifest["splits"]["train"]["frames"] == manifest["splits"]["val"]["frames"] == 6
    assert "train 6, val 6, test 0" in capsys.readouterr().out

    model = tmp_path / "runs" / "model.onnx"
    train = ["train", "--data", str(data / "train"), "--val", str(data / "val")]
    small = ["--iterations", "2", "--val-every", "2", "--val-frames", "2"]
    small += ["--rois-per-batch", "16", "--checkpoint-every", "2"]
    assert cli.main([*train, "--out", str(model), *small]) == 0
    out = capsys.readouterr().out
    assert "trained 2 iterations" in out and "on 6 frames" in out, out
    assert "best validation MAP" in out  # the val split was read
    assert Detector(DetectorConfig(model_path=model)).meta.trained

    params = tmp_path / "mine.toml"
    shipped = str(ROOT / "models" / "detector.onnx")
    estimate = ["estimate-params", "--data", str(data / "val"), "--model", shipped]
    assert cli.main([*estimate, "--out", str(params)]) == 0
    assert "written to" in capsys.readouterr().out
    loaded = TrackingParams.load(params)
    assert loaded.extra["frames"] == 6 and loaded.frame_rate_hz == 5.0
