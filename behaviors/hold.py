"""``[guidance] kind = "hold"``: stand still and greet once.

The placeholder behaviour until the guidance state machine exists: it requests
zero velocity on every estimate (so the governor streams zeros and the base
holds its position) and speaks the greeting once, with the first estimate.
"""

from __future__ import annotations

from dataclasses import dataclass

from robotapp.behaviors.behavior import Behavior, Decision
from robotapp.common.options import option
from robotapp.common.types import ZERO_VELOCITY, BaseState
from robotapp.perception.types import PeopleEstimate


@dataclass
class HoldConfig:
    greeting: str = option(
        "Hello, I am the guide robot. I can show you the way to the stairs or the elevator.",
        "spoken once when perception first reports (empty = silent)",
    )


class HoldBehavior(Behavior):
    """Requests zero velocity; says the greeting once."""

    def __init__(self, config: HoldConfig) -> None:
        self.config = config
        self._greeted = False

    async def update(
        self, estimate: PeopleEstimate, base: BaseState | None, now: float
    ) -> Decision:
        say: tuple[str, ...] = ()
        if not self._greeted:
            self._greeted = True
            if self.config.greeting:
                say = (self.config.greeting,)
        return Decision(velocity=ZERO_VELOCITY, say=say, state="holding")
