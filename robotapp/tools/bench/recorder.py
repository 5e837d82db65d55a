"""The recorder's overhead on the app: ``python -m robotapp.tools.bench.recorder``.

:func:`bench_recorder` runs the dry run (``config/dry-run.toml``: the built-in qHD sample,
looping, the proposals pipeline with the shipped model, the kinematic base) for
``seconds`` per case, with and without ``[camera] record``, at the camera pace ``fast`` (as
fast as the camera decodes: the worst case for the recorder) and ``recorded`` (the
sample's 15 frames/s, a Kinect-like rate), and reports per case: the camera's frames/s,
perception's frames/s and mean latency (the worker's, as in the summary line), frames
recorded and dropped, and the governor's commands/s and overruns.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import tempfile
import time
from pathlib import Path
from typing import Any

from robotapp.resources import CONFIG_DIR
from robotapp.runtime.app import App
from robotapp.runtime.config import load_config
from robotapp.runtime.systemd import Notifier


def run_case(pace: str, record: Path | None, seconds: float) -> dict[str, Any]:
    """One dry run of ``seconds`` at ``pace``, recording into ``record`` (None: not)."""
    overrides = [
        f"camera.pace={pace}",
        "camera.loop=true",
        f"service.max_runtime_s={seconds}",
        "logging.level=warning",
    ]
    if record is not None:
        overrides += [f"camera.record={record}", "camera.record_min_free_mb=0"]
    app = App(load_config(CONFIG_DIR / "dry-run.toml", overrides), notifier=Notifier({}))
    started = time.perf_counter()
    code = asyncio.run(app.run())
    elapsed = time.perf_counter() - started
    stats = app.worker.stats
    recorder = app.recorder
    return {
        "pace": pace,
        "recording": record is not None,
        "exit_code": code,
        "seconds": round(elapsed, 2),
        "camera_fps": round(app.frames / seconds, 2),
        "perception_fps": round(stats.processed / seconds, 2),
        "perception_ms": round(stats.mean_latency_s * 1e3, 1),
        "recorded": recorder.written if recorder else 0,
        "recorded_fps": round(recorder.written / seconds, 2) if recorder else 0.0,
        "dropped": (recorder.dropped + recorder.late) if recorder else 0,
        "commands_per_s": round(app.governor.sent / seconds, 2),
        "overruns": app.governor.overruns,
    }


def bench_recorder(
    seconds: float = 15.0, paces: tuple[str, ...] = ("fast", "recorded")
) -> list[dict[str, Any]]:
    """Every case (module docstring), without then with recording, per pace; the
    recordings go to a temporary folder, removed afterwards."""
    results = []
    with tempfile.TemporaryDirectory(prefix="bench-recorder-") as tmp:
        for pace in paces:
            results.append(run_case(pace, None, seconds))
            results.append(run_case(pace, Path(tmp) / pace, seconds))
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m robotapp.tools.bench.recorder",
        description="the recorder's overhead on the dry run (module docstring)",
    )
    parser.add_argument("--seconds", type=float, default=15.0, help="per case (default 15)")
    parser.add_argument("--json", default=None, metavar="OUT", help="also write the results")
    args = parser.parse_args(argv)
    results = bench_recorder(args.seconds)
    header = (
        "pace      recording  camera f/s  perception f/s  perception ms  recorded f/s  "
        "dropped  commands/s  overruns"
    )
    print(header)
    for r in results:
        print(
            f"{r['pace']:<9} {'yes' if r['recording'] else 'no':<10} {r['camera_fps']:>10} "
            f"{r['perception_fps']:>15} {r['perception_ms']:>14} {r['recorded_fps']:>13} "
            f"{r['dropped']:>8} {r['commands_per_s']:>11} {r['overruns']:>9}"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
