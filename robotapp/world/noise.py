"""Depth noise: the sensor models of the renderer, by camera type.

- time of flight (Kinect v2, Orbbec Femto): :mod:`robotapp.world.sensor_tof`;
- structured light (Kinect v1, RealSense): :mod:`robotapp.world.sensor_structured_light`;
- the cameras and which model each has: :mod:`robotapp.world.sensor_models`.

A scenario's ``noise = "kinect2"`` (docs/scenario-format.md) means "the camera's sensor
model": the renderer's ``noise`` option, by default :class:`Kinect2Noise` (the Kinect v2
time-of-flight model the shipped detector was trained on; the one fitted to real frames
is :data:`~robotapp.world.sensor_tof.KINECT2_FITTED`). This module keeps the names the project
used before the models were split: :class:`Kinect2Noise` is
:class:`~robotapp.world.sensor_tof.ToFNoise`, :func:`apply_kinect2` applies it with no
more than the incidence angles known.
"""

from __future__ import annotations

import numpy as np

from robotapp.world.sensor_geometry import SampleGeometry
from robotapp.world.sensor_structured_light import StructuredLightNoise
from robotapp.world.sensor_tof import ToFNoise, apply_tof, edge_band_px

Kinect2Noise = ToFNoise
SensorNoise = ToFNoise | StructuredLightNoise

__all__ = [
    "Kinect2Noise",
    "SensorNoise",
    "StructuredLightNoise",
    "ToFNoise",
    "apply_kinect2",
    "edge_band_px",
]


def apply_kinect2(
    z: np.ndarray,
    cos_incidence: np.ndarray,
    rng: np.random.Generator,
    params: ToFNoise | None = None,
) -> np.ndarray:
    """Noisy copy of the (rows, cols) sample depth ``z`` (0 = no hit), float32, by the
    time-of-flight model with only the incidence known (no multipath, albedo 1)."""
    return apply_tof(z, SampleGeometry(np.asarray(cos_incidence)), rng, params)
