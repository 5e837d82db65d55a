"""``robotapp config list`` and ``robotapp config show NAME``: the configurations and
scenarios the package ships, by name.

``list`` names the built-in configurations (usable as ``--config NAME``), scenarios
(usable as ``robotapp simulate NAME``) and the other files a deployment installs (the
systemd unit, the udev rules); ``show NAME`` prints one as shipped, to start a
deployment's own: ``robotapp config show robot > robot.toml``,
``robotapp config show robotapp.service > /etc/systemd/system/robotapp.service``.
"""

from __future__ import annotations

import argparse
import sys

from robotapp.cli.common import EXIT_OK, Subparsers, fail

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
    show.add_argument("name", metavar="NAME", help="a name or file from `robotapp config list`")


def run(args: argparse.Namespace) -> int:
    from robotapp.resources import builtin_configs, builtin_scenarios, shipped_files

    configs, scenarios = builtin_configs(), builtin_scenarios()
    others = {
        name: path
        for name, path in shipped_files().items()
        if path not in configs.values() and path not in scenarios.values()
    }
    if args.action == "list":
        width = max(len(n) for n in [*configs, *scenarios, *others])
        for title, table in (
            ("configurations (robotapp run --config NAME):", configs),
            ("scenarios (robotapp simulate NAME):", scenarios),
            ("files (robotapp config show NAME > DESTINATION):", others),
        ):
            print(title)
            for name, path in table.items():
                print(f"  {name:<{width}}  {path}")
        return EXIT_OK
    name = args.name
    path = (
        others.get(name)
        or configs.get(name.removesuffix(".toml"))
        or scenarios.get(name.removesuffix(".toml"))
    )
    if path is None:
        known = ", ".join([*configs, *scenarios, *others])
        return fail(f"no built-in configuration, scenario or file {args.name!r}; known: {known}")
    sys.stdout.write(path.read_text(encoding="utf-8"))
    return EXIT_OK
