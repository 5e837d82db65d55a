"""Local sliding templates and the dense sliding window baseline (paper III-A).

Templates, in the paper's symbols (a person of height h_p = 1.75 m and width
w_p = 0.4 m; sizes in metres at the segment's distance z, the optical z of its
centroid, projected with the pinhole model: width_px = fx W / z, height_px = fy H / z):

    T1: W = w_p,                       H = h_p         pedestrian, front views
    T2: W = w_p + 2 (1/3) w_p = 5/3 w_p,  H = h_p      side views, crutches / walker
    T3: W = w_p + 2 (2/3) w_p = 7/3 w_p,  H = h_p      side view, pushing a wheelchair
    T4: W = w_p,                       H = 3/4 h_p     wheelchair user (front)
    T5: W = 5/3 w_p,                   H = 3/4 h_p     wheelchair user (side)

("stretched with a factor of 1/3 to each side", "again with a factor of 2/3", "height
reduced by a factor of 1/4"). T4 and T5 keep their bottom edge on the floor: the height
is taken off the top.

Placement: every template's bottom edge is the image row of the floor point under
the segment's centroid (the centroid moved to the floor, z_base = 0, through the
camera mount, then projected); horizontally each template is centred at the
centroid's column u_c and slid to l positions symmetric around it with a stride of
n_s pixels:

    u_k = u_c + (k - (l - 1) / 2) n_s,   k = 0 .. l - 1,

giving 5 l proposals per segment. The paper gives n_s in pixels (not metres), so by
default the stride does not change with distance; ``stride_scales_with_distance``
makes it n_s * stride_reference_m / z instead (an option, not the paper's method).
The paper gives no numbers for l and n_s; 9 positions (45 boxes per segment, ~450 per
frame with ~10 segments, the paper's average) and 8 px are this project's defaults.

Clipping: boxes are clipped to the image, pixel coordinates 0 .. width - 1 and
0 .. height - 1 (Fast R-CNN's convention), and never dropped, so a segment always
has exactly 5 l boxes. A box partly outside becomes its part inside the image; a box
entirely outside (or thinner than a pixel after clipping) becomes a 1-pixel sliver on
the nearest border, so that x2 > x1 and y2 > y1 always hold.

Dense sliding window (DSW, the paper's baseline, "more than 29'000 boxes"): the
same five shapes sized at several distances d (``dsw_distances_m``, geometric from
0.8 m to 10 m), slid over the whole image width with a stride of
``dsw_stride_fraction`` of each box's width, with the bottom edge on the floor line of
distance d and at ``dsw_vertical_positions`` rows around it (steps of
``dsw_vertical_stride_fraction`` of the box height, for terrain and pitch error).
Defaults (18 distances) give 29,988 boxes at 960x540 (Kinect v2 qHD intrinsics). Near distances put
the floor line below the image, so their clipped boxes can repeat.

Box order in a RoiSet: segment, then template T1..T5, then position k.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from robotapp.common.geometry import base_from_optical, inverse_transform, transform
from robotapp.common.types import CameraMount, Intrinsics
from robotapp.perception.detection.types import RoiSet, Segment

#: Width and height of T1..T5 relative to T1 (w_p, h_p).
WIDTH_FACTORS = np.array([1.0, 5.0 / 3.0, 7.0 / 3.0, 1.0, 5.0 / 3.0])
HEIGHT_FACTORS = np.array([1.0, 1.0, 1.0, 0.75, 0.75])
TEMPLATE_IDS = np.arange(1, 6, dtype=np.int8)

_DSW_DISTANCES = tuple(round(float(d), 4) for d in np.geomspace(0.8, 10.0, 18))


def _positive(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise TypeError(f"{name} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number) or number <= 0.0:
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return number


def _count(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or int(value) < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class TemplateConfig:
    """Template geometry (paper III-A symbols) and the DSW baseline's settings.

    ``person_height_m`` h_p and ``person_width_m`` w_p size T1; ``positions`` l is the
    number of horizontal positions per template; ``stride_px`` n_s the stride in pixels,
    a float (2.5 px is fine; it is stored as float, must be > 0, and is never truncated);
    ``stride_scales_with_distance`` (default False, as the paper: n_s is in pixels)
    makes the stride n_s * stride_reference_m / z. ``dsw_distances_m`` are the DSW scales
    (distances at which the five shapes are sized), ``dsw_stride_fraction`` the DSW's
    horizontal stride as a fraction of the box width, ``dsw_vertical_positions`` the
    number of rows per scale (odd: centred on the floor line) spaced by
    ``dsw_vertical_stride_fraction`` of the box height.
    """

    person_height_m: float = 1.75
    person_width_m: float = 0.4
    positions: int = 9
    stride_px: float = 8.0
    stride_scales_with_distance: bool = False
    stride_reference_m: float = 1.0
    dsw_distances_m: tuple[float, ...] = _DSW_DISTANCES
    dsw_stride_fraction: float = 0.1
    dsw_vertical_positions: int = 3
    dsw_vertical_stride_fraction: float = 0.1

    def __post_init__(self) -> None:
        def put(name: str, value: object) -> None:
            object.__setattr__(self, name, value)

        for name in (
            "person_height_m",
            "person_width_m",
            "stride_px",
            "stride_reference_m",
            "dsw_stride_fraction",
            "dsw_vertical_stride_fraction",
        ):
            put(name, _positive(name, getattr(self, name)))
        put("positions", _count("positions", self.positions))
        put("dsw_vertical_positions", _count("dsw_vertical_positions", self.dsw_vertical_positions))
        if not isinstance(self.stride_scales_with_distance, bool):
            raise TypeError("stride_scales_with_distance must be a bool")
        distances = tuple(_positive("dsw_distances_m", d) for d in self.dsw_distances_m)
        if not distances:
            raise ValueError("dsw_distances_m must not be empty")
        put("dsw_distances_m", distances)


# -- geometry --------------------------------------------------------------------------------


def _clip(boxes: np.ndarray, width: int, height: int) -> np.ndarray:
    """Clip (..., 4) boxes to 0..width-1, 0..height-1 keeping every box >= 1 px."""
    out = np.empty_like(boxes)
    for lo, hi, size in ((0, 2, width), (1, 3, height)):
        first = np.clip(boxes[..., lo], 0.0, size - 2.0)
        out[..., lo] = first
        out[..., hi] = np.clip(np.maximum(boxes[..., hi], first + 1.0), first + 1.0, size - 1.0)
    return out


def _empty() -> RoiSet:
    return RoiSet(
        boxes=np.zeros((0, 4), np.float32),
        segment=np.zeros(0, np.int32),
        template=np.zeros(0, np.int8),
    )


# -- local sliding templates -------------------------------------------------------------------


def local_templates(
    segments: Sequence[Segment],
    intrinsics: Intrinsics,
    mount: CameraMount,
    config: TemplateConfig | None = None,
) -> RoiSet:
    """The 5 l local sliding templates of every segment (module docstring: geometry).

    Each segment's size distance is z of ``centroid_optical`` (must be finite and > 0);
    its centre column u_c = cx + fx x / z; the bottom edge is the row of the floor point
    under the centroid (if that point is not in front of the camera, the templates are
    centred vertically on the centroid instead). ``RoiSet.segment`` holds
    ``Segment.index``. Boxes are clipped to the image but never dropped.
    """
    cfg = config or TemplateConfig()
    if len(segments) == 0:
        return _empty()
    cent = np.array([s.centroid_optical for s in segments], dtype=np.float64).reshape(-1, 3)
    if not np.all(np.isfinite(cent)) or np.any(cent[:, 2] <= 0.0):
        raise ValueError("segment centroids must be finite with optical z > 0")
    x, y, z = cent[:, 0], cent[:, 1], cent[:, 2]
    fx, fy = intrinsics.fx, intrinsics.fy
    u_c = intrinsics.cx + fx * x / z
    h_px = fy * cfg.person_height_m / z  # (S,) height of T1

    # Floor point under the centroid, back in the optical frame, projected.
    rot, t = base_from_optical(mount)
    base = transform(cent, rot, t)
    base[:, 2] = 0.0
    floor = inverse_transform(base, rot, t)
    in_front = floor[:, 2] > 1e-6
    safe_z = np.where(in_front, floor[:, 2], 1.0)
    v_floor = np.where(
        in_front,
        intrinsics.cy + fy * floor[:, 1] / safe_z,
        intrinsics.cy + fy * y / z + 0.5 * h_px,
    )

    stride = np.full_like(z, cfg.stride_px)
    if cfg.stride_scales_with_distance:
        stride = cfg.stride_px * cfg.stride_reference_m / z
    l_pos = cfg.positions
    k = np.arange(l_pos, dtype=np.float64) - (l_pos - 1) / 2.0
    centres = u_c[:, None, None] + k[None, None, :] * stride[:, None, None]  # (S, 1, l)
    half_w = (0.5 * fx * cfg.person_width_m / z)[:, None, None] * WIDTH_FACTORS[None, :, None]
    heights = h_px[:, None, None] * HEIGHT_FACTORS[None, :, None]  # (S, 5, 1)
    bottom = v_floor[:, None, None]

    n_seg = cent.shape[0]
    shape = (n_seg, 5, l_pos)
    boxes = np.empty((*shape, 4), dtype=np.float64)
    boxes[..., 0] = centres - half_w
    boxes[..., 2] = centres + half_w
    boxes[..., 1] = np.broadcast_to(bottom - heights, shape)
    boxes[..., 3] = np.broadcast_to(bottom, shape)
    boxes = _clip(boxes, intrinsics.width, intrinsics.height)

    index = np.array([s.index for s in segments], dtype=np.int32)
    return RoiSet(
        boxes=boxes.reshape(-1, 4).astype(np.float32),
        segment=np.repeat(index, 5 * l_pos),
        template=np.tile(np.repeat(TEMPLATE_IDS, l_pos), n_seg),
    )


# -- dense sliding window baseline ------------------------------------------------------------


def _floor_row(d: float, intrinsics: Intrinsics, rot: np.ndarray, t: np.ndarray) -> float | None:
    """Image row of the floor point at optical depth ``d`` straight ahead (in the vertical
    plane of the optical axis), or None when there is none in front of the camera."""
    axis = rot[:, 2]
    ahead = np.array([axis[0], axis[1], 0.0])
    norm = float(np.linalg.norm(ahead))
    if norm < 1e-9:
        return None
    ahead /= norm
    along = float(ahead @ axis)
    s = (d + t[2] * axis[2]) / along  # (P - t) . axis = d with P = t + s ahead - t_z e_z
    if s <= 0.0:
        return None
    point = (s * ahead - np.array([0.0, 0.0, t[2]])) @ rot  # optical frame
    if point[2] <= 1e-6:
        return None
    return float(intrinsics.cy + intrinsics.fy * point[1] / point[2])


@functools.lru_cache(maxsize=16)
def _dsw_cached(intrinsics: Intrinsics, mount: CameraMount, cfg: TemplateConfig) -> RoiSet:
    rot, t = base_from_optical(mount)
    width, height = intrinsics.width, intrinsics.height
    n_rows = cfg.dsw_vertical_positions
    rows = np.arange(n_rows, dtype=np.float64) - (n_rows - 1) / 2.0
    chunks: list[np.ndarray] = []
    templates: list[np.ndarray] = []
    for d in cfg.dsw_distances_m:
        h1 = intrinsics.fy * cfg.person_height_m / d
        v_floor = _floor_row(d, intrinsics, rot, t)
        for w_f, h_f, tid in zip(WIDTH_FACTORS, HEIGHT_FACTORS, TEMPLATE_IDS, strict=True):
            w = intrinsics.fx * cfg.person_width_m * w_f / d
            h = h1 * h_f
            step = cfg.dsw_stride_fraction * w
            span = (width - 1.0) - w
            n_x = math.floor(span / step + 1e-9) + 1 if span >= 0.0 else 1
            cx = (width - 1.0) / 2.0 + (np.arange(n_x) - (n_x - 1) / 2.0) * step
            bottom0 = v_floor if v_floor is not None else intrinsics.cy + 0.5 * h
            bottoms = bottom0 + rows * cfg.dsw_vertical_stride_fraction * h
            cxg, bg = np.meshgrid(cx, bottoms, indexing="ij")
            box = np.stack([cxg - w / 2.0, bg - h, cxg + w / 2.0, bg], axis=-1).reshape(-1, 4)
            chunks.append(box)
            templates.append(np.full(box.shape[0], tid, dtype=np.int8))
    boxes = _clip(np.concatenate(chunks), width, height).astype(np.float32)
    template = np.concatenate(templates)
    segment = np.full(boxes.shape[0], -1, dtype=np.int32)
    for array in (boxes, template, segment):
        array.setflags(write=False)
    return RoiSet(boxes=boxes, segment=segment, template=template)


def dsw_rois(
    intrinsics: Intrinsics, mount: CameraMount, config: TemplateConfig | None = None
) -> RoiSet:
    """The dense sliding window ROIs (module docstring), ``segment`` = -1, cached per
    (intrinsics, mount, config); the arrays are read-only (shared between calls)."""
    return _dsw_cached(intrinsics, mount, config or TemplateConfig())
