"""Every bad input a clear error (issue 19): for each configuration input that ``robotapp
run`` could fail on, config validation fails first, so ``robotapp check-config`` and
``robotapp run`` both exit 2 before anything starts, with one line on stderr that names the
file (or the ``--set``), the ``[section] key`` and what is wrong, and never a traceback.

The table (:data:`CASES`) is the one of docs/hardware.md, "Bad inputs": the detector model
(corrupt, empty, truncated, not the detector, a broken contract), the tracking parameters
(not UTF-8, ragged or wrongly shaped matrices, rows not summing to 1, not finite), the
configuration file's own bytes, the speech player's command line, output paths that cannot
be written (under a file, under /proc or /sys, a folder for a file and a file for a folder),
and the usual ones (unknown key, wrong type, out of range, missing file, bad TOML).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

from robotapp.cli import main
from robotapp.perception.tracking.params import generic_params
from robotapp.resources import SHIPPED_MODEL
from robotapp.runtime.config import ConfigError, _check_value, load_config

ROOT = Path(__file__).resolve().parents[1]


# -- the inputs ---------------------------------------------------------------------------


def other_onnx(path: Path) -> Path:
    """A valid ONNX model that is not the detector (one Relu)."""
    import onnx
    from onnx import TensorProto, helper

    x = helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 3])
    y = helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 3])
    graph = helper.make_graph([helper.make_node("Relu", ["x"], ["y"])], "relu", [x], [y])
    onnx.save(helper.make_model(graph), path)
    return path


def broken_contract(path: Path) -> Path:
    """The shipped detector with its metadata ``input_width`` not a number."""
    import onnx

    model = onnx.load(SHIPPED_MODEL)
    for prop in model.metadata_props:
        if prop.key == "input_width":
            prop.value = "wide"
    onnx.save(model, path)
    return path


def model_bytes(make: Callable[[bytes], bytes]) -> Callable[[Path], Path]:
    def write(path: Path) -> Path:
        path.write_bytes(make(SHIPPED_MODEL.read_bytes()))
        return path

    return write


MODELS: dict[str, Callable[[Path], Path]] = {
    "empty": model_bytes(lambda data: b""),
    "truncated head": model_bytes(lambda data: data[:1000]),
    "truncated tail": model_bytes(lambda data: data[:-64]),
    "random bytes": model_bytes(lambda data: bytes((i * 131 + 7) % 256 for i in range(4096))),
    "text": model_bytes(lambda data: b"this is not a model\n"),
    "not the detector": other_onnx,
    "broken contract": broken_contract,
}


def params_toml(**changes: object) -> str:
    """The generic tracking parameters as TOML, with ``changes`` (values written as JSON,
    which is TOML for lists of numbers and plain strings; ``"nan"`` stays a bare word)."""
    data = tomllib.loads(generic_params().to_toml())
    data.update(changes)
    lines = [f"{key} = {json.dumps(value)}" for key, value in data.items()]
    return "\n".join(lines).replace('"nan"', "nan") + "\n"


def identity(k: int = 6) -> list[list[float]]:
    return [[1.0 if i == j else 0.0 for j in range(k)] for i in range(k)]


PARAMS: dict[str, bytes] = {
    "params not UTF-8 (string)": params_toml(source="@@").encode().replace(b"@@", b"\xff\xfe"),
    "params not UTF-8 (comment)": b"# \xe9t\xe9\n" + params_toml().encode(),
    "params ragged measurement": params_toml(
        measurement=[*identity()[:5], [0.0, 0.0, 1.0]]
    ).encode(),
    "params ragged transition": params_toml(
        transition=[*identity()[:5], [0.0] * 5 + [0.5, 0.5]]
    ).encode(),
    "params ragged observation_cov": params_toml(observation_cov=[[0.04, 0.0], [0.01]]).encode(),
    "params rows not summing to 1": params_toml(prior=[0.5] * 6).encode(),
    "params not finite": params_toml(prior=["nan"] * 6).encode(),
}


# -- the table ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Case:
    """One bad input: ``make(tmp_path)`` -> (the configuration file's bytes, --set options);
    the one error line names ``where`` (the file, or the --set when ``by_set``), ``key``
    (``[section] key``) and every one of ``says``."""

    make: Callable[[Path], tuple[bytes, list[str]]]
    key: str
    says: tuple[str, ...] = ()
    by_set: bool = False


def config(text: str, *overrides: str) -> Callable[[Path], tuple[bytes, list[str]]]:
    """A case's configuration: ``text`` with ``{tmp}`` the test's folder."""
    return lambda tmp: (text.replace("{tmp}", str(tmp)).encode(), list(overrides))


def model_case(name: str) -> Case:
    def make(tmp: Path) -> tuple[bytes, list[str]]:
        path = MODELS[name](tmp / "model.onnx")
        return f'[perception]\nkind = "proposals"\nmodel = "{path}"\n'.encode(), []

    return Case(make, "[perception] model", ("is not a usable detector model",))


def params_case(name: str, says: str) -> Case:
    def make(tmp: Path) -> tuple[bytes, list[str]]:
        (tmp / "params.toml").write_bytes(PARAMS[name])
        return b'[tracking]\nparams = "params.toml"\n', []

    return Case(make, "[tracking] params", ("params.toml", says))


def blocker(tmp: Path) -> Path:
    """A plain file where a folder would have to be."""
    path = tmp / "a-file"
    path.write_text("")
    return path


CASES: dict[str, Case] = {
    **{f"model {name}": model_case(name) for name in MODELS},
    "params not UTF-8 (string)": params_case("params not UTF-8 (string)", "not UTF-8"),
    "params not UTF-8 (comment)": params_case("params not UTF-8 (comment)", "line 1"),
    "params ragged measurement": params_case("params ragged measurement", "'measurement' row 6"),
    "params ragged transition": params_case("params ragged transition", "'transition' row 6"),
    "params ragged observation_cov": params_case(
        "params ragged observation_cov", "'observation_cov' row 2"
    ),
    "params rows not summing to 1": params_case("params rows not summing to 1", "sum to 1"),
    "params not finite": params_case("params not finite", "finite"),
    "config not UTF-8": Case(
        lambda tmp: (b'[camera]\nkind = "playback"\npath = "caf\xe9"\n', []),
        "[camera] path",
        ("line 3, column 12", "0xe9 is not UTF-8"),
    ),
    "speech player unbalanced quote": Case(
        config('[speech]\nkind = "pyttsx3"\nplayer = \'aplay "\'\n'),
        "[speech] player",
        ("cannot be parsed", "No closing quotation"),
    ),
    "speech player unbalanced quote (--set)": Case(
        config('[speech]\nkind = "pyttsx3"\n', 'speech.player=aplay "'),
        "[speech] player",
        ("--set speech.player=aplay", "cannot be parsed"),
        by_set=True,
    ),
    "speech player empty with play": Case(
        config("[speech]\nkind = \"pyttsx3\"\nplayer = ''\n"), "[speech] player", ("play",)
    ),
    "base trace under a file": Case(
        lambda tmp: (f'[base]\ntrace = "{blocker(tmp)}/trace.jsonl"\n'.encode(), []),
        "[base] trace",
        ("cannot be created", "is a file, not a folder"),
    ),
    "event log under /proc": Case(
        config('[logging]\nevent_log = "/proc/robotapp-nowhere/events.jsonl"\n'),
        "[logging] event_log",
        ("cannot be created", "proc filesystem"),
    ),
    "event log is a folder": Case(
        config('[logging]\nevent_log = "{tmp}"\n'),
        "[logging] event_log",
        ("names a folder, not a file",),
    ),
    "camera record is a file": Case(
        lambda tmp: (f'[camera]\nrecord = "{blocker(tmp)}"\n'.encode(), []),
        "[camera] record",
        ("names a file, not a folder",),
    ),
    "view video under a file": Case(
        lambda tmp: (f'[view]\nvideo = "{blocker(tmp)}/sub/run.mp4"\n'.encode(), []),
        "[view] video",
        ("is a file, not a folder",),
    ),
    "view mcap under /sys": Case(
        config('[view]\nmcap = "/sys/robotapp-nowhere/run.mcap"\n'),
        "[view] mcap",
        ("sysfs filesystem",),
    ),
    "speech record under a file": Case(
        lambda tmp: (
            f'[speech]\nkind = "log"\nrecord = "{blocker(tmp)}/said.jsonl"\n'.encode(),
            [],
        ),
        "[speech] record",
        ("is a file, not a folder",),
    ),
    "unknown key": Case(config("[motion]\nrate = 10\n"), "[motion] unknown key 'rate'"),
    "wrong type": Case(config("[motion]\nrate_hz = 'fast'\n"), "[motion] rate_hz", ("a number",)),
    "out of range": Case(config("[motion]\nrate_hz = 1000\n"), "[motion] rate_hz", ("<= 100",)),
    "missing recording": Case(
        config('[camera]\nkind = "playback"\npath = "no/such/recording"\n'),
        "[camera] path",
        ("does not exist",),
    ),
    "missing model": Case(
        config('[perception]\nkind = "proposals"\nmodel = "no-such.onnx"\n'),
        "[perception] model",
        ("does not exist",),
    ),
    "bad TOML": Case(
        config('[camera]\nkind = "playback"\npace = fast\n'), "[camera] pace", ("not valid TOML",)
    ),
    "bad --set value": Case(
        config("", "motion.rate_hz=-3"), "rate_hz", ("--set motion.rate_hz=-3",), by_set=True
    ),
}

#: Appended to every case: a short run, should its validation let it through.
SAFE = b"\n[service]\nmax_runtime_s = 2.0\n"


def one_error_line(capfd: pytest.CaptureFixture[str], rc: int) -> str:
    out, err = capfd.readouterr()
    assert rc == 2, (rc, out, err)
    assert "Traceback" not in err and out == "", (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("robotapp: configuration error: "), lines[0]
    return lines[0]


@pytest.mark.parametrize("name", sorted(CASES))
def test_a_bad_input_is_one_line_and_exit_2_for_check_config_and_run(
    name: str, tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    case = CASES[name]
    text, overrides = case.make(tmp_path)
    path = tmp_path / "robotapp.toml"
    path.write_bytes(text + SAFE)
    args = [str(path)]
    for override in overrides:
        args += ["--set", override]
    for command in ("check-config", "run"):
        line = one_error_line(capfd, main([command, *args]))
        assert (f"--set {overrides[0]}" if case.by_set else str(path)) in line, line
        for fragment in (case.key, *case.says):
            assert fragment in line, (command, fragment, line)


def test_the_table_holds_the_sixteen_cases_of_the_report_and_the_usual_ones() -> None:
    report = [n for n in CASES if n.startswith(("model ", "params ", "config "))]
    report += [n for n in CASES if "player unbalanced" in n]
    report += ["base trace under a file", "event log under /proc"]
    assert len(set(report)) >= 16
    assert {"unknown key", "wrong type", "out of range", "missing recording", "bad TOML"} <= set(
        CASES
    )


# -- the same through a real process ------------------------------------------------------


@pytest.mark.parametrize("command", ["check-config", "run"])
def test_undecodable_bytes_in_a_real_process_are_one_line_not_a_traceback(
    tmp_path: Path, command: str
) -> None:
    path = tmp_path / "latin1.toml"
    path.write_bytes(b'# caf\xe9 au lait\n[camera]\nkind = "playback"\n')
    result = subprocess.run(
        [sys.executable, "-m", "robotapp", command, str(path)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    (line,) = result.stderr.strip().splitlines()
    assert f"{path}: line 1, column 6: byte 0xe9 is not UTF-8" in line


def test_a_byte_order_mark_is_named(tmp_path: Path) -> None:
    path = tmp_path / "bom.toml"
    path.write_bytes(b'\xef\xbb\xbf[camera]\nkind = "playback"\n')
    with pytest.raises(ConfigError, match="byte-order mark"):
        load_config(path)


# -- the mechanism ------------------------------------------------------------------------


def test_output_paths_are_checked_but_nothing_is_created(tmp_path: Path) -> None:
    deep = tmp_path / "runs" / "today"
    text = (
        f'[logging]\nevent_log = "{deep}/events.jsonl"\n[base]\ntrace = "{deep}/trace.jsonl"\n'
        f'[camera]\nrecord = "{deep}/rec"\n[view]\nvideo = "{deep}/run.mp4"\n'
    )
    path = tmp_path / "ok.toml"
    path.write_text(text)
    config = load_config(path)
    assert config.logging.event_log == str(deep / "events.jsonl")
    assert not (tmp_path / "runs").exists()  # validation wrote nothing


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into any folder")
def test_an_output_in_a_folder_that_is_not_writable_is_named(tmp_path: Path) -> None:
    (tmp_path / "ok.toml").write_text("")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(ConfigError, match=rf"\[logging\] event_log .*{locked} is not writable"):
            load_config(tmp_path / "ok.toml", [f"logging.event_log={locked}/sub/events.jsonl"])
    finally:
        locked.chmod(0o700)


def test_an_option_check_hook_is_run_on_the_value_and_its_exception_is_the_problem() -> None:
    from robotapp.common.options import option

    def check(value: str) -> str | None:
        if value == "boom":
            raise RuntimeError("checker broke")
        return None if value.startswith("ok") else "is not ok\n(second line)"

    meta = dict(option("", "doc", check=check).metadata)
    assert _check_value("ok fine", str, meta, ROOT) == ("ok fine", "")
    assert _check_value("bad", str, meta, ROOT) == (None, "is not ok (second line)")
    assert (
        _check_value("boom", str, meta, ROOT)[1] == "cannot be checked: RuntimeError: checker broke"
    )
    assert _check_value("", str, meta, ROOT) == ("", "")  # empty: "none", not checked


def test_validating_the_dry_run_opens_the_model_and_stays_fast() -> None:
    load_config(ROOT / "config" / "dry-run.toml")  # onnxruntime imported once
    start = time.perf_counter()
    config = load_config(ROOT / "config" / "dry-run.toml")
    elapsed = time.perf_counter() - start
    assert config.perception.options.model == str(SHIPPED_MODEL)
    assert math.isfinite(elapsed) and elapsed < 1.0, elapsed
