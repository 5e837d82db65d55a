"""Simulated devices: the kinematic base and the simulated world (scenarios, people's
motion, the depth renderer, and the closed-loop camera and base); docs/simulation.md."""
