"""``robotapp estimate-params --data DIR --model FILE --out PARAMS.toml``: estimate the
tracker's parameters (HMM, KF noise) from labelled data, the paper's way (III-C;
robotapp/tools/evaluation/estimate_params.py)."""

from __future__ import annotations

import argparse
import shlex
import time
from pathlib import Path

from robotapp.cli.common import EXIT_OK, EXIT_USAGE, Subparsers, fail, open_sources

NAME = "estimate-params"


def add_parser(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        NAME,
        help="estimate the tracker's parameters (HMM, KF noise) from labelled data",
        description="The paper's way (III-C): measurement model and prior from the "
        "detector's proposals, transitions and KF noise from the ground truth "
        "(robotapp/tools/evaluation/estimate_params.py).",
    )
    parser.add_argument(
        "--data",
        action="append",
        required=True,
        metavar="DIR",
        help="validation data: a recording, a folder above recordings, a MobilityAids "
        "folder or a scenario (repeatable)",
    )
    parser.add_argument("--model", required=True, metavar="FILE", help="ONNX detector")
    parser.add_argument(
        "--out", required=True, metavar="PARAMS.toml", help="e.g. config/params/<name>.toml"
    )
    parser.add_argument(
        "--frames",
        type=int,
        default=None,
        metavar="N",
        help="run the detector on N frames spread over the data (default: all)",
    )
    parser.add_argument(
        "--image-set",
        default="val",
        metavar="NAME",
        help="MobilityAids ImageSets list of --data (if present; default val)",
    )
    parser.add_argument(
        "--alpha",
        type=float,
        default=1.0,
        metavar="A",
        help="Dirichlet pseudo-counts on unobserved class transitions (default 1)",
    )


def run(args: argparse.Namespace) -> int:
    """``args.argv``: the command line, recorded in the parameter file's source."""
    from robotapp.perception.pipeline import ProposalPipeline, ProposalPipelineConfig
    from robotapp.tools.evaluation.estimate_params import EstimateError, describe_source, gather
    from robotapp.tools.evaluation.estimate_params import estimate as estimate_params
    from robotapp.tools.progress import Progress

    if args.frames is not None and args.frames < 1:
        return fail("--frames must be >= 1")
    if not (args.alpha >= 0 and args.alpha < float("inf")):
        return fail(f"--alpha must be >= 0, got {args.alpha}")
    model = Path(args.model)
    if not model.is_file():
        return fail(f"--model {model}: no such file")
    sources = open_sources(args.data, args.image_set, option="--data")
    if sources is None:
        return EXIT_USAGE
    pipeline = ProposalPipeline(ProposalPipelineConfig(model=str(model.resolve())))
    started = time.perf_counter()
    gathered = gather(sources, pipeline, args.frames, Progress("estimate-params").update)
    command = shlex.join(["robotapp", *args.argv])
    try:
        params = estimate_params(
            gathered,
            alpha=args.alpha,
            source=describe_source(command, args.data, args.model, gathered),
            score_threshold=pipeline.detector.config.score_threshold,
        )
    except EstimateError as exc:
        return fail(str(exc))
    params.extra["wall_s"] = round(time.perf_counter() - started, 1)
    params.save(args.out)
    print(
        f"{gathered.frames} frames, {gathered.proposals} proposals, "
        f"{params.extra['pairs']} detection pairs, {params.extra['transitions']} transitions "
        f"in {params.extra['wall_s']} s; written to {args.out}"
    )
    return EXIT_OK
