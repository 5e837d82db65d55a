"""The command line, ``robotapp COMMAND ...``; one module per command, named after it:

- ``run``: the robot app, with the drivers of the configuration (robotapp/cli/run.py);
  ``--config`` takes a file or a built-in configuration's name (``dry-run``, ``robot``).
- ``check-config``: validate a configuration and print it resolved, documented.
- ``config list`` / ``config show NAME``: the built-in configurations and scenarios.
- ``doctor``: check each configured device once (camera, base, speech, model; no motion).
- ``simulate``: the app closed loop in a scenario's simulated world, on virtual time.
- ``synth``: render a scenario open loop into a recording (or the MobilityAids layout).
- ``bench``: time the perception pipeline on synthetic qHD frames.
- ``evaluate``: score the pipeline on labelled data, as the paper (MAP, CLEAR MOT).
- ``estimate-params``: estimate the tracker's parameters (HMM, KF noise) from labelled data.
- ``train``: train the Fast R-CNN detector and export it to ONNX (extra 'train': torch).
- ``view``: draw what the robot sees and decides, frame by frame, into a video (extra 'view').
- ``detect RECORDING --out RESULTS.jsonl``: offline perception, one JSON line per frame.
- ``import SOURCE -o RECORDING``: a ROS bag or a folder of depth images into a recording.
- ``check-real DIR``: the detector and tracker on real depth frames, against the goals.
- ``dataset synth``: random simulated scenes into train/val/test splits.
- ``--version``: the version.

Exit codes: 0 clean, 1 runtime failure, 2 configuration or usage error.

A command module has ``NAME`` (the command word), ``add_parser(subparsers)`` (adds its
parser to ``robotapp``'s subparsers) and ``run(args) -> int`` (runs it on the parsed
arguments; ``args.argv`` holds the command line's words, without the program name; returns
the exit code). Importing one loads no tool, torch or operator view: the tool commands
import their tool modules inside ``run``. What they share is in robotapp/cli/common.py.
"""

from __future__ import annotations

import argparse
import sys

from robotapp import __version__
from robotapp.cli import (
    bench,
    check_config,
    check_real,
    config,
    dataset,
    detect,
    doctor,
    estimate_params,
    evaluate,
    import_cmd,
    run,
    simulate,
    synth,
    train,
    view,
)
from robotapp.cli.common import EXIT_USAGE, Parser

#: The commands, in the order ``robotapp --help`` lists them.
COMMANDS = (
    run,
    check_config,
    config,
    doctor,
    simulate,
    synth,
    bench,
    evaluate,
    estimate_params,
    train,
    view,
    detect,
    import_cmd,
    check_real,
    dataset,
)
_BY_NAME = {command.NAME: command for command in COMMANDS}


def build_parser() -> argparse.ArgumentParser:
    """``robotapp``'s parser: ``--version`` and each command's subparser."""
    parser = Parser(
        prog="robotapp",
        description="People and mobility-aid perception and guidance for a hospital Robotino.",
    )
    parser.add_argument("--version", action="version", version=f"robotapp {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for command in COMMANDS:
        command.add_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """``robotapp``: parse ``argv`` (default: ``sys.argv[1:]``), run the command; its exit
    code (2 with the help when no command is given)."""
    words = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    args = parser.parse_args(words)
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    args.argv = words
    return _BY_NAME[args.command].run(args)
