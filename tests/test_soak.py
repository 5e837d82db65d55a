"""The soak benchmark (robotapp/tools/bench/soak.py), run short: the real ``robotapp run``
subprocess on the looping built-in sample (with its all-zero and corrupt frames), the fake
Robotino on loopback with REST faults, /proc sampled. Not a timed test: the figures are
checked for sense (the app up until SIGTERM and exiting 0, threads and descriptors not
growing, commands received, the faults injected and survived), not for speed."""

from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from robotapp.drivers.robotino.fake_rest_server import Command
from robotapp.tools.bench.soak import SoakOptions, parse_args, run_soak
from robotapp.tools.bench.soak_faults import FaultRecord, parse_kinds
from robotapp.tools.bench.soak_report import judge_faults
from robotapp.tools.bench.soak_stats import (
    CommandGaps,
    ProcessSample,
    rss_slope_mib_per_h,
    sample_process,
)


@pytest.mark.timeout(90)
def test_a_short_soak_survives_its_faults_and_reports_sensible_figures(tmp_path: Path) -> None:
    out = tmp_path / "soak"
    options = SoakOptions(
        out=out,
        max_wall_s=60.0,  # a bound only: the two faults end it
        max_faults=2,
        fault_every_s=3.0,
        fault_duration_s=1.0,
        settle_s=0.8,
        sample_every_s=0.5,
        warmup_s=5.0,
        recover_window_s=6.0,
        faults=("bumper", "http_500"),
    )
    report = run_soak(options)
    checks = report["verdict"]["checks"]
    failed = [name for name, ok in checks.items() if not ok]
    assert report["verdict"]["ok"], f"failed checks {failed}; report {out / 'soak.md'}"
    # the checks that matter are among those judged
    for name in ("ready", "alive_until_sigterm", "exit_0", "last_command_zero"):
        assert checks[name], name
    assert checks["stopped_during:bumper"] and checks["none_during:http_500"]
    assert checks["motion_resumed:bumper"] and checks["motion_resumed:http_500"]
    assert [f["kind"] for f in report["faults"]] == ["bumper", "http_500"]
    assert report["ended_by"] == "max_faults = 2 reached"
    assert report["stop"] == {**report["stop"], "exit_code": 0, "killed": False, "signalled": True}

    played = report["played"]
    assert played["frames"] > 0 and played["perception_done"] > 0
    passes = (played["frames"] + played["bad_frames"]) / report["recording"]["frames_per_pass"]
    assert played["bad_frames"] >= 2 * math.floor(passes)  # both baked-in faults, every pass
    rss = report["rss_mib"]
    assert 50.0 < rss["at_ready"] < 4096.0  # onnxruntime and open3d loaded, nothing absurd
    assert rss["after_warmup"][0] <= rss["last"] <= rss["after_warmup"][1]
    threads, fds = report["threads"], report["fds"]
    assert 2 <= threads[0] <= threads[1] < 64 and checks["threads_bounded"]
    assert 3 <= fds[0] <= fds[1] < 256 and checks["fds_bounded"]
    gaps = report["command_gaps"]["outside_faults"]
    assert gaps["intervals"] > 10
    assert gaps["median_ms"] < 200.0  # the governor commands at 10 Hz
    assert report["command_gaps"]["all"]["max_ms"] >= 1000.0  # the HTTP 500s: no command
    assert report["fake"]["commands"] > 20 and report["watchdog_pings"] > 5

    assert json.loads((out / "soak.json").read_text())["verdict"] == report["verdict"]
    assert "verdict: ok" in (out / "soak.md").read_text()
    assert (out / "rss.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_rss_slope_is_the_least_squares_slope_after_the_warm_up() -> None:
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 1800.0, 5.0)
    rss = 200.0 + 4.0 / 3600.0 * t + rng.normal(0.0, 0.5, t.size)
    rss[t < 100.0] += 50.0  # the warm-up, left out
    samples = [ProcessSample(float(a), float(b), 10, 12) for a, b in zip(t, rss, strict=True)]
    fit = rss_slope_mib_per_h(samples, warmup_s=100.0)
    assert fit is not None
    slope, error = fit
    keep = t >= 100.0
    coefficients, covariance = np.polyfit(t[keep], rss[keep], 1, cov="unscaled")
    residual = rss[keep] - np.polyval(coefficients, t[keep])
    sigma2 = float(residual @ residual) / (keep.sum() - 2)
    assert slope == pytest.approx(coefficients[0] * 3600.0, rel=1e-9)
    assert error == pytest.approx(math.sqrt(sigma2 * covariance[0, 0]) * 3600.0, rel=1e-6)
    assert abs(slope - 4.0) < 3 * error
    assert rss_slope_mib_per_h(samples[:2], warmup_s=0.0) is None


