"""`robotapp config list/show` and built-in names for --config and simulate's scenario."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from robotapp.cli import main
from robotapp.cli.common import config_path, scenario_path
from robotapp.resources import CONFIG_DIR, SCENARIO_DIR, SHIPPED_MODEL
from robotapp.runtime.config import load_config


def test_list_names_the_configs_scenarios_and_files(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["config", "list"]) == 0
    out = capsys.readouterr().out
    for name in ("dry-run", "robot", "sim", "walker_approaches", "guidance/walker"):
        assert f"  {name} " in out
    assert "robotapp.service" in out and "udev/90-robotapp.rules" in out


def test_show_prints_a_file_as_shipped(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["config", "show", "robot"]) == 0
    assert capsys.readouterr().out == (CONFIG_DIR / "robot.toml").read_text()
    assert main(["config", "show", "robotapp.service"]) == 0
    assert "ExecStart=" in capsys.readouterr().out
    assert main(["config", "show", "no-such-thing"]) == 2
    assert "no built-in configuration" in capsys.readouterr().err


def test_a_copied_config_still_finds_the_shipped_model(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """`config show robot > robot.toml` anywhere: "shipped" names the packaged files."""
    assert main(["config", "show", "dry-run"]) == 0
    copy = tmp_path / "mine.toml"
    copy.write_text(capsys.readouterr().out)
    tomllib.loads(copy.read_text())
    monkeypatch.chdir(tmp_path)
    config = load_config(copy)
    assert config.perception.options.model == str(SHIPPED_MODEL)
    assert config.tracking.params == str(CONFIG_DIR / "params" / "synthetic.toml")


def test_names_resolve_to_built_in_files_and_paths_stay_paths(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    assert config_path("dry-run") == CONFIG_DIR / "dry-run.toml"
    assert config_path("sim.toml") == CONFIG_DIR / "sim.toml"
    assert config_path("conf/dry-run.toml") == Path("conf/dry-run.toml")  # a path: as given
    (tmp_path / "dry-run").write_text("")
    assert config_path("dry-run") == Path("dry-run")  # an existing file wins
    assert scenario_path("guidance/walker") == SCENARIO_DIR / "guidance" / "walker.toml"
    assert scenario_path("mine.toml") == Path("mine.toml")
    assert main(["check-config", "dry-run"]) == 0
