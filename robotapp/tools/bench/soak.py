"""The soak benchmark: ``python -m robotapp.tools.bench.soak`` (docs/deploy.md, "Soak test").

It runs the real ``robotapp run`` as a subprocess for a long time and watches it:

1. the recording: the built-in sample (or ``--source DIR``) rewritten with the project's
   :class:`~robotapp.drivers.playback.recording.RecordingWriter`, with two camera faults
   baked in, an all-zero frame and a frame whose PNG is corrupt (both are skipped by the
   playback camera, on every pass of the loop);
2. the robot: a :class:`~robotapp.drivers.robotino.fake_rest_server.FakeRobotino` in this
   process, on loopback;
3. the app: ``robotapp run`` with a generated configuration: that playback camera with
   ``loop = true`` and ``pace = "fast"``, ``[base] kind = "robotino_rest"`` at the fake's
   URL, the shipped perception, ``[guidance] kind = "constant"`` (driving forward and
   turning, forever), ``NOTIFY_SOCKET`` pointing to a socket of this process (so the app
   sends READY=1, WATCHDOG=1 and its STATUS= line, as under systemd);
4. the watch: every ``sample_every_s``, the app's RSS, threads and open descriptors
   (:mod:`robotapp.tools.bench.soak_stats`) and the commands the fake received (their
   gaps); every ``fault_every_s``, one REST fault (:mod:`robotapp.tools.bench.soak_faults`)
   held ``fault_duration_s``;
5. the end: when the camera has delivered ``frames`` frames (good and bad: the simulated
   time is frames / the recording's fps; default an hour), after ``max_wall_s`` or after
   ``max_faults`` faults (and the last one's recovery), SIGTERM;
   the exit status and the time to exit are recorded, and ``soak.json``, ``soak.md`` and
   ``rss.png`` are written to ``out`` (:mod:`robotapp.tools.bench.soak_report`).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robotapp.drivers.playback.recording import RecordingReader, RecordingWriter
from robotapp.drivers.robotino.fake_rest_server import FakeRobotino
from robotapp.tools.bench.soak_faults import (
    FAULT_CYCLE,
    FaultRecord,
    parse_kinds,
    switch_off,
    switch_on,
)
from robotapp.tools.bench.soak_report import build_report, write_report
from robotapp.tools.bench.soak_stats import CommandGaps, ProcessSample, parse_status, sample_process
from robotapp.world.sample import default_cache_dir, ensure_sample_recording

#: Where the camera faults sit in each pass of the soak recording (fractions of the pass).
ZERO_FRAME_AT = 1 / 3
CORRUPT_FRAME_AT = 2 / 3
#: The corrupt PNG: a PNG signature and an IHDR chunk cut short.
CORRUPT_PNG = b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\x00\x00\x03"


@dataclass
class SoakOptions:
    """What one soak does (module docstring). ``frames`` None: an hour at the recording's
    rate; ``max_wall_s`` 0: no wall-time limit; ``max_faults``: stop after this many REST
    faults (0: no limit); ``warmup_s``: RSS samples before this (s
    since the app started) are left out of the slope; once the frames are played (or the
    wall time is up) no fault starts, and the soak waits for motion to resume after the
    last one, at most ``recover_window_s``."""

    out: Path
    frames: int | None = None
    max_wall_s: float = 0.0
    max_faults: int = 0
    fault_every_s: float = 60.0
    fault_duration_s: float = 5.0
    settle_s: float = 1.0
    recover_window_s: float = 15.0
    sample_every_s: float = 5.0
    warmup_s: float = 120.0
    faults: tuple[str, ...] = FAULT_CYCLE
    source: Path | None = None
    vx_mps: float = 0.2
    omega_radps: float = 0.3
    ready_timeout_s: float = 120.0
    stop_timeout_s: float = 15.0


@dataclass
class SoakState:
    """What the watch loop gathers."""

    t0: float  # time.monotonic() when the app was started
    samples: list[ProcessSample] = field(default_factory=list)
    status: list[dict[str, Any]] = field(default_factory=list)  # (t, counters) per sample
    faults: list[FaultRecord] = field(default_factory=list)
    gaps: CommandGaps = field(default_factory=CommandGaps)
    ready_s: float | None = None
    pings: int = 0
    latest_status: dict[str, Any] | None = None
    ended_by: str = ""


def write_soak_recording(source: Path, dest: Path) -> dict[str, Any]:
    """``source``'s frames rewritten into ``dest`` with an all-zero frame inserted at
    :data:`ZERO_FRAME_AT` of the pass and a frame whose PNG is then overwritten with
    :data:`CORRUPT_PNG` at :data:`CORRUPT_FRAME_AT`; frame k stamped k / fps. Returns the
    pass's frame count, its bad frames and the fps."""
    reader = RecordingReader(source)
    meta = reader.meta
    n = len(reader)
    if n < 3:
        raise ValueError(f"--source {source}: {n} frames; the soak needs at least 3")
    zero_at, corrupt_at = round(n * ZERO_FRAME_AT), round(n * CORRUPT_FRAME_AT) + 1
    intr = meta.intrinsics
    source_text = f"robotapp soak: {reader.path} with an all-zero and a corrupt frame"
    with RecordingWriter(dest, intr, meta.mount, meta.fps, source_text) as writer:
        for entry in reader.entries:
            if writer.frame_count == zero_at:
                writer.write(np.zeros((intr.height, intr.width)), writer.frame_count / meta.fps)
            entry_written = writer.write(
                reader.load_depth(entry), writer.frame_count / meta.fps, entry.odom
            )
            if entry_written.index == corrupt_at:
                corrupt_file = entry_written.depth_file
    corrupt_file.write_bytes(CORRUPT_PNG)
    return {"path": str(dest), "frames_per_pass": n + 1, "bad_per_pass": 2, "fps": meta.fps}


