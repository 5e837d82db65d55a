"""Journal priorities (robotapp/runtime/journal.py, ``setup_logging``): under systemd
(``JOURNAL_STREAM`` naming the output) every line starts with its syslog priority
``<N>``, a traceback's lines included; elsewhere lines stay plain, with the time."""

from __future__ import annotations

import logging
import os
import re
import shutil
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from robotapp.runtime import journal
from tests.helpers import ROOT

PREFIX = re.compile(r"^<(\d)>")
#: levelname -> the priority its lines must carry
WANTED = {"CRITICAL": "2", "ERROR": "3", "WARNING": "4", "INFO": "6", "DEBUG": "7"}
TIME = re.compile(r"^\d\d:\d\d:\d\d\.\d{3} [A-Z]+ ")


def stream_id(path: Path) -> str:
    st = os.stat(path)
    return f"{st.st_dev}:{st.st_ino}"


def closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_to_file(tmp_path: Path, args: list[str], journal_stream: str | None) -> list[str]:
    """Run ``args`` with stdout and stderr into one file (``JOURNAL_STREAM`` set to
    ``journal_stream``, or unset when None); its lines."""
    out = tmp_path / "out.log"
    env = {k: v for k, v in os.environ.items() if k != "JOURNAL_STREAM"}
    with out.open("w") as f:
        if journal_stream == "this file":
            journal_stream = stream_id(out)
        if journal_stream is not None:
            env["JOURNAL_STREAM"] = journal_stream
        subprocess.run(args, stdout=f, stderr=subprocess.STDOUT, env=env, cwd=ROOT, timeout=120)
    return out.read_text().splitlines()


def failing_args(recording: Path) -> list[str]:
    """``robotapp run`` of the dry run at level debug against a Robotino that refuses
    connections: a warning (reconnecting) and an error (drivers failed to start), exit 1;
    debug lines, if any (asyncio's)."""
    return [
        "run",
        "--config",
        "config/dry-run.toml",
        "--set",
        f"camera.path={recording}",
        "--set",
        "logging.level=debug",
        "--set",
        "base.kind=robotino_rest",
        "--set",
        f"base.url=http://127.0.0.1:{closed_port()}",
        "--set",
        "base.open_timeout_s=0.3",
    ]


def robotapp_runs(tmp_path: Path, recording: Path, journal_stream: str | None) -> list[str]:
    """The lines of a dry run of half a second (info lines) and of the failing run."""
    lines = []
    for name, args in (
        (
            "dry",
            [
                "run",
                "--config",
                "config/dry-run.toml",
                "--set",
                f"camera.path={recording}",
                "--set",
                "service.max_runtime_s=0.5",
            ],
        ),
        ("failing", failing_args(recording)),
    ):
        folder = tmp_path / name
        folder.mkdir()
        lines += run_to_file(folder, [sys.executable, "-m", "robotapp", *args], journal_stream)
    return lines


def test_priorities_of_the_logging_levels() -> None:
    assert journal.priority(logging.CRITICAL) == 2
    assert journal.priority(logging.CRITICAL + 10) == 2
    assert journal.priority(logging.ERROR) == 3
    assert journal.priority(logging.WARNING) == 4
    assert journal.priority(logging.INFO) == 6
    assert journal.priority(logging.INFO + 5) == 6  # between info and warning
    assert journal.priority(logging.DEBUG) == 7
    assert journal.priority(logging.NOTSET) == 7


def test_every_line_of_a_record_carries_its_priority() -> None:
    try:
        raise ValueError("bad\nvalue")
    except ValueError:
        record = logging.LogRecord(
            "robotapp", logging.ERROR, __file__, 1, "one\ntwo", None, sys.exc_info()
        )
    lines = journal.JournalFormatter(journal.JOURNAL_FORMAT).format(record).split("\n")
    assert lines[0] == "<3>ERROR robotapp: one" and lines[1] == "<3>two"
    assert any("Traceback" in line for line in lines) and len(lines) > 4
    assert all(line.startswith("<3>") for line in lines)
    warning = logging.LogRecord("py.warnings", logging.WARNING, "", 1, "x.py:1: W\n", None, None)
    assert journal.JournalFormatter("%(message)s").format(warning) == "<4>x.py:1: W"


