"""What a sensor model may know of the cast samples besides their depth.

The renderer fills one :class:`SampleGeometry` per frame (all arrays on the (rows, cols)
ray grid); a model uses what it needs: the time-of-flight model the normals (multipath at
concave corners) and the albedo (dark materials), the structured-light model the sample
columns in pixels and the focal length (the projector's shadows).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class SampleGeometry:
    """``cos_incidence``: |cos| of the angle between ray and surface normal (1 where no
    hit); ``dirs``: ray directions scaled to optical z = 1 (so a hit is at centre + z
    dirs), any frame; ``normals``: unit surface normals in the same frame, or None;
    ``albedo``: reflectance in (0, 1] (1 = a bright matte surface), or None = all 1;
    ``u_px``: (cols,) image column of each sample column's centre; ``fx``: focal length (px)."""

    cos_incidence: np.ndarray
    dirs: np.ndarray | None = None
    normals: np.ndarray | None = None
    albedo: np.ndarray | None = None
    u_px: np.ndarray | None = None
    fx: float = 1.0


def edge_samples(
    z: np.ndarray, jump_m: float, jump_rel: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Edge samples (rows, cols indices): one of the 4 neighbours with a reading differs by
    more than jump_m + jump_rel z; and, for each, the depth of the neighbour that differs
    most from it."""
    zn = np.where(z > 0, z, np.nan)
    jump = np.zeros_like(z)
    with np.errstate(invalid="ignore"):
        dh = np.abs(np.diff(zn, axis=1))
        dv = np.abs(np.diff(zn, axis=0))
    np.fmax(jump[:, 1:], dh, out=jump[:, 1:])
    np.fmax(jump[:, :-1], dh, out=jump[:, :-1])
    np.fmax(jump[1:], dv, out=jump[1:])
    np.fmax(jump[:-1], dv, out=jump[:-1])
    er, ec = np.nonzero(jump > jump_m + jump_rel * z)
    padded = np.pad(zn, 1, constant_values=np.nan)
    cand = np.stack(
        [padded[er, ec + 1], padded[er + 2, ec + 1], padded[er + 1, ec], padded[er + 1, ec + 2]]
    )
    diff = np.nan_to_num(np.abs(cand - z[er, ec]), nan=-1.0)
    other = cand[np.argmax(diff, axis=0), np.arange(len(er))]
    return er, ec, other


def grazing_failures(
    z: np.ndarray,
    signal: np.ndarray,
    rng: np.random.Generator,
    grazing_deg: tuple[float, float],
) -> np.ndarray:
    """Flat indices of samples that fail for a weak return: with theta_eff =
    arccos(signal), signal = albedo |cos(incidence)|, a reading fails with probability
    clip((theta_eff - g0) / (g1 - g0), 0, 1) (for albedo 1 the grazing-angle ramp)."""
    g0, g1 = grazing_deg
    weak = np.flatnonzero((signal < np.cos(np.radians(g0))).ravel() & (z.ravel() > 0))
    theta = np.degrees(np.arccos(np.clip(signal.ravel()[weak], 0.0, 1.0)))
    return weak[rng.random(len(weak)) < (theta - g0) / (g1 - g0)]


class EdgeParams(Protocol):
    """What :func:`edge_effects` reads of a sensor model's parameters."""

    edge_jump_m: float
    edge_jump_rel: float
    flying: float
    holes: float


def edge_effects(
    out: np.ndarray, z: np.ndarray, rng: np.random.Generator, params: EdgeParams
) -> None:
    """At the edge samples of ``z`` (:func:`edge_samples` with ``edge_jump_m``,
    ``edge_jump_rel``), in ``out`` in place: with probability ``flying`` a flying pixel,
    z_f + (0.1 + 0.8 u) (z_other - z_f) with u uniform, a depth between the two surfaces;
    with probability ``holes`` no reading."""
    flying, holes = params.flying, params.holes
    er, ec, other = edge_samples(z, params.edge_jump_m, params.edge_jump_rel)
    u = rng.random((2, len(er)))
    fly = (u[0] < flying) & (out[er, ec] > 0)
    zf = out[er[fly], ec[fly]]
    out[er[fly], ec[fly]] = zf + (0.1 + 0.8 * u[1][fly]) * (other[fly] - zf)
    hole = (u[0] >= flying) & (u[0] < flying + holes)
    out[er[hole], ec[hole]] = 0.0