def write_config(path: Path, recording: Path, url: str, options: SoakOptions) -> Path:
    """The app's configuration for the soak (module docstring, 3.)."""
    text = f"""# written by python -m robotapp.tools.bench.soak
[camera]
kind = "playback"
path = {json.dumps(str(recording))}
pace = "fast"
loop = true

[base]
kind = "robotino_rest"
url = {json.dumps(url)}

[speech]
kind = "log"

[perception]
kind = "proposals"
model = "shipped"

[tracking]
params = "shipped"

[guidance]
kind = "constant"
vx_mps = {options.vx_mps}
omega_radps = {options.omega_radps}
duration_s = 0.0

[motion]
rate_hz = 10.0

[service]
watchdog = true
max_runtime_s = 0.0

[logging]
level = "warning"
event_log = {json.dumps(str(path.parent / "events.jsonl"))}
"""
    path.write_text(text)
    return path


def start_app(config: Path, notify: Path, log_file: Path) -> subprocess.Popen[bytes]:
    """``robotapp run --config CONFIG`` (this interpreter), notifying ``notify``, with
    systemd's watchdog asked for (pings every 0.5 s); output to ``log_file``."""
    env = {**os.environ, "NOTIFY_SOCKET": str(notify), "WATCHDOG_USEC": "1000000"}
    env.pop("WATCHDOG_PID", None)
    with log_file.open("wb") as out:
        return subprocess.Popen(
            [sys.executable, "-m", "robotapp", "run", "--config", str(config)],
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
        )


def drain_notify(sock: socket.socket, state: SoakState, now: float) -> None:
    """Read every datagram waiting on ``sock``: READY=1, WATCHDOG=1 pings, STATUS=."""
    while True:
        try:
            message = sock.recv(65536).decode("utf-8", "replace")
        except (BlockingIOError, InterruptedError):
            return
        if message == "READY=1" and state.ready_s is None:
            state.ready_s = now - state.t0
        elif message == "WATCHDOG=1":
            state.pings += 1
        elif message.startswith("STATUS="):
            state.latest_status = parse_status(message) or state.latest_status


def total_frames(status: dict[str, Any] | None) -> int:
    """Frames the camera went through: delivered and bad (the simulated time's measure)."""
    return 0 if status is None else status["frames"] + status["bad"]


def _fault_step(robot: FakeRobotino, state: SoakState, options: SoakOptions, now: float) -> None:
    """Switch the current fault off when its time is up; the next one on when due."""
    current = state.faults[-1] if state.faults else None
    if current is not None and current.end is None:
        if now - current.start >= options.fault_duration_s:
            switch_off(robot, current.kind)
            current.end = now
        return
    if state.ready_s is None or not options.faults:
        return
    last = current.start if current is not None else state.t0 + state.ready_s
    if now - last >= options.fault_every_s:
        kind = options.faults[len(state.faults) % len(options.faults)]
        switch_on(robot, kind)
        state.faults.append(FaultRecord(kind, now))


