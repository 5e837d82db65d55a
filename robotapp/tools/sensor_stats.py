"""Depth-sensor statistics of a set of frames, real or rendered, to put the two side by side.

``python -m robotapp.tools.sensor_stats DIR --fx 525`` measures the 16-bit depth images
(mm, 0 = no reading; ``*.png`` / ``*.pgm``, searched recursively, 8-bit masks skipped)
under DIR; ``--render CAMERA`` measures frames our world renders with that camera
(:data:`robotapp.world.sensor_models.CAMERAS`) in random training scenes instead.
Depth is rounded to whole millimetres first (as a real sensor's and our recordings' PNGs).
The figures (docs/simulation.md, "Sensor models") are:

- **Planes** (floor and walls): up to three planes by RANSAC in inverse depth, where a
  plane is linear in the pixel coordinates, 1/z = a u + b v + c (so no intrinsics are
  needed to find it, and a fixed tolerance in 1/z is one growing with z^2 in z). The
  normal in the optical frame is n ~ (a fx, b fy, a cx + b cy + c); a plane with
  |n_y| > 0.8 |n| is floor, else wall. Per 0.5 m bin of z: the robust std of the residual
  z - 1 / (a u + b v + c) (1.4826 x median absolute deviation) and the quantisation step
  (the median gap between the distinct depths measured in the bin).
- **Dropout against incidence**: inside each plane's region (its inlier mask closed
  with a 5x5 square) the fraction of pixels without a reading, per bin of the angle
  between the ray and the plane's normal.
- **Edges** (rows and columns): pixel i is an edge pixel when its neighbours k = 3 away,
  on both sides, have readings differing by d > max(0.3 m, 0.1 z_near) and the surfaces
  beyond them are flat (each differs from the next pixel out by less than 0.1 d: a step,
  not a slope such as the far floor); it is *flying*
  when its own reading is between them with 15 % of d to spare on each side, a *hole*
  when it has none. Reported: flying and hole fractions of the edge pixels.
- **Holes**: the fraction of pixels without a reading; the sizes of their 8-connected
  components; along rows, the runs of missing pixels between two readings that differ by
  more than the edge jump and at least MIN_SHADOW = 3 px long (shadows; shorter ones are
  edge holes): how many lie left and right of the nearer side, their
  median length, and the baseline that length gives a structured-light sensor,
  b = length / (fx (1 / z_near - 1 / z_far)) (the projector's offset from the camera).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np
from scipy import ndimage

from robotapp.tools.datasets.random_scenes import random_scene
from robotapp.world.motion import PeopleMotion, robot_pose_open_loop
from robotapp.world.noise import SensorNoise, ToFNoise, edge_band_px
from robotapp.world.render import DepthRenderer
from robotapp.world.sensor_models import CAMERAS, camera

Z_BINS_M = tuple(np.round(np.arange(0.5, 8.01, 0.5), 2))
ANGLE_BINS_DEG = (0.0, 30.0, 50.0, 60.0, 70.0, 80.0, 90.0)
INV_TOL = 0.004  # RANSAC inlier tolerance on 1/z (1/m): 4 mm at 1 m, 6.4 cm at 4 m
EDGE_K = 3
MIN_PLANE_FRACTION = 0.03
MIN_SHADOW = 3  # px: shorter runs beside a depth step are edge holes, not shadows


@dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics of the frames measured (px)."""

    fx: float
    fy: float
    cx: float
    cy: float


@dataclass
class SensorStats:
    """The figures of one set of frames (module docstring); lists are per bin."""

    frames: int = 0
    pixels: int = 0
    holes: int = 0
    noise: dict[str, dict[float, list[float]]] = field(default_factory=dict)  # kind->z->res
    levels: dict[str, dict[float, list[np.ndarray]]] = field(default_factory=dict)
    angle_hits: np.ndarray = field(default_factory=lambda: np.zeros(len(ANGLE_BINS_DEG) - 1))
    angle_miss: np.ndarray = field(default_factory=lambda: np.zeros(len(ANGLE_BINS_DEG) - 1))
    edge_pixels: int = 0
    edge_flying: int = 0
    edge_holes: int = 0
    hole_sizes: list[int] = field(default_factory=list)
    shadow_left: int = 0  # shadow runs left of the nearer side
    shadow_right: int = 0
    shadow_lengths: list[int] = field(default_factory=list)
    shadow_baselines: list[float] = field(default_factory=list)


