"""Behaviours: what the robot does with what perception sees. They decide velocity
requests and prompts; they never touch drivers (the motion governor does)."""

from robotapp.behaviors.behavior import Behavior, Decision

__all__ = ["Behavior", "Decision"]
