"""Synthetic Kinect v2 depth: ray casting the world with open3d, noise, ground truth.

Per frame (:meth:`DepthRenderer.render`):

1. Camera pose from the robot pose and the sensor mount (:mod:`robotapp.world.camera_model`).
2. One ray per ``ray_step`` x ``ray_step`` output pixels (default 2: 480x270 rays
   for 960x540, about the real sensor's 512x424 samples), direction (x_n, y_n, 1) in
   the optical frame, so the hit distance is the optical z (depth, not ray length).
3. Static world: walls (5 cm thick boxes centred on their line) and boxes live in an
   ``open3d.t.geometry.RaycastingScene`` built once; every ray is cast against it
   each frame. The floor (z = 0) is intersected analytically: t = -c_z / d_z.
4. People (:func:`robotapp.world.bodies.person_mesh`): one scene per frame holding a
   copy of each person in view, copy j lifted by ALONE_SPACING_M (j + 1), 100 m
   apart, so no copy can hide another; the rays of person j's amodal box (the whole image if
   part of the person is behind the camera), lifted the same, are cast against it.
   This gives each person's coverage *alone* (hits below the floor, where a mesh
   dips into it, do not count); the nearest of static hit, floor and
   the people's hits is the first hit of the complete world. One BVH build and two
   casts per frame, and the unoccluded coverage for ``visible_fraction`` is exact.
5. Depth per sample: "none" = exact z; "kinect2" = the renderer's sensor model (option
   ``noise``: by default the Kinect v2 time-of-flight model
   :class:`robotapp.world.sensor_tof.ToFNoise`; or
   :class:`robotapp.world.sensor_structured_light.StructuredLightNoise`; the cameras
   and their models: :mod:`robotapp.world.sensor_models`), given the incidence, the
   normals, the rays, the sample columns and each sample's albedo (static surfaces 1,
   each person's clothing :func:`person_albedo`). Then, for both, readings with
   z < min_range_m or z > max_range_m become 0.
6. Nearest-neighbour resampling to the output size; for "kinect2" the left and
   right bands (:func:`robotapp.world.noise.edge_band_px`, the model's
   ``band_fraction``: 100 px at 960 for the Kinect v2) become 0. "none" has no bands.

Ground truth (:class:`~robotapp.world.spec.PersonTruth`), from the geometry, before
any noise or dropout (so it is the same for both noise models away from the edge
bands): a pixel is *visible* for a person if its ray's first hit is one of that
person's triangles at an optical z within [min_range_m, max_range_m] and, for
"kinect2", it is outside the edge bands (the depth camera's narrower field of view:
a person there is not seen, and the bands count as the image's edges do: not
covered, so a person cut by a band is truncated, not occluded; ``in_fov`` too
only counts vertices between the bands). ``visible_box`` bounds those
output pixels (= ``label_image == id``); ``amodal_box`` bounds the projections of
the person's mesh vertices in front of the camera (z > 1 cm), clipped to the image;
``visible_fraction`` = visible pixels / pixels the person covers within range with
everything else (people too) removed; ``in_fov`` = a visible pixel exists or a
vertex projects into the image at a depth within range; ``camera`` = the body
centre on the floor in the optical frame.

The noise generator is ``numpy.random.default_rng([seed, frame_index])``
(non-negative by modulo 2^63): same inputs, same bytes.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import open3d as o3d

from robotapp.common.geometry import inverse_transform, world_from_optical
from robotapp.common.types import CameraMount, Pose2D
from robotapp.world.bodies import person_mesh
from robotapp.world.camera_model import (
    RayGrid,
    projected_box,
)
from robotapp.world.noise import Kinect2Noise, SensorNoise, edge_band_px
from robotapp.world.sensor_geometry import SampleGeometry
from robotapp.world.spec import (
    NOISE_CHOICES,
    BoxSpec,
    PersonState,
    PersonTruth,
    SensorSpec,
    WallSpec,
)

WALL_THICKNESS_M = 0.05
NEAR_M = 0.01  # vertices nearer than this (optical z) do not count for the amodal box
ALONE_SPACING_M = 100.0
#: Clothing reflectance in the near infrared: a person's is dark (albedo drawn from
#: DARK_ALBEDO) with probability DARK_CLOTHING, else drawn from BRIGHT_ALBEDO. Dark
#: clothing and hair are where real Kinect v2 frames lose readings on a body.
DARK_CLOTHING = 0.2
DARK_ALBEDO = (0.15, 0.35)
BRIGHT_ALBEDO = (0.5, 1.0)
_BOX_TRIS = np.array(
    [[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
     [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]],
    dtype=np.uint32,
)  # fmt: skip


def _box_mesh(cx: float, cy: float, sx: float, sy: float, sz: float, yaw: float) -> np.ndarray:
    """The 8 corners of a box standing on the floor (order of ``_BOX_TRIS``)."""
    c, s = math.cos(yaw), math.sin(yaw)
    corners = []
    for z in (0.0, sz):
        for lx, ly in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            x, y = lx * sx / 2, ly * sy / 2
            corners.append((cx + c * x - s * y, cy + s * x + c * y, z))
    return np.array(corners, dtype=np.float32)


def person_albedo(seed: int, person_id: int) -> float:
    """The albedo of a person's clothing (:data:`DARK_CLOTHING`), fixed by (seed, id)."""
    rng = np.random.default_rng([seed % 2**63, person_id % 2**63, 3])
    lo, hi = DARK_ALBEDO if rng.random() < DARK_CLOTHING else BRIGHT_ALBEDO
    return float(rng.uniform(lo, hi))


