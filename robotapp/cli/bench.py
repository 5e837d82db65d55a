"""``robotapp bench``: time the perception pipeline on synthetic qHD frames, with the
untrained reference model unless ``--model`` (robotapp/tools/bench/perception.py)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from robotapp.cli.common import EXIT_OK, Subparsers, fail

NAME = "bench"


def add_parser(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        NAME, help="time the perception pipeline on synthetic qHD frames"
    )
    parser.add_argument("--frames", type=int, default=30, metavar="N", help="frames timed")
    parser.add_argument("--threads", type=int, default=2, metavar="T", help="onnxruntime threads")
    parser.add_argument(
        "--model",
        default=None,
        metavar="FILE",
        help="ONNX detector (default: the untrained reference model)",
    )
    parser.add_argument("--json", default=None, metavar="OUT", help="also write the result here")
    parser.add_argument(
        "--report", default=None, metavar="DIR", help="also write bench.md and runtime.png here"
    )


def run(args: argparse.Namespace) -> int:
    from robotapp.tools.bench.perception import format_table, run_bench

    if args.frames < 1 or args.threads < 1:
        return fail("--frames and --threads must be >= 1")
    model = Path(args.model) if args.model else None
    if model is not None and not model.is_file():
        return fail(f"--model {model}: no such file")
    result = run_bench(frames=args.frames, threads=args.threads, model=model)
    print(format_table(result))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    if args.report:
        from robotapp.tools.evaluation.report import write_bench_report

        print(f"report: {write_bench_report(result, Path(args.report))}")
    return EXIT_OK
