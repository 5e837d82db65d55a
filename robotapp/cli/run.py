"""``robotapp run --config FILE [--set SECTION.KEY=VALUE ...] [--record DIR]``: the robot
app, with the drivers the configuration names, until it stops (exit 0), fails (1) or the
configuration or scenario is wrong (2). ``robotapp run FILE`` is the same; ``--record DIR``
is ``--set camera.record=DIR`` (every frame the camera delivered, recorded into a new
subfolder of DIR: robotapp/runtime/recorder.py).

The configuration argument of ``run``, ``check-config`` and ``doctor`` is defined here
(:func:`add_config_argument`, :func:`config_argument`): the documented form is
``--config FILE``; a positional ``FILE`` is accepted by all three as well."""

from __future__ import annotations

import argparse
import asyncio
import logging
from pathlib import Path
from typing import TYPE_CHECKING

from robotapp.cli import common
from robotapp.cli.common import EXIT_FAILURE, EXIT_USAGE, Subparsers, add_overrides, fail

if TYPE_CHECKING:
    from robotapp.runtime.config import AppConfig

NAME = "run"

DESCRIPTION = (
    "Run the robot app: the camera, base and speaker the configuration names, the "
    "perception worker, the behaviour and the motion governor, until it is stopped "
    "(SIGTERM, SIGINT, SIGHUP, SIGQUIT: zero velocity first; the end of a recording or "
    "[service] max_runtime_s). Exit status 0 "
    "on a clean stop, 1 on a runtime failure, 2 for a configuration error. Use "
    "'robotapp check-config --config FILE' to see every option."
)


def add_config_argument(parser: argparse.ArgumentParser) -> None:
    """The configuration file, ``--config FILE`` or (the same) a positional ``FILE``, and
    ``--set``; :func:`config_argument` gives the one named."""
    parser.add_argument(
        "--config",
        default=None,
        metavar="FILE",
        help="configuration file (TOML), e.g. config/dry-run.toml",
    )
    parser.add_argument(
        "config_file",
        nargs="?",
        default=None,
        metavar="FILE",
        help="the same as --config FILE (either form may be used)",
    )
    add_overrides(parser)


def config_argument(args: argparse.Namespace) -> str | None:
    """The configuration named by ``--config FILE`` or ``FILE``; None (the error printed)
    when there is none, or two different ones."""
    given = [name for name in (args.config, args.config_file) if name]
    if not given:
        fail("a configuration file is needed: --config FILE (e.g. config/dry-run.toml)")
        return None
    if len(given) == 2 and given[0] != given[1]:
        fail(f"two configuration files given ({given[0]} and {given[1]}): give one")
        return None
    return given[0]


def add_parser(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        NAME, help="run the robot app (drivers from the configuration)", description=DESCRIPTION
    )
    add_config_argument(parser)
    add_record_argument(parser)


def add_record_argument(parser: argparse.ArgumentParser) -> None:
    """``--record DIR`` (``run``, ``simulate``): :func:`record_override` makes it the
    ``--set camera.record=DIR`` it stands for."""
    parser.add_argument(
        "--record",
        default=None,
        metavar="DIR",
        help="record every frame the camera delivers, with odometry, the velocity command and "
        "(simulated) ground truth, into a new subfolder of DIR named by the UTC start time "
        "(same as --set camera.record=DIR; docs/recording-format.md)",
    )


def record_override(args: argparse.Namespace) -> list[str]:
    """``["camera.record=/abs/DIR"]`` for ``--record DIR`` (after the --set options, so it
    wins), else nothing."""
    return [f"camera.record={Path(args.record).resolve()}"] if args.record else []


def run(args: argparse.Namespace) -> int:
    path = config_argument(args)
    if path is None:
        return EXIT_USAGE
    config = common.load(path, [*args.overrides, *record_override(args)])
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
