"""``[view]``: the operator view of a running app - a Foxglove live view and a video.

Both are off by default (the robot's config leaves them off: nothing is served and
nothing is drawn). docs/view.md says what they show and how to connect.
"""

from __future__ import annotations

from dataclasses import dataclass

from robotapp.common.options import option


@dataclass
class ViewConfig:
    """``[view]`` options."""

    live: bool = option(
        False,
        "serve the live view over Foxglove's WebSocket protocol (foxglove-sdk; connect the "
        "Foxglove app to ws://HOST:PORT)",
    )
    host: str = option(
        "127.0.0.1",
        "address the live view listens on: loopback by default (an SSH tunnel reaches it); "
        '"0.0.0.0" serves every network the robot is on',
    )
    port: int = option(8765, "TCP port of the live view (0: any free port)", min=0, max=65535)
    rate_hz: float = option(
        5.0,
        "the live view publishes at most this many frames a second (the rest are skipped)",
        min=0.0,
        max=60.0,
        min_exclusive=True,
    )
    video: str = option(
        "", "record the operator view of this run to this MP4 file (empty: none)", path="out"
    )
    video_fps: float = option(
        15.0,
        "frame rate written into the video when the camera does not say its own (a "
        "simulated world's scenario does)",
        min=1.0,
        max=60.0,
    )

    def __post_init__(self) -> None:
        if not isinstance(self.host, str) or not self.host.strip():
            raise ValueError(f"host must be an address, got {self.host!r}")
