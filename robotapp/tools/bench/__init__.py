"""Benchmarks: perception stages, the renderer, the operator view."""
