"""``[base] kind = "robotino_rest"``: the options of the Robotino REST driver.

Timing contract (docs/robotino.md, section 2): the robot stops when no
``/data/omnidrive`` command arrives for 200 ms. The driver therefore posts a command
at least every ``command_period_s`` (resending the governor's last one when the
governor is late), but never keeps a non-zero command alive for more than
``hold_s`` after the governor's last ``set_velocity``: then it sends zero itself.
"""

from __future__ import annotations

from dataclasses import dataclass
from urllib.parse import urlsplit

from robotapp.common.options import option

#: The robot stops after this long without a command (the REST API's documented watchdog).
ROBOT_WATCHDOG_S = 0.2


def url_problem(url: str) -> str | None:
    """Why ``url`` cannot address a Robotino's REST server, or None if it can.

    A usable URL is ``http://HOST`` or ``http://HOST:PORT`` (an optional trailing
    ``/``), without user, path, query or fragment.
    """
    try:
        parts = urlsplit(url)
        port = parts.port
    except ValueError as exc:
        return f"it cannot be parsed ({exc})"
    if not parts.scheme:
        return "it has no scheme"
    if parts.scheme != "http":
        return f"its scheme is {parts.scheme!r}, the Robotino's REST server speaks plain http"
    if not parts.hostname:
        return "it has no host"
    if parts.username is not None or parts.password is not None:
        return "it carries a user name or password"
    if parts.path not in ("", "/") or parts.query or parts.fragment:
        return "it has a path, query or fragment (the driver adds /data/... itself)"
    if port == 0:
        return "its port is 0"
    return None


@dataclass
class RobotinoRestConfig:
    """``[base] kind = "robotino_rest"``: a Robotino 3/4 driven over its REST API (V4 images)."""

    url: str = option(
        "http://192.168.0.1",
        "the robot's REST server, http://HOST[:PORT] (port 80 when not given)",
    )
    sid: str = option("robotapp", "client name sent as the sid query parameter of /data/omnidrive")
    connect_timeout_s: float = option(
        0.1, "longest wait for a TCP connection to the robot", min=0.0, max=5.0, min_exclusive=True
    )
    read_timeout_s: float = option(
        0.1,
        "longest wait for a whole answer, from sending the request to its last byte (a total "
        "deadline, not per read); a slower answer counts as a link failure",
        min=0.0,
        max=5.0,
        min_exclusive=True,
    )
    open_timeout_s: float = option(
        2.0,
        "open() fails when the robot has not answered a first command and state read in this long",
        min=0.0,
        max=60.0,
        min_exclusive=True,
    )
    command_period_s: float = option(
        0.1,
        "a command is posted at least this often (the governor's last one is resent when it "
        "is late), so the robot's 200 ms watchdog never stops it while it is commanded",
        min=0.02,
        max=0.15,
    )
    hold_s: float = option(
        0.5,
        "a non-zero command is resent for at most this long after the governor's last "
        "set_velocity; then the driver sends zero itself (safety when the governor is silent)",
        min=0.0,
        max=2.0,
        min_exclusive=True,
    )
    state_period_s: float = option(
        0.05, "how often odometry and bumper are read", min=0.01, max=1.0
    )
    stale_after_s: float = option(
        0.5,
        "state() raises DriverError when the newest odometry or bumper reading is older than this",
        min=0.0,
        max=5.0,
        min_exclusive=True,
    )
    retry_initial_s: float = option(
        0.05,
        "first wait before reconnecting after a link failure (then doubled)",
        min=0.001,
        max=10.0,
    )
    retry_max_s: float = option(1.0, "longest wait between reconnection tries", min=0.001, max=60.0)
    close_tries: int = option(
        3, "close() tries this many times to post a zero command", min=1, max=10
    )
    close_timeout_s: float = option(
        0.25,
        "close() ends the request in flight and posts zero over a new connection within this "
        "long, else gives up (the robot's own 200 ms stop then holds); the app gives "
        "base.close 0.3 s",
        min=0.0,
        max=5.0,
        min_exclusive=True,
    )
    trace: str = option(
        "",
        "JSON-lines file receiving every command posted to the robot (empty = none)",
        path="out",
    )

    def __post_init__(self) -> None:
        """Checks across options; each message starts with the option it is about."""
        problem = url_problem(self.url)
        if problem:
            raise ValueError(
                f"url = {self.url!r} is not usable: {problem}; expected http://HOST[:PORT], "
                'e.g. "http://192.168.0.1"'
            )
        if not self.sid or not self.sid.isprintable() or " " in self.sid:
            raise ValueError(f"sid = {self.sid!r} must be a non-empty client name without spaces")
        if self.command_period_s >= ROBOT_WATCHDOG_S:
            raise ValueError(
                f"command_period_s = {self.command_period_s} must be below the robot's "
                f"{ROBOT_WATCHDOG_S} s watchdog"
            )
        if self.hold_s < self.command_period_s:
            raise ValueError(
                f"hold_s = {self.hold_s} must be at least command_period_s = "
                f"{self.command_period_s}"
            )
        if self.stale_after_s <= self.state_period_s:
            raise ValueError(
                f"stale_after_s = {self.stale_after_s} must be longer than state_period_s = "
                f"{self.state_period_s}"
            )
        if self.retry_max_s < self.retry_initial_s:
            raise ValueError(
                f"retry_max_s = {self.retry_max_s} must be at least retry_initial_s = "
                f"{self.retry_initial_s}"
            )