def _sample(
    proc: subprocess.Popen[bytes], robot: FakeRobotino, state: SoakState, now: float
) -> None:
    sample = sample_process(proc.pid, now - state.t0)
    if sample is not None:
        state.samples.append(sample)
    state.gaps.update(robot.commands)
    if state.latest_status is not None:
        state.status.append({"t": round(now - state.t0, 2), **state.latest_status})


def watch(
    proc: subprocess.Popen[bytes],
    robot: FakeRobotino,
    sock: socket.socket,
    state: SoakState,
    options: SoakOptions,
    target_frames: int,
) -> None:
    """The watch loop (module docstring, 4.) until the frames are done, the wall time is
    up, the app exits, or it is not ready in ``ready_timeout_s``; ``state.ended_by`` says
    which."""
    next_sample = state.t0
    done = ""  # why the soak is over; then no more faults, and the last one's recovery
    while True:
        now = time.monotonic()
        drain_notify(sock, state, now)
        in_fault = bool(state.faults) and state.faults[-1].end is None
        if not done or in_fault:
            _fault_step(robot, state, options, now)
        if now >= next_sample:
            _sample(proc, robot, state, now)
            next_sample += options.sample_every_s
        if proc.poll() is not None:
            state.ended_by = f"the app exited by itself with status {proc.returncode}"
            return
        if state.ready_s is None and now - state.t0 > options.ready_timeout_s:
            state.ended_by = f"not ready in {options.ready_timeout_s} s"
            return
        if not done and total_frames(state.latest_status) >= target_frames:
            done = f"{target_frames} frames played"
        if not done and options.max_wall_s and now - state.t0 >= options.max_wall_s:
            done = f"max_wall_s = {options.max_wall_s} reached"
        if not done and options.max_faults and len(state.faults) >= options.max_faults:
            done = f"max_faults = {options.max_faults} reached"
        if done and _recovered(robot, state, options, now):
            state.ended_by = done
            return
        time.sleep(0.1)


def _recovered(robot: FakeRobotino, state: SoakState, options: SoakOptions, now: float) -> bool:
    """No fault in force, and the last one over for ``recover_window_s`` (or motion came
    back after it)."""
    if not state.faults:
        return True
    last = state.faults[-1]
    if last.end is None:
        return False
    if now - last.end >= options.recover_window_s:
        return True
    state.gaps.update(robot.commands)
    moved = state.gaps.first_motion_after(last.end)
    return moved is not None and now - moved >= options.settle_s


def stop_app(proc: subprocess.Popen[bytes], timeout_s: float) -> dict[str, Any]:
    """SIGTERM, then the exit status and how long the exit took (SIGKILL after
    ``timeout_s``: then ``killed`` is true)."""
    if proc.poll() is not None:
        return {"exit_code": proc.returncode, "exit_s": 0.0, "killed": False, "signalled": False}
    started = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    try:
        code = proc.wait(timeout_s)
        killed = False
    except subprocess.TimeoutExpired:
        proc.kill()
        code = proc.wait()
        killed = True
    exit_s = round(time.monotonic() - started, 2)
    return {"exit_code": code, "exit_s": exit_s, "killed": killed, "signalled": True}


