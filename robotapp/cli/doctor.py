"""``robotapp doctor --config FILE``: check each configured device once (camera, base,
speech, model) without moving the robot; robotapp/runtime/doctor.py does the checks.

Each check prints one line, ``OK   NAME: ...`` or ``FAIL NAME: what -> how to fix``, on
stdout; so does a configuration that does not load (``FAIL config: ...``, exit 2). The
drivers' own log lines (warnings and worse) say the same things as the check lines, so
they are held back while a check runs: after a check that passed they follow its line on
stderr, after one that failed they are dropped (its FAIL line says what went wrong).
``--verbose`` prints them all on stderr as they happen instead."""

from __future__ import annotations

import argparse
import logging
import math
import sys

from robotapp.cli import common
from robotapp.cli.common import EXIT_FAILURE, EXIT_OK, EXIT_USAGE, Subparsers, fail
from robotapp.cli.run import add_config_argument, config_argument

NAME = "doctor"

LOG_FORMAT = "%(levelname)s %(name)s: %(message)s"


def add_parser(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        NAME,
        help="check each configured device once (camera, base, speech, model; no motion "
        "unless --motion-check)",
        description="Try each device of the configuration once and say, one line each, "
        "what works and how to fix what does not: one valid frame from the camera, "
        "odometry, bumper and one zero-velocity command from and to the base (the robot "
        "never moves, unless --motion-check), the test phrase through the speaker, the "
        "detector model on a dummy input. Exit status 0 when every check passed, 1 when "
        "one failed, 2 for a configuration or usage error.",
    )
    add_config_argument(parser)
    parser.add_argument("--quiet-speech", action="store_true", help="do not speak the test phrase")
    parser.add_argument(
        "--motion-check",
        action="store_true",
        help="also check the drive's speed profile: drives about 0.15 m straight ahead at "
        "0.1 m/s and compares the odometry with the command (keep the way clear)",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="longest wait for each device (default 10 s)",
    )
    parser.add_argument(
        "--verbose",
        action="store_true",
        help="print the drivers' own warnings on stderr as they happen (by default they "
        "are held back: a failed check's line already says what went wrong)",
    )


class _HeldLog(logging.Handler):
    """Log records held back until the line of the check they happened in is out."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.setFormatter(logging.Formatter(LOG_FORMAT))
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)

    def pass_on(self, show: bool) -> None:
        """Print the held records on stderr (``show``) or drop them."""
        records, self.records = self.records, []
        for record in records if show else ():
            print(self.format(record), file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    import asyncio

    from robotapp.runtime.config import ConfigError, load_config
    from robotapp.runtime.doctor import CheckResult, run_checks  # imports the drivers

    if not (args.timeout > 0 and math.isfinite(args.timeout)):
        return fail(f"--timeout must be > 0 seconds, got {args.timeout}")
    path = config_argument(args)
    if path is None:
        return EXIT_USAGE
    try:
        config = load_config(common.config_path(path), args.overrides)
    except ConfigError as exc:
        print(
            f"FAIL config: {exc} -> fix the file; robotapp check-config --config FILE shows "
            "every option with its documentation",
            flush=True,
        )
        return EXIT_USAGE
    held = _HeldLog()
    handler = logging.StreamHandler(sys.stderr) if args.verbose else held
    handler.setFormatter(logging.Formatter(LOG_FORMAT))
    logging.basicConfig(level=logging.WARNING, handlers=[handler], force=True)

    def report(result: CheckResult) -> None:
        print(result.line(), flush=True)
        held.pass_on(show=result.ok)

    report(CheckResult("config", True, f"{config.source} validates"))
    results = asyncio.run(
        run_checks(
            config,
            timeout_s=args.timeout,
            quiet_speech=args.quiet_speech,
            report=report,
            motion_check=args.motion_check,
        )
    )
    held.pass_on(show=True)
    failed = [r.name for r in results if not r.ok]
    print(
        f"{len(results) - len(failed)} of {len(results)} device checks passed"
        + (f"; failed: {', '.join(failed)}" if failed else ""),
        flush=True,
    )
    return EXIT_FAILURE if failed else EXIT_OK
