"""Configuration of the playback camera (``[camera] kind = "playback"``)."""

from __future__ import annotations

from dataclasses import dataclass

from robotapp.common.options import option
from robotapp.drivers.camera import CameraRecordConfig


@dataclass
class PlaybackCameraConfig(CameraRecordConfig):
    path: str = option(
        "",
        "recording folder in the project's format (docs/recording-format.md); empty = the "
        "built-in sample recording, generated under the cache folder on first use",
        path="dir",
    )
    pace: str = option(
        "recorded",
        "'recorded' replays at the recorded frame times (scaled by speed); 'fast' as fast as "
        "the consumer takes frames",
        choices=("recorded", "fast"),
    )
    speed: float = option(1.0, "replay speed factor for pace = 'recorded'", min=0.05, max=100.0)
    loop: bool = option(False, "start again at the first frame after the last, forever")
