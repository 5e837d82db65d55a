"""What the command modules share: the parser class that exits 2 on usage errors, the
``--config``/``--set`` arguments, the logging setup, the exit codes, loading a configuration
with a clear error, and opening labelled data for the tools.

Nothing here imports the app, its configuration, a tool or torch when imported: those come
inside the functions that need them, so ``robotapp --help`` stays light.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeAlias

if TYPE_CHECKING:
    from robotapp.runtime.config import AppConfig

EXIT_OK, EXIT_FAILURE, EXIT_USAGE = 0, 1, 2

#: What ``add_parser`` of a command module receives (``ArgumentParser.add_subparsers()``).
Subparsers: TypeAlias = "argparse._SubParsersAction[argparse.ArgumentParser]"


class Parser(argparse.ArgumentParser):
    """The parser of ``robotapp`` and of each command."""

    def error(self, message: str) -> None:  # argparse exits 2 on usage errors, as we want
        self.print_usage(sys.stderr)
        self.exit(EXIT_USAGE, f"robotapp: error: {message}\n")


def add_overrides(parser: argparse.ArgumentParser) -> None:
    """``--set SECTION.KEY=VALUE`` (repeatable) into ``args.overrides``."""
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        dest="overrides",
        help="override one option (repeatable)",
    )


def add_config_args(parser: argparse.ArgumentParser, positional: bool) -> None:
    """The configuration file (``FILE`` or a required ``--config FILE``) and ``--set``."""
    if positional:
        parser.add_argument("config", metavar="FILE", help="configuration file (TOML)")
    else:
        parser.add_argument(
            "--config",
            required=True,
            metavar="FILE",
            help="configuration file (TOML), e.g. config/dry-run.toml",
        )
    add_overrides(parser)


def setup_logging(level: str) -> None:
    """Log lines to stdout; no timestamps under systemd (journald adds its own)."""
    fmt = "%(levelname)s %(name)s: %(message)s"
    if not os.environ.get("JOURNAL_STREAM"):
        fmt = "%(asctime)s.%(msecs)03d " + fmt
    logging.basicConfig(
        stream=sys.stdout, level=level.upper(), format=fmt, datefmt="%H:%M:%S", force=True
    )


def fail(message: str, kind: str = "error") -> int:
    """Print ``robotapp: <kind>: <message>`` to stderr; the usage exit status (2)."""
    print(f"robotapp: {kind}: {message}", file=sys.stderr)
    return EXIT_USAGE


def load(path: str, overrides: list[str]) -> AppConfig | None:
    """The configuration at ``path`` with ``overrides``; None (the error printed) when it
    does not load."""
    from robotapp.runtime.config import ConfigError, load_config

    try:
        return load_config(path, overrides)
    except ConfigError as exc:
        fail(str(exc), "configuration error")
        return None


def proposals_config(path: str) -> AppConfig | None:
    """The app configuration at ``path`` for a tool that runs the paper's pipeline: None
    (the error printed) when it does not load or its ``[perception] kind`` is not
    "proposals"."""
    config = load(path, [])
    if config is None:
        return None
    if config.perception.kind != "proposals":
        fail(f'{path}: [perception] kind must be "proposals"')
        return None
    return config


def open_sources(names: list[str], image_set: str | None, option: str = "") -> list[Any] | None:
    """The labelled frame sources of ``names`` (recordings, folders above them, MobilityAids
    folders, scenarios); None (the error printed) when one is missing or does not open.
    ``option`` (e.g. "--data"): the option named in the errors, with the path."""
    from robotapp.tools.evaluation.run import expand_input, open_source
    from robotapp.world.sample import default_cache_dir

    cache = default_cache_dir()
    sources: list[Any] = []
    for name in names:
        path = Path(name)
        where = f"{option} {path}" if option else str(path)
        if not path.exists():
            fail(f"{where}: no such recording, dataset or scenario")
            return None
        try:
            sources.extend(open_source(p, image_set, cache) for p in expand_input(path))
        except ValueError as exc:  # RecordingError, DatasetError, ScenarioError
            fail(f"{where}: {exc}" if option else str(exc))
            return None
    return sources
