"""The simulated world: scenarios, bodies, motion, rendering and sensor noise. The sim
drivers (drivers/sim) sit on it; it imports only the shared vocabulary."""
