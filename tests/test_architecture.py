"""What docs/architecture.md promises of the code's shape: small functions, a live path
without tools or torch, and one frame's way through at most 15 files (the ones it names)."""

from __future__ import annotations

import ast
import asyncio
import re
import subprocess
import sys
import threading
from pathlib import Path
from types import FrameType
from typing import Any

from robotapp.behaviors.behavior import Decision
from robotapp.common.types import DepthFrame, Velocity
from robotapp.drivers.robotino.fake_rest_server import FakeRobotino
from robotapp.perception.types import PeopleEstimate
from robotapp.runtime.app import App
from robotapp.runtime.config import load_config
from robotapp.runtime.systemd import Notifier

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("robotapp", "drivers", "behaviors")


def test_no_function_is_longer_than_100_lines() -> None:
    long = []
    for folder in PACKAGES:
        for path in sorted((ROOT / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                    lines = node.end_lineno - node.lineno + 1  # type: ignore[operator]
                    if lines > 100:
                        long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} {lines}")
    assert long == []


def test_the_run_path_imports_no_tool_no_torch_and_no_view() -> None:
    """What `robotapp run --config config/dry-run.toml` imports, up to a built App: no
    tool, no torch, and of the operator view only its options (the view is imported when
    ``[view]`` asks for it)."""
    code = (
        "import sys; from robotapp.cli import main; import robotapp.cli.run; "
        "from robotapp.runtime.app import App; "
        "from robotapp.runtime.config import load_config; "
        "App(load_config('config/dry-run.toml')); "
        "bad = sorted(m for m in sys.modules if m == 'torch' or m.startswith("
        "('torch.', 'robotapp.tools', 'robotapp.view.', 'cv2', 'foxglove')) "
        "and m != 'robotapp.view.config'); print(bad)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]"


#: the types that carry one frame's content from the camera to the base
CARRIERS = (DepthFrame, PeopleEstimate, Decision, Velocity)


class FramePath:
    """A profiler hook (every thread) that records the project files whose functions take
    or give back a carrier (a depth frame, its estimate, the decision, the velocity), or
    hand a velocity command to a base (``set_velocity``)."""

    def __init__(self) -> None:
        self.files: set[str] = set()
        self.roots = tuple(str(ROOT / p) + "/" for p in PACKAGES)

    def __call__(self, frame: FrameType, event: str, arg: Any) -> None:
        if event not in ("call", "return"):
            return
        filename = frame.f_code.co_filename
        if not filename.startswith(self.roots):
            return
        carried = event == "return" and isinstance(arg, CARRIERS)
        if event == "call":
            carried = frame.f_code.co_name == "set_velocity" or any(
                isinstance(v, CARRIERS) for v in frame.f_locals.values()
            )
        if carried:
            self.files.add(str(Path(filename).relative_to(ROOT)))


def documented_frame_path() -> list[str]:
    """The files of docs/architecture.md's table "One frame's way" (first column)."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    section = text.split("## One frame's way", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"^\| \d+ \| `([^`]+)` \|", section, flags=re.M)


def test_one_frame_from_the_playback_camera_to_the_rest_base_crosses_the_documented_files(
    tmp_path: Path,
) -> None:
    documented = documented_frame_path()
    assert 0 < len(documented) <= 15
    with FakeRobotino() as robot:
        config = load_config(
            ROOT / "config" / "dry-run.toml",
            [
                "camera.pace=fast",
                "base.kind=robotino_rest",
                f"base.url={robot.url}",
                "guidance.kind=guidance",
                "service.max_runtime_s=3",
            ],
        )
        app = App(config, notifier=Notifier({}))
        path = FramePath()
        threading.setprofile(path)
        sys.setprofile(path)
        try:
            code = asyncio.run(app.run())
        finally:
            sys.setprofile(None)
            threading.setprofile(None)  # type: ignore[arg-type]
    assert code == 0
    assert app.worker.stats.processed > 0 and app.governor.sent > 0
    traced = sorted(path.files)
    assert set(traced) <= set(documented), traced
    # the way's main stops are all on it
    for stop in (
        "drivers/playback/camera.py",
        "robotapp/runtime/worker.py",
        "robotapp/perception/pipeline.py",
        "robotapp/runtime/governor.py",
        "drivers/robotino/rest.py",
    ):
        assert stop in traced, (stop, traced)
