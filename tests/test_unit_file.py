"""The systemd unit: what the issue asks of it, and systemd's own verdict on it."""

from __future__ import annotations

import configparser
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
UNIT = ROOT / "config" / "robotapp.service"


def read_unit() -> configparser.ConfigParser:
    parser = configparser.ConfigParser(strict=False, interpolation=None)
    parser.optionxform = str  # keys are case-sensitive
    parser.read_string(UNIT.read_text())
    return parser


def test_unit_has_notify_watchdog_restart_user_and_hardening() -> None:
    service = read_unit()["Service"]
    assert service["Type"] == "notify"
    assert int(service["WatchdogSec"]) > 2  # above the app's default stall_timeout_s
    assert service["Restart"] == "on-failure"
    assert service["User"] == "robotapp"
    for key in ("NoNewPrivileges", "ProtectHome", "PrivateTmp"):
        assert service[key] == "yes"
    assert service["ProtectSystem"] == "strict"
    assert "--config /etc/robotapp/robot.toml" in service["ExecStart"]


def test_systemd_analyze_accepts_the_unit(tmp_path: Path) -> None:
    analyze = shutil.which("systemd-analyze")
    assert analyze, "systemd-analyze missing: `make setup` installs Debian's systemd"
    robotapp = Path(sys.executable).with_name("robotapp")
    unit = tmp_path / "robotapp.service"
    unit.write_text(UNIT.read_text().replace("/opt/robotapp/venv/bin/robotapp", str(robotapp)))
    result = subprocess.run(
        [analyze, "verify", str(unit)],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "SYSTEMD_LOG_LEVEL": "warning"},
    )
    problems = [
        line
        for line in (result.stdout + result.stderr).splitlines()
        if ("robotapp.service" in line and str(unit) in line) or "Unknown key" in line
    ]
    assert not problems, problems


# -- hardening: systemd's exposure score, and the drivers under the unit's system-call filter --

FILTER = ROOT / "tests" / "syscall_filter.py"
EXPOSURE_GOAL = 2.0


def test_systemd_analyze_security_exposure_is_at_most_2() -> None:
    analyze = shutil.which("systemd-analyze")
    assert analyze, "systemd-analyze missing: `make setup` installs Debian's systemd"
    result = subprocess.run(
        [analyze, "security", "--offline=yes", str(UNIT)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    overall = [line for line in result.stdout.splitlines() if "Overall exposure level" in line]
    assert overall, result.stdout + result.stderr
    exposure = float(overall[0].split(":")[1].split()[0])
    print(f"systemd-analyze security --offline=yes: exposure {exposure}")
    assert exposure <= EXPOSURE_GOAL


def under_filter(*command: str) -> list[str]:
    return [sys.executable, str(FILTER), str(UNIT), "--", *command]


def test_the_filter_is_real_a_denied_call_fails_with_eperm() -> None:
    """The harness installs the unit's filter (so the drivers' runs below prove something):
    sched_setaffinity (@resources, taken away by the unit) fails, getpid does not."""
    code = "import os; os.getpid(); os.sched_setaffinity(0, {0})"
    result = subprocess.run(
        under_filter(sys.executable, "-c", code), capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 1
    assert "PermissionError: [Errno 1]" in result.stderr
    plain = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=60)
    assert plain.returncode == 0


def filtered_dry_run(tmp_path: Path, recording: Path, *overrides: str) -> subprocess.Popen:
    args = [sys.executable, "-m", "robotapp", "run", "--config", str(ROOT / "config/dry-run.toml")]
    for override in (
        f"camera.path={recording}",
        "guidance.kind=hold",
        f"logging.event_log={tmp_path / 'events.jsonl'}",
        *overrides,
    ):
        args += ["--set", override]
    return subprocess.Popen(
        under_filter(*args), cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )


def test_rest_base_speech_and_live_view_work_under_the_units_filter(
    tmp_path: Path, small_recording: Path
) -> None:
    """The robotino_rest base (TCP to a real HTTP server on loopback), pyttsx3 speech
    (espeak-ng writing real audio), the live view (a websocket server) and onnxruntime's
    detector all run under the unit's SystemCallFilter: the run ends by itself with exit 0,
    the robot received the commands and the final zero, the greeting was written as audio."""
    from robotapp.drivers.robotino.fake_rest_server import FakeRobotino

    speech = tmp_path / "speech"
    with FakeRobotino(0) as robot:
        proc = filtered_dry_run(
            tmp_path,
            small_recording,
            "base.kind=robotino_rest",
            f"base.url={robot.url}",
            "speech.kind=pyttsx3",
            "speech.play=false",
            f"speech.save_dir={speech}",
            "view.live=true",
            "view.port=0",
        )
        out, _ = proc.communicate(timeout=120)
        commands = robot.commands
    assert proc.returncode == 0, out
    assert "Operation not permitted" not in out, out
    assert len(commands) > 5 and commands[-1].is_zero(), out
    wavs = list(speech.glob("*.wav"))
    assert wavs and all(w.stat().st_size > 1000 for w in wavs), out
    assert (tmp_path / "events.jsonl").stat().st_size > 0


def test_serial_base_works_under_the_units_filter(tmp_path: Path, small_recording: Path) -> None:
    """The robotino_serial base (pyserial on a pseudo-terminal, the fake I/O board outside
    the filter) runs under the unit's SystemCallFilter: exit 0, the board was driven."""
    from robotapp.drivers.robotino.fake_board import FakeBoard

    board = FakeBoard().start()
    try:
        proc = filtered_dry_run(
            tmp_path, small_recording, "base.kind=robotino_serial", f"base.port={board.path}"
        )
        out, _ = proc.communicate(timeout=120)
        frames = len(board.frames)
    finally:
        board.stop()
    assert proc.returncode == 0, out
    assert "Operation not permitted" not in out, out
    assert frames > 5, out
