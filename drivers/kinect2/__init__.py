"""The Kinect v2 depth camera through libfreenect2 (``[camera] kind = "kinect2"``).

- :mod:`robotapp.drivers.kinect2.config`: the options (:class:`Kinect2CameraConfig`).
- :mod:`robotapp.drivers.kinect2.registration`: pure numpy: libfreenect2's registered
  "bigdepth" (or the undistorted SD depth) to a :class:`~robotapp.common.types.DepthFrame`
  depth image in metres, and the matching intrinsics.
- :mod:`robotapp.drivers.kinect2.device`: one open device through pylibfreenect2 (packet
  pipeline, frame listener, registration).
- :mod:`robotapp.drivers.kinect2.camera`: :class:`Kinect2Camera`, the device loop in its own
  thread, the latest-frame handoff to asyncio, reconnects with backoff.

pylibfreenect2 is an optional dependency (the extra ``kinect``) on top of a
libfreenect2 the user builds (docs/hardware.md). Nothing here imports it until a
camera starts; :func:`missing_dependency` lets the configuration refuse the kind
up front when it is not installed.
"""

from __future__ import annotations

import importlib.util

#: What to do when pylibfreenect2 is missing (the configuration error and the driver say it).
INSTALL_HINT = (
    "build and install libfreenect2, then install the optional extra `kinect` into the "
    "virtualenv: LIBFREENECT2_INSTALL_PREFIX=$HOME/freenect2 pip install "
    "'robotapp[kinect]' (docs/hardware.md, section \"Kinect v2\")"
)


def missing_dependency() -> str | None:
    """Why the kinect2 camera cannot be used here (pylibfreenect2 not installed), or None.

    Only looks the module up (``importlib.util.find_spec``): importing it would load
    libfreenect2 itself, which is the driver's business when it starts.
    """
    if importlib.util.find_spec("pylibfreenect2") is None:
        return f"pylibfreenect2 is not installed; {INSTALL_HINT}"
    return None


__all__ = ["INSTALL_HINT", "missing_dependency"]
