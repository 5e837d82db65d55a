"""What the command modules share: the parser class that exits 2 on usage errors, the
``--config``/``--set`` arguments, the logging setup, the exit codes, loading a configuration
with a clear error, and opening labelled data for the tools.

Nothing here imports the app, its configuration, a tool or torch when imported: those come
inside the functions that need them, so ``robotapp --help`` stays light.
"""

from __future__ import annotations

import argparse
import logging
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
    """Log at ``level`` and above as ``LEVEL logger: message`` lines.

    In a terminal (or a pipe, a file): to stdout, each line starting with the time
    (``HH:MM:SS.mmm``). Under systemd, when ``JOURNAL_STREAM`` names stdout or stderr
    (:func:`robotapp.runtime.journal.journal_stream`): to that stream, without the time
    (journald adds its own), every line of a record (a traceback's too) starting with the
    record's syslog priority, ``<2>`` critical, ``<3>`` error, ``<4>`` warning, ``<6>``
    info, ``<7>`` debug, so that ``journalctl -p warning`` filters; Python warnings and
    uncaught exceptions are logged there as well (:func:`~robotapp.runtime.journal.
    log_to_journal`)."""
    from robotapp.runtime import journal

    stream = journal.journal_stream()
    if stream is not None:
        journal.log_to_journal(stream, level)
        return
    logging.basicConfig(
        stream=sys.stdout,
        level=level.upper(),
        format="%(asctime)s.%(msecs)03d " + journal.JOURNAL_FORMAT,
        datefmt="%H:%M:%S",
        force=True,
    )


def fail(message: str, kind: str = "error") -> int:
    """Print ``robotapp: <kind>: <message>`` to stderr (at priority error in the journal);
    the usage exit status (2)."""
    import logging

    from robotapp.runtime.journal import prefix

    print(f"{prefix(sys.stderr, logging.ERROR)}robotapp: {kind}: {message}", file=sys.stderr)
    return EXIT_USAGE


def config_path(name_or_path: str) -> Path:
    """A configuration file: ``name_or_path`` itself when it names a file (or looks like a
    path), else the built-in configuration of that name (``dry-run``, ``sim``, ``robot``:
    ``robotapp config list``)."""
    from robotapp.resources import builtin_configs

    path = Path(name_or_path)
    builtin = builtin_configs().get(name_or_path.removesuffix(".toml"))
    if path.exists() or builtin is None or len(path.parts) > 1:
        return path
    return builtin


def scenario_path(name_or_path: str) -> Path:
    """A scenario file: ``name_or_path`` itself when it names a file (or looks like a path
    with a folder), else the built-in scenario of that name (``walker_approaches``,
    ``guidance/walker``: ``robotapp config list``)."""
    from robotapp.resources import builtin_scenarios

    path = Path(name_or_path)
    builtin = builtin_scenarios().get(name_or_path.removesuffix(".toml"))
    return path if path.exists() or builtin is None else builtin


def load(path: str, overrides: list[str]) -> AppConfig | None:
    """The configuration ``path`` (a file, or a built-in configuration's name) with
    ``overrides``; None (the error printed) when it does not load."""
    from robotapp.runtime.config import ConfigError, load_config

    try:
        return load_config(config_path(path), overrides)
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
