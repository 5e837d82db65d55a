"""Where the files the project ships are: the detector model and its card, the
configurations, the tracking parameters, the scenarios, the systemd unit and the udev rules.

Found with :mod:`importlib.resources`: in an installed wheel they are the package data
``robotapp/configs/`` and ``robotapp/models/`` (setup.py maps the repository's ``config/``
and ``models/`` there); in a source checkout (an editable install, or the tests) they are
those folders beside the package. Both keep the same relative layout, so a configuration's
``../models/detector.onnx`` names the shipped model in either.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def _shipped(in_package: str, in_checkout: str) -> Path:
    package = Path(str(files("robotapp")))
    inside = package / in_package
    return inside if inside.is_dir() else package.parent / in_checkout


#: The configuration folder: dry-run.toml, sim.toml, robot.toml, params/, scenarios/, the
#: systemd unit robotapp.service and udev/.
CONFIG_DIR = _shipped("configs", "config")
#: The models folder: detector.onnx and its card README.md.
MODELS_DIR = _shipped("models", "models")
#: The shipped detector (models/README.md).
SHIPPED_MODEL = MODELS_DIR / "detector.onnx"
#: The tracking parameters estimated for the shipped model.
SHIPPED_PARAMS = CONFIG_DIR / "params" / "synthetic.toml"
#: The scenarios of the simulated world.
SCENARIO_DIR = CONFIG_DIR / "scenarios"


def builtin_configs() -> dict[str, Path]:
    """The built-in configurations by name (``dry-run`` -> .../dry-run.toml)."""
    return {p.stem: p for p in sorted(CONFIG_DIR.glob("*.toml"))}


def builtin_scenarios() -> dict[str, Path]:
    """The built-in scenarios by name, relative to the scenario folder without ``.toml``
    (``walker_approaches``, ``guidance/walker``)."""
    return {
        p.relative_to(SCENARIO_DIR).with_suffix("").as_posix(): p
        for p in sorted(SCENARIO_DIR.rglob("*.toml"))
    }


def shipped_files() -> dict[str, Path]:
    """Every file of the configuration folder by its path there (``dry-run.toml``,
    ``robotapp.service``, ``udev/90-robotapp.rules``, ``params/synthetic.toml``, ...)."""
    return {
        p.relative_to(CONFIG_DIR).as_posix(): p
        for p in sorted(CONFIG_DIR.rglob("*"))
        if p.is_file() and p.suffix in (".toml", ".service", ".rules")
    }
