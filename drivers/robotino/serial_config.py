"""``[base] kind = "robotino_serial"``: the Robotino's I/O board over its USB serial port.

Only usable on the robot's own PC with the drive daemon controld3 stopped (it owns the
port); docs/hardware.md.
"""

from __future__ import annotations

from dataclasses import dataclass

from robotapp.common.options import option

#: The I/O board's USB CDC device (vendor 0x1E29, product 0x040D) by its stable name.
DEFAULT_PORT = "/dev/serial/by-id/*REC_GmbH_Robotino_3*"

BAUD_RATES = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600)


@dataclass
class RobotinoSerialConfig:
    """The serial base's options; :meth:`__post_init__` checks the timing options together."""

    port: str = option(
        DEFAULT_PORT,
        "serial device of the I/O board: a path, or a glob pattern resolved when the port is "
        "opened (controld3 must be stopped: it owns the port)",
    )
    baud: int = option(115200, "baud rate (the board: 115200, 8N1)", choices=BAUD_RATES)
    poll_period_s: float = option(
        0.02,
        "one frame (motor speeds + requests) this often, like the robot's own daemon",
        min=0.005,
        max=0.1,
    )
    reply_timeout_s: float = option(
        0.2,
        "the longest wait for the board's reply to one frame (then the next frame goes out "
        "at once, so the board's 300 ms watchdog is always fed)",
        min=0.005,
        max=0.25,
    )
    link_timeout_s: float = option(
        0.5,
        "no valid reply for this long: the link is down (motors taken as stopped, state() "
        "and set_velocity() raise until replies come back)",
        min=0.02,
        max=5.0,
    )
    hold_s: float = option(
        0.5,
        "a non-zero speed is sent at most this long after the last set_velocity(); then zeros "
        "(the governor went silent)",
        min=0.02,
        max=1.0,
    )
    reconnect_max_s: float = option(
        2.0, "longest wait between attempts to reopen a lost port", min=0.05, max=60.0
    )
    robot_model: int = option(
        3,
        "Robotino model: 3 or 4 (rb 0.175 m, rw 0.060 m, gear 32) or 2 (rb 0.132 m, rw 0.040 m, "
        "gear 16)",
        choices=(2, 3, 4),
    )
    emergency_bumper: bool = option(
        True, "ask the board to stop the motors itself on bumper contact (SET_EMERGENCY_BUMPER)"
    )
    stop_decel_mps2: float = option(
        1.0,
        "a normal stop (set_velocity zero while moving, close) ramps the planar speed down at "
        "this deceleration, below the I/O board's own limit of about 2.4 m/s^2; safety stops "
        "(stop(), bumper, hold_s expired, link down) are immediate",
        min=0.0,
        max=2.4,
        min_exclusive=True,
    )
    stop_alpha_radps2: float = option(
        3.0,
        "a normal stop ramps the turn rate down at this angular deceleration",
        min=0.0,
        max=20.0,
        min_exclusive=True,
    )
    trace: str = option(
        "", "JSON-lines file receiving every velocity command (empty = none)", path="out"
    )

    def __post_init__(self) -> None:
        if self.link_timeout_s <= self.reply_timeout_s:
            raise ValueError(
                f"link_timeout_s = {self.link_timeout_s} must be longer than reply_timeout_s "
                f"= {self.reply_timeout_s}"
            )
        if self.reply_timeout_s + self.poll_period_s >= 0.3:
            raise ValueError(
                f"reply_timeout_s = {self.reply_timeout_s} with poll_period_s = "
                f"{self.poll_period_s}: together they must stay under the board's 0.3 s "
                "watchdog"
            )