def static_mesh(
    walls: tuple[WallSpec, ...], boxes: tuple[BoxSpec, ...]
) -> tuple[np.ndarray, np.ndarray]:
    """Walls (5 cm thick boxes centred on their line) and boxes as one triangle mesh."""
    verts, tris = [], []
    for w in walls:
        (x0, y0), (x1, y1) = w.start, w.end
        length = math.hypot(x1 - x0, y1 - y0)
        if length <= 0:
            continue
        yaw = math.atan2(y1 - y0, x1 - x0)
        verts.append(
            _box_mesh((x0 + x1) / 2, (y0 + y1) / 2, length, WALL_THICKNESS_M, w.height_m, yaw)
        )
    for b in boxes:
        verts.append(_box_mesh(b.center[0], b.center[1], *b.size, b.yaw))
    for k in range(len(verts)):
        tris.append(_BOX_TRIS + 8 * k)
    if not verts:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32)
    return np.concatenate(verts), np.concatenate(tris)


@dataclass
class RenderResult:
    """One rendered frame.

    ``depth_m``: (height, width) float32 optical z in metres, 0 = no reading.
    ``truth``: one :class:`PersonTruth` per person passed in, in that order.
    ``camera_rotation`` (world_from_optical) and ``camera_position``: the camera pose.
    ``label_image`` (computed on first use): (height, width) int32 person id of the
    pixels visible for that person (module docstring), 0 elsewhere.
    """

    depth_m: np.ndarray
    truth: list[PersonTruth]
    camera_rotation: np.ndarray
    camera_position: np.ndarray
    grid: RayGrid = field(repr=False)
    sample_labels: np.ndarray = field(repr=False)  # (rows, cols) person index + 1, 0 = none
    ids: np.ndarray = field(repr=False)  # person index + 1 -> id (0 -> 0)
    _labels: np.ndarray | None = field(default=None, repr=False)

    @property
    def label_image(self) -> np.ndarray:
        if self._labels is None:
            self._labels = self.grid.upsample(self.ids[self.sample_labels])
        return self._labels


