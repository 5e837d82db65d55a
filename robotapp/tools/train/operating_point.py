"""The detector's operating point: precision and recall against the score threshold.

``python -m robotapp.tools.train.operating_point --model M.onnx DATA [DATA ...]`` runs the
whole inference pipeline (:class:`~robotapp.perception.pipeline.ProposalPipeline`, the
paper's one decision per segment, NMS) on labelled data with every detection kept down to
score 0.05, as ``robotapp evaluate`` does, then for each threshold t keeps the detections
with score >= t and matches them per class exactly as the detector AP does
(:func:`~robotapp.tools.evaluation.detection.average_precision`: IoU >= 0.5, difficult
ground truth neither a hit nor a miss):

    precision(t) = TP(t) / (TP(t) + FP(t)),   recall(t) = TP(t) / N_gt,
    F1(t) = 2 P R / (P + R)

summed over the five classes (a detection of the wrong class is a false positive and its
person a miss), plus the MAP of the curve truncated at t (``map_at``: what ``robotapp
evaluate`` reports as ``map_at_threshold`` for t = the deployed threshold). Filtering after
the decision is exact: greedy NMS never lets a detection under t suppress one above it.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from robotapp.common.classes import PERSON_CLASSES
from robotapp.tools.evaluation import detection
from robotapp.tools.evaluation.types import GtBox, Hypothesis

#: The thresholds swept by default (0.05: every detection, the standard MAP; the deployed 0.9).
THRESHOLDS = (0.05, 0.3, 0.4, 0.5, 0.6, 0.7, 0.75, 0.8, 0.85, 0.9, 0.93, 0.95, 0.97)


def sweep(
    gts: Sequence[GtBox], hyps: Sequence[Hypothesis], thresholds: Sequence[float] = THRESHOLDS
) -> list[dict[str, float]]:
    """One row per threshold: {threshold, precision, recall, f1, tp, fp, n_gt, map_at}
    (module docstring); precision is 1 where nothing is kept."""
    curves = [detection.average_precision(gts, hyps, c) for c in PERSON_CLASSES]
    n_gt = sum(c.n_gt for c in curves)
    rows = []
    for t in thresholds:
        tp = sum(int(c.tp[c.scores >= t].sum()) for c in curves)
        fp = sum(int((~c.tp[c.scores >= t]).sum()) for c in curves)
        p = tp / (tp + fp) if tp + fp else 1.0
        r = tp / n_gt if n_gt else float("nan")
        f1 = 2 * p * r / (p + r) if p + r > 0 else 0.0
        kept = [h for h in hyps if h.score >= t]
        rows.append(
            {
                "threshold": float(t),
                "precision": p,
                "recall": r,
                "f1": f1,
                "tp": tp,
                "fp": fp,
                "n_gt": n_gt,
                "map_at": float(detection.mean_ap(gts, kept).map),
            }
        )
    return rows


def measure(model: str, data: Sequence[str], threads: int = 2) -> dict[str, Any]:
    """Run ``model`` over ``data`` (recordings or folders above them) and sweep."""
    from robotapp.perception.pipeline import ProposalPipeline, ProposalPipelineConfig
    from robotapp.tools.evaluation.run import collect, scoring_options
    from robotapp.tools.train.data import find_sources

    sources = [s for p in data for s in find_sources(p)]
    options, _ = scoring_options(ProposalPipelineConfig(model=model, threads=threads))
    collected = collect(
        [(s.reader, s.mount, s.description) for s in sources], ProposalPipeline(options)
    )
    return {
        "model": model,
        "data": list(data),
        "frames": collected.frames,
        "rows": sweep(collected.visible, collected.hypotheses),
    }


def table(result: dict[str, Any]) -> str:
    """The sweep as a Markdown table."""
    lines = [
        "| threshold | precision | recall | F1 | TP | FP | MAP at t |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in result["rows"]:
        lines.append(
            f"| {r['threshold']:.2f} | {r['precision']:.3f} | {r['recall']:.3f} | "
            f"{r['f1']:.3f} | {r['tp']} | {r['fp']} | {r['map_at']:.3f} |"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", nargs="+", help="recordings with ground truth, or folders above")
    parser.add_argument("--model", required=True, help="ONNX detector")
    parser.add_argument("--json", default=None, help="also write the sweep here")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    result = measure(args.model, args.data, args.threads)
    print(f"{args.model}: {result['frames']} frames")
    print(table(result))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
