"""The depth cameras the world can render, each with its sensor model.

A :class:`CameraType` is a pinhole image (size, focal lengths, principal point), its range
and the model of :mod:`robotapp.world.sensor_tof` (time of flight) or
:mod:`robotapp.world.sensor_structured_light` (structured light / active stereo) with
its parameters. :meth:`CameraType.sensor` gives the scenario's :class:`SensorSpec` for a
mount; the renderer takes the model as its ``noise`` option (``DepthRenderer(spec,
noise=camera.noise, ray_step=camera.ray_step)``).

- ``kinect2_qhd``: 960x540, fx 540.686, 0.5-8 m, time of flight with the bands of
  registered qHD; noise fitted to real Kinect v2 frames.
- ``kinect1_vga``: 640x480, fx 525 (OpenNI's default), 0.8-8 m, structured light with
  the projector 7.5 cm right of the camera; fitted to real Kinect v1 frames.
- ``femto_nfov``: 640x576, fx 504, 0.5-3.86 m, time of flight without bands (Orbbec
  Femto Bolt / Azure Kinect narrow field of view unbinned); nominal figures.
- ``realsense_d435``: 848x480, fx 430, 0.3-8 m, active stereo with a 5 cm baseline;
  data-sheet figures.
"""

from __future__ import annotations

from dataclasses import dataclass

from robotapp.world.sensor_structured_light import REALSENSE_D435, StructuredLightNoise
from robotapp.world.sensor_tof import FEMTO, KINECT2_FITTED, ToFNoise
from robotapp.world.spec import SensorSpec


@dataclass(frozen=True)
class CameraType:
    """One depth camera (module docstring); ``ray_step``: output pixels per cast ray;
    ``native_step``: output pixels per pixel the sensor measures (2 for registered qHD,
    which upsamples the Kinect v2's 512x424; 1 where the image is the sensor's own)."""

    name: str
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    min_range_m: float
    max_range_m: float
    noise: ToFNoise | StructuredLightNoise
    ray_step: int = 2
    native_step: int = 1

    def sensor(self, mount_height_m: float = 1.0, mount_pitch_deg: float = 0.0) -> SensorSpec:
        """The scenario's ``[sensor]`` for this camera on that mount (noise = the model)."""
        return SensorSpec(
            width=self.width,
            height=self.height,
            fx=self.fx,
            fy=self.fy,
            cx=self.cx,
            cy=self.cy,
            mount_height_m=mount_height_m,
            mount_pitch_deg=mount_pitch_deg,
            min_range_m=self.min_range_m,
            max_range_m=self.max_range_m,
            noise="kinect2",
        )


CAMERAS: dict[str, CameraType] = {
    c.name: c
    for c in (
        CameraType(
            "kinect2_qhd",
            960,
            540,
            540.686,
            540.686,
            479.75,
            269.75,
            0.5,
            8.0,
            KINECT2_FITTED,
            2,
            2,
        ),
        CameraType(
            "kinect1_vga", 640, 480, 525.0, 525.0, 319.5, 239.5, 0.8, 8.0, StructuredLightNoise()
        ),
        CameraType("femto_nfov", 640, 576, 504.0, 504.0, 319.5, 287.5, 0.5, 3.86, FEMTO),
        CameraType(
            "realsense_d435", 848, 480, 430.0, 430.0, 423.5, 239.5, 0.3, 8.0, REALSENSE_D435
        ),
    )
}


def camera(name: str) -> CameraType:
    """The camera called ``name``; a clear error naming the choices otherwise."""
    if name not in CAMERAS:
        raise ValueError(f"camera {name!r}: expected one of {', '.join(CAMERAS)}")
    return CAMERAS[name]
