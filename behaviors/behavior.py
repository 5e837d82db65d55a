"""The behaviour interface.

``update(estimate, base, now)`` is called on the event loop for every new
perception estimate; it must be quick (no I/O). It returns a :class:`Decision`:
the velocity it wants (None = no opinion, and the governor stops the robot once
it has been silent for its timeout), prompts to speak, and its state's name for
logs and the operator.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from drivers.types import BaseState, Velocity
from robotapp.perception.types import PeopleEstimate


@dataclass(frozen=True)
class Decision:
    velocity: Velocity | None
    say: tuple[str, ...] = ()
    state: str = ""


class Behavior(Protocol):
    def update(self, estimate: PeopleEstimate, base: BaseState | None, now: float) -> Decision: ...
