"""Configuration: every shipped file validates; every kind of mistake exits 2 naming it."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robotapp.runtime.config import ConfigError, load_config, parse_override, render_config

ROOT = Path(__file__).resolve().parents[1]
DRY_RUN = ROOT / "config" / "dry-run.toml"


def robotapp(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "robotapp", *args],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )


@pytest.mark.parametrize("name", ["dry-run.toml", "robot.toml"])
def test_shipped_configs_validate(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    # robot.toml names the Kinect v2, whose pylibfreenect2 this machine lacks: pretend it is
    # there (the refusal without it is tests/test_kinect2.py's)
    from robotapp.runtime import config as config_module

    monkeypatch.setitem(config_module.SECTIONS["camera"].checks, "kinect2", lambda: None)
    config = load_config(ROOT / "config" / name)
    assert config.motion.rate_hz == 10.0
    if name == "robot.toml":  # the real hardware, never a fake, and no live view by default
        assert (config.camera.kind, config.base.kind) == ("kinect2", "robotino_rest")
        assert config.speech.kind == "pyttsx3" and not config.view.live


def test_check_config_prints_the_resolved_config_as_valid_toml() -> None:
    result = robotapp("check-config", str(DRY_RUN), "--set", "camera.pace=fast")
    assert result.returncode == 0, result.stderr
    resolved = tomllib.loads(result.stdout)
    assert resolved["camera"]["pace"] == "fast"
    assert resolved["camera"]["kind"] == "playback"
    assert resolved["motion"]["command_timeout_s"] == 0.5  # defaults filled in
    assert "# planar speed limit" in result.stdout  # documented


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


CASES = {
    "unknown section": ("[camra]\nkind = 'playback'\n", [], ["[camra]", "unknown section"]),
    "unknown key": ("[camera]\nkind = 'playback'\nfps = 30\n", [], ["fps", "unknown key", "pace"]),
    "wrong type": ("[motion]\nrate_hz = 'fast'\n", [], ["rate_hz", '"fast"', "a number"]),
    "out of range": ("[motion]\nrate_hz = 1000\n", [], ["rate_hz", "1000", "<= 100.0"]),
    "not a choice": ("[logging]\nlevel = 'loud'\n", [], ["level", '"loud"', '"debug"']),
    "unknown kind": ("[camera]\nkind = 'kinect1'\n", [], ["kind", '"kinect1"', '"playback"']),
    "missing file": (
        "[camera]\nkind = 'playback'\npath = 'no/such/recording'\n",
        [],
        ["path", "no/such/recording", "does not exist"],
    ),
    "bad --set syntax": ("", ["camera.pace"], ["--set camera.pace", "section.key=value"]),
    "bad --set key": ("", ["camera.colour=1"], ["--set camera.colour=1", "colour"]),
    "bad --set value": ("", ["motion.rate_hz=-3"], ["--set motion.rate_hz=-3", "rate_hz", ">="]),
    "bad --set section": ("", ["cam.pace=fast"], ["--set cam.pace=fast", "[cam]"]),
    "old angle name": (
        "[base]\nstart_pose = [1.0, 2.0, 0.5]\n",
        [],
        ["start_pose", "unknown key", "start_x_m", "start_y_m", "start_yaw_deg"],
    ),
    "old velocity name": (
        "[guidance]\nkind = 'constant'\nvelocity = [0.2, 0, 0]\n",
        [],
        ["velocity", "unknown key", "vx_mps", "vy_mps", "omega_radps"],
    ),
    "angle out of range": (
        "[base]\nstart_yaw_deg = 90\n",
        ["base.start_yaw_deg=270"],
        ["--set base.start_yaw_deg=270", "start_yaw_deg", "<= 180.0"],
    ),
    "not toml": ("[camera\n", [], ["not valid TOML"]),
    "not toml at a key": (
        "[camera]\nkind = 'playback'\npace = fast\n",
        [],
        ["[camera] pace: not valid TOML", "line 3"],
    ),
    "output under a file": (
        "[logging]\nevent_log = 'bad.toml/events.jsonl'\n",
        [],
        ["[logging] event_log", "cannot be created", "is a file, not a folder"],
    ),
}
# more, with the files they need (models, tracking parameters, bytes that are not UTF-8), and
# each through `run` as well: tests/test_bad_inputs.py


@pytest.mark.parametrize("case", sorted(CASES))
def test_config_errors_exit_2_naming_file_key_and_value(tmp_path: Path, case: str) -> None:
    text, overrides, expected = CASES[case]
    path = write(tmp_path, text)
    args = ["check-config", str(path)]
    for override in overrides:
        args += ["--set", override]
    result = robotapp(*args)
    assert result.returncode == 2, (case, result.stdout, result.stderr)
    message = result.stderr.strip()
    assert len(message.splitlines()) == 1, message
    if not overrides:
        assert str(path) in message
    for fragment in expected:
        assert fragment in message, (fragment, message)


def test_run_also_validates_before_anything_starts(tmp_path: Path) -> None:
    result = robotapp("run", "--config", str(write(tmp_path, "[motion]\nrate_hz = 0\n")))
    assert result.returncode == 2
    assert "rate_hz" in result.stderr


def test_missing_config_file_exits_2(tmp_path: Path) -> None:
    result = robotapp("check-config", str(tmp_path / "none.toml"))
    assert result.returncode == 2 and "not found" in result.stderr


def test_usage_errors_exit_2() -> None:
    assert robotapp("run").returncode == 2  # --config missing
    assert robotapp("fly").returncode == 2
    version = robotapp("--version")
    assert version.returncode == 0 and version.stdout.startswith("robotapp ")


def test_relative_paths_are_taken_from_the_config_folder(tmp_path: Path) -> None:
    (tmp_path / "rec").mkdir()
    path = write(tmp_path, "[camera]\nkind = 'playback'\npath = 'rec'\n")
    config = load_config(path)
    assert config.camera.options.path == str((tmp_path / "rec").resolve())


def test_override_values_are_toml_or_plain_strings() -> None:
    assert parse_override("motion.rate_hz=20") == ("motion", "rate_hz", 20)
    assert parse_override("camera.pace=fast") == ("camera", "pace", "fast")
    assert parse_override("camera.loop=true") == ("camera", "loop", True)
    assert parse_override("navigation.stairs_route=[[1, 2.5]]") == (
        "navigation",
        "stairs_route",
        [[1, 2.5]],
    )
    with pytest.raises(ConfigError):
        parse_override("=3")


def test_int_is_accepted_for_float_and_bool_is_not_a_number(tmp_path: Path) -> None:
    config = load_config(write(tmp_path, "[motion]\nrate_hz = 20\n"))
    assert config.motion.rate_hz == 20.0 and isinstance(config.motion.rate_hz, float)
    with pytest.raises(ConfigError, match="rate_hz"):
        load_config(write(tmp_path, "[motion]\nrate_hz = true\n"))


def test_render_round_trips(tmp_path: Path) -> None:
    config = load_config(DRY_RUN, ["guidance.kind=constant", "guidance.vx_mps=0.2"])
    again = write(tmp_path, render_config(config))
    assert load_config(again).guidance == config.guidance


scalars = st.one_of(
    st.booleans(),
    st.integers(-(2**40), 2**40),
    st.floats(allow_nan=False, allow_infinity=False, width=32),
    st.text(alphabet=st.characters(codec="utf-8", exclude_categories=("Cs", "Cc")), max_size=20),
)


@settings(max_examples=200, deadline=None)
@given(value=st.one_of(scalars, st.lists(st.floats(-1e6, 1e6, width=32), max_size=4)))
def test_override_values_round_trip_through_the_printed_form(value) -> None:
    from robotapp.runtime.config import _fmt

    assert parse_override(f"motion.rate_hz={_fmt(value)}")[2] == value
