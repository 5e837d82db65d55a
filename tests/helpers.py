"""Helpers shared by the tests."""

from __future__ import annotations

import asyncio
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: Real depth frames held beside the checkout (never copied into it; see each test's skip
#: reason): ``$ROBOTAPP_REALDATA``, else ../shared/realdata.
REALDATA = Path(os.environ.get("ROBOTAPP_REALDATA", ROOT.parent / "shared" / "realdata"))

#: A small sensor (a fifth of qHD) for scenario files in tests: fast to render.
SMALL_SENSOR = """
[sensor]
width = 192
height = 108
fx = 108.1372
fy = 108.1372
cx = 95.95
cy = 53.95
"""


def run_robotapp(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    """``python -m robotapp ARGS`` from the project root, output captured."""
    return subprocess.run(
        [sys.executable, "-m", "robotapp", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


class ManualClock:
    """A clock the test moves by hand: ``t`` is now; ``sleep`` advances it and yields once."""

    def __init__(self, start: float = 100.0) -> None:
        self.t = start

    def now(self) -> float:
        return self.t

    async def sleep(self, seconds: float) -> None:
        self.t += max(0.0, seconds)
        await asyncio.sleep(0)
