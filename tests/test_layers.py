"""The layering of DESIGN.md, checked on the source: each layer imports only those below it."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def imports_of(folder: str) -> dict[str, set[str]]:
    """file -> the top-level-qualified modules it imports."""
    found: dict[str, set[str]] = {}
    for path in sorted((ROOT / folder).rglob("*.py")):
        names: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module)
        found[str(path.relative_to(ROOT))] = names
    return found


def offenders(folder: str, forbidden: tuple[str, ...]) -> list[str]:
    return [
        f"{file} imports {name}"
        for file, names in imports_of(folder).items()
        for name in sorted(names)
        if any(name == f or name.startswith(f + ".") for f in forbidden)
    ]


def test_drivers_import_nothing_above_them() -> None:
    assert offenders("drivers", ("robotapp", "behaviors")) == []


def test_perception_has_no_asyncio_files_sockets_or_clocks() -> None:
    forbidden = (
        "asyncio",
        "socket",
        "robotapp.runtime.app",
        "robotapp.cli",
        "behaviors",
        "drivers.clock",
        "drivers.factory",
        "threading",
    )
    assert offenders("robotapp/perception", forbidden) == []
    # time: only the performance counter, for stage timings (no decision reads a clock)
    for path in sorted((ROOT / "robotapp/perception").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                assert "time" not in [a.name for a in node.names], path
            if isinstance(node, ast.ImportFrom) and node.module == "time":
                assert [a.name for a in node.names] == ["perf_counter"], path


def test_behaviours_do_not_touch_drivers_internals_or_the_composition() -> None:
    forbidden = (
        "drivers.factory",
        "drivers.playback",
        "drivers.sim",
        "drivers.speech",
        "robotapp.runtime.app",
        "robotapp.cli",
        "robotapp.runtime.config",
        "asyncio",
        "socket",
    )
    assert offenders("behaviors", forbidden) == []


def test_tools_do_not_import_the_live_loop() -> None:
    assert (
        offenders("robotapp/datasets", ("robotapp.runtime.app", "robotapp.cli", "behaviors")) == []
    )


def test_training_is_a_tool_outside_the_live_loop() -> None:
    forbidden = ("robotapp.runtime.app", "robotapp.cli", "behaviors", "drivers.factory", "asyncio")
    assert offenders("robotapp/train", forbidden) == []
    # torch is optional (extra 'train'): only the training package and the CLI's lazy
    # import of it may need it
    for folder in (
        "drivers",
        "behaviors",
        "robotapp/perception",
        "robotapp/datasets",
        "robotapp/evaluation",
    ):
        assert offenders(folder, ("torch", "robotapp.tools.train")) == [], folder


def test_the_operator_view_draws_and_serves_but_never_drives() -> None:
    """robotapp/view: called by the composition (app, cli) and the replay; it reads
    behaviours' config and perception's types, but never the loop, the drivers' factory or
    a driver of its own (it sends nothing to the robot)."""
    forbidden = (
        "robotapp.runtime.app",
        "robotapp.cli",
        "drivers.factory",
        "drivers.robotino",
        "asyncio",
    )
    found = offenders("robotapp/view", forbidden)
    # the benchmark alone runs a client event loop (it is a tool run by hand, not the app)
    assert [f for f in found if not f.startswith("robotapp/tools/bench/view.py")] == []
