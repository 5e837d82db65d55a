"""``[guidance] kind = "guidance"``: :class:`GuidanceBehavior`, the machine on estimates."""

from __future__ import annotations

from robotapp.behaviors.behavior import Behavior, Decision
from robotapp.behaviors.guidance.config import GuidanceConfig
from robotapp.behaviors.guidance.machine import GuidanceMachine
from robotapp.behaviors.guidance.navigator import NavigatorLike, default_navigator
from robotapp.behaviors.guidance.observation import Observation
from robotapp.common.types import BaseState
from robotapp.perception.types import PeopleEstimate


class GuidanceBehavior(Behavior):
    """Runs :class:`~robotapp.behaviors.guidance.machine.GuidanceMachine` on each estimate.

    ``navigator`` drives to the goals ("stairs", "elevator", "home"); without one, a
    ``robotapp.behaviors.navigation.Navigator`` with its default config is built on the first
    update (the machine too). A driver fault is the base's latest reading older than
    ``base_timeout_s``, or one reported with :meth:`set_fault` until it is cleared with
    ``set_fault(None)``.
    """

    def __init__(self, config: GuidanceConfig, navigator: NavigatorLike | None = None) -> None:
        self.config = config
        self._navigator = navigator
        self._machine: GuidanceMachine | None = None
        self._reported_fault: str | None = None

    @property
    def machine(self) -> GuidanceMachine:
        if self._machine is None:
            navigator = self._navigator or default_navigator()
            self._navigator = navigator
            self._machine = GuidanceMachine(self.config, navigator)
        return self._machine

    @property
    def state(self) -> str:
        """The machine's state ("" before the first update)."""
        return self.machine.state_id

    @property
    def fault_reason(self) -> str | None:
        """The driver fault the latest update saw (None = none)."""
        return self.machine.fault_reason

    def set_fault(self, reason: str | None) -> None:
        """Report a driver fault (the app's view of a driver), or clear it with None."""
        self._reported_fault = reason

    async def update(
        self, estimate: PeopleEstimate, base: BaseState | None, now: float
    ) -> Decision:
        observation = Observation.of(estimate, base, now, self.config)
        return await self.machine.advance(observation, self._reported_fault)
