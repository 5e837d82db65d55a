"""The behaviour interface: :class:`Behavior` and its :class:`Decision`.

``await update(estimate, base, now)`` is called on the event loop for every new
perception estimate; it must be quick (no I/O). It returns a :class:`Decision`: the
velocity it wants (None = no opinion, and the governor stops the robot once it has been
silent for its timeout), prompts to speak, its state's name for logs and the operator,
and events for the event log (``(kind, fields)``: the app writes each as
``{"t": ..., "event": kind, **fields}``; see docs/guidance.md).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

from robotapp.common.types import BaseState, Velocity
from robotapp.perception.types import PeopleEstimate


@dataclass(frozen=True)
class Decision:
    velocity: Velocity | None
    say: tuple[str, ...] = ()
    state: str = ""
    events: tuple[tuple[str, dict[str, Any]], ...] = ()


class Behavior(ABC):
    """What the app runs as ``[guidance]`` (built from
    :data:`robotapp.behaviors.registry.BEHAVIORS`)."""

    @abstractmethod
    async def update(
        self, estimate: PeopleEstimate, base: BaseState | None, now: float
    ) -> Decision:
        """One estimate: what to do now. ``base`` is the base's latest state (None before
        its first reading); ``now`` is the app's clock (the virtual one in simulation) and
        the only time source a behaviour may read."""

    def set_fault(self, reason: str | None) -> None:  # noqa: B027 (optional, a no-op)
        """The app reports the base driver's fault before each update (``reason``), or
        that there is none (None clears it). A behaviour that does not care ignores it:
        the default does nothing."""
