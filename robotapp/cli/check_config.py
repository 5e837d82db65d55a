"""``robotapp check-config --config FILE [--set SECTION.KEY=VALUE ...]``: validate a
configuration and print it resolved, every option with its documentation (exit 2 when it
is wrong: every input that ``robotapp run`` would fail on is checked, docs/hardware.md "Bad
inputs"). ``robotapp check-config FILE`` is the same."""

from __future__ import annotations

import argparse
import sys

from robotapp.cli.common import EXIT_OK, EXIT_USAGE, Subparsers, load
from robotapp.cli.run import add_config_argument, config_argument

NAME = "check-config"


def add_parser(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        NAME,
        help="validate a configuration and print it resolved",
        description="Validate a configuration (with its --set overrides) exactly as "
        "'robotapp run' would (the detector model and the tracking parameters are opened "
        "and checked, output paths checked without writing anything), then print every "
        "section and option resolved, with its default and its documentation. A problem "
        "gives one line naming the file (or the --set), the key, the value and what is "
        "wrong or allowed, and exit status 2.",
    )
    add_config_argument(parser)


def run(args: argparse.Namespace) -> int:
    from robotapp.runtime.config import render_config

    path = config_argument(args)
    if path is None:
        return EXIT_USAGE
    config = load(path, args.overrides)
    if config is None:
        return EXIT_USAGE
    sys.stdout.write(render_config(config))
    return EXIT_OK
