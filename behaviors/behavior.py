"""The behaviour interface.

``update(estimate, base, now)`` is called on the event loop for every new
perception estimate; it must be quick (no I/O). It returns a :class:`Decision`
(or an awaitable of one: the app awaits it, for behaviours with async callbacks):
the velocity it wants (None = no opinion, and the governor stops the robot once
it has been silent for its timeout), prompts to speak, its state's name for logs
and the operator, and events for the event log (``(kind, fields)``: the app writes
each as ``{"t": ..., "event": kind, **fields}``; see docs/guidance.md).
"""

from __future__ import annotations

from collections.abc import Awaitable
from dataclasses import dataclass
from typing import Any, Protocol

from robotapp.common.types import BaseState, Velocity
from robotapp.perception.types import PeopleEstimate


@dataclass(frozen=True)
class Decision:
    velocity: Velocity | None
    say: tuple[str, ...] = ()
    state: str = ""
    events: tuple[tuple[str, dict[str, Any]], ...] = ()


class Behavior(Protocol):
    def update(
        self, estimate: PeopleEstimate, base: BaseState | None, now: float
    ) -> Decision | Awaitable[Decision]: ...
