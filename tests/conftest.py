"""Shared fixtures: a small recording, the project root, and a private cache folder."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from robotapp.common.types import CameraMount, Intrinsics, Pose2D
from robotapp.drivers.playback.recording import RecordingWriter

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True, scope="session")
def _private_cache(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Keep the tests' built-in sample out of the user's cache folder."""
    os.environ["ROBOTAPP_CACHE"] = str(tmp_path_factory.mktemp("cache"))


def write_small_recording(path: Path, frames: int = 30, fps: float = 15.0) -> Path:
    """A 64x48 recording: a floor-like ramp with a moving near blob, robot standing still."""
    intr = Intrinsics(width=64, height=48, fx=50.0, fy=50.0, cx=31.5, cy=23.5)
    with RecordingWriter(path, intr, CameraMount(z=1.0), fps, source="tests") as writer:
        for k in range(frames):
            depth = np.tile(np.linspace(4.0, 1.0, 48, dtype=np.float32)[:, None], (1, 64))
            depth[10:40, 20 + k % 20 : 28 + k % 20] = 2.0
            writer.write(depth, stamp=k / fps, odom=Pose2D(0.01 * k, 0.0, 0.0))
    return path


@pytest.fixture(scope="session")
def small_recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_small_recording(tmp_path_factory.mktemp("rec") / "small")
