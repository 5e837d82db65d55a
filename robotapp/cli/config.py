"""``robotapp config list`` and ``robotapp config show NAME``: the configurations and
scenarios the package ships, by name.

``list`` names the built-in configurations (usable as ``--config NAME``) and scenarios
(usable as ``robotapp simulate NAME``); ``show NAME`` prints one as shipped, to start a
deployment's own: ``robotapp config show robot > robot.toml``.
"""

from __future__ import annotations

import argparse
import sys

from robotapp.cli.common import EXIT_OK, EXIT_USAGE, Subparsers, fail

NAME = "config"


def add_parser(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        NAME,
        help="list the built-in configurations and scenarios, or print one",
        description="The configurations and scenarios shipped with robotapp, by name: "
        "`robotapp run --config NAME`, `robotapp simulate NAME`; `show` prints one to start "
        "your own (robotapp config show robot > robot.toml).",
    )
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    actions.add_parser(
        "list",
        help="the built-in configurations and scenarios",
        description="List the built-in configurations and scenarios with their files.",
    )
    show = actions.add_parser(
        "show",
        help="print a built-in configuration or scenario",
        description="Print a built-in configuration (or scenario) as shipped, e.g. to start "
        "a deployment's own: robotapp config show robot > robot.toml",
    )
    show.add_argument("name", metavar="NAME", help="a name from `robotapp config list`")


def run(args: argparse.Namespace) -> int:
    from robotapp.resources import builtin_configs, builtin_scenarios

    configs, scenarios = builtin_configs(), builtin_scenarios()
    if args.action == "list":
        width = max(len(n) for n in [*configs, *scenarios])
        print("configurations (robotapp run --config NAME):")
        for name, path in configs.items():
            print(f"  {name:<{width}}  {path}")
        print("scenarios (robotapp simulate NAME):")
        for name, path in scenarios.items():
            print(f"  {name:<{width}}  {path}")
        return EXIT_OK
    name = args.name.removesuffix(".toml")
    path = configs.get(name) or scenarios.get(name)
    if path is None:
        known = ", ".join([*configs, *scenarios])
        return fail(f"no built-in configuration or scenario {args.name!r}; known: {known}")
    sys.stdout.write(path.read_text(encoding="utf-8"))
    return EXIT_OK if path.is_file() else EXIT_USAGE
