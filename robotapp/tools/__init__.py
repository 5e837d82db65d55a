"""Tools run by hand, never by the runtime: datasets, evaluation, training, benchmarks."""
