"""Tracking: Kalman filter + Hungarian association, the class HMM, field of view, parameters."""
