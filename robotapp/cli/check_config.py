"""``robotapp check-config FILE [--set SECTION.KEY=VALUE ...]``: validate a configuration
and print it resolved, every option with its documentation (exit 2 when it is wrong)."""

from __future__ import annotations

import argparse
import sys

from robotapp.cli.common import EXIT_OK, EXIT_USAGE, Subparsers, add_config_args, load

NAME = "check-config"


def add_parser(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(NAME, help="validate a configuration and print it resolved")
    add_config_args(parser, positional=True)


def run(args: argparse.Namespace) -> int:
    from robotapp.runtime.config import render_config

    config = load(args.config, args.overrides)
    if config is None:
        return EXIT_USAGE
    sys.stdout.write(render_config(config))
    return EXIT_OK