def load_frames(folder: Path) -> list[np.ndarray]:
    """The 16-bit depth images under ``folder`` (recursively, sorted), in metres."""
    if not folder.is_dir():
        raise ValueError(f"{folder}: no such folder")
    out = []
    for path in sorted(p for p in folder.rglob("*") if p.suffix.lower() in (".png", ".pgm")):
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if image is None or image.dtype != np.uint16 or image.ndim != 2:
            continue  # masks, colour images
        out.append(image.astype(np.float32) / 1000.0)
    if not out:
        raise ValueError(f"{folder}: no 16-bit depth images (*.png, *.pgm) found")
    return out


def fit_plane_inverse(
    u: np.ndarray, v: np.ndarray, w: np.ndarray, rng: np.random.Generator, iters: int = 200
) -> tuple[np.ndarray, np.ndarray] | None:
    """RANSAC of w = 1/z = a u + b v + c on samples; (a, b, c) and the inlier mask."""
    n = len(w)
    if n < 50:
        return None
    design = np.stack([u, v, np.ones_like(u)], axis=1)
    best, best_count = None, 0
    picks = rng.integers(0, n, (iters, 3))
    for pick in picks:
        try:
            coef = np.linalg.solve(design[pick], w[pick])
        except np.linalg.LinAlgError:
            continue
        count = int((np.abs(design @ coef - w) < INV_TOL).sum())
        if count > best_count:
            best, best_count = coef, count
    if best is None:
        return None
    inl = np.abs(design @ best - w) < INV_TOL
    coef = np.linalg.lstsq(design[inl], w[inl], rcond=None)[0]
    return coef, np.abs(design @ coef - w) < INV_TOL


