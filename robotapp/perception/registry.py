"""The pipelines ``[perception] kind`` can name: kind -> (config dataclass, class)."""

from __future__ import annotations

from robotapp.perception.passthrough import PassThroughConfig, PassThroughPipeline
from robotapp.perception.pipeline import ProposalPipeline, ProposalPipelineConfig

PIPELINES: dict[str, tuple[type, type]] = {
    "passthrough": (PassThroughConfig, PassThroughPipeline),
    "proposals": (ProposalPipelineConfig, ProposalPipeline),
}
