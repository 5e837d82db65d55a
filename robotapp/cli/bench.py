"""``robotapp bench``: time the perception pipeline on synthetic qHD frames, with the
shipped model (robotapp.resources.SHIPPED_MODEL) unless ``--model FILE`` or
``--untrained`` (robotapp/tools/bench/perception.py). A missing shipped model is an
error, never a silent switch to the untrained reference model."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from robotapp.cli.common import EXIT_OK, EXIT_USAGE, Subparsers, fail
from robotapp.resources import SHIPPED_MODEL

NAME = "bench"


def add_parser(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        NAME,
        help="time the perception pipeline on synthetic qHD frames",
        description="Render config/scenarios/five_people.toml (960x540, Kinect v2 noise, "
        "one person of each class) and time every stage of the perception pipeline on it: "
        "proposals, the detector, the network alone on 450 ROIs, the dense-sliding-window "
        "baseline with the same detector, both clustering methods, the tracker with 50 "
        "people, and the whole per-frame pipeline. The model is the shipped "
        "models/detector.onnx unless --model or --untrained says otherwise. The JSON keys "
        "are listed in docs/perception.md.",
    )
    parser.add_argument("--frames", type=int, default=30, metavar="N", help="frames timed")
    parser.add_argument("--threads", type=int, default=2, metavar="T", help="onnxruntime threads")
    model = parser.add_mutually_exclusive_group()
    model.add_argument(
        "--model",
        default=None,
        metavar="FILE",
        help="ONNX detector (default: the shipped models/detector.onnx)",
    )
    model.add_argument(
        "--untrained",
        action="store_true",
        help="time the untrained reference model instead (a Fast R-CNN of the same shape "
        "with random weights, built in the cache: timing only, it detects nothing)",
    )
    parser.add_argument("--json", default=None, metavar="OUT", help="also write the result here")
    parser.add_argument(
        "--report", default=None, metavar="DIR", help="also write bench.md and runtime.png here"
    )


def _model(args: argparse.Namespace) -> Path | None:
    """The detector to time; None (the error printed) when it is missing."""
    if args.untrained:
        from robotapp.tools.untrained_model import build_untrained_model
        from robotapp.world.sample import default_cache_dir

        path = default_cache_dir() / "untrained-fast-rcnn-v1.onnx"
        if not path.exists():
            path.parent.mkdir(parents=True, exist_ok=True)
            build_untrained_model(path)
        return path
    if args.model:
        path = Path(args.model)
        if not path.is_file():
            fail(f"--model {path}: no such file")
            return None
        return path
    if not SHIPPED_MODEL.is_file():
        fail(
            f"the shipped model {SHIPPED_MODEL} is missing from this installation: give "
            "--model FILE, or --untrained to time the untrained reference model"
        )
        return None
    return SHIPPED_MODEL


def run(args: argparse.Namespace) -> int:
    from robotapp.tools.bench.perception import format_table, run_bench

    if args.frames < 1 or args.threads < 1:
        return fail("--frames and --threads must be >= 1")
    model = _model(args)
    if model is None:
        return EXIT_USAGE
    print(f"model: {model}", flush=True)
    result = run_bench(frames=args.frames, threads=args.threads, model=model)
    print(format_table(result))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    if args.report:
        from robotapp.tools.evaluation.report import write_bench_report

        print(f"report: {write_bench_report(result, Path(args.report))}")
    return EXIT_OK
