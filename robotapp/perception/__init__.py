"""Perception: depth frame in, people out. Plain functions and classes only: no
asyncio, no files, no sockets, no clocks (stamps come with the frame)."""

from robotapp.perception.types import PeopleEstimate, PerceptionPipeline, TrackedPerson

__all__ = ["PeopleEstimate", "PerceptionPipeline", "TrackedPerson"]