def run_soak(options: SoakOptions) -> dict[str, Any]:
    """One soak (module docstring); returns the report (also written to ``options.out``)."""
    out = Path(options.out)
    out.mkdir(parents=True, exist_ok=True)
    source = options.source or ensure_sample_recording(default_cache_dir())
    recording_dir = out / "recording"
    if recording_dir.exists():
        raise FileExistsError(f"{recording_dir} exists: give an empty --out folder")
    recording = write_soak_recording(Path(source), recording_dir)
    target = options.frames or round(3600 * recording["fps"])
    notify_path = out / "notify.sock"
    with contextlib.suppress(FileNotFoundError):
        notify_path.unlink()
    with (
        FakeRobotino() as robot,
        socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as sock,
    ):
        sock.bind(str(notify_path))
        sock.setblocking(False)
        config = write_config(out / "soak.toml", recording_dir, robot.url, options)
        state = SoakState(t0=time.monotonic())
        proc = start_app(config, notify_path, out / "app.log")
        try:
            watch(proc, robot, sock, state, options, target)
            if state.faults and state.faults[-1].end is None:  # the app died mid-fault
                switch_off(robot, state.faults[-1].kind)
                state.faults[-1].end = time.monotonic()
            wall_s = time.monotonic() - state.t0
            stop = stop_app(proc, options.stop_timeout_s)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        drain_notify(sock, state, time.monotonic())
        state.gaps.update(robot.commands)
        fake = {
            "commands": len(state.gaps.times),
            "requests": dict(robot.requests),
            "watchdog_stops": len(robot.watchdog_stops),
            "last_command_zero": bool(state.gaps.zero and state.gaps.zero[-1]),
        }
    notify_path.unlink(missing_ok=True)
    report = build_report(
        options=_options_json(options),
        recording=recording,
        target_frames=target,
        state=state,
        wall_s=wall_s,
        stop=stop,
        fake=fake,
    )
    write_report(report, state.samples, out)
    return report


def _options_json(options: SoakOptions) -> dict[str, Any]:
    values = asdict(options)
    values["out"] = str(options.out)
    values["source"] = None if options.source is None else str(options.source)
    values["faults"] = list(options.faults)
    return values


def parse_args(argv: list[str] | None) -> SoakOptions:
    parser = argparse.ArgumentParser(
        prog="python -m robotapp.tools.bench.soak",
        description="robotapp run on a looping playback with faults injected, watched for "
        "memory, threads, descriptors and command gaps (docs/deploy.md, Soak test)",
    )
    parser.add_argument("--out", required=True, metavar="DIR", help="an empty or new folder")
    parser.add_argument(
        "--frames",
        type=int,
        default=None,
        metavar="N",
        help="stop after the camera played N frames (default: an hour at the recording's rate)",
    )
    parser.add_argument(
        "--max-wall-s",
        type=float,
        default=0.0,
        metavar="S",
        help="stop after S seconds of wall time whatever the frames (0: none)",
    )
    parser.add_argument(
        "--max-faults",
        type=int,
        default=0,
        metavar="N",
        help="stop after N REST faults (and the recovery from the last; 0: no limit)",
    )
    parser.add_argument(
        "--fault-every-s",
        type=float,
        default=60.0,
        metavar="S",
        help="a REST fault every S s of wall time (default 60)",
    )
    parser.add_argument("--fault-duration-s", type=float, default=5.0, metavar="S")
    parser.add_argument("--sample-every-s", type=float, default=5.0, metavar="S")
    parser.add_argument(
        "--warmup-s",
        type=float,
        default=120.0,
        metavar="S",
        help="RSS samples before this are left out of the slope",
    )
    parser.add_argument(
        "--faults",
        default=",".join(FAULT_CYCLE),
        help=f"the REST faults, cycled (default {','.join(FAULT_CYCLE)})",
    )
    parser.add_argument(
        "--source",
        default=None,
        metavar="DIR",
        help="the recording to loop (default: the built-in sample)",
    )
    args = parser.parse_args(argv)
    try:
        faults = parse_kinds(args.faults)
    except ValueError as exc:
        parser.error(str(exc))
    for name in ("fault_every_s", "fault_duration_s", "sample_every_s"):
        if not getattr(args, name) > 0:
            parser.error(f"--{name.replace('_', '-')} must be > 0")
    if args.frames is not None and args.frames < 1:
        parser.error("--frames must be >= 1")
    if args.max_faults < 0:
        parser.error("--max-faults must be >= 0")
    return SoakOptions(
        out=Path(args.out),
        frames=args.frames,
        max_wall_s=args.max_wall_s,
        max_faults=args.max_faults,
        fault_every_s=args.fault_every_s,
        fault_duration_s=args.fault_duration_s,
        sample_every_s=args.sample_every_s,
        warmup_s=args.warmup_s,
        faults=faults,
        source=None if args.source is None else Path(args.source),
    )


def main(argv: list[str] | None = None) -> int:
    options = parse_args(argv)
    report = run_soak(options)
    print((options.out / "soak.md").read_text())
    return 0 if report["verdict"]["ok"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
