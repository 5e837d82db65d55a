"""The soak benchmark's report: the figures, the verdict, ``soak.json``, ``soak.md`` and
``rss.png``.

The verdict's checks (each true or false in ``verdict.checks``; ``ok`` is all of them):

- ``ready``: the app sent READY=1; ``alive_until_sigterm``: it was still running when the
  soak ended and sent SIGTERM; ``exit_0``: it then exited with status 0 within the stop
  timeout (no SIGKILL); ``last_command_zero``: the last command the robot received was zero;
- ``commands_received``: the fake robot received commands; ``faults_injected``: at least
  one REST fault was injected (when any was due); ``camera_faults_skipped``: the camera
  skipped bad frames (the recording's) and went on delivering frames;
- per fault (soak_faults.py): ``stopped_during`` (from ``settle_s`` after the start to the
  end: only zero commands on bumper contact; at most one motion begun on frozen odometry,
  the governor's retry), ``none_during`` (HTTP 500, server stopped: no command was taken
  then), ``motion_resumed`` (a non-zero command arrived after the fault ended, before the
  next one began or the soak ended);
- ``threads_bounded`` and ``fds_bounded``: after the warm-up, the largest count in the
  second half of the samples is at most the largest of the first half plus
  :data:`THREADS_SLACK` or :data:`FDS_SLACK` (pools that start threads on demand);
- ``rss_flat``: the RSS slope after the warm-up is not above :data:`MAX_RSS_SLOPE_MIB_H`
  by more than twice its standard error (only a slope significantly above it fails); judged
  only when the samples after the warm-up span at least :data:`MIN_SLOPE_SPAN_S`
  (shorter, the slope is reported and the check is left out).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from robotapp.tools.bench.soak_faults import MOTION_STARTS_ALLOWED, NONE_ARRIVE, RETRY_PAUSE_S
from robotapp.tools.bench.soak_stats import (
    ProcessSample,
    finite_or_none,
    min_max,
    rss_slope_mib_per_h,
)

if TYPE_CHECKING:
    from robotapp.tools.bench.soak import SoakState

THREADS_SLACK = 2
FDS_SLACK = 4
MAX_RSS_SLOPE_MIB_H = 5.0
MIN_SLOPE_SPAN_S = 300.0


def judge_faults(state: SoakState, settle_s: float, run_end: float) -> None:
    """Fill in each fault's commands, non-zero commands after ``settle_s``, the time to
    the first motion after it ended, and its checks (module docstring)."""
    gaps = state.gaps
    for i, fault in enumerate(state.faults):
        end = fault.end if fault.end is not None else run_end
        fault.commands, fault.nonzero_after_settle = gaps.between(fault.start + settle_s, end)
        fault.motion_starts = gaps.motion_starts(fault.start + settle_s, end, RETRY_PAUSE_S)
        next_start = state.faults[i + 1].start if i + 1 < len(state.faults) else run_end
        moved = gaps.first_motion_after(end)
        fault.resumed_after_s = None if moved is None or moved > next_start else moved - end
        allowed = MOTION_STARTS_ALLOWED.get(fault.kind)
        if allowed == 0:
            fault.checks["stopped_during"] = fault.nonzero_after_settle == 0
        elif allowed is not None:
            fault.checks["stopped_during"] = fault.motion_starts <= allowed
        if fault.kind in NONE_ARRIVE:
            fault.checks["none_during"] = fault.commands == 0
        fault.checks["motion_resumed"] = fault.resumed_after_s is not None


def bounded(samples: list[ProcessSample], field: str, warmup_s: float, slack: int) -> bool:
    """The second half's max (after the warm-up) <= the first half's max + ``slack``."""
    after = [getattr(s, field) for s in samples if s.t >= warmup_s]
    if len(after) < 2:
        return True
    half = len(after) // 2
    return max(after[half:]) <= max(after[:half]) + slack


def _rss_at(samples: list[ProcessSample], t: float | None) -> float | None:
    """RSS (MiB) of the first sample at or after ``t`` (None: none)."""
    later = [s.rss_mib for s in samples if t is not None and s.t >= t]
    return round(later[0], 2) if later else None


def rates(status: list[dict[str, Any]], fps: float) -> dict[str, Any]:
    """Camera and perception frames per second over the run, from the STATUS= counters,
    and the simulated time played (frames and bad frames / the recording's fps)."""
    if len(status) < 2:
        return {"camera_fps": None, "perception_fps": None, "simulated_s": None}
    first, last = status[0], status[-1]
    dt = last["t"] - first["t"]
    played = last["frames"] + last["bad"]
    return {
        "camera_fps": finite_or_none((played - first["frames"] - first["bad"]) / dt, 1),
        "perception_fps": finite_or_none((last["processed"] - first["processed"]) / dt, 2),
        "perception_ms": last["perception_ms"],
        "frames": last["frames"],
        "bad_frames": last["bad"],
        "perception_done": last["processed"],
        "simulated_s": round(played / fps, 1),
    }


def build_report(
    *,
    options: dict[str, Any],
    recording: dict[str, Any],
    target_frames: int,
    state: SoakState,
    wall_s: float,
    stop: dict[str, Any],
    fake: dict[str, Any],
) -> dict[str, Any]:
    """The report's JSON object (module docstring)."""
    warmup = float(options["warmup_s"])
    judge_faults(state, float(options["settle_s"]), state.t0 + wall_s)
    windows = [(f.start, (f.end or state.t0 + wall_s) + 10.0) for f in state.faults]
    after = [s for s in state.samples if s.t >= warmup]
    span = after[-1].t - after[0].t if len(after) >= 2 else 0.0
    fit = rss_slope_mib_per_h(state.samples, warmup)
    slope, slope_error = (None, None) if fit is None else fit
    played = rates(state.status, float(recording["fps"]))
    checks: dict[str, bool] = {
        "ready": state.ready_s is not None,
        "alive_until_sigterm": bool(stop["signalled"]),
        "exit_0": stop["exit_code"] == 0 and not stop["killed"],
        "last_command_zero": bool(fake["last_command_zero"]),
        "commands_received": fake["commands"] > 0,
        "camera_faults_skipped": (played.get("bad_frames") or 0) > 0
        and (played.get("frames") or 0) > 0,
        "threads_bounded": bounded(state.samples, "threads", warmup, THREADS_SLACK),
        "fds_bounded": bounded(state.samples, "fds", warmup, FDS_SLACK),
    }
    if options["faults"] and wall_s > options["fault_every_s"] + (state.ready_s or 0):
        checks["faults_injected"] = len(state.faults) > 0
    for fault in state.faults:
        for name, ok in fault.checks.items():
            checks[f"{name}:{fault.kind}"] = checks.get(f"{name}:{fault.kind}", True) and ok
    if span >= MIN_SLOPE_SPAN_S and slope is not None and slope_error is not None:
        checks["rss_flat"] = slope - 2.0 * slope_error <= MAX_RSS_SLOPE_MIB_H
    return {
        "options": options,
        "recording": recording,
        "target_frames": target_frames,
        "ended_by": state.ended_by,
        "wall_s": round(wall_s, 1),
        "ready_s": finite_or_none(state.ready_s),
        "played": played,
        "rss_mib": {
            "at_ready": _rss_at(state.samples, state.ready_s),
            "after_warmup": min_max(state.samples, "rss_mib", warmup),
            "last": finite_or_none(state.samples[-1].rss_mib) if state.samples else None,
            "slope_mib_per_h": finite_or_none(slope, 3),
            "slope_stderr_mib_per_h": finite_or_none(slope_error, 3),
            "slope_span_s": round(span, 1),
        },
        "threads": min_max(state.samples, "threads", warmup),
        "fds": min_max(state.samples, "fds", warmup),
        "watchdog_pings": state.pings,
        "command_gaps": {
            "all": state.gaps.statistics(t0=state.t0),
            "outside_faults": state.gaps.statistics(windows, t0=state.t0),
            "outside_faults_note": "intervals overlapping a fault or the 10 s after it left out",
        },
        "fake": fake,
        "faults": [f.to_json(state.t0) for f in state.faults],
        "stop": stop,
        "samples": [s.to_json() for s in state.samples],
        "verdict": {"ok": all(checks.values()), "checks": checks},
    }


def markdown(report: dict[str, Any]) -> str:
    """``soak.md``: the figures and the verdict, with RSS over time as a table of at most
    about 20 rows."""
    rss, played, gaps = report["rss_mib"], report["played"], report["command_gaps"]
    lines = [
        "# Soak benchmark",
        "",
        f"- ended by: {report['ended_by']}; wall time {report['wall_s']} s, READY after "
        f"{report['ready_s']} s",
        f"- played: {played.get('frames')} frames + {played.get('bad_frames')} bad (skipped) = "
        f"{played.get('simulated_s')} s of simulated time; camera {played.get('camera_fps')} "
        f"frames/s, perception {played.get('perception_fps')} frames/s "
        f"({played.get('perception_ms')} ms)",
        f"- RSS: {rss['at_ready']} MiB at READY, {rss['after_warmup']} MiB (min, max) "
        f"after the warm-up, {rss['last']} MiB at the end; slope "
        f"{rss['slope_mib_per_h']} ± {rss['slope_stderr_mib_per_h']} MiB/h over "
        f"{rss['slope_span_s']} s",
        f"- threads (min, max) {report['threads']}, open descriptors {report['fds']} "
        f"(after the warm-up); {report['watchdog_pings']} watchdog pings",
        f"- command gaps, all: {gaps['all']}",
        f"- command gaps, outside faults: {gaps['outside_faults']}",
        f"- fake robot: {report['fake']['commands']} commands, "
        f"{report['fake']['watchdog_stops']} watchdog stops",
        f"- stop: {report['stop']}",
        "",
        "| fault | start s | end s | commands | non-zero after settle (motions begun) | "
        "motion resumed after s |",
        "|---|---|---|---|---|---|",
    ]
    for f in report["faults"]:
        lines.append(
            f"| {f['kind']} | {f['start_s']} | {f['end_s']} | {f['commands']} | "
            f"{f['nonzero_after_settle']} ({f['motion_starts']}) | {f['resumed_after_s']} |"
        )
    lines += ["", "| t s | RSS MiB | threads | fds |", "|---|---|---|---|"]
    samples = report["samples"]
    step = max(1, len(samples) // 20)
    for s in [*samples[::step], *samples[-1:]][: len(samples)]:
        lines.append(f"| {s['t']} | {s['rss_mib']} | {s['threads']} | {s['fds']} |")
    verdict = report["verdict"]
    failed = [name for name, ok in verdict["checks"].items() if not ok]
    lines += ["", f"verdict: {'ok' if verdict['ok'] else 'FAILED: ' + ', '.join(failed)}", ""]
    return "\n".join(lines)


def plot(report: dict[str, Any], samples: list[ProcessSample], path: Path) -> Path:
    """``rss.png``: RSS, threads and descriptors over time, the faults as vertical lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = [s.t / 60.0 for s in samples]
    fig, (ax_rss, ax_count) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    ax_rss.plot(t, [s.rss_mib for s in samples], label="RSS")
    ax_rss.set_ylabel("RSS (MiB)")
    ax_count.plot(t, [s.threads for s in samples], label="threads")
    ax_count.plot(t, [s.fds for s in samples], label="open descriptors")
    ax_count.set_xlabel("time since the app started (min)")
    ax_count.legend(loc="lower right")
    for fault in report["faults"]:
        for ax in (ax_rss, ax_count):
            ax.axvline(fault["start_s"] / 60.0, color="grey", alpha=0.3, linewidth=0.8)
    rss = report["rss_mib"]
    ax_rss.axvline(report["options"]["warmup_s"] / 60.0, color="tab:red", linestyle=":")
    ax_rss.set_title(
        f"soak: RSS slope {rss['slope_mib_per_h']} ± {rss['slope_stderr_mib_per_h']} MiB/h "
        "after the warm-up (dotted); faults grey"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def write_report(report: dict[str, Any], samples: list[ProcessSample], out: Path) -> None:
    """``soak.json``, ``soak.md`` and ``rss.png`` in ``out``."""
    (out / "soak.json").write_text(json.dumps(report, indent=2) + "\n")
    (out / "soak.md").write_text(markdown(report))
    if samples:
        plot(report, samples, out / "rss.png")
