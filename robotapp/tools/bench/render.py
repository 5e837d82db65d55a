"""Render benchmark: ``bench_render()`` times :class:`~robotapp.world.render.DepthRenderer`
(meant for a ``robotapp bench`` command; also ``python -m robotapp.tools.bench.render``)."""

from __future__ import annotations

import math
import time

import numpy as np

from robotapp.common.classes import PERSON_CLASSES
from robotapp.common.types import Pose2D
from robotapp.world.bodies import person_mesh
from robotapp.world.render import DepthRenderer
from robotapp.world.spec import BoxSpec, PersonState, SensorSpec, WallSpec


def bench_render(n_frames: int = 30, noise: str = "kinect2") -> dict[str, float]:
    """Time :meth:`DepthRenderer.render` at 960x540: a corridor (two walls, an end
    wall), three boxes, five people (one per class) walking, the robot driving.

    Returns frames, mean / median / p90 / max milliseconds per frame, fps, rays per
    frame, the triangle count of the people, and the mean milliseconds of the stages
    of :attr:`DepthRenderer.timings` (static_ms, people_ms, depth_ms, truth_ms); the
    first (template-building) frame is not counted.
    """
    sensor = SensorSpec(mount_pitch_deg=5.0, noise=noise)
    walls = (
        WallSpec((-2.0, 2.0), (14.0, 2.0)),
        WallSpec((-2.0, -2.0), (14.0, -2.0)),
        WallSpec((14.0, -2.0), (14.0, 2.0)),
    )
    boxes = (
        BoxSpec((5.0, -1.6), (0.6, 0.6, 0.9)),
        BoxSpec((8.0, 1.5), (1.0, 0.5, 1.2), 0.3),
        BoxSpec((3.0, 1.6), (0.5, 0.5, 0.8)),
    )
    renderer = DepthRenderer(sensor, walls, boxes, seed=1)
    starts = [(2.5, 0.8), (3.5, -0.6), (5.0, 0.3), (6.5, -1.0), (4.2, 1.3)]

    def people(k: int) -> list[PersonState]:
        t = k / 15.0
        out = []
        for i, (cls, (x, y)) in enumerate(zip(PERSON_CLASSES, starts, strict=True)):
            speed = 0.5 + 0.15 * i
            heading = math.pi if i % 2 else 0.5 * math.pi
            d = speed * t
            px, py = x + d * math.cos(heading), y + 0.2 * d * math.sin(heading)
            phase = (d / 1.05) % 1.0
            out.append(PersonState(i + 1, cls, px, py, heading, speed, phase, 1.6 + 0.05 * i, i))
        return out

    times = []
    stages: dict[str, list[float]] = {}
    tris = 0
    for k in range(n_frames + 1):
        robot = Pose2D(0.02 * k, 0.0, 0.01 * k)
        ppl = people(k)
        t0 = time.perf_counter()
        renderer.render(robot, ppl, k)
        if k:
            times.append(time.perf_counter() - t0)
            for name, sec in renderer.timings.items():
                stages.setdefault(name, []).append(sec)
        tris = sum(len(person_mesh(p)[1]) for p in ppl)
    ms = np.array(times) * 1e3
    return {
        "frames": float(n_frames),
        "mean_ms": float(ms.mean()),
        "median_ms": float(np.median(ms)),
        "p90_ms": float(np.percentile(ms, 90)),
        "max_ms": float(ms.max()),
        "fps": float(1e3 / ms.mean()),
        "rays": float(renderer.grid.rows * renderer.grid.cols),
        "person_triangles": float(tris),
        **{f"{name}_ms": float(np.mean(v) * 1e3) for name, v in stages.items()},
    }


if __name__ == "__main__":  # python -m robotapp.tools.bench.render
    for key, value in bench_render().items():
        print(f"{key:>18}: {value:.2f}")
