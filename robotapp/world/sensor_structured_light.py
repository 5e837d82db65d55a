"""Structured-light / active-stereo depth (Kinect v1, RealSense D4xx), on the cast samples.

Depth comes from the disparity between the camera and a projector (or a second camera)
``projector_x_m`` along the optical x axis (image right), so in inverse depth
w = 1/z = d / (f b) everything is uniform. Steps, in this order (one numpy Generator,
seeded by the renderer from (seed, frame index)):

1. Shadows, on the exact depth: a point the camera sees is measured only if the
   projector sees it too. In each image row (the epipolar line) the projector's column
   of sample i is u_p(i) = u(i) - fx b / z(i); with b > 0 the sample is in shadow when a
   sample to its right has u_p(j) < u_p(i) - tol (a nearer surface covers it from the
   projector: the hole lies *left* of a foreground edge, fx b (1/z_near - 1/z_far) px
   wide), with b < 0 mirrored (a sample to its left with u_p(j) > u_p(i) + tol);
   tol = half a sample's width.
2. Weak returns: signal = albedo |cos theta|; a reading fails with probability
   clip((arccos(signal) - g0) / (g1 - g0), 0, 1).
3. Depth edges (as :mod:`robotapp.world.sensor_tof` step 2): of the samples next to a
   depth step a fraction ``flying`` take a depth between the two surfaces, a fraction
   ``holes`` none (the correlation window straddles the edge).
4. Disparity noise and quantisation: w = 1/z + noise_inv N(0, 1), then w rounded to a
   multiple of ``step_inv`` (1/m), z = 1/w: depth noise noise_inv z^2 and depth steps
   step_inv z^2 (the disparity's sub-pixel resolution q: step_inv = q / (f b)).
5. Random dropouts: a fraction ``dropout`` of the samples read nothing.

Fitted values (docs/simulation.md, "Sensor models", ``python -m
robotapp.tools.sensor_stats``), Kinect v1: step_inv from the distinct depths of real
frames' floor and wall (2.86e-3 z^2: 10 mm at 1.75 m, 111 mm at 6.25 m; the theory,
q = 1/8 px, f = 580 px, b = 7.5 cm, gives 2.87e-3); noise_inv so that the rendered
floor's residuals match the real ones (2.3-2.5e-3 z^2 in all, with the quantisation);
the shadow side from their holes beside depth steps (three quarters of the holes 3 px
or wider lie left of the nearer side); flying and holes from their edge profile. The
RealSense D435's are its data sheet's (5 cm baseline, about 0.08 px sub-pixel RMS),
not fitted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robotapp.world.sensor_geometry import SampleGeometry, edge_effects, grazing_failures


@dataclass(frozen=True)
class StructuredLightNoise:
    """Parameters of the structured-light model (module docstring); defaults: Kinect v1."""

    projector_x_m: float = 0.075  # the projector's offset along the optical x axis (m)
    step_inv: float = 0.00286  # quantisation of 1/z (1/m): depth step step_inv z^2
    noise_inv: float = 0.0025  # noise of 1/z (1/m): depth noise noise_inv z^2
    grazing_deg: tuple[float, float] = (75.0, 85.0)
    edge_jump_m: float = 0.05
    edge_jump_rel: float = 0.04
    flying: float = 0.01
    holes: float = 0.1
    dropout: float = 0.001
    band_fraction: float = 0.0  # no bands: the depth image is the camera's own

    def apply(
        self, z: np.ndarray, geometry: SampleGeometry, rng: np.random.Generator
    ) -> np.ndarray:
        """Noisy copy of the (rows, cols) sample depth ``z`` (0 = no hit), float32."""
        return apply_structured_light(z, geometry, rng, self)


#: Intel RealSense D435 (active stereo, the right imager 5 cm right of the left one, the
#: depth camera): data-sheet values, not fitted to real frames.
REALSENSE_D435 = StructuredLightNoise(
    projector_x_m=0.05, step_inv=0.0015, noise_inv=0.0038, holes=0.3, dropout=0.005
)


def shadow_mask(z: np.ndarray, u_px: np.ndarray, fx: float, baseline_m: float) -> np.ndarray:
    """(rows, cols) bool: the samples the projector does not see (step 1 of the module
    docstring); ``u_px`` the (cols,) image column of each sample column."""
    if baseline_m == 0 or z.shape[1] < 2:
        return np.zeros(z.shape, dtype=bool)
    with np.errstate(divide="ignore"):
        shift = np.where(z > 0, fx * baseline_m / np.where(z > 0, z, 1.0), 0.0)
    up = u_px[None, :] - shift
    tol = 0.5 * float(u_px[1] - u_px[0])
    if baseline_m > 0:
        right_min = np.minimum.accumulate(up[:, ::-1], axis=1)[:, ::-1]
        cover = np.full(z.shape, np.inf)
        cover[:, :-1] = right_min[:, 1:]
        return (z > 0) & (cover < up - tol)
    left_max = np.maximum.accumulate(up, axis=1)
    cover = np.full(z.shape, -np.inf)
    cover[:, 1:] = left_max[:, :-1]
    return (z > 0) & (cover > up + tol)


def apply_structured_light(
    z: np.ndarray,
    geometry: SampleGeometry,
    rng: np.random.Generator,
    params: StructuredLightNoise | None = None,
) -> np.ndarray:
    """Noisy copy of the (rows, cols) sample depth ``z`` (0 = no hit), float32."""
    params = params or StructuredLightNoise()
    z = np.asarray(z, dtype=np.float32)
    out = z.copy()
    if geometry.u_px is not None:
        out[shadow_mask(z, geometry.u_px, geometry.fx, params.projector_x_m)] = 0.0
    gauss = rng.standard_normal(z.shape, dtype=np.float32)
    albedo = geometry.albedo
    signal = geometry.cos_incidence if albedo is None else geometry.cos_incidence * albedo
    out.ravel()[grazing_failures(z, signal, rng, params.grazing_deg)] = 0.0

    edge_effects(out, z, rng, params)

    valid = out > 0
    w = np.where(valid, 1.0 / np.where(valid, out, 1.0), 0.0) + params.noise_inv * gauss
    if params.step_inv > 0:
        w = np.round(w / params.step_inv) * params.step_inv
    out = np.where(valid & (w > 0), 1.0 / np.where(w > 0, w, 1.0), 0.0).astype(np.float32)
    n = out.size
    out.ravel()[rng.integers(0, n, rng.binomial(n, params.dropout))] = 0.0
    out[z <= 0] = 0.0
    return out
