"""Depth noise of the Kinect v2 ("kinect2"), applied to the cast samples.

The model works on the ray samples (about the real sensor's 512x424 resolution)
before they are resampled to the output image, so neighbouring output pixels share
a reading, as in registered qHD depth. Steps, in this order, each drawing from the
same numpy Generator (seeded by the renderer from (seed, frame index)):

1. Grazing angles: with theta the angle between the ray and the surface normal, a
   reading fails with probability clip((theta - 75 deg) / 10 deg, 0, 1): none
   below 75 deg, half at 80 deg, all beyond 85 deg.
2. Depth edges: a sample is on an edge if one of its 4 neighbours with a reading
   differs by more than 0.05 m + 0.04 z. Of the edge samples 35 % become flying
   pixels, z = z + t (z_other - z) with t ~ U(0.1, 0.9) between the two surfaces
   (both the near and the far side), and 15 % read nothing (registration holes).
3. Gaussian depth noise: z += sigma(z) N(0, 1), sigma(z) = 1.5 mm (z / 1 m)^2:
   1.5 mm at 1 m, 6 mm at 2 m, 3.0 cm at 4.5 m, 9.6 cm at 8 m.
4. Random dropouts: 1 % of the samples read nothing.

Range limits (min_range_m, max_range_m on the noisy z) are the renderer's, for
every noise model. The bands without depth at the left and right image edges
(:func:`edge_band_px`: 0.104 of the width each side, 100 px at 960) are applied
to the output image, since the colour camera sees wider than the depth camera.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Kinect2Noise:
    """Parameters of the model (module docstring)."""

    sigma_1m: float = 0.0015  # sigma(z) = sigma_1m z^2 (m)
    grazing_deg: tuple[float, float] = (75.0, 85.0)  # failure probability ramps 0 -> 1
    edge_jump_m: float = 0.05  # edge: |dz| > edge_jump_m + edge_jump_rel z
    edge_jump_rel: float = 0.04
    flying: float = 0.35  # fraction of edge samples mixed between the two surfaces
    holes: float = 0.15  # fraction of edge samples without a reading
    dropout: float = 0.01
    band_fraction: float = 0.104  # no depth in this fraction of the width at each side


def edge_band_px(width: int, fraction: float = Kinect2Noise.band_fraction) -> int:
    """Width (px) of each of the left and right bands without depth."""
    return round(fraction * width)


def _edges(z: np.ndarray, params: Kinect2Noise) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Edge samples (rows, cols indices) and, for each, the depth of the 4-neighbour
    with a reading that differs most from it."""
    zn = np.where(z > 0, z, np.nan)
    jump = np.zeros_like(z)
    with np.errstate(invalid="ignore"):
        dh = np.abs(np.diff(zn, axis=1))
        dv = np.abs(np.diff(zn, axis=0))
    np.fmax(jump[:, 1:], dh, out=jump[:, 1:])
    np.fmax(jump[:, :-1], dh, out=jump[:, :-1])
    np.fmax(jump[1:], dv, out=jump[1:])
    np.fmax(jump[:-1], dv, out=jump[:-1])
    er, ec = np.nonzero(jump > params.edge_jump_m + params.edge_jump_rel * z)
    padded = np.pad(zn, 1, constant_values=np.nan)
    cand = np.stack(
        [padded[er, ec + 1], padded[er + 2, ec + 1], padded[er + 1, ec], padded[er + 1, ec + 2]]
    )
    diff = np.nan_to_num(np.abs(cand - z[er, ec]), nan=-1.0)
    other = cand[np.argmax(diff, axis=0), np.arange(len(er))]
    return er, ec, other


def apply_kinect2(
    z: np.ndarray,
    cos_incidence: np.ndarray,
    rng: np.random.Generator,
    params: Kinect2Noise | None = None,
) -> np.ndarray:
    """Noisy copy of the (rows, cols) sample depth ``z`` (0 = no hit), float32.

    ``cos_incidence`` = |cos| of the angle between each ray and the surface normal;
    ``params`` default to :class:`Kinect2Noise` ().
    """
    params = params or Kinect2Noise()
    z = np.asarray(z, dtype=np.float32)
    out = z.copy()
    gauss = rng.standard_normal(z.shape, dtype=np.float32)

    g0, g1 = params.grazing_deg
    steep = np.flatnonzero((cos_incidence < np.cos(np.radians(g0))).ravel() & (z.ravel() > 0))
    theta = np.degrees(np.arccos(np.clip(cos_incidence.ravel()[steep], 0.0, 1.0)))
    fail = rng.random(len(steep)) < (theta - g0) / (g1 - g0)
    out.ravel()[steep[fail]] = 0.0

    er, ec, other = _edges(z, params)
    u = rng.random((2, len(er)))
    fly = (u[0] < params.flying) & (out[er, ec] > 0)
    zf = out[er[fly], ec[fly]]
    out[er[fly], ec[fly]] = zf + (0.1 + 0.8 * u[1][fly]) * (other[fly] - zf)
    hole = (u[0] >= params.flying) & (u[0] < params.flying + params.holes)
    out[er[hole], ec[hole]] = 0.0

    out += params.sigma_1m * out * out * gauss
    n = out.size
    out.ravel()[rng.integers(0, n, rng.binomial(n, params.dropout))] = 0.0
    out[z <= 0] = 0.0
    return out
