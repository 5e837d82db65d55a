"""``robotapp doctor --config FILE``: check each configured device once (camera, base,
speech, model) without moving the robot; robotapp/runtime/doctor.py does the checks."""

from __future__ import annotations

import argparse

from robotapp.cli.common import Subparsers, add_config_args

NAME = "doctor"


def add_parser(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        NAME, help="check each configured device once (camera, base, speech, model; no motion)"
    )
    add_config_args(parser, positional=False)
    parser.add_argument("--quiet-speech", action="store_true", help="do not speak the test phrase")
    parser.add_argument(
        "--timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="longest wait for each device (default 10 s)",
    )


def run(args: argparse.Namespace) -> int:
    from robotapp.runtime.doctor import doctor_main  # imports the drivers: only when run

    return doctor_main(args)
