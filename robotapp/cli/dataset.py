"""``robotapp dataset synth --out DIR --frames N``: dataset tools; ``synth`` renders random
scenes into train/val/test splits (robotapp/tools/datasets/dataset_synth.py)."""

from __future__ import annotations

import argparse
from pathlib import Path

from robotapp.cli.common import EXIT_OK, Parser, Subparsers, fail

NAME = "dataset"


def add_parser(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(NAME, help="dataset tools")
    dataset_sub = parser.add_subparsers(
        dest="dataset_command", metavar="COMMAND", parser_class=Parser, required=True
    )
    synth = dataset_sub.add_parser("synth", help="random scenes into train/val/test splits")
    synth.add_argument("--out", required=True, metavar="DIR", help="output folder")
    synth.add_argument("--frames", required=True, type=int, metavar="N", help="frames in all")
    synth.add_argument("--seed", type=int, default=0, metavar="S", help="dataset seed")
    synth.add_argument("--workers", type=int, default=1, metavar="K", help="processes")
    synth.add_argument(
        "--frames-per-scene",
        type=int,
        default=10,
        metavar="F",
        help="frames per random scene (5 frames/s)",
    )
    synth.add_argument(
        "--format",
        choices=("mobilityaids", "recording"),
        default="mobilityaids",
        help="MobilityAids layout (default) or recordings",
    )


def run(args: argparse.Namespace) -> int:
    # args.dataset_command is "synth", the one dataset command (the parser requires one)
    from robotapp.tools.datasets.dataset_synth import synth_dataset
    from robotapp.tools.progress import Progress

    if args.frames < 1 or args.workers < 1 or args.frames_per_scene < 1:
        return fail("--frames, --workers and --frames-per-scene must be >= 1")
    manifest = synth_dataset(
        Path(args.out),
        args.frames,
        args.seed,
        args.workers,
        args.frames_per_scene,
        args.format,
        Progress("dataset synth").update,
    )
    splits = manifest["splits"]
    assert isinstance(splits, dict)
    summary = ", ".join(f"{name} {split['frames']}" for name, split in splits.items())
    print(f"{args.out}: {manifest['frames']} frames in {manifest['seconds']} s ({summary})")
    return EXIT_OK
