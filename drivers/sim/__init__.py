"""Simulated devices: the kinematic base (and, later, the simulated world)."""
