"""The app as systemd runs it: a subprocess with NOTIFY_SOCKET and WATCHDOG_USEC."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def dry_run(recording: Path, *overrides: str) -> list[str]:
    """The command line of a dry run on ``recording`` with ``--set`` overrides."""
    args = [sys.executable, "-m", "robotapp", "run", "--config", str(ROOT / "config/dry-run.toml")]
    for override in (f"camera.path={recording}", *overrides):
        args += ["--set", override]
    return args


def start_app(
    tmp_path: Path, recording: Path, *extra: str
) -> tuple[subprocess.Popen, socket.socket]:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(tmp_path / "notify.sock"))
    sock.settimeout(0.2)
    env = {
        **os.environ,
        "NOTIFY_SOCKET": str(tmp_path / "notify.sock"),
        "WATCHDOG_USEC": "400000",  # pings every 0.2 s
    }
    args = dry_run(
        recording,
        "camera.loop=true",
        f"base.trace={tmp_path / 'commands.jsonl'}",
        f"logging.event_log={tmp_path / 'events.jsonl'}",
        *extra,
    )
    proc = subprocess.Popen(
        args, env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    return proc, sock


def receive(sock: socket.socket, until: float) -> list[str]:
    messages = []
    while time.monotonic() < until:
        try:
            messages.append(sock.recv(4096).decode())
        except TimeoutError:
            continue
    return messages


def wait_for(sock: socket.socket, wanted: str, timeout: float) -> list[str]:
    deadline = time.monotonic() + timeout
    seen = []
    while time.monotonic() < deadline:
        try:
            message = sock.recv(4096).decode()
        except TimeoutError:
            continue
        seen.append(message)
        if message == wanted:
            return seen
    raise AssertionError(f"{wanted} not received in {timeout} s; got {seen}")


def test_notify_lifecycle_watchdog_and_sigterm(tmp_path: Path, small_recording: Path) -> None:
    proc, sock = start_app(
        tmp_path,
        small_recording,
        "guidance.kind=constant",
        "guidance.vx_mps=0.3",
        "guidance.omega_radps=0.2",
        "guidance.duration_s=0",
    )
    try:
        wait_for(sock, "READY=1", timeout=30)
        during = receive(sock, time.monotonic() + 1.5)
        pings = [m for m in during if m == "WATCHDOG=1"]
        assert len(pings) >= 5, during  # one every 0.2 s
        assert any(m.startswith("STATUS=camera ok") for m in during), during
        # the robot is moving when SIGTERM comes
        lines = (tmp_path / "commands.jsonl").read_text().splitlines()
        assert any(json.loads(line)["vx"] > 0 for line in lines)
        sent = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(timeout=5)
        elapsed = time.monotonic() - sent
        after = receive(sock, time.monotonic() + 0.2)
    finally:
        if proc.poll() is None:
            proc.kill()
        output = proc.stdout.read() if proc.stdout else ""
        sock.close()
    assert rc == 0, output
    assert elapsed < 2.0, elapsed
    assert "STOPPING=1" in after or "STOPPING=1" in during, after
    last = json.loads((tmp_path / "commands.jsonl").read_text().splitlines()[-1])
    assert (last["vx"], last["vy"], last["omega"]) == (0, 0, 0), last
    events = [json.loads(line) for line in (tmp_path / "events.jsonl").read_text().splitlines()]
    kinds = [e["event"] for e in events]
    assert kinds[0] == "started" and kinds[-1] == "stopped"
    stopping = next(e for e in events if e["event"] == "stopping")
    assert stopping["reason"] == "SIGTERM" and stopping["zero_sent"] is True


def test_sigint_also_stops_cleanly(tmp_path: Path, small_recording: Path) -> None:
    proc, sock = start_app(tmp_path, small_recording)
    try:
        wait_for(sock, "READY=1", timeout=30)
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(timeout=5)
    finally:
        if proc.poll() is None:
            proc.kill()
        sock.close()
    assert rc == 0


def test_dry_run_ends_by_itself_with_exit_0(tmp_path: Path, small_recording: Path) -> None:
    result = subprocess.run(
        dry_run(small_recording, "camera.pace=fast"),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "camera stream ended" in result.stdout
    assert "say: Hello" in result.stdout