def test_the_journal_stream_is_the_one_journal_stream_names(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    with (tmp_path / "out").open("w") as out, (tmp_path / "err").open("w") as err:
        monkeypatch.setattr(sys, "stdout", out)
        monkeypatch.setattr(sys, "stderr", err)
        assert journal.journal_stream({"JOURNAL_STREAM": stream_id(tmp_path / "out")}) is out
        assert journal.journal_stream({"JOURNAL_STREAM": stream_id(tmp_path / "err")}) is err
        (tmp_path / "other").touch()
        for value in (stream_id(tmp_path / "other"), "", "8", "8:", "a:b", " 8:9", "8:9:1"):
            assert journal.journal_stream({"JOURNAL_STREAM": value}) is None, value
        assert journal.journal_stream({}) is None
        monkeypatch.setenv("JOURNAL_STREAM", stream_id(tmp_path / "err"))
        assert journal.prefix(err, logging.ERROR) == "<3>"
        assert journal.prefix(out, logging.ERROR) == ""
        monkeypatch.delenv("JOURNAL_STREAM")
        assert journal.prefix(err, logging.ERROR) == ""


def test_under_the_journal_robotapp_run_lines_start_with_their_priority(
    tmp_path: Path, small_recording: Path
) -> None:
    lines = robotapp_runs(tmp_path, small_recording, "this file")
    assert lines, "no output"
    seen = set()
    for line in lines:
        match = PREFIX.match(line)
        assert match, f"no priority prefix: {line!r}"
        level = line[match.end() :].split(" ", 1)[0]
        assert WANTED[level] == match.group(1), line
        seen.add(level)
    assert {"INFO", "WARNING", "ERROR"} <= seen, lines  # and DEBUG ones are <7>
    assert not any(TIME.match(PREFIX.sub("", line)) for line in lines)  # journald has the time


@pytest.mark.parametrize("journal_stream", [None, "another stream"])
def test_elsewhere_robotapp_run_lines_are_plain_with_the_time(
    tmp_path: Path, small_recording: Path, journal_stream: str | None
) -> None:
    if journal_stream is not None:  # set, but naming another file (a redirected output)
        (tmp_path / "journal").touch()
        journal_stream = stream_id(tmp_path / "journal")
    lines = robotapp_runs(tmp_path, small_recording, journal_stream)
    assert lines and all(TIME.match(line) for line in lines), lines
    for level in ("INFO", "WARNING", "ERROR"):
        assert any(f" {level} " in line for line in lines), (level, lines)


SNIPPET = """
import logging, threading, warnings
from robotapp.cli.common import setup_logging
setup_logging("debug")
log = logging.getLogger("robotapp.test")
log.debug("a debug line")
try:
    raise KeyError("inner")
except KeyError:
    log.exception("an error with its traceback")
warnings.warn("a python warning")
thread = threading.Thread(target=lambda: 1 / 0, name="worker")
thread.start()
thread.join()
raise RuntimeError("uncaught")
"""


def test_tracebacks_warnings_and_uncaught_exceptions_keep_their_priority(
    tmp_path: Path,
) -> None:
    lines = run_to_file(tmp_path, [sys.executable, "-c", SNIPPET], "this file")
    assert all(PREFIX.match(line) for line in lines), lines
    text = "\n".join(lines)
    assert "<7>DEBUG robotapp.test: a debug line" in text
    # the logged traceback: every line of it at error, up to its last
    start = lines.index("<3>ERROR robotapp.test: an error with its traceback")
    end = next(i for i, line in enumerate(lines) if "KeyError: 'inner'" in line)
    assert all(line.startswith("<3>") for line in lines[start : end + 1])
    assert any(line.startswith("<4>WARNING py.warnings:") for line in lines)
    assert "<4>" not in lines  # no empty entry after the warning
    assert "<2>CRITICAL robotapp: uncaught ZeroDivisionError in thread worker" in text
    last = lines.index("<2>CRITICAL robotapp: uncaught RuntimeError: uncaught")
    assert all(line.startswith("<2>") for line in lines[last:])
    assert lines[-1] == "<2>RuntimeError: uncaught"


def test_the_journal_itself_filters_by_priority(tmp_path: Path, small_recording: Path) -> None:
    """Live check, where journald runs and this user may read what it logged: the lines of
    ``robotapp run`` under ``systemd-cat`` (its output connected to the journal),
    ``JOURNAL_STREAM`` naming that connection as systemd would."""
    cat, journalctl = shutil.which("systemd-cat"), shutil.which("journalctl")
    if not (cat and journalctl and Path("/run/systemd/journal/stdout").exists()):
        pytest.skip("no systemd journal here")
    tag = f"robotapp-test-{uuid.uuid4().hex[:12]}"
    launcher = (
        "import os, sys; st = os.fstat(1); "
        "os.environ['JOURNAL_STREAM'] = f'{st.st_dev}:{st.st_ino}'; "
        "os.execv(sys.executable, [sys.executable, '-m', 'robotapp', *sys.argv[1:]])"
    )
    subprocess.run(
        [cat, "-t", tag, sys.executable, "-c", launcher, *failing_args(small_recording)],
        cwd=ROOT,
        timeout=120,
        check=False,
    )

    def read(*extra: str) -> list[str]:
        result = subprocess.run(
            [journalctl, "-t", tag, "-o", "cat", "--no-pager", *extra],
            capture_output=True,
            text=True,
            timeout=30,
            check=False,
        )
        return result.stdout.splitlines()

    deadline = time.monotonic() + 5.0
    every = read()
    while not any(" ERROR " in f" {line}" for line in every) and time.monotonic() < deadline:
        time.sleep(0.2)
        every = read()
    if not every:
        pytest.skip("the journal is not readable by this user")
    assert not any(PREFIX.match(line) for line in every)  # journald took the prefixes
    important = read("-p", "warning")
    assert any(line.startswith("WARNING ") for line in important), important
    assert any(line.startswith("ERROR ") for line in important), important
    assert not any(line.startswith(("INFO ", "DEBUG ")) for line in important), important


def test_a_configuration_error_reaches_the_journal_as_an_error(tmp_path: Path) -> None:
    """Printed before logging starts (exit 2), it still carries ``<3>``."""
    args = [sys.executable, "-m", "robotapp", "run", "--config", str(tmp_path / "none.toml")]
    lines = run_to_file(tmp_path, args, "this file")
    assert lines and lines[0].startswith("<3>robotapp: configuration error: "), lines
    plain = run_to_file(tmp_path, args, None)
    assert plain[0].startswith("robotapp: configuration error: "), plain
