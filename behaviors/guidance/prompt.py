"""The step-in-front prompt: :class:`StepInFrontPrompt`, a rule beside the state machine.

It asks people to step into the area of interest while nobody has been decided (the
machine is in one of :data:`~robotapp.behaviors.guidance.states.WAITING_STATES`): when someone
has been around for ``prompt_after_s``, or, in ``waiting``, when a track has been
within ``near_m`` but outside the area for half as long; never more often than
``prompt_repeat_s``. Its timers run across the waiting states, whose transitions do not
reset them, so it keeps its own.
"""

from __future__ import annotations

import math

from robotapp.behaviors.guidance.config import GuidanceConfig
from robotapp.behaviors.guidance.observation import Observation
from robotapp.behaviors.guidance.states import WAITING_STATES


class StepInFrontPrompt:
    """Timers of the prompt; :meth:`due` is asked once per update, after the machine's
    ticks, with the state they ended in."""

    def __init__(self, config: GuidanceConfig) -> None:
        self.config = config
        self._someone_since: float | None = None  # someone around, nobody decided, since
        self._close_since: dict[int, float] = {}  # track close but outside the area, since
        self._last = -math.inf

    def due(self, observation: Observation, state: str) -> bool:
        """Whether to say the prompt now (then it counts as said: the repeat interval
        starts). Outside the waiting states the timers are reset."""
        cfg = self.config
        if state not in WAITING_STATES:
            self._someone_since = None
            self._close_since = {}
            return False
        now = observation.now
        if observation.people:
            self._someone_since = now if self._someone_since is None else self._someone_since
        else:
            self._someone_since = None
        close = [
            tid
            for tid, d in observation.distance.items()
            if d <= cfg.near_m and tid not in observation.in_area
        ]
        self._close_since = {tid: self._close_since.get(tid, now) for tid in close}
        due = self._someone_since is not None and now - self._someone_since >= cfg.prompt_after_s
        if state == "waiting" and any(
            now - since >= cfg.prompt_after_s / 2 for since in self._close_since.values()
        ):
            due = True
        if due and now - self._last >= cfg.prompt_repeat_s:
            self._last = now
            return True
        return False
