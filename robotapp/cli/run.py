"""``robotapp run --config FILE [--set SECTION.KEY=VALUE ...]``: the robot app, with the
drivers the configuration names, until it stops (exit 0), fails (1) or the configuration
or scenario is wrong (2)."""

from __future__ import annotations

import argparse
import asyncio
import logging
from typing import TYPE_CHECKING

from robotapp.cli import common
from robotapp.cli.common import EXIT_FAILURE, EXIT_USAGE, Subparsers, add_config_args, fail

if TYPE_CHECKING:
    from robotapp.runtime.config import AppConfig

NAME = "run"


def add_parser(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(NAME, help="run the robot app (drivers from the configuration)")
    add_config_args(parser, positional=False)


def run(args: argparse.Namespace) -> int:
    config = common.load(args.config, args.overrides)
    if config is None:
        return EXIT_USAGE
    return run_app(config)


def run_app(config: AppConfig) -> int:
    """Build the app of ``config`` and run it to its end (also ``robotapp simulate``)."""
    from robotapp.runtime.app import App  # imports the drivers: only when running
    from robotapp.runtime.config import ConfigError
    from robotapp.world.scenario import ScenarioError

    common.setup_logging(config.logging.level)  # looked up here: tests replace it
    try:
        app = App(config)
    except ScenarioError as exc:
        return fail(str(exc), "scenario error")
    except ConfigError as exc:
        return fail(str(exc), "configuration error")
    except Exception as exc:
        logging.getLogger("robotapp").error("cannot build the app: %s", exc)
        return EXIT_FAILURE
    return asyncio.run(app.run())
