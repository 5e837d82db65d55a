"""The rooms of docs/architecture.md, checked on the source: each imports only what its
room may (every import counts, also one inside a function)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: room -> its folder
ROOMS = {
    "common": "robotapp/common",
    "drivers": "drivers",
    "world": "robotapp/world",
    "perception": "robotapp/perception",
    "behaviors": "behaviors",
    "view": "robotapp/view",
    "runtime": "robotapp/runtime",
    "tools": "robotapp/tools",
    "cli": "robotapp/cli",
}
#: the modules of each room, as imported (drivers/ and behaviors/ install as robotapp.drivers
#: and robotapp.behaviors: setup.py)
MODULES = {
    room: folder.replace("/", ".") if folder.startswith("robotapp") else f"robotapp.{folder}"
    for room, folder in ROOMS.items()
}


def imports_of(folder: str) -> dict[str, set[str]]:
    """file -> the absolute modules it imports (``from a.b import c`` counts a.b and a.b.c)."""
    found: dict[str, set[str]] = {}
    for path in sorted((ROOT / folder).rglob("*.py")):
        names: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module)
                names.update(f"{node.module}.{alias.name}" for alias in node.names)
        found[str(path.relative_to(ROOT))] = names
    return found


def _within(name: str, prefixes: tuple[str, ...]) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def offenders(folder: str, forbidden: tuple[str, ...], allowed: tuple[str, ...] = ()) -> list[str]:
    """Imports from ``folder`` of a ``forbidden`` module that no ``allowed`` prefix covers."""
    return [
        f"{file} imports {name}"
        for file, names in imports_of(folder).items()
        for name in sorted(names)
        if _within(name, forbidden) and not _within(name, allowed)
    ]


def project_imports_outside(folder: str, allowed: tuple[str, ...]) -> list[str]:
    """Imports of the project's own modules from ``folder`` outside ``allowed``."""
    return offenders(folder, ("robotapp", "drivers", "behaviors"), allowed)


def test_no_module_imports_drivers_or_behaviors_as_top_level_packages() -> None:
    for folder in ("robotapp", "drivers", "behaviors", "tests"):
        assert offenders(folder, ("drivers", "behaviors")) == [], folder


def test_the_shared_vocabulary_imports_nothing_of_the_project() -> None:
    assert project_imports_outside("robotapp/common", (MODULES["common"],)) == []


def test_drivers_import_only_the_vocabulary_and_the_sim_drivers_the_world() -> None:
    found = project_imports_outside("drivers", (MODULES["drivers"], MODULES["common"]))
    # the sim drivers (camera and base of the simulated world) sit on the world
    assert [f for f in found if not f.startswith("drivers/sim/") or "robotapp.world" not in f] == []


def test_the_world_uses_only_the_vocabulary_and_the_recording_format() -> None:
    allowed = (MODULES["world"], MODULES["common"], "robotapp.drivers.playback.recording")
    assert project_imports_outside("robotapp/world", allowed) == []


def test_perception_has_no_asyncio_files_sockets_clocks_drivers_or_tools() -> None:
    allowed = (MODULES["perception"], MODULES["common"])
    assert project_imports_outside("robotapp/perception", allowed) == []
    assert offenders("robotapp/perception", ("asyncio", "socket", "threading", "torch")) == []
    # time: only the performance counter, for stage timings (no decision reads a clock)
    for path in sorted((ROOT / "robotapp/perception").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                assert "time" not in [a.name for a in node.names], path
            if isinstance(node, ast.ImportFrom) and node.module == "time":
                assert [a.name for a in node.names] == ["perf_counter"], path


def test_behaviors_see_estimates_and_the_vocabulary_never_drivers_or_the_runtime() -> None:
    allowed = (MODULES["behaviors"], MODULES["common"], "robotapp.perception.types")
    assert project_imports_outside("behaviors", allowed) == []
    assert offenders("behaviors", ("asyncio", "socket")) == []


def test_the_operator_view_draws_and_serves_but_never_drives() -> None:
    """robotapp/view: called by the runtime; it reads behaviours' config and perception's
    types, but never the runtime, the tools or a driver (it sends nothing to the robot)."""
    allowed = (MODULES["view"], MODULES["common"], MODULES["perception"], MODULES["behaviors"])
    assert project_imports_outside("robotapp/view", allowed) == []


def test_the_runtime_never_imports_the_tools_or_the_cli() -> None:
    assert offenders("robotapp/runtime", (MODULES["tools"], MODULES["cli"], "torch")) == []


def test_the_tools_never_import_the_cli() -> None:
    assert offenders("robotapp/tools", (MODULES["cli"],)) == []


def test_torch_is_imported_by_the_training_tool_alone() -> None:
    """torch is the optional extra 'train': only robotapp/tools/train may import it."""
    for folder in [*ROOMS.values(), "robotapp"]:
        found = offenders(folder, ("torch",))
        assert [f for f in found if not f.startswith("robotapp/tools/train/")] == [], folder


def test_every_python_file_of_the_package_is_in_a_room() -> None:
    roomed = tuple(f + "/" for f in ROOMS.values())
    loose = {"robotapp/__init__.py", "robotapp/__main__.py", "robotapp/resources.py"}
    files = [
        str(p.relative_to(ROOT))
        for folder in ("robotapp", "drivers", "behaviors")
        for p in (ROOT / folder).rglob("*.py")
    ]
    assert [f for f in files if not f.startswith(roomed) and f not in loose] == []
