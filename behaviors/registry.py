"""The behaviours ``[guidance] kind`` can name: kind -> :class:`BehaviorKind`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from robotapp.behaviors.behavior import Behavior
from robotapp.behaviors.constant import ConstantBehavior, ConstantConfig
from robotapp.behaviors.guidance import GuidanceBehavior, GuidanceConfig
from robotapp.behaviors.hold import HoldBehavior, HoldConfig
from robotapp.behaviors.navigation import NavigationConfig, Navigator


@dataclass(frozen=True)
class BehaviorKind:
    """One kind: its options' dataclass (``[guidance]`` less ``kind``), how to build it
    from those options and the ``[navigation]`` config, and what it does in a line."""

    config: type
    build: Callable[[Any, NavigationConfig], Behavior]
    summary: str


def _hold(options: HoldConfig, navigation: NavigationConfig) -> Behavior:
    return HoldBehavior(options)


def _constant(options: ConstantConfig, navigation: NavigationConfig) -> Behavior:
    return ConstantBehavior(options)


def _guidance(options: GuidanceConfig, navigation: NavigationConfig) -> Behavior:
    return GuidanceBehavior(options, navigator=Navigator(navigation))


BEHAVIORS: dict[str, BehaviorKind] = {
    "hold": BehaviorKind(HoldConfig, _hold, "stand still and greet once"),
    "constant": BehaviorKind(
        ConstantConfig, _constant, "request one fixed velocity, for bringing up a base"
    ),
    "guidance": BehaviorKind(
        GuidanceConfig,
        _guidance,
        "the person guidance state machine, driving with a Navigator of [navigation]",
    ),
}
