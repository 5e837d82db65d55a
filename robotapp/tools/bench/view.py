"""Does the live view touch the loop's timing? ``python -m robotapp.tools.bench.view``.

Runs the whole app twice on the real clock (``robotapp simulate SCENARIO --realtime``,
``service.max_runtime_s`` seconds each), once with ``[view] live = false`` and once
with the live view on and a Foxglove client (``websockets``, in this process)
subscribed to every topic, so the view draws, encodes and sends everything it can.
Per run: the perception latency (the app's summary), frames dropped by the
latest-frame mailbox, the motion governor's command intervals from the base's trace
(median, p99, max; a real Robotino stops after 200 ms without a command), and the
messages the client received. Prints a table (and ``--json OUT``).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import re
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from robotapp import resources

SUMMARY = re.compile(
    r"camera \w+[^:]*: (?P<frames>\d+) frames, (?P<dropped>\d+) dropped.*?"
    r"perception (?P<done>\d+) done, (?P<ms>[\d.]+) ms"
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _client(port: int, stop: threading.Event, counts: dict[str, int]) -> None:
    """Subscribe to every advertised topic and count the messages until ``stop``."""
    import websockets

    async def run() -> None:
        deadline = time.monotonic() + 30
        while not stop.is_set() and time.monotonic() < deadline:  # the app starts up
            try:
                ws = await websockets.connect(
                    f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], max_size=None
                )
                break
            except OSError:
                await asyncio.sleep(0.2)
        else:
            return
        async with ws:
            while not stop.is_set():
                try:
                    message = await asyncio.wait_for(ws.recv(), 0.5)
                except TimeoutError:
                    continue
                except websockets.ConnectionClosed:
                    return
                if isinstance(message, str):
                    data = json.loads(message)
                    if data.get("op") == "advertise":
                        subs = [{"id": c["id"], "channelId": c["id"]} for c in data["channels"]]
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                else:
                    counts["messages"] = counts.get("messages", 0) + 1
                    counts["bytes"] = counts.get("bytes", 0) + len(message)

    asyncio.run(run())


def run_once(scenario: Path, seconds: float, live: bool) -> dict[str, Any]:
    """One real-time run of the app; its timing figures (module docstring)."""
    with tempfile.TemporaryDirectory() as tmp:
        trace, events = Path(tmp) / "trace.jsonl", Path(tmp) / "events.jsonl"
        port = _free_port()
        cmd = [
            sys.executable,
            "-m",
            "robotapp",
            "simulate",
            str(scenario),
            "--realtime",
            "--quiet",
            "--events",
            str(events),
            "--set",
            f"service.max_runtime_s={seconds}",
            "--set",
            f"base.trace={trace}",
            "--set",
            "logging.level=warning",
            "--set",
            f"view.live={'true' if live else 'false'}",
            "--set",
            f"view.port={port}",
        ]
        counts: dict[str, int] = {}
        stop = threading.Event()
        client = threading.Thread(target=_client, args=(port, stop, counts), daemon=True)
        if live:
            client.start()
        done = subprocess.run(cmd, capture_output=True, text=True, check=False)
        stop.set()
        if live:
            client.join(5)
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed ({done.returncode}): {done.stderr[-2000:]}")
        stopped = [json.loads(x) for x in events.read_text().splitlines() if '"stopped"' in x]
        match = SUMMARY.search(stopped[-1]["summary"]) if stopped else None
        if match is None:
            raise RuntimeError(f"no summary in {events}")
        times = np.array([json.loads(x)["t"] for x in trace.read_text().splitlines()])
        gaps = np.diff(times) * 1e3 if len(times) > 1 else np.zeros(1)
    return {
        "live": live,
        "frames": int(match["frames"]),
        "dropped": int(match["dropped"]),
        "perception_ms": float(match["ms"]),
        "commands": len(times),
        "command_gap_ms": {
            "median": round(float(np.median(gaps)), 1),
            "p99": round(float(np.percentile(gaps, 99)), 1),
            "max": round(float(gaps.max()), 1),
        },
        "client_messages": counts.get("messages", 0),
        "client_mbytes": round(counts.get("bytes", 0) / 1e6, 2),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m robotapp.tools.bench.view", description=__doc__
    )
    parser.add_argument(
        "--scenario", default=str(resources.SCENARIO_DIR / "guidance" / "walker.toml")
    )
    parser.add_argument("--seconds", type=float, default=20.0, help="real time per run")
    parser.add_argument("--json", default=None, metavar="OUT")
    args = parser.parse_args(argv)
    results = [run_once(Path(args.scenario), args.seconds, live) for live in (False, True)]
    print(
        "| live view | frames | dropped | perception ms | command gap median / p99 / max ms "
        "| client messages (MB) |"
    )
    print("|---|---|---|---|---|---|")
    for r in results:
        g = r["command_gap_ms"]
        print(
            f"| {'on, client subscribed' if r['live'] else 'off'} | {r['frames']} | "
            f"{r['dropped']} | {r['perception_ms']:.1f} | {g['median']} / {g['p99']} / "
            f"{g['max']} | {r['client_messages']} ({r['client_mbytes']}) |"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
