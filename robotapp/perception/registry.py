"""The pipelines ``[perception] kind`` can name: kind -> :class:`PipelineKind`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from robotapp.perception.passthrough import PassThroughConfig, PassThroughPipeline
from robotapp.perception.pipeline import ProposalPipeline, ProposalPipelineConfig
from robotapp.perception.tracking.tracker import TrackerConfig
from robotapp.perception.types import PerceptionPipeline


@dataclass(frozen=True)
class PipelineKind:
    """One kind: its options' dataclass (``[perception]`` less ``kind``), how to build it
    from those options and the ``[tracking]`` config, and what it does in a line."""

    config: type
    build: Callable[[Any, TrackerConfig], PerceptionPipeline]
    summary: str


def _passthrough(options: PassThroughConfig, tracking: TrackerConfig) -> PerceptionPipeline:
    return PassThroughPipeline(options)  # tracks nobody: the [tracking] options are unused


def _proposals(options: ProposalPipelineConfig, tracking: TrackerConfig) -> PerceptionPipeline:
    return ProposalPipeline(options, tracking=tracking)


PIPELINES: dict[str, PipelineKind] = {
    "passthrough": PipelineKind(
        PassThroughConfig, _passthrough, "report no people: the loop end to end without a model"
    ),
    "proposals": PipelineKind(
        ProposalPipelineConfig,
        _proposals,
        "the paper's depth proposals, Fast R-CNN (onnxruntime) and the people tracker of "
        "[tracking]",
    ),
}
