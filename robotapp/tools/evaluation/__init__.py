"""Evaluation: detector AP/MAP, CLEAR MOT, the paper's framework evaluation, distance
bins and reports (docs/evaluation.md)."""
