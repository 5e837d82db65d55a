"""``robotapp synth SCENARIO -o DIR``: render a scenario open loop into a recording (or the
MobilityAids layout) in a new folder (robotapp/tools/datasets/synth.py)."""

from __future__ import annotations

import argparse
from pathlib import Path

from robotapp.cli.common import EXIT_OK, Subparsers, fail

NAME = "synth"


def add_parser(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        NAME,
        help="render a scenario open loop into a recording",
        description="Render a scenario (docs/scenario-format.md) open loop, frame by "
        "frame, into a new folder: the project's recording format with the ground truth in "
        "every frame (docs/recording-format.md), or the MobilityAids dataset layout. The "
        "robot follows the scenario's [robot] path; follow_robot people stay where they "
        "are. Prints the frames per second; a bad scenario exits 2 naming the key.",
    )
    parser.add_argument(
        "scenario", metavar="SCENARIO", help="scenario file (TOML, docs/scenario-format.md)"
    )
    parser.add_argument("-o", "--out", required=True, metavar="DIR", help="output folder (new)")
    parser.add_argument(
        "--format",
        choices=("recording", "mobilityaids"),
        default="recording",
        help="the project's recording format (default) or the MobilityAids layout",
    )


def run(args: argparse.Namespace) -> int:
    from robotapp.tools.datasets.synth import MobilityAidsSink, RecordingSink, synthesise
    from robotapp.tools.progress import Progress
    from robotapp.world.scenario import ScenarioError, load_scenario

    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as exc:
        return fail(str(exc), "scenario error")
    out = Path(args.out)
    if out.exists() and any(out.iterdir()):
        return fail(f"{out} exists and is not empty")
    sink = (
        MobilityAidsSink(out, scenario)
        if args.format == "mobilityaids"
        else RecordingSink(out, scenario)
    )
    stats = synthesise(scenario, sink, Progress(f"synth {scenario.name}").update)
    print(
        f"{out}: {stats.frames} frames of {scenario.name!r} in {stats.seconds:.1f} s "
        f"({stats.fps:.1f} frames/s, rendering {1e3 * stats.render_s / max(stats.frames, 1):.0f}"
        " ms/frame)"
    )
    return EXIT_OK
