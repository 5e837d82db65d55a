"""Configuration of the Kinect v2 camera (``[camera] kind = "kinect2"``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from robotapp.common.options import option
from robotapp.common.types import CameraMount
from robotapp.drivers.camera import CameraRecordConfig

PIPELINES = ("auto", "cuda", "opencl", "opengl", "cpu")
OUTPUTS = ("qhd", "sd")


@dataclass
class Kinect2CameraConfig(CameraRecordConfig):
    """``[camera] kind = "kinect2"``: a Kinect v2 through libfreenect2 (docs/hardware.md)."""

    serial: str = option("", "serial number of the Kinect v2 to open (empty = the first one found)")
    pipeline: str = option(
        "auto",
        "libfreenect2 packet pipeline that decodes depth: 'cuda', 'opencl', 'opengl', 'cpu', or "
        "'auto' = the first of cuda, opencl, opengl, cpu that pylibfreenect2 was built with "
        "(opengl only with a display: libfreenect2 ends the process when it cannot open one); "
        "the one used is logged",
        choices=PIPELINES,
    )
    output: str = option(
        "qhd",
        "'qhd': depth registered to the colour camera, 960x540 (as iai_kinect2's qhd topics, "
        "the paper's input); 'sd': the raw 512x424 depth camera, undistorted",
        choices=OUTPUTS,
    )
    min_depth_m: float = option(
        0.5, "readings nearer than this are no reading (0)", min=0.0, max=10.0
    )
    max_depth_m: float = option(
        4.5,
        "readings farther than this are no reading (0); libfreenect2's own limit is 4.5 m "
        "(pylibfreenect2 cannot change it)",
        min=0.1,
        max=10.0,
    )
    reconnect_initial_s: float = option(
        0.5,
        "first wait before reopening a lost device; doubled after each failed attempt",
        min=0.01,
        max=60.0,
    )
    reconnect_max_s: float = option(
        10.0, "longest wait between reconnect attempts", min=0.01, max=300.0
    )
    frame_timeout_s: float = option(
        2.0,
        "no frame for this long means the device is lost: it is closed and reopened",
        min=0.05,
        max=60.0,
    )
    open_timeout_s: float = option(
        10.0,
        "start() fails when the device has not opened within this time",
        min=0.1,
        max=120.0,
    )
    mount_x_m: float = option(0.0, "camera position on the base: x forward (m)", min=-2, max=2)
    mount_y_m: float = option(0.0, "camera position on the base: y left (m)", min=-2, max=2)
    mount_z_m: float = option(
        1.0, "height of the camera's optical centre above the floor (m)", min=0.05, max=3.0
    )
    mount_roll_deg: float = option(0.0, "camera roll on the base (deg)", min=-180, max=180)
    mount_pitch_deg: float = option(
        0.0, "camera pitch on the base (deg; > 0 looks down)", min=-90, max=90
    )
    mount_yaw_deg: float = option(
        0.0, "camera yaw on the base (deg; > 0 looks left)", min=-180, max=180
    )

    def __post_init__(self) -> None:
        if not self.min_depth_m < self.max_depth_m:
            raise ValueError(
                f"min_depth_m = {self.min_depth_m} must be less than max_depth_m = "
                f"{self.max_depth_m}"
            )
        if not self.reconnect_initial_s <= self.reconnect_max_s:
            raise ValueError(
                f"reconnect_initial_s = {self.reconnect_initial_s} must not exceed "
                f"reconnect_max_s = {self.reconnect_max_s}"
            )

    def mount(self) -> CameraMount:
        """The camera pose on the base (angles in radians, as :class:`CameraMount` wants)."""
        return CameraMount(
            x=self.mount_x_m,
            y=self.mount_y_m,
            z=self.mount_z_m,
            roll=math.radians(self.mount_roll_deg),
            pitch=math.radians(self.mount_pitch_deg),
            yaw=math.radians(self.mount_yaw_deg),
        )
