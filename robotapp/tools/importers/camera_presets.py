"""Pinhole intrinsics of common depth cameras, for image folders that come without them
(``robotapp import FOLDER --camera NAME``; docs/importing.md lists them with their sources).

Each preset is the image size and fx, fy, cx, cy in the project's convention
(:class:`~robotapp.common.types.Intrinsics`: integer pixel centres, u = fx X / Z + cx).
They are nominal values: a calibrated camera (a ROS ``camera_info``, a calibration file)
is always better, and ``--fx --fy --cx --cy`` override single values of a preset.
"""

from __future__ import annotations

from dataclasses import dataclass

from robotapp.common.types import Intrinsics


@dataclass(frozen=True, slots=True)
class CameraPreset:
    """A named camera: its ``intrinsics``, what image it describes and where the numbers
    come from (``source``)."""

    name: str
    intrinsics: Intrinsics
    image: str
    source: str


_QHD = Intrinsics.kinect2_qhd()

PRESETS: dict[str, CameraPreset] = {
    preset.name: preset
    for preset in (
        CameraPreset(
            "kinect1",
            Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5),
            "Kinect v1 / Xtion (OpenNI) depth registered to the colour camera, VGA",
            "the ROS openni_camera / openni_launch default colour camera model (used when "
            "no calibration is loaded); the TUM RGB-D benchmark's 'ROS default' parameters",
        ),
        CameraPreset(
            "kinect1-ir",
            Intrinsics(640, 480, 575.8157, 575.8157, 314.5, 235.5),
            "Kinect v1 raw depth (the IR camera, not registered), VGA",
            "the ROS openni_camera default depth camera model (focal length 575.8157 px, "
            "principal point 314.5, 235.5)",
        ),
        CameraPreset(
            "kinect2-hd",
            Intrinsics(1920, 1080, 1081.372, 1081.372, 959.5, 539.5),
            "Kinect v2 depth registered to the colour camera, full HD",
            "the Kinect v2 colour camera's factory parameters as libfreenect2 reads them "
            "from the device (the same on every unit: fx = fy = 1081.372, cx = 959.5, "
            "cy = 539.5); iai_kinect2's kinect2_bridge uses them when not calibrated",
        ),
        CameraPreset(
            "kinect2-qhd",
            _QHD,
            "Kinect v2 depth registered to the colour camera, qHD (kinect2_bridge's "
            "/kinect2/qhd/image_depth_rect; the paper's input)",
            "kinect2-hd halved (fx, fy, cx, cy / 2), iai_kinect2's qHD camera matrix; the "
            "project's Intrinsics.kinect2_qhd()",
        ),
        CameraPreset(
            "kinect2-sd",
            Intrinsics(512, 424, 365.456, 365.456, 254.878, 205.395),
            "Kinect v2 depth (IR) camera, 512x424 (kinect2_bridge's /kinect2/sd)",
            "one device's factory IR parameters as libfreenect2 reports them, widely "
            "quoted (e.g. OpenKinect-for-Processing's CameraParams); each unit differs by "
            "a few pixels, so calibrate or take the device's own values when you can",
        ),
    )
}


def preset(name: str) -> CameraPreset:
    """The preset called ``name``; KeyError (listing the presets) for another name."""
    try:
        return PRESETS[name]
    except KeyError:
        raise KeyError(f"no camera preset {name!r}; presets: {', '.join(PRESETS)}") from None
