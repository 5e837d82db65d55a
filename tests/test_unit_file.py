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
