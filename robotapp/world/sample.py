"""The built-in sample recording: a small corridor scene rendered analytically.

It lets ``robotapp run --config config/dry-run.toml`` replay real-looking depth
frames with no download and no other step: the app calls
:func:`ensure_sample_recording` when the playback camera's ``path`` is empty. It is
a stand-in until the synthetic world renderer (``specs/scenario.md``) exists,
which will write richer recordings in the same format.

The scene, in the world frame (REP 103, which is also the base frame: the robot
stands still at the origin, odometry 0, 0, 0): a floor at z = 0, side walls at
y = +-2.5 m and an end wall at x = 9 m (all 2.5 m high), a cart (a 0.6 x 0.6 x
0.9 m box) standing at (4, -1.6), and one person, an upright cylinder of radius
0.2 m and height 1.75 m, walking at constant speed from (6, 0.5) to (2, 0),
towards the camera. The camera is the Kinect v2's registered qHD depth
(:meth:`Intrinsics.kinect2_qhd`) 1.0 m above the floor, level (pitch 0), at 15
frames/s for 6 s (90 frames). One ray per pixel is cast with numpy; depth gets
Gaussian noise of sigma = 1.5 mm * z^2 (fixed seed), readings beyond 8 m or
closer than 0.5 m are dropped, and the 100 px bands at the left and right edges
carry no depth, as in registered qHD. Generation is deterministic: the same
version gives the same bytes.

Each frame's ``truth`` is this sample's own simple ground truth:
``{"people": [{"id": 1, "class": "pedestrian", "world": [x, y]}]}``, the centre of
the cylinder on the floor in the world frame (m). The synthetic renderer will
write a richer ground truth.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robotapp.common.geometry import base_from_optical
from robotapp.common.types import CameraMount, Intrinsics, Pose2D
from robotapp.drivers.playback.recording import META_FILE, RecordingWriter

# Bump when the scene or the rendering changes: the cache folder is keyed by it.
SAMPLE_VERSION = "v1"
SAMPLE_FPS = 15.0
SAMPLE_FRAMES = 90
SAMPLE_SEED = 20170904

ROOM_HALF_WIDTH = 2.5
ROOM_END_X = 9.0
ROOM_START_X = -2.0
WALL_HEIGHT = 2.5
CART_CENTER = (4.0, -1.6)
CART_SIZE = (0.6, 0.6, 0.9)
PERSON_START = (6.0, 0.5)
PERSON_END = (2.0, 0.0)
PERSON_RADIUS = 0.2
PERSON_HEIGHT = 1.75
NOISE_PER_M2 = 0.0015  # sigma = 1.5 mm * z^2
MIN_RANGE = 0.5
MAX_RANGE = 8.0
BLANK_COLUMNS = 100

_STALE_TMP_S = 3600.0  # a temporary folder this old is from an interrupted generation


def default_cache_dir() -> Path:
    """Where generated data is cached: $ROBOTAPP_CACHE, else $CACHE_DIRECTORY (set by
    systemd's CacheDirectory=; the first of several), else $XDG_CACHE_HOME/robotapp
    (if absolute), else ~/.cache/robotapp."""
    if os.environ.get("ROBOTAPP_CACHE"):
        return Path(os.environ["ROBOTAPP_CACHE"])
    if os.environ.get("CACHE_DIRECTORY"):
        return Path(os.environ["CACHE_DIRECTORY"].split(":")[0])
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    if xdg and Path(xdg).is_absolute():
        return Path(xdg) / "robotapp"
    return Path.home() / ".cache" / "robotapp"


def ensure_sample_recording(cache_dir: Path) -> Path:
    """The sample recording's folder under ``cache_dir``, generated on first use.

    The folder is named after :data:`SAMPLE_VERSION`. It is rendered into a
    temporary folder beside it and renamed into place, so it either exists
    complete or not at all: a concurrent generation loses the race harmlessly, an
    interrupted one leaves only a temporary folder (removed by a later call once
    stale). Takes a few seconds the first time.
    """
    cache_dir = Path(cache_dir)
    target = cache_dir / f"sample-recording-{SAMPLE_VERSION}"
    if (target / META_FILE).is_file():
        return target
    cache_dir.mkdir(parents=True, exist_ok=True)
    _remove_stale_temporaries(cache_dir)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=cache_dir))
    try:
        tmp.chmod(0o755)  # mkdtemp makes it private; the cache is not secret
        write_sample_recording(tmp)
        try:
            tmp.rename(target)
        except OSError:
            if not (target / META_FILE).is_file():
                raise
            # another process finished first: its copy is identical
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return target


def write_sample_recording(path: Path) -> None:
    """Render the sample into ``path`` (an empty or missing folder)."""
    intrinsics = Intrinsics.kinect2_qhd()
    mount = CameraMount(z=1.0, pitch=0.0)
    scene = _Scene(intrinsics, mount)
    rng = np.random.default_rng(SAMPLE_SEED)
    source = (
        f"robotapp built-in sample {SAMPLE_VERSION}: analytic corridor with one walking person "
        "(robotapp.world.sample)"
    )
    # Render frame k + 1 in a worker thread while frame k is encoded and written (numpy
    # and open3d release the GIL); one worker draws the noise in frame order.
    with (
        RecordingWriter(path, intrinsics, mount, SAMPLE_FPS, source) as writer,
        ThreadPoolExecutor(max_workers=1) as pool,
    ):
        pending = pool.submit(scene.render, person_position(0), rng)
        for k in range(SAMPLE_FRAMES):
            person = person_position(k)
            depth = pending.result()
            if k + 1 < SAMPLE_FRAMES:
                pending = pool.submit(scene.render, person_position(k + 1), rng)
            truth = {
                "people": [
                    {
                        "id": 1,
                        "class": "pedestrian",
                        "world": [round(person[0], 6), round(person[1], 6)],
                    }
                ]
            }
            writer.write(depth, stamp=k / SAMPLE_FPS, odom=Pose2D(), truth=truth)


def person_position(k: int) -> tuple[float, float]:
    """World (x, y) of the person's centre in frame k: a straight walk at constant speed."""
    f = k / (SAMPLE_FRAMES - 1)
    return (
        PERSON_START[0] + f * (PERSON_END[0] - PERSON_START[0]),
        PERSON_START[1] + f * (PERSON_END[1] - PERSON_START[1]),
    )


@dataclass
class _Rays:
    origin: np.ndarray  # (3,) camera centre in the world
    d: np.ndarray  # (3, H, W) ray directions in the world, scaled so optical z = 1


class _Scene:
    """Ray caster: depth along the optical axis = the ray parameter t, since each
    ray's direction has optical z component 1."""

    def __init__(self, intrinsics: Intrinsics, mount: CameraMount) -> None:
        self.intrinsics = intrinsics
        self.rays = _camera_rays(intrinsics, mount)
        self.static = self._static_depth()

    def render(self, person: tuple[float, float], rng: np.random.Generator) -> np.ndarray:
        """Depth (float32 m, 0 = none) with the person at ``person``, noise from ``rng``."""
        z = np.minimum(self.static, _cylinder(self.rays, person, PERSON_RADIUS, PERSON_HEIGHT))
        noise = rng.standard_normal(z.shape, dtype=np.float32)
        with np.errstate(invalid="ignore"):
            z = (z + noise * (NOISE_PER_M2 * z * z)).astype(np.float32)
            z[~((z >= MIN_RANGE) & (z <= MAX_RANGE))] = 0.0  # also the inf of no hit
        z[:, :BLANK_COLUMNS] = 0.0
        z[:, z.shape[1] - BLANK_COLUMNS :] = 0.0
        return z

    def _static_depth(self) -> np.ndarray:
        r = self.rays
        h, w = WALL_HEIGHT, ROOM_HALF_WIDTH
        x_range, y_range, z_range = (ROOM_START_X, ROOM_END_X), (-w, w), (0.0, h)
        floor = _plane(r, 2, 0.0, {0: x_range, 1: y_range})
        left = _plane(r, 1, w, {0: x_range, 2: z_range})
        right = _plane(r, 1, -w, {0: x_range, 2: z_range})
        end = _plane(r, 0, ROOM_END_X, {1: y_range, 2: z_range})
        cx, cy = CART_CENTER
        sx, sy, sz = CART_SIZE
        cart = _box(r, (cx - sx / 2, cy - sy / 2, 0.0), (cx + sx / 2, cy + sy / 2, sz))
        return np.minimum.reduce([floor, left, right, end, cart])


def _camera_rays(intrinsics: Intrinsics, mount: CameraMount) -> _Rays:
    u = np.arange(intrinsics.width, dtype=np.float64)
    v = np.arange(intrinsics.height, dtype=np.float64)
    uu, vv = np.meshgrid((u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy)
    optical = np.stack([uu, vv, np.ones_like(uu)])  # x right, y down, z forward
    rotation, origin = base_from_optical(mount)
    d = np.einsum("ij,jhw->ihw", rotation, optical)
    return _Rays(origin=origin, d=d)


def _plane(
    rays: _Rays, axis: int, value: float, bounds: dict[int, tuple[float, float]]
) -> np.ndarray:
    """t where rays meet the plane coordinate[axis] = value inside ``bounds``; inf elsewhere."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (value - rays.origin[axis]) / rays.d[axis]
    hit = np.isfinite(t) & (t > 0)
    for other, (lo, hi) in bounds.items():
        c = rays.origin[other] + t * rays.d[other]
        hit &= (c >= lo) & (c <= hi)
    return np.where(hit, t, np.inf)


def _box(rays: _Rays, lo: tuple[float, float, float], hi: tuple[float, float, float]) -> np.ndarray:
    """t of the first hit on an axis-aligned box (slab method); inf where missed."""
    t_near = np.full(rays.d.shape[1:], -np.inf)
    t_far = np.full(rays.d.shape[1:], np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for axis in range(3):
            t1 = (lo[axis] - rays.origin[axis]) / rays.d[axis]
            t2 = (hi[axis] - rays.origin[axis]) / rays.d[axis]
            t_near = np.maximum(t_near, np.nan_to_num(np.minimum(t1, t2), nan=-np.inf))
            t_far = np.minimum(t_far, np.nan_to_num(np.maximum(t1, t2), nan=np.inf))
    hit = (t_near <= t_far) & (t_near > 0)
    return np.where(hit, t_near, np.inf)


def _cylinder(rays: _Rays, center: tuple[float, float], radius: float, height: float) -> np.ndarray:
    """t of the first hit on an upright cylinder standing on the floor (side and top); inf
    where missed."""
    ox = rays.origin[0] - center[0]
    oy = rays.origin[1] - center[1]
    dx, dy, dz = rays.d
    a = dx * dx + dy * dy
    b = 2.0 * (dx * ox + dy * oy)
    c = ox * ox + oy * oy - radius * radius
    disc = b * b - 4.0 * a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        t_side = (-b - np.sqrt(disc)) / (2.0 * a)
        z = rays.origin[2] + t_side * dz
        side = (disc >= 0) & (t_side > 0) & (z >= 0) & (z <= height)
        t_top = (height - rays.origin[2]) / dz
        tx = ox + t_top * dx
        ty = oy + t_top * dy
        top = np.isfinite(t_top) & (t_top > 0) & (tx * tx + ty * ty <= radius * radius)
    return np.minimum(np.where(side, t_side, np.inf), np.where(top, t_top, np.inf))


def _remove_stale_temporaries(cache_dir: Path) -> None:
    now = time.time()
    for tmp in cache_dir.glob(".sample-recording-*.tmp"):
        try:
            if tmp.is_dir() and now - tmp.stat().st_mtime > _STALE_TMP_S:
                shutil.rmtree(tmp, ignore_errors=True)
        except OSError:
            pass
