"""``[view]``: the operator view of a running app - a Foxglove live view, its channels
kept in an MCAP file, and a video.

All are off by default (the robot's config leaves them off: nothing is served, written
or drawn). docs/view.md says what they show and how to connect or open them.
"""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass

from robotapp.common.options import option


def is_loopback(host: str) -> bool:
    """True for an address only this machine reaches: ``localhost``, 127.0.0.0/8, ``::1``.
    Any other name or address (``0.0.0.0`` included) reaches beyond it."""
    name = host.strip().strip("[]")
    if name.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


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
        '"0.0.0.0" serves every network the robot is on (needs allow_remote = true)',
    )
    allow_remote: bool = option(
        False,
        "allow the live view on an address other networks reach (a host other than loopback): "
        "everyone who can reach it sees the depth images, the people tracked and the map, "
        "without a password",
    )
    port: int = option(8765, "TCP port of the live view (0: any free port)", min=0, max=65535)
    rate_hz: float = option(
        5.0,
        "the live view and the MCAP file take at most this many frames per second of the "
        "camera's time (the rest are skipped)",
        min=0.0,
        max=60.0,
        min_exclusive=True,
    )
    mcap: str = option(
        "",
        "keep the live view's channels (/tf, the images, the calibration, the map, the "
        "guidance log) in this MCAP file, with or without the live view; finished at "
        "shutdown, SIGTERM included (empty: none)",
        path="out",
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
        if self.live and not self.allow_remote and not is_loopback(self.host):
            raise ValueError(
                f"host = {self.host!r} serves the live view beyond this machine, to anyone "
                "who can reach it (depth images, people, map; no password): set "
                "allow_remote = true to allow that, or keep the loopback default and use an "
                "SSH tunnel"
            )
        if self.mcap and not str(self.mcap).endswith(".mcap"):
            raise ValueError(f"mcap must name a .mcap file, got {self.mcap!r}")
