"""Time-of-flight depth (Kinect v2, Orbbec Femto), applied to the cast samples.

The model works on the ray samples (the sensor's own resolution, e.g. the Kinect v2's
512x424) before they are resampled to the output image. Steps, in this order, each
drawing from the same numpy Generator (seeded by the renderer from (seed, frame index)):

1. Weak returns: with signal = albedo |cos theta| (theta between ray and normal, albedo
   the surface's reflectance, 1 unless the renderer gives one: people's clothing), a
   reading fails with probability clip((arccos(signal) - 75 deg) / 10 deg, 0, 1): for a
   bright surface none below 75 deg, half at 80 deg, all beyond 85 deg; a dark one
   (albedo 0.2) fails already facing the camera.
2. Depth edges: a sample is on an edge if one of its 4 neighbours with a reading
   differs by more than 0.05 m + 0.04 z. Of the edge samples a fraction ``flying``
   become flying pixels, z = z + t (z_other - z) with t ~ U(0.1, 0.9) between the two
   surfaces (near and far side alike), and a fraction ``holes`` read nothing (the
   driver's flying-pixel filter drops most mixed readings).
3. Multipath at concave corners (where two surfaces meet at more than 30 degrees with
   no depth step between them and the second is in front of the first's plane: floor and
   wall): light bouncing off the other surface lengthens the path, z += multipath_m
   exp(-s / multipath_decay_m), s the distance from the corner line (m, along the image),
   for s < 3 multipath_decay_m and samples within 0.3 m of the corner's depth.
4. Gaussian depth noise: z += sigma(z) N(0, 1), sigma(z) = sigma_1m (z / 1 m)^2 /
   sqrt(albedo).
5. Random dropouts: a fraction ``dropout`` of the samples read nothing.

Range limits are the renderer's. The bands without depth at the left and right image
edges of registered Kinect v2 qHD (:func:`edge_band_px`, ``band_fraction`` of the width
each side) are applied by the renderer to the output image.

Fitted values (:data:`KINECT2_FITTED`; docs/simulation.md, "Sensor models", measured by
``python -m robotapp.tools.sensor_stats``): sigma_1m from the floor and wall residuals
of real Kinect v2 frames at 2.5-4.5 m; ``flying`` and ``holes`` from their edge profile
(1 % of the edge pixels between the two surfaces, 40 % without a reading, at the native
512x424); ``multipath_m`` and the Femto's figures are from the literature (no real frames
of those here). The defaults of :class:`ToFNoise` are the model before fitting.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy import ndimage

from robotapp.world.sensor_geometry import SampleGeometry, edge_effects, grazing_failures

CORNER_COS = float(np.cos(np.radians(30.0)))  # normals further apart than this: a corner
MULTIPATH_STRIDE = 4  # corners are looked for on every 4th sample (see multipath_bias)


@dataclass(frozen=True)
class ToFNoise:
    """Parameters of the time-of-flight model (module docstring).

    The defaults are the Kinect v2 model the shipped detector was trained on (before the
    models were fitted: no multipath, no materials), so scenarios and the closed-loop
    runs render the same bytes as before until the detector is retrained;
    :data:`KINECT2_FITTED` is the Kinect v2 fitted to real frames (the training scenes'
    camera ``kinect2_qhd``)."""

    sigma_1m: float = 0.0015  # sigma(z) = sigma_1m z^2 (m)
    grazing_deg: tuple[float, float] = (75.0, 85.0)  # failure probability ramps 0 -> 1
    edge_jump_m: float = 0.05  # edge: |dz| > edge_jump_m + edge_jump_rel z
    edge_jump_rel: float = 0.04
    flying: float = 0.35  # fraction of edge samples mixed between the two surfaces
    holes: float = 0.15  # fraction of edge samples without a reading
    multipath_m: float = 0.0  # bias at a concave corner (m)
    multipath_decay_m: float = 0.15
    dropout: float = 0.01
    band_fraction: float = 0.104  # no depth in this fraction of the width at each side
    materials: bool = False  # whether the albedo the renderer gives counts (steps 1 and 4)

    def apply(
        self, z: np.ndarray, geometry: SampleGeometry, rng: np.random.Generator
    ) -> np.ndarray:
        """Noisy copy of the (rows, cols) sample depth ``z`` (0 = no hit), float32."""
        return apply_tof(z, geometry, rng, self)


#: The Kinect v2 fitted to real frames (docs/simulation.md, "Sensor models"): sigma from
#: the floor and wall residuals at 2.5-4.5 m (1.7 mm z^2), flying and holes from the
#: edge profile (1 % of the edge pixels between the surfaces, 40 % without a reading, at
#: the native 512x424), dark clothing; multipath 2 cm at corners from the literature
#: (the real crops show no corner to fit it on).
KINECT2_FITTED = ToFNoise(sigma_1m=0.0017, flying=0.01, holes=0.7, multipath_m=0.02, materials=True)

#: Orbbec Femto Bolt / Mega (the Azure Kinect's sensor), narrow field of view unbinned:
#: less noise than the Kinect v2 (random error about 1-2 mm at 1-3 m, its data sheet),
#: no bands (the depth image is not registered to a wider colour camera); edges and
#: corners as the fitted Kinect v2 (no real Femto frames here).
FEMTO = replace(KINECT2_FITTED, sigma_1m=0.0008, band_fraction=0.0)


def edge_band_px(width: int, fraction: float = ToFNoise.band_fraction) -> int:
    """Width (px) of each of the left and right bands without depth."""
    return round(fraction * width)


def multipath_bias(z: np.ndarray, geometry: SampleGeometry, params: ToFNoise) -> np.ndarray | None:
    """Step 3 of the module docstring: the (rows, cols) depth bias, None if no corner.

    Corners are found on every MULTIPATH_STRIDE-th sample in each direction (the bias is
    smooth over tens of samples; this keeps the model a few milliseconds a frame)."""
    n, d = geometry.normals, geometry.dirs
    if n is None or d is None or params.multipath_m <= 0 or geometry.u_px is None:
        return None
    f = MULTIPATH_STRIDE
    zc, nc, dc = z[::f, ::f], n[::f, ::f], d[::f, ::f]
    if min(zc.shape) < 2:
        return None
    p = zc[..., None] * dc  # hit points relative to the optical centre
    corner = np.zeros(zc.shape, dtype=bool)
    for a, b in (
        ((slice(0, -1), slice(None)), (slice(1, None), slice(None))),
        ((slice(None), slice(0, -1)), (slice(None), slice(1, None))),
    ):
        za, zb, na = zc[a], zc[b], nc[a]
        bend = np.einsum("ijk,ijk->ij", na, nc[b]) < CORNER_COS
        close = np.abs(za - zb) < f * (params.edge_jump_m + params.edge_jump_rel * za)
        facing = np.where(np.einsum("ijk,ijk->ij", na, dc[a])[..., None] < 0, na, -na)
        concave = np.einsum("ijk,ijk->ij", p[b] - p[a], facing) > 0
        hit = bend & close & concave & (za > 0) & (zb > 0)
        corner[a] |= hit
        corner[b] |= hit
    if not corner.any():
        return None
    dist, (ri, ci) = ndimage.distance_transform_edt(~corner, return_indices=True)
    spacing = float(geometry.u_px[1] - geometry.u_px[0]) if len(geometry.u_px) > 1 else 1.0
    s = (dist * (f * spacing / geometry.fx) * zc).astype(np.float32)
    z_corner = zc[ri, ci]
    rows = np.minimum(np.arange(z.shape[0]) // f, zc.shape[0] - 1)
    cols = np.minimum(np.arange(z.shape[1]) // f, zc.shape[1] - 1)
    s_up = s.take(cols, axis=1).take(rows, axis=0)
    near = (s_up < 3 * params.multipath_decay_m) & (z > 0)
    near &= np.abs(z - z_corner.take(cols, axis=1).take(rows, axis=0)) < 0.3
    bias = np.float32(params.multipath_m) * np.exp(-s_up / np.float32(params.multipath_decay_m))
    return np.where(near, bias, np.float32(0.0))


def apply_tof(
    z: np.ndarray,
    geometry: SampleGeometry,
    rng: np.random.Generator,
    params: ToFNoise | None = None,
) -> np.ndarray:
    """Noisy copy of the (rows, cols) sample depth ``z`` (0 = no hit), float32."""
    params = params or ToFNoise()
    z = np.asarray(z, dtype=np.float32)
    out = z.copy()
    gauss = rng.standard_normal(z.shape, dtype=np.float32)
    albedo = geometry.albedo if params.materials else None
    signal = geometry.cos_incidence if albedo is None else geometry.cos_incidence * albedo
    out.ravel()[grazing_failures(z, signal, rng, params.grazing_deg)] = 0.0

    edge_effects(out, z, rng, params)

    bias = multipath_bias(z, geometry, params)
    if bias is not None:
        out += (bias * (out > 0)).astype(np.float32)
    sigma = params.sigma_1m * out * out
    if albedo is not None:
        sigma /= np.sqrt(np.clip(albedo, 0.05, 1.0))
    out += sigma * gauss
    n = out.size
    out.ravel()[rng.integers(0, n, rng.binomial(n, params.dropout))] = 0.0
    out[z <= 0] = 0.0
    return out
