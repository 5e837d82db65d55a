"""VelocityTrace: the one line format of every base's ``trace``; failures never stop a base."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest

from robotapp.common.types import Velocity
from robotapp.drivers.errors import DriverError
from robotapp.drivers.velocity_trace import VelocityTrace


def test_one_line_per_command_appended(tmp_path: Path) -> None:
    path = tmp_path / "new" / "commands.jsonl"
    trace = VelocityTrace(path)
    trace.write(1.23456789, Velocity(0.2, 0.0, -0.1))
    trace.write(2.0, Velocity(), "close", ok=False)
    assert path.read_text().count("\n") == 2  # line-buffered: on disk before close
    trace.close()
    trace.close()  # idempotent
    VelocityTrace(path).write(3.0, Velocity())  # appends
    lines = [json.loads(line) for line in path.read_text().splitlines()]
    assert lines[0] == {
        "t": 1.234568,
        "vx": 0.2,
        "vy": 0.0,
        "omega": -0.1,
        "source": "command",
        "ok": True,
    }
    assert lines[1]["source"] == "close" and lines[1]["ok"] is False
    assert len(lines) == 3 and all(list(line) == list(lines[0]) for line in lines)


def test_an_unopenable_path_is_a_driver_error_naming_it(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("")
    with pytest.raises(DriverError, match=r"cannot open base\.trace .*file/x\.jsonl"):
        VelocityTrace(tmp_path / "file" / "x.jsonl")


def test_a_failed_write_is_logged_once_and_stops_tracing(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    trace = VelocityTrace(tmp_path / "commands.jsonl")

    class Full:
        def write(self, text: str) -> int:
            raise OSError(28, "No space left on device")

        def close(self) -> None:
            pass

    trace._file = Full()  # type: ignore[assignment]
    with caplog.at_level(logging.ERROR):
        for _ in range(3):
            trace.write(0.0, Velocity(0.1, 0.0, 0.0))  # never raises
    assert not trace.active and trace.lines == 0
    assert caplog.text.count("write failed") == 1 and "tracing stopped" in caplog.text
