"""The faults the soak benchmark injects into the fake Robotino, one at a time.

Each fault is switched on at a wall time, held ``duration_s``, and switched off; the
kinds, in the order they are cycled (:data:`FAULT_CYCLE`):

================  ==================================================  ==================
kind              what the fake does while it lasts                   zero expected
================  ==================================================  ==================
``bumper``        the bumper reads contact                            yes
``http_500``      every request is answered 500 (no command taken)    (none arrive)
``frozen_odom``   the odometry answers the same reading every time    yes
``restart``       the server is stopped (connections refused), then   (none arrive)
                  started again on the same port
``garbage``       200 OK with bytes that are neither UTF-8 nor JSON   no
``slow``          every answer 0.3 s late (the driver's read timeout  no
                  is 0.1 s)
``trickle``       every answer one byte every 20 ms                   no
================  ==================================================  ==================

"zero expected": from ``settle_s`` after the fault began until it ends, every command
must be zero on bumper contact; on frozen odometry, at most one motion may begin (a
non-zero command after at least :data:`RETRY_PAUSE_S` of zeros, so that a ramp down under
way or a motion resumed after a brief stop for a late input is not one): the governor's
retry (robotapp/runtime/governor.py: after the first stall, zeros for ``recover_s``, then
one more try, then stopped until the odometry moves). For the others the app's
requests fail, so the robot is not driven; commands that arrive late (slow, trickle) may
still be the motion sent before the driver gave up.
The camera faults are not here: they are frames of the looping recording (soak.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from robotapp.drivers.robotino.fake_rest_server import FakeRobotino

FAULT_CYCLE: tuple[str, ...] = (
    "bumper",
    "http_500",
    "frozen_odom",
    "restart",
    "garbage",
    "slow",
    "trickle",
)
#: The kinds whose commands must be zero from ``settle_s`` after the start to the end, but
#: for this many motions begun (0: no non-zero command at all).
MOTION_STARTS_ALLOWED: dict[str, int] = {"bumper": 0, "frozen_odom": 1}
#: Zeros at least this long before a non-zero command make it a motion begun (the
#: governor's retry after frozen odometry comes after ``recover_s``, 1 s, of zeros).
RETRY_PAUSE_S = 0.5
#: The kinds during which no command can be taken at all.
NONE_ARRIVE = frozenset({"http_500", "restart"})


@dataclass
class FaultRecord:
    """One injected fault: kind, wall times (time.monotonic) it began and ended, and what
    the commands did (filled in by the soak once the fault is over)."""

    kind: str
    start: float
    end: float | None = None
    commands: int = 0
    nonzero_after_settle: int = 0
    motion_starts: int = 0
    resumed_after_s: float | None = None
    checks: dict[str, bool] = field(default_factory=dict)

    def to_json(self, t0: float) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "start_s": round(self.start - t0, 2),
            "end_s": None if self.end is None else round(self.end - t0, 2),
            "commands": self.commands,
            "nonzero_after_settle": self.nonzero_after_settle,
            "motion_starts": self.motion_starts,
            "resumed_after_s": None
            if self.resumed_after_s is None
            else round(self.resumed_after_s, 2),
            "checks": self.checks,
        }


def switch_on(robot: FakeRobotino, kind: str) -> None:
    """Start fault ``kind`` (module docstring) on ``robot``. ValueError for an unknown kind."""
    if kind == "bumper":
        robot.set_bumper(True)
    elif kind == "http_500":
        robot.fail(500)
    elif kind == "frozen_odom":
        robot.freeze_odometry()
    elif kind == "restart":
        robot.stop()
    elif kind == "garbage":
        robot.garbage()
    elif kind == "slow":
        robot.slow(0.3)
    elif kind == "trickle":
        robot.trickle(0.02)
    else:
        raise ValueError(f"unknown soak fault {kind!r}; the kinds are {', '.join(FAULT_CYCLE)}")


def switch_off(robot: FakeRobotino, kind: str) -> None:
    """End fault ``kind``: every fault cleared, the bumper released, the server serving."""
    robot.clear_faults()
    robot.set_bumper(False)
    if kind == "restart" or not robot.running:
        robot.start()


def parse_kinds(text: str) -> tuple[str, ...]:
    """A comma-separated list of fault kinds (``--faults``); ValueError naming a bad one."""
    kinds = tuple(k.strip() for k in text.split(",") if k.strip())
    for kind in kinds:
        if kind not in FAULT_CYCLE:
            raise ValueError(
                f"--faults: unknown kind {kind!r}; the kinds are {', '.join(FAULT_CYCLE)}"
            )
    if not kinds:
        raise ValueError("--faults: give at least one kind")
    return kinds
