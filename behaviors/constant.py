"""``[guidance] kind = "constant"``: request one fixed velocity, for bringing up a base.

A commissioning behaviour: on every estimate it requests the body-frame velocity
(``vx_mps``, ``vy_mps``, ``omega_radps``) until ``duration_s`` has passed since the
first estimate, then zero. Everything the governor does still applies (limits, ramps,
stops on silence, stale perception, bumper, errors and shutdown), so it is also
the way to watch the whole motion path work on the robot with wheels off the
ground.
"""

from __future__ import annotations

from dataclasses import dataclass

from robotapp.behaviors.behavior import Behavior, Decision
from robotapp.common.options import option
from robotapp.common.types import ZERO_VELOCITY, BaseState, Velocity
from robotapp.perception.types import PeopleEstimate


@dataclass
class ConstantConfig:
    """``[guidance] kind = "constant"``: the velocity requested and for how long."""

    vx_mps: float = option(0.1, "requested body velocity: forward (m/s)", min=-2.0, max=2.0)
    vy_mps: float = option(0.0, "requested body velocity: left (m/s)", min=-2.0, max=2.0)
    omega_radps: float = option(
        0.0, "requested body velocity: turn rate (rad/s, > 0 turns left)", min=-2.0, max=2.0
    )
    duration_s: float = option(
        5.0, "request it this long after the first estimate, then zero (0 = forever)", min=0.0
    )


class ConstantBehavior(Behavior):
    """Requests ``config``'s velocity for ``config.duration_s``, then zero."""

    def __init__(self, config: ConstantConfig) -> None:
        self.config = config
        self._started: float | None = None

    async def update(
        self, estimate: PeopleEstimate, base: BaseState | None, now: float
    ) -> Decision:
        if self._started is None:
            self._started = now
        elapsed = now - self._started
        if self.config.duration_s and elapsed >= self.config.duration_s:
            return Decision(velocity=ZERO_VELOCITY, state="done")
        cfg = self.config
        return Decision(velocity=Velocity(cfg.vx_mps, cfg.vy_mps, cfg.omega_radps), state="driving")