def _planes(
    z: np.ndarray, camera: Camera, rng: np.random.Generator
) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Up to three planes of the frame: (kind, coefficients, full-size inlier mask)."""
    h, w = z.shape
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float32)
    free = z > 0
    total = int(free.sum())
    out = []
    for _ in range(3):
        idx = np.flatnonzero(free.ravel())
        if len(idx) < max(200, MIN_PLANE_FRACTION * total):
            break
        sub = idx[rng.permutation(len(idx))[:4000]]
        fit = fit_plane_inverse(uu.ravel()[sub], vv.ravel()[sub], 1.0 / z.ravel()[sub], rng)
        if fit is None:
            break
        coef = fit[0]
        with np.errstate(divide="ignore"):
            pred = coef[0] * uu + coef[1] * vv + coef[2]
            inl = free & (np.abs(pred - 1.0 / np.where(free, z, 1.0)) < INV_TOL)
        if inl.sum() < max(200, MIN_PLANE_FRACTION * total):
            break
        normal = np.array(
            [
                coef[0] * camera.fx,
                coef[1] * camera.fy,
                coef[0] * camera.cx + coef[1] * camera.cy + coef[2],
            ]
        )
        kind = "floor" if abs(normal[1]) > 0.8 * np.linalg.norm(normal) else "wall"
        out.append((kind, coef, inl))
        free &= ~inl
    return out


def _plane_figures(
    z: np.ndarray, camera: Camera, stats: SensorStats, rng: np.random.Generator
) -> None:
    h, w = z.shape
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float32)
    for kind, coef, inl in _planes(z, camera, rng):
        pred = 1.0 / (coef[0] * uu[inl] + coef[1] * vv[inl] + coef[2])
        zi = z[inl]
        bins = np.digitize(zi, Z_BINS_M)
        for b in np.unique(bins):
            if b == 0 or b >= len(Z_BINS_M):
                continue
            key = float(Z_BINS_M[b - 1])
            stats.noise.setdefault(kind, {}).setdefault(key, []).extend((zi - pred)[bins == b])
            stats.levels.setdefault(kind, {}).setdefault(key, []).append(np.unique(zi[bins == b]))
        region = ndimage.binary_closing(inl, np.ones((5, 5), bool)) & (inl | (z <= 0))
        normal = np.array(
            [
                coef[0] * camera.fx,
                coef[1] * camera.fy,
                coef[0] * camera.cx + coef[1] * camera.cy + coef[2],
            ]
        )
        dirs = np.stack(
            [(uu - camera.cx) / camera.fx, (vv - camera.cy) / camera.fy, np.ones_like(uu)], -1
        )
        cos = np.abs(dirs[region] @ normal) / (
            np.linalg.norm(dirs[region], axis=1) * np.linalg.norm(normal)
        )
        angle = np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))
        miss = z[region] <= 0
        stats.angle_hits += np.histogram(angle[~miss], ANGLE_BINS_DEG)[0]
        stats.angle_miss += np.histogram(angle[miss], ANGLE_BINS_DEG)[0]


def _edge_figures(z: np.ndarray, stats: SensorStats) -> None:
    k = EDGE_K
    for arr in (z, z.T):
        a, b, c = arr[:, 1 : -2 * k - 1], arr[:, 2 * k + 1 : -1], arr[:, k + 1 : -k - 1]
        a_out, b_out = arr[:, : -2 * k - 2], arr[:, 2 * k + 2 :]
        near, far = np.minimum(a, b), np.maximum(a, b)
        d = far - near
        flat = (np.abs(a - a_out) < 0.1 * d) & (np.abs(b - b_out) < 0.1 * d)
        edge = (near > 0) & (a_out > 0) & (b_out > 0) & flat & (d > np.maximum(0.3, 0.1 * near))
        margin = 0.15 * d
        flying = edge & (c > near + margin) & (c < far - margin)
        stats.edge_pixels += int(edge.sum())
        stats.edge_flying += int(flying.sum())
        stats.edge_holes += int((edge & (c <= 0)).sum())


def _hole_figures(z: np.ndarray, camera: Camera, stats: SensorStats) -> None:
    missing = z <= 0
    stats.pixels += z.size
    stats.holes += int(missing.sum())
    labels, n = ndimage.label(missing, np.ones((3, 3), bool))
    if n:
        stats.hole_sizes.extend(np.bincount(labels.ravel())[1:].tolist())
    pad = np.pad(missing, ((0, 0), (1, 1)), constant_values=False).astype(np.int8)
    step = np.diff(pad, axis=1)
    rows_s, starts = np.nonzero(step == 1)
    _, ends = np.nonzero(step == -1)  # run covers starts .. ends - 1
    ok = (starts > 0) & (ends < z.shape[1])
    rows_s, starts, ends = rows_s[ok], starts[ok], ends[ok]
    left, right = z[rows_s, starts - 1], z[rows_s, np.minimum(ends, z.shape[1] - 1)]
    near, far = np.minimum(left, right), np.maximum(left, right)
    jump = (near > 0) & (far - near > np.maximum(0.3, 0.1 * near)) & (ends - starts >= MIN_SHADOW)
    length = (ends - starts)[jump]
    stats.shadow_left += int((jump & (right < left)).sum())  # nearer side on the right
    stats.shadow_right += int((jump & (left < right)).sum())
    stats.shadow_lengths.extend(length.tolist())
    disparity = camera.fx * (1.0 / near[jump] - 1.0 / far[jump])
    stats.shadow_baselines.extend((length / disparity).tolist())


def measure(frames: Iterable[np.ndarray], camera: Camera, seed: int = 0) -> SensorStats:
    """The figures (module docstring) of depth frames in metres (0 = no reading)."""
    stats = SensorStats()
    rng = np.random.default_rng(seed)
    for depth in frames:
        z = np.round(np.asarray(depth, dtype=np.float64) * 1000.0) / 1000.0
        if z.ndim != 2:
            raise ValueError(f"frame {stats.frames}: expected a 2-D depth image, got {z.shape}")
        stats.frames += 1
        _plane_figures(z, camera, stats, rng)
        _edge_figures(z, stats)
        _hole_figures(z, camera, stats)
    return stats


def summary(stats: SensorStats, min_samples: int = 200) -> dict[str, object]:
    """The figures as plain numbers: noise and step (mm) per plane kind and z bin, dropout
    per angle bin, edge, hole and shadow figures."""
    noise: dict[str, dict[str, tuple[float, float, int]]] = {}
    for kind, by_z in stats.noise.items():
        for zb, res in sorted(by_z.items()):
            r = np.asarray(res)
            if len(r) < min_samples:
                continue
            std = 1.4826 * float(np.median(np.abs(r - np.median(r))))
            gaps = [np.diff(lv) for lv in stats.levels[kind][zb] if len(lv) > 1]
            gap = np.concatenate(gaps) if gaps else np.zeros(1)
            step = float(np.median(gap[gap > 0])) if (gap > 0).any() else 0.0
            noise.setdefault(kind, {})[f"{zb:.1f}-{zb + 0.5:.1f}"] = (
                round(std * 1e3, 1),
                round(step * 1e3, 1),
                len(r),
            )
    seen = stats.angle_hits + stats.angle_miss
    dropout = {
        f"{ANGLE_BINS_DEG[i]:.0f}-{ANGLE_BINS_DEG[i + 1]:.0f}": round(
            float(stats.angle_miss[i] / seen[i]), 3
        )
        for i in range(len(seen))
        if seen[i] >= min_samples
    }
    sizes = np.asarray(stats.hole_sizes or [0])
    shadows = stats.shadow_left + stats.shadow_right
    return {
        "frames": stats.frames,
        "noise_mm": noise,
        "dropout_by_angle": dropout,
        "edge_pixels": stats.edge_pixels,
        "flying_fraction": round(stats.edge_flying / max(stats.edge_pixels, 1), 3),
        "edge_hole_fraction": round(stats.edge_holes / max(stats.edge_pixels, 1), 3),
        "hole_fraction": round(stats.holes / max(stats.pixels, 1), 3),
        "hole_components_per_frame": round(len(stats.hole_sizes) / max(stats.frames, 1), 1),
        "hole_size_median_px": float(np.median(sizes)),
        "hole_size_p90_px": float(np.percentile(sizes, 90)),
        "shadow_runs": shadows,
        "shadow_left_of_near_fraction": round(stats.shadow_left / max(shadows, 1), 3),
        "shadow_length_median_px": float(np.median(stats.shadow_lengths or [0])),
        "shadow_baseline_median_m": round(float(np.median(stats.shadow_baselines or [0])), 4),
    }


#: The Kinect v2 model as it was before the models were fitted (docs/simulation.md):
#: 35 % flying and 15 % missing edge samples, sigma 1.5 mm z^2, no multipath, no
#: materials (still :class:`ToFNoise`'s defaults); the "before" column of the comparison.
LEGACY_KINECT2 = ToFNoise()


def legacy_model(camera_name: str) -> ToFNoise:
    """What the renderer gave that camera before the sensor models: the legacy Kinect v2
    model, without the qHD bands for any other camera."""
    return (
        LEGACY_KINECT2
        if camera_name == "kinect2_qhd"
        else replace(LEGACY_KINECT2, band_fraction=0.0)
    )


def rendered_frames(
    camera_name: str,
    frames: int,
    seed: int = 0,
    noise: SensorNoise | None = None,
    crops: bool = False,
) -> tuple[list[np.ndarray], Camera]:
    """``frames`` frames of random training scenes (:func:`random_scene`, frame 0 of scenes
    0 .. frames - 1) seen by the camera, with its sensor model or ``noise``; each at the
    sensor's own resolution (every ``native_step``-th pixel: the Kinect v2's 512x424 in its
    upsampled qHD) and
    without the edge bands (real frames and crops have none), and those pixels' intrinsics.
    ``crops``: instead of whole frames, each person's visible box widened by half its width
    on each side (as the real Kinect v2 patches: a person with the floor and wall around;
    the principal point returned is then meaningless, as the patches')."""
    cam = camera(camera_name)
    out = []
    for i in range(frames):
        drawn = random_scene(seed, i, 1, cameras=(camera_name,))
        options = drawn.renderer_options()
        if noise is not None:
            options["noise"] = noise
        sc = drawn.scenario
        renderer = DepthRenderer(sc.sensor, sc.walls, sc.boxes, sc.seed, **options)  # type: ignore[arg-type]
        motion = PeopleMotion(sc, open_loop=True)
        robot = robot_pose_open_loop(sc.robot, 0.0)
        result = renderer.render(robot, motion.step(0.0, robot), 0)
        depth = result.depth_m
        band = edge_band_px(cam.width, renderer.noise.band_fraction)
        if not crops:
            out.append(depth[:: cam.native_step, band : cam.width - band : cam.native_step])
            continue
        for truth in result.truth:
            if truth.visible_box is None or truth.visible_fraction < 0.5:
                continue
            x0, y0, x1, y1 = truth.visible_box
            pad = (x1 - x0) // 2
            x0, x1 = max(x0 - pad, band), min(x1 + pad, cam.width - band - 1)
            if x1 - x0 >= 16 and y1 - y0 >= 32:
                out.append(depth[y0 : y1 + 1 : cam.native_step, x0 : x1 + 1 : cam.native_step])
    band = edge_band_px(cam.width, (noise or cam.noise).band_fraction)
    st = cam.native_step
    return out, Camera(cam.fx / st, cam.fy / st, (cam.cx - band) / st, cam.cy / st)


def report_lines(name: str, figures: dict[str, object]) -> list[str]:
    """The figures as text lines (noise: std / step mm and samples per z bin)."""
    lines = [f"## {name}: {figures['frames']} frames"]
    for kind, bins in figures["noise_mm"].items():  # type: ignore[attr-defined]
        cells = ", ".join(f"{zb} m: {std}/{step} ({n})" for zb, (std, step, n) in bins.items())
        lines.append(f"noise {kind} (std/step mm): {cells}")
    lines.append(f"dropout by incidence (deg): {figures['dropout_by_angle']}")
    keys = [k for k in figures if k not in ("frames", "noise_mm", "dropout_by_angle")]
    lines.extend(f"{k}: {figures[k]}" for k in keys)
    return lines


def main(argv: list[str] | None = None) -> int:
    """``python -m robotapp.tools.sensor_stats``: the figures of a folder or of rendered frames."""
    parser = argparse.ArgumentParser(
        prog="python -m robotapp.tools.sensor_stats", description=__doc__.split("\n")[0]
    )
    parser.add_argument("folder", nargs="?", help="folder of 16-bit depth images (mm)")
    parser.add_argument("--fx", type=float, default=525.0, help="focal length x (px; default 525)")
    parser.add_argument("--fy", type=float, help="focal length y (px; default fx)")
    parser.add_argument("--cx", type=float, help="principal point x (px; default the image centre)")
    parser.add_argument("--cy", type=float, help="principal point y (px; default the image centre)")
    parser.add_argument(
        "--render", metavar="CAMERA", help=f"measure rendered frames instead: {', '.join(CAMERAS)}"
    )
    parser.add_argument(
        "--legacy", action="store_true", help="with --render: the model before this one"
    )
    parser.add_argument("--frames", type=int, default=12, help="rendered frames (default 12)")
    parser.add_argument(
        "--crops", action="store_true", help="with --render: the people's boxes, not whole frames"
    )
    parser.add_argument("--seed", type=int, default=0, help="scene seed of the rendered frames")
    parser.add_argument("--json", metavar="OUT", help="also write the figures as JSON")
    args = parser.parse_args(argv)
    try:
        if args.render:
            frames, cam = rendered_frames(
                args.render,
                args.frames,
                args.seed,
                legacy_model(args.render) if args.legacy else None,
                args.crops,
            )
            name = f"rendered {args.render}" + (" (legacy model)" if args.legacy else "")
            if not frames:
                raise ValueError("no person crops in the rendered frames: render more")
        elif args.folder:
            frames = load_frames(Path(args.folder))
            h, w = frames[0].shape
            cx = (w - 1) / 2 if args.cx is None else args.cx
            cy = (h - 1) / 2 if args.cy is None else args.cy
            cam = Camera(args.fx, args.fy or args.fx, cx, cy)
            name = Path(args.folder).name
        else:
            parser.error("give a folder or --render CAMERA")
    except ValueError as exc:
        print(f"sensor_stats: {exc}", file=sys.stderr)
        return 2
    figures = summary(measure(frames, cam))
    print("\n".join(report_lines(name, figures)))
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
