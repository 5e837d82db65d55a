"""Groups of the guidance states (:class:`~robotapp.behaviors.guidance.machine.GuidanceMachine`'s
state ids), for the rules and readers that ask "is the robot waiting / driving"."""

from __future__ import annotations

#: States in which nobody has been decided yet (the robot stands at home).
WAITING_STATES = frozenset({"waiting", "observing", "deciding"})
#: States in which the navigator drives.
DRIVING_STATES = frozenset({"guiding", "returning"})
#: States through which one estimate may move the machine several steps (before a decision).
SETTLING_STATES = frozenset({"observing", "deciding"})
