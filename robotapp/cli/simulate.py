"""``robotapp simulate SCENARIO``: the app closed loop in a scenario's simulated world, on
virtual time (``--realtime``: the real clock), with config/sim.toml unless ``--config``;
``--record DIR`` records every rendered frame with its ground truth (as ``robotapp run``)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from robotapp.cli.common import EXIT_USAGE, Subparsers, add_overrides, load, scenario_path
from robotapp.cli.run import add_record_argument, record_override, run_app
from robotapp.resources import CONFIG_DIR

NAME = "simulate"


def add_parser(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        NAME,
        help="run the app closed loop in a scenario's simulated world (virtual time)",
        description="Run the whole app in the simulated world of a scenario "
        "(docs/scenario-format.md): the simulated camera renders what the robot sees from "
        "wherever the app's own velocity commands have driven it, and people react (those "
        "with then = 'follow_robot' follow it). Runs on virtual time, as fast as the "
        "computation allows and repeatable exactly, unless --realtime. The configuration "
        "is the built-in sim unless --config; each event prints as a line unless --quiet "
        "(docs/simulation.md).",
    )
    parser.add_argument(
        "scenario",
        metavar="SCENARIO",
        help="scenario file (TOML), or a built-in scenario's name (robotapp config list)",
    )
    parser.add_argument(
        "--config",
        default=None,
        metavar="FILE",
        help="configuration file or built-in name (default: the built-in sim)",
    )
    add_overrides(parser)
    parser.add_argument(
        "--realtime", action="store_true", help="run on the real clock instead of virtual time"
    )
    parser.add_argument(
        "--events",
        default=None,
        metavar="OUT.jsonl",
        help="write the app's events here (JSON lines; same as --set logging.event_log=...)",
    )
    parser.add_argument(
        "--video",
        default=None,
        metavar="FILE.mp4",
        help="record the operator view of the run, every frame (same as --set view.video=...; "
        "docs/view.md)",
    )
    add_record_argument(parser)
    parser.add_argument(
        "--quiet", action="store_true", help="do not print each event as a readable line"
    )


def run(args: argparse.Namespace) -> int:
    config_path = args.config or str(CONFIG_DIR / "sim.toml")
    scenario = scenario_path(args.scenario).resolve()
    overrides = [f"camera.scenario={scenario}", *args.overrides]
    if args.realtime:
        overrides.append("service.clock=monotonic")
    if args.events:
        overrides.append(f"logging.event_log={Path(args.events).resolve()}")
    if args.video:
        overrides.append(f"view.video={Path(args.video).resolve()}")
    if not args.quiet:
        overrides.append("logging.echo_events=true")
    overrides += record_override(args)
    config = load(config_path, overrides)
    if config is None:
        return EXIT_USAGE
    started = time.perf_counter()
    code = run_app(config)
    print(f"simulated {scenario.name} in {time.perf_counter() - started:.1f} s of real time")
    return code
