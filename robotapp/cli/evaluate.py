"""``robotapp evaluate INPUT... --json OUT``: score the pipeline on labelled data as the
paper does (detector MAP, framework MAP raw / KF / KF+HMM, CLEAR MOT), optionally with a
report (robotapp/tools/evaluation/). The detector is ``--model``, else ``[perception]
model`` of ``--config``, else the shipped model (robotapp.resources.SHIPPED_MODEL)."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from robotapp.cli.common import (
    EXIT_OK,
    EXIT_USAGE,
    Subparsers,
    fail,
    open_sources,
    proposals_config,
)
from robotapp.resources import SHIPPED_MODEL

if TYPE_CHECKING:
    from robotapp.perception.pipeline import ProposalPipelineConfig
    from robotapp.perception.tracking.tracker import TrackerConfig

NAME = "evaluate"


def add_parser(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        NAME,
        help="score the pipeline on labelled data, as the paper",
        description="Run the perception pipeline and the tracker on labelled data "
        "(recordings with ground truth, folders above them, MobilityAids folders, or "
        "scenario files, rendered first) and score them the way the paper (ECMR 2017, "
        "Vasquez et al.) reports: detector AP per class and MAP, the framework MAP and "
        "recall raw / +KF / +KF+HMM, MAP by distance, the confusion matrix and CLEAR MOT. "
        "Writes the result as JSON and, with --report, report.md with plots beside the "
        "paper's figures (docs/evaluation.md).",
    )
    parser.add_argument(
        "inputs",
        nargs="+",
        metavar="RECORDING_OR_DATASET",
        help="recordings with ground truth (or folders above them), MobilityAids folders "
        "or scenarios",
    )
    parser.add_argument(
        "--model",
        default=None,
        metavar="FILE",
        help="ONNX detector (default: [perception] model of --config, else the shipped "
        "models/detector.onnx)",
    )
    parser.add_argument(
        "--config",
        default=None,
        metavar="FILE",
        help="take [perception] and [tracking] options from this configuration",
    )
    parser.add_argument(
        "--params",
        default=None,
        metavar="FILE",
        help="a file recorded with the result (not used; the tracker's: --tracking-params)",
    )
    parser.add_argument(
        "--tracking-params",
        default=None,
        metavar="FILE",
        help="tracking parameter file (robotapp estimate-params; default: [tracking] params "
        "of --config, else config/params/synthetic.toml where it exists, else the "
        "tracker's generic defaults)",
    )
    parser.add_argument(
        "--image-set",
        default=None,
        metavar="NAME",
        help="MobilityAids ImageSets list to read (default: all images)",
    )
    parser.add_argument(
        "--min-score",
        type=float,
        default=None,
        metavar="S",
        help="lowest detection score ranked in the detector MAP (default 0.05, as "
        "Fast R-CNN's test; the tracker and the framework figures use [perception] "
        "score_threshold)",
    )
    parser.add_argument("--json", required=True, metavar="OUT", help="result file (JSON)")
    parser.add_argument(
        "--report", default=None, metavar="DIR", help="report.md and PNG plots here"
    )


def run(args: argparse.Namespace) -> int:
    from robotapp.perception.pipeline import ProposalPipeline
    from robotapp.tools.evaluation.run import (
        DETECTOR_MIN_SCORE,
        collect,
        score,
        scoring_options,
        tracker_config,
    )
    from robotapp.tools.progress import Progress

    chosen = _perception(args)
    if chosen is None:
        return EXIT_USAGE
    options, tracking_base = chosen
    params: dict[str, object] = {}
    if args.params:
        try:
            params = {"file": args.params, "text": Path(args.params).read_text()}
        except OSError as exc:
            return fail(f"--params {args.params}: {exc}")
    try:  # a TrackerConfig loads its parameter file when made
        tracking = tracker_config(args.tracking_params, tracking_base)
    except ValueError as exc:  # ParamsError names the file and key
        return fail(f"tracking parameters: {exc}")
    sources = open_sources(args.inputs, args.image_set)
    if sources is None:
        return EXIT_USAGE
    if args.min_score is not None and not 0.0 <= args.min_score <= 1.0:
        return fail(f"--min-score must be in [0, 1], got {args.min_score}")
    min_score = DETECTOR_MIN_SCORE if args.min_score is None else args.min_score
    run_options, operating = scoring_options(options, min_score)
    pipeline = ProposalPipeline(run_options)
    collected = collect(sources, pipeline, Progress("evaluate").update, tracking, operating)
    result = score(
        collected,
        options.model,
        pipeline.detector.meta.trained,
        {**params, "perception": dataclasses.asdict(options), "detector_min_score": min_score},
    )
    Path(args.json).write_text(json.dumps(result, indent=2, default=str) + "\n")
    _print_summary(result, collected.frames, operating, tracking, args.json)
    if args.report:
        from robotapp.tools.evaluation.report import write_report

        print(f"report: {write_report(result, Path(args.report))}")
    return EXIT_OK


def _perception(
    args: argparse.Namespace,
) -> tuple[ProposalPipelineConfig, TrackerConfig | None] | None:
    """The pipeline's options (of ``--config``, with ``--model``; the shipped model when
    neither names one) and the tracking options of ``--config``; None (the error printed)
    when the model file is missing."""
    from robotapp.perception.pipeline import ProposalPipelineConfig

    options = ProposalPipelineConfig(model="")
    tracking_base = None
    if args.config:
        config = proposals_config(args.config)
        if config is None:
            return None
        options = config.perception.options
        tracking_base = config.tracking
    if args.model:
        model, where = str(Path(args.model).resolve()), f"--model {args.model}"
    elif options.model:
        model, where = options.model, f"[perception] model of {args.config}"
    else:
        model, where = str(SHIPPED_MODEL), "the shipped model"
    if not Path(model).is_file():
        fail(f"{where}: no such file ({model}); give a detector model with --model FILE")
        return None
    return dataclasses.replace(options, model=model), tracking_base


def _print_summary(
    result: dict[str, Any], frames: int, operating: float, tracking: TrackerConfig, out: str
) -> None:
    det, fw, mot = result["detector"], result["framework"], result["mot"]
    print(
        f"{frames} frames, {result['people']} people: detector MAP {det['map']} "
        f"(at score >= {operating}: {det['map_at_threshold']}), "
        f"framework MAP raw {fw['raw']['map']} / KF {(fw['kf'] or {}).get('map')} / "
        f"KF+HMM {(fw['kf_hmm'] or {}).get('map')}, MOTA {(mot or {}).get('mota')} "
        f"(tracking parameters: {tracking.params or 'generic defaults'}); "
        f"written to {out}"
    )
