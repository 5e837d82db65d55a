"""The pass-through pipeline: reports no people. It stands in for the detector and
tracker until they exist, so the loop, the mailbox and the worker thread carry
real frames end to end."""

from __future__ import annotations

from dataclasses import dataclass

from robotapp.common.types import DepthFrame
from robotapp.perception.types import PeopleEstimate


@dataclass
class PassThroughConfig:
    """``[perception] kind = "passthrough"`` has no options."""


class PassThroughPipeline:
    """Frame in, an estimate with no people out (stamp and odometry copied)."""

    def __init__(self, config: PassThroughConfig | None = None) -> None:
        self.config = config or PassThroughConfig()

    def process(self, frame: DepthFrame) -> PeopleEstimate:
        return PeopleEstimate(seq=frame.seq, stamp=frame.stamp, odom=frame.odom)
