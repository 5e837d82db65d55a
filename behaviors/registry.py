"""The behaviours ``[guidance] kind`` can name: kind -> (config dataclass, class)."""

from __future__ import annotations

from behaviors.constant import ConstantBehavior, ConstantConfig
from behaviors.guidance import GuidanceBehavior, GuidanceConfig
from behaviors.hold import HoldBehavior, HoldConfig

BEHAVIORS: dict[str, tuple[type, type]] = {
    "hold": (HoldConfig, HoldBehavior),
    "constant": (ConstantConfig, ConstantBehavior),
    "guidance": (GuidanceConfig, GuidanceBehavior),
}
