"""Where the files the project ships live: the detector model, the configurations, the
tracking parameters and the scenarios (one place instead of ``Path(__file__).parents[N]``
lookups spread over the modules)."""

from __future__ import annotations

from pathlib import Path

#: The project's root folder (beside robotapp/: models/, config/).
ROOT = Path(__file__).resolve().parents[1]
#: The shipped detector (models/README.md).
SHIPPED_MODEL = ROOT / "models" / "detector.onnx"
#: The configuration folder and the tracking parameters estimated for the shipped model.
CONFIG_DIR = ROOT / "config"
SHIPPED_PARAMS = CONFIG_DIR / "params" / "synthetic.toml"
SCENARIO_DIR = CONFIG_DIR / "scenarios"