class DepthRenderer:
    """Renders the scenario's world as the Kinect v2 on the robot sees it (module docstring).

    ``ray_step``: output pixels per cast ray in each direction (2: 480x270 rays at
    960x540; 1: one ray per pixel). ``threads``: open3d ray-casting threads (0 = all
    cores). ``noise``: the sensor model of "kinect2" (default
    :class:`~robotapp.world.noise.Kinect2Noise`, the Kinect v2; any model of
    :mod:`robotapp.world.sensor_models`). ``mount``: the camera's pose on the base
    instead of the sensor spec's (e.g. with a roll, which a scenario cannot give).
    Static geometry is fixed at construction; :meth:`render` may be called with any
    robot pose and people.
    """

    def __init__(
        self,
        sensor: SensorSpec,
        walls: tuple[WallSpec, ...] = (),
        boxes: tuple[BoxSpec, ...] = (),
        seed: int = 0,
        *,
        ray_step: int = 2,
        threads: int = 0,
        noise: SensorNoise | None = None,
        mount: CameraMount | None = None,
    ) -> None:
        if sensor.noise not in NOISE_CHOICES:
            raise ValueError(f"sensor.noise {sensor.noise!r}: expected one of {NOISE_CHOICES}")
        self.sensor = sensor
        self.intrinsics = sensor.intrinsics()
        self.mount = mount or sensor.mount()
        self.seed = seed
        self.threads = threads
        self.noise: SensorNoise = noise or Kinect2Noise()
        self.grid = RayGrid.build(self.intrinsics, ray_step)
        self._static = static_mesh(tuple(walls), tuple(boxes))
        self._static_scene: o3d.t.geometry.RaycastingScene | None = None
        if len(self._static[1]):
            self._static_scene = o3d.t.geometry.RaycastingScene()
            _add(self._static_scene, *self._static)
        self._rays = np.empty((self.grid.rows * self.grid.cols, 6), dtype=np.float32)
        self._rays_t = o3d.core.Tensor.from_numpy(self._rays)  # shares the buffer
        #: Seconds spent in the stages of the last render: static (cast against walls,
        #: boxes and the floor), people (meshes, their scene and cast), depth (noise,
        #: resampling), truth.
        self.timings: dict[str, float] = {}

    # -- one frame ---------------------------------------------------------------------

    def render(
        self, robot_pose: Pose2D, people: list[PersonState], frame_index: int
    ) -> RenderResult:
        """Depth and ground truth of one frame. Not reentrant: one call at a time."""
        s, g, intr = self.sensor, self.grid, self.intrinsics
        t0 = time.perf_counter()
        rot, centre = world_from_optical(robot_pose, self.mount)
        self._rays[:, :3] = centre
        self._rays[:, 3:] = g.dirs @ rot.T.astype(np.float32)
        noisy = s.noise == "kinect2"
        z, normal, t_floor = self._cast_static(centre, normals=noisy)
        t1 = time.perf_counter()

        meshes = [person_mesh(p) for p in people]
        opt = [inverse_transform(v, rot, centre) for v, _ in meshes]
        amodal = [projected_box(p_opt, intr) for p_opt in opt]
        alone = self._cast_people(meshes, opt, amodal, t_floor)
        labels = np.zeros((g.rows, g.cols), dtype=np.int32)
        for k, (sub, t_k, n_k) in alone.items():
            nearer = t_k < z[sub]
            z[sub] = np.where(nearer, t_k, z[sub])
            labels[sub] = np.where(nearer, k + 1, labels[sub])
            if normal is not None:
                normal[sub] = np.where(nearer[..., None], n_k, normal[sub])
        hit = np.isfinite(z)
        z = np.where(hit, z, np.float32(0.0))
        in_range = (z >= s.min_range_m) & (z <= s.max_range_m)
        labels[~in_range] = 0
        blind = self._blind_columns() if noisy else None
        if blind is not None:
            labels[:, blind] = 0  # the depth camera does not see the bands
        t2 = time.perf_counter()

        if normal is not None:
            rng = np.random.default_rng([self.seed % 2**63, frame_index % 2**63])
            z = self.noise.apply(z, self._geometry(normal, hit, labels, people), rng)
        z[(z < s.min_range_m) | (z > s.max_range_m)] = 0.0
        depth = g.upsample(z)
        if noisy:
            band = edge_band_px(intr.width, self.noise.band_fraction)
            depth[:, :band] = 0.0
            depth[:, intr.width - band :] = 0.0
        t3 = time.perf_counter()

        truth = self._truth(people, opt, amodal, labels, alone, rot, centre, blind)
        ids = np.array([0] + [p.id for p in people], dtype=np.int32)
        t4 = time.perf_counter()
        self.timings = {"static": t1 - t0, "people": t2 - t1, "depth": t3 - t2, "truth": t4 - t3}
        return RenderResult(depth, truth, rot, centre, g, labels, ids)

    def _geometry(
        self, normal: np.ndarray, hit: np.ndarray, labels: np.ndarray, people: list[PersonState]
    ) -> SampleGeometry:
        """What the sensor model knows of the samples (:class:`SampleGeometry`)."""
        g = self.grid
        dirs = self._rays[:, 3:].reshape(g.rows, g.cols, 3)
        cos_inc = np.abs(np.einsum("ijk,ijk->ij", normal, dirs))
        cos_inc = np.where(hit, cos_inc / g.dir_norm.reshape(g.rows, g.cols), 1.0)
        albedo = None
        if people and labels.any():
            table = np.array(
                [1.0] + [person_albedo(self.seed, p.id) for p in people], dtype=np.float32
            )
            albedo = table[labels]
        u_px = (np.arange(g.cols) + 0.5) * self.intrinsics.width / g.cols - 0.5
        return SampleGeometry(cos_inc, dirs, normal, albedo, u_px, self.intrinsics.fx)

    def _blind_columns(self) -> np.ndarray:
        """(cols,) bool: sample columns all of whose output pixels lie in the edge bands."""
        g = self.grid
        band = edge_band_px(self.intrinsics.width, self.noise.band_fraction)
        return (g.col_last < band) | (g.col_first >= self.intrinsics.width - band)

    def _cast_static(
        self, centre: np.ndarray, *, normals: bool
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """First-hit optical z (inf = none) of the static world and the floor, the unit
        normals there if ``normals``, and the floor's z alone."""
        g = self.grid
        shape = (g.rows, g.cols)
        dz = self._rays[:, 5]
        with np.errstate(divide="ignore"):
            t_floor = np.where(dz < 0, np.float32(-centre[2]) / dz, np.float32(np.inf))
        if centre[2] <= 0:
            t_floor[:] = np.inf
        normal = None
        if normals:
            normal = np.zeros((*shape, 3), dtype=np.float32)
            normal[..., 2] = 1.0
        t_floor = t_floor.reshape(shape)
        if self._static_scene is None:
            return t_floor.copy(), normal, t_floor
        hits = self._static_scene.cast_rays(self._rays_t, nthreads=self.threads)
        t = hits["t_hit"].numpy()
        nearer = t < t_floor.ravel()
        z = np.where(nearer, t, t_floor.ravel()).reshape(shape)
        if normal is not None:
            normal.reshape(-1, 3)[nearer] = hits["primitive_normals"].numpy()[nearer]
        return z, normal, t_floor

    def _cast_people(
        self,
        meshes: list[tuple[np.ndarray, np.ndarray]],
        opt: list[np.ndarray],
        amodal: list[tuple[int, int, int, int] | None],
        t_floor: np.ndarray,
    ) -> dict[int, tuple[tuple[slice, slice], np.ndarray, np.ndarray]]:
        """Per person in view: (sample region, z alone (inf = miss), normals) (step 4 of
        the module docstring). Parts below the floor do not count as hits: the floor
        hides nothing standing on it, only mesh parts that dip into it."""
        g = self.grid
        scene = o3d.t.geometry.RaycastingScene()
        grid_rays = self._rays.reshape(g.rows, g.cols, 6)
        jobs, rays = [], []
        for k, p_opt in enumerate(opt):
            region = _sample_region(p_opt, amodal[k], g)
            if region is None:
                continue
            lift = np.array([0.0, 0.0, ALONE_SPACING_M * (len(jobs) + 1)], dtype=np.float32)
            geometry = _add(scene, meshes[k][0] + lift, meshes[k][1])
            r = grid_rays[region].reshape(-1, 6).copy()
            r[:, 2] += lift[2]
            rays.append(r)
            jobs.append((k, region, geometry))
        if not jobs:
            return {}
        hits = scene.cast_rays(o3d.core.Tensor(np.concatenate(rays)), nthreads=self.threads)
        t, ids = hits["t_hit"].numpy(), hits["geometry_ids"].numpy()
        normals = hits["primitive_normals"].numpy()
        out, start = {}, 0
        for (k, region, geometry), r in zip(jobs, rays, strict=True):
            seg = slice(start, start + len(r))
            start += len(r)
            shape = (region[0].stop - region[0].start, region[1].stop - region[1].start)
            t_k = np.where(ids[seg] == geometry, t[seg], np.float32(np.inf)).reshape(shape)
            t_k[t_k >= t_floor[region]] = np.inf
            out[k] = (region, t_k, normals[seg].reshape(*shape, 3))
        return out

    # -- ground truth --------------------------------------------------------------------

    def _truth(
        self,
        people: list[PersonState],
        opt: list[np.ndarray],
        amodal: list[tuple[int, int, int, int] | None],
        labels: np.ndarray,
        alone: dict[int, tuple[tuple[slice, slice], np.ndarray, np.ndarray]],
        rot: np.ndarray,
        centre: np.ndarray,
        blind: np.ndarray | None = None,
    ) -> list[PersonTruth]:
        s, g, intr = self.sensor, self.grid, self.intrinsics
        band = edge_band_px(intr.width, self.noise.band_fraction) if blind is not None else 0
        out = []
        for k, (person, p_opt) in enumerate(zip(people, opt, strict=True)):
            visible_box = None
            fraction = 0.0
            if k in alone:
                region, t_k, _ = alone[k]
                own = labels[region] == k + 1
                covered = (t_k >= s.min_range_m) & (t_k <= s.max_range_m)
                if blind is not None:  # like the image's own edges: not covered
                    covered &= ~blind[region[1]][None, :]
                weights = g.weights[region]
                if own.any():
                    rows, cols = np.flatnonzero(own.any(axis=1)), np.flatnonzero(own.any(axis=0))
                    r0, c0 = region[0].start, region[1].start
                    visible_box = g.pixel_box(
                        c0 + cols[0], r0 + rows[0], c0 + cols[-1], r0 + rows[-1]
                    )
                    fraction = min(1.0, float(weights[own].sum() / weights[covered].sum()))
            in_fov = visible_box is not None
            if not in_fov and amodal[k] is not None:
                q = p_opt[(p_opt[:, 2] >= s.min_range_m) & (p_opt[:, 2] <= s.max_range_m)]
                u = intr.fx * q[:, 0] / q[:, 2] + intr.cx
                v = intr.fy * q[:, 1] / q[:, 2] + intr.cy
                inside = (u >= band - 0.5) & (u < intr.width - band - 0.5) & (v >= -0.5)
                in_fov = bool((inside & (v < intr.height - 0.5)).any())
            cam = inverse_transform(np.array([[person.x, person.y, 0.0]]), rot, centre)[0]
            out.append(
                PersonTruth(
                    id=person.id,
                    cls=person.cls,
                    visible_box=visible_box,
                    amodal_box=amodal[k],
                    visible_fraction=fraction,
                    world=(float(person.x), float(person.y)),
                    camera=(float(cam[0]), float(cam[1]), float(cam[2])),
                    in_fov=in_fov,
                )
            )
        return out


def _sample_region(
    p_opt: np.ndarray, amodal: tuple[int, int, int, int] | None, g: RayGrid
) -> tuple[slice, slice] | None:
    """The samples whose rays can hit a mesh (optical-frame vertices ``p_opt``): those
    of its amodal box (+1 sample margin) when all of it is in front of the camera
    (triangles project inside their vertices' box), all of them when it straddles the
    camera plane, none when it is behind the camera or projects outside the image."""
    z = p_opt[:, 2]
    if not (z > 0).any():
        return None
    if (z <= NEAR_M).any():
        return np.s_[0 : g.rows, 0 : g.cols]
    if amodal is None:
        return None
    c0, r0, c1, r1 = g.sample_box(amodal)
    return np.s_[max(r0 - 1, 0) : min(r1 + 2, g.rows), max(c0 - 1, 0) : min(c1 + 2, g.cols)]


def _add(scene: o3d.t.geometry.RaycastingScene, verts: np.ndarray, tris: np.ndarray) -> int:
    return int(
        scene.add_triangles(
            o3d.core.Tensor(np.ascontiguousarray(verts, dtype=np.float32)),
            o3d.core.Tensor(np.ascontiguousarray(tris, dtype=np.uint32)),
        )
    )
