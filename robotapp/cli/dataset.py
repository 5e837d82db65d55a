"""``robotapp dataset synth --out DIR --frames N``: dataset tools; ``synth`` renders random
scenes into train/val/test splits (robotapp/tools/datasets/dataset_synth.py): by default
recordings in ``DIR/train``, ``DIR/val``, ``DIR/test``, which ``robotapp train --data
DIR/train --val DIR/val``, ``robotapp estimate-params --data DIR/val`` and ``robotapp
evaluate DIR/test`` read as they are."""

from __future__ import annotations

import argparse
from pathlib import Path

from robotapp.cli.common import EXIT_OK, Parser, Subparsers, fail

NAME = "dataset"


def add_parser(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        NAME,
        help="dataset tools",
        description="Tools that make data sets; 'robotapp dataset synth' renders random "
        "scenes of the simulated world into train / val / test splits.",
    )
    dataset_sub = parser.add_subparsers(
        dest="dataset_command", metavar="COMMAND", parser_class=Parser, required=True
    )
    synth = dataset_sub.add_parser(
        "synth",
        help="random scenes into train/val/test splits",
        description="Draw random scenes of the simulated world (every class balanced, "
        "people 0.5-10 m away, occlusions, clutter, a moving robot in some, the camera "
        "0.9-1.2 m high and tilted 0-10 degrees down), render --frames-per-scene frames "
        "of each at 5 frames/s in --workers processes, and split them by scene 70/15/15 "
        "into train, val and test. The same --seed gives the same files whatever the "
        "number of workers. Output: one recording per scene with the full ground truth "
        "in DIR/train, DIR/val and DIR/test (docs/simulation.md), what `robotapp train "
        "--data DIR/train --val DIR/val` and `robotapp estimate-params --data DIR/val` "
        "read; or with --format mobilityaids the MobilityAids layout.",
    )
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
        choices=("recording", "mobilityaids"),
        default="recording",
        help="recordings in DIR/train, DIR/val, DIR/test (default), or one MobilityAids "
        "layout with ImageSets/train.txt, val.txt, test.txt",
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