def test_sampling_this_process_reads_its_own_proc_entries() -> None:
    import os
    import threading

    sample = sample_process(os.getpid(), 0.0)
    assert sample is not None
    assert sample.threads >= threading.active_count()
    assert sample.fds >= 3 and sample.rss_mib > 10.0
    assert sample_process(2**22 + 12345, 0.0) is None  # above pid_max: no such process


def fake_commands(times_and_vx: list[tuple[float, float]]) -> list[Command]:
    return [Command(t, vx, 0.0, 0.0, "robotapp") for t, vx in times_and_vx]


def judged(kind: str, vx: list[float]) -> FaultRecord:
    """A fault ``kind`` from t = 1 to t = 4 (settle 0) judged on commands at 10 Hz."""
    state = SimpleNamespace(gaps=CommandGaps(), faults=[FaultRecord(kind, 1.0, 4.0)])
    state.gaps.update(fake_commands([(0.1 * i, v) for i, v in enumerate(vx)]))
    judge_faults(state, settle_s=0.0, run_end=6.0)  # type: ignore[arg-type]
    return state.faults[0]


def test_the_stop_checks_allow_the_governors_retry_and_nothing_more() -> None:
    # 10 Hz: moving, a ramp down from t = 1 (under way: not a motion begun), zeros, a
    # retry from t = 2.5 with a brief stop (0.2 s, a late input) in it, zeros from
    # t = 3.3, moving again from t = 4 (the fault over)
    ramp, retry = [0.2] * 10 + [0.15, 0.1, 0.05], [0.1] * 4 + [0.0] * 2 + [0.1] * 2
    vx = ramp + [0.0] * 12 + retry + [0.0] * 7 + [0.1] * 20
    frozen = judged("frozen_odom", vx)
    assert frozen.motion_starts == 1 and frozen.checks["stopped_during"]
    assert frozen.resumed_after_s == pytest.approx(0.0, abs=0.11)
    assert frozen.checks["motion_resumed"]
    bumper = judged("bumper", vx)  # under the bumper, even the ramp down is too much
    assert bumper.nonzero_after_settle == 3 + 6 and not bumper.checks["stopped_during"]
    twice = ramp + [0.0] * 7 + [0.1] * 3 + [0.0] * 6 + retry + [0.0] * 10  # two retries
    assert not judged("frozen_odom", twice).checks["stopped_during"]
    never = judged("frozen_odom", [*ramp, *[0.0] * 47])  # stopped for good
    assert never.resumed_after_s is None and not never.checks["motion_resumed"]


def test_command_gaps_are_read_incrementally_and_leave_out_fault_windows() -> None:
    gaps = CommandGaps()
    assert gaps.update(fake_commands([(0.0, 0.0), (0.1, 0.0), (0.2, 0.0)])) == 3
    commands = fake_commands([(0.0, 0.0), (0.1, 0.0), (0.2, 0.0), (2.2, 0.1), (2.3, 0.1)])
    assert gaps.update(commands) == 2
    assert gaps.times == [0.0, 0.1, 0.2, 2.2, 2.3]
    assert gaps.statistics()["max_ms"] == pytest.approx(2000.0)
    assert gaps.statistics([(0.5, 1.0)])["max_ms"] == pytest.approx(100.0)
    assert gaps.between(0.0, 2.25) == (4, 1)


def test_an_unknown_fault_kind_is_named(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ValueError, match="'nope'"):
        parse_kinds("bumper,nope")
    assert parse_kinds(" bumper , restart") == ("bumper", "restart")
    with pytest.raises(SystemExit) as exit_info:
        parse_args(["--out", "x", "--faults", "bumper,nope"])
    assert exit_info.value.code == 2
    assert "--faults: unknown kind 'nope'" in capsys.readouterr().err
