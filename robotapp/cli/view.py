"""``robotapp view RECORDING --out FILE.mp4``: run a recording through the perception
pipeline and draw each frame, what the robot sees and decides, into a video (extra 'view';
docs/view.md; robotapp/tools/replay.py)."""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from robotapp.cli.common import EXIT_OK, EXIT_USAGE, Subparsers, fail, proposals_config
from robotapp.resources import SHIPPED_MODEL

NAME = "view"


def add_parser(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        NAME,
        help="draw what the robot sees and decides, frame by frame, into a video (extra 'view')",
        description="Run a recording through the perception pipeline and draw each frame: "
        "the depth image with proposals, detections and tracks beside a map with the "
        "robot, the area of interest, tracks, goals and routes (docs/view.md).",
    )
    parser.add_argument(
        "recording",
        metavar="RECORDING",
        help="a recording, a scenario file or a MobilityAids folder",
    )
    parser.add_argument(
        "--events",
        default=None,
        metavar="EVENTS.jsonl",
        help="the app's event log: the guidance state, decision and last spoken line",
    )
    parser.add_argument(
        "--events-offset",
        type=float,
        default=0.0,
        metavar="S",
        help="move the frames this many seconds later against the events (default 0: a "
        "recording the app made lines up by its app_t0, any other puts its first frame at "
        "the 'started' event)",
    )
    parser.add_argument(
        "--config",
        default=None,
        metavar="FILE",
        help="take [perception], [tracking], [guidance] and [navigation] from this configuration",
    )
    parser.add_argument(
        "--model",
        default=None,
        metavar="FILE",
        help="ONNX detector (default: [perception] model of --config, else models/detector.onnx)",
    )
    parser.add_argument("--out", required=True, metavar="FILE.mp4", help="the video (H.264)")


def run(args: argparse.Namespace) -> int:
    try:
        from robotapp.tools.replay import replay
    except ImportError as exc:  # the extra 'view' (MissingExtraError says what to install)
        return fail(str(exc))
    from robotapp.behaviors.guidance import GuidanceConfig
    from robotapp.perception.pipeline import ProposalPipelineConfig
    from robotapp.tools.progress import Progress
    from robotapp.view.errors import ViewError

    options = ProposalPipelineConfig(model="")
    tracking = guidance = navigation = None
    if args.config:
        config = proposals_config(args.config)
        if config is None:
            return EXIT_USAGE
        options, tracking = config.perception.options, config.tracking
        navigation = config.navigation
        if isinstance(config.guidance.options, GuidanceConfig):  # else: the defaults' area
            guidance = config.guidance.options
    model = args.model or options.model or str(SHIPPED_MODEL)
    if not Path(model).is_file():
        return fail(f"detector model {model}: no such file")
    options = dataclasses.replace(options, model=str(Path(model).resolve()))
    out = Path(args.out)
    if out.suffix.lower() != ".mp4":
        return fail(f"--out {out}: the video must be an .mp4 file")
    started = time.perf_counter()
    try:
        frames = replay(
            args.recording,
            out,
            args.events,
            perception=options,
            tracking=tracking,
            guidance=guidance,
            navigation=navigation,
            events_offset_s=args.events_offset,
            progress=Progress("view").update,
        )
    except (ViewError, ImportError) as exc:  # bad input, or the extra is missing
        return fail(str(exc))
    print(f"{out}: {frames} frames in {time.perf_counter() - started:.1f} s")
    return EXIT_OK
