"""The command line: ``robotapp run``, ``robotapp check-config``, ``--version``.

Exit codes: 0 clean, 1 runtime failure, 2 configuration or usage error.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import os
import sys

from robotapp import __version__
from robotapp.config import AppConfig, ConfigError, load_config, render_config

EXIT_OK, EXIT_FAILURE, EXIT_USAGE = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse exits 2 on usage errors, as we want
        self.print_usage(sys.stderr)
        self.exit(EXIT_USAGE, f"robotapp: error: {message}\n")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="robotapp",
        description="People and mobility-aid perception and guidance for a hospital Robotino.",
    )
    parser.add_argument("--version", action="version", version=f"robotapp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    def add_config_args(p: argparse.ArgumentParser, positional: bool) -> None:
        if positional:
            p.add_argument("config", metavar="FILE", help="configuration file (TOML)")
        else:
            p.add_argument(
                "--config",
                required=True,
                metavar="FILE",
                help="configuration file (TOML), e.g. config/dry-run.toml",
            )
        p.add_argument(
            "--set",
            action="append",
            default=[],
            metavar="SECTION.KEY=VALUE",
            dest="overrides",
            help="override one option (repeatable)",
        )

    run = sub.add_parser("run", help="run the robot app (drivers from the configuration)")
    add_config_args(run, positional=False)
    check = sub.add_parser("check-config", help="validate a configuration and print it resolved")
    add_config_args(check, positional=True)
    return parser


def setup_logging(level: str) -> None:
    """Log lines to stdout; no timestamps under systemd (journald adds its own)."""
    fmt = "%(levelname)s %(name)s: %(message)s"
    if not os.environ.get("JOURNAL_STREAM"):
        fmt = "%(asctime)s.%(msecs)03d " + fmt
    logging.basicConfig(
        stream=sys.stdout, level=level.upper(), format=fmt, datefmt="%H:%M:%S", force=True
    )


def _load(path: str, overrides: list[str]) -> AppConfig | None:
    try:
        return load_config(path, overrides)
    except ConfigError as exc:
        print(f"robotapp: configuration error: {exc}", file=sys.stderr)
        return None


def _run(config: AppConfig) -> int:
    from robotapp.app import App  # imports the drivers: only when running

    setup_logging(config.logging.level)
    try:
        app = App(config)
    except ConfigError as exc:
        print(f"robotapp: configuration error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except Exception as exc:
        logging.getLogger("robotapp").error("cannot build the app: %s", exc)
        return EXIT_FAILURE
    return asyncio.run(app.run())


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.command is None:
        _parser().print_help()
        return EXIT_USAGE
    config = _load(args.config, args.overrides)
    if config is None:
        return EXIT_USAGE
    if args.command == "check-config":
        sys.stdout.write(render_config(config))
        return EXIT_OK
    return _run(config)


if __name__ == "__main__":
    sys.exit(main())
