"""What guidance needs of a navigator: :class:`NavigatorLike` and its :class:`NavStepLike`.

:class:`robotapp.behaviors.navigation.Navigator` is the one the app passes (built from
``[navigation]``); the tests pass a fake. Goals are "stairs", "elevator" and "home".
"""

from __future__ import annotations

from typing import Protocol

from robotapp.common.types import BaseState, Velocity


class NavStepLike(Protocol):
    """One navigator step: the body-frame velocity it asks for and how far it got."""

    velocity: Velocity
    status: str  # "driving" | "arrived" | "blocked" | "idle"
    remaining_m: float


class NavigatorLike(Protocol):
    """Drives to one goal at a time; ``goal`` is None while it has none."""

    goal: str | None

    def start(self, goal: str, speed_limit_mps: float) -> None: ...

    def step(self, base: BaseState, now: float, clearance_m: float | None) -> NavStepLike: ...

    def stop(self) -> None: ...


def default_navigator() -> NavigatorLike:
    """A :class:`robotapp.behaviors.navigation.Navigator` with the default ``[navigation]``
    routes."""
    from robotapp.behaviors.navigation import NavigationConfig, Navigator

    return Navigator(NavigationConfig())
