"""``robotapp train --data DIR --out MODEL.onnx``: train the GoogLeNet-xxs Fast R-CNN
detector on recordings or MobilityAids folders and export it to ONNX (extra 'train':
torch; also under torchrun, docs/training.md; robotapp/tools/train/)."""

from __future__ import annotations

import argparse
import os
from typing import TYPE_CHECKING

from robotapp.cli.common import EXIT_OK, Subparsers, fail, setup_logging

if TYPE_CHECKING:
    from robotapp.tools.train.trainer import TrainConfig

NAME = "train"


def add_parser(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        NAME,
        help="train the Fast R-CNN detector (extra 'train': torch) and export it to ONNX",
        description="Train GoogLeNet-xxs Fast R-CNN on recordings or MobilityAids folders; "
        "runs under torchrun --nproc-per-node N as well (docs/training.md).",
    )
    _add_data_args(parser)
    _add_schedule_args(parser)
    _add_checkpoint_args(parser)
    _add_model_args(parser)


def _add_data_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--data",
        action="append",
        required=True,
        metavar="DIR",
        help="training data: a recording, a MobilityAids folder, or a folder above recordings "
        "(repeatable)",
    )
    parser.add_argument("--out", required=True, metavar="MODEL.onnx", help="exported model")
    parser.add_argument(
        "--val",
        action="append",
        default=[],
        metavar="DIR",
        help="validation data, same kinds (repeatable); MAP every --val-every iterations",
    )
    parser.add_argument(
        "--image-set",
        default="train",
        metavar="NAME",
        help="MobilityAids ImageSets list of --data (if present; default train)",
    )
    parser.add_argument(
        "--val-image-set",
        default="val",
        metavar="NAME",
        help="MobilityAids ImageSets list of --val (if present; default val)",
    )


def _add_schedule_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--iterations", type=int, default=20000, metavar="N")
    parser.add_argument("--images-per-batch", type=int, default=2, metavar="N")
    parser.add_argument("--rois-per-batch", type=int, default=128, metavar="R")
    parser.add_argument("--lr", type=float, default=0.001, help="SGD learning rate (paper 0.001)")
    parser.add_argument("--momentum", type=float, default=0.9, help="SGD momentum (paper 0.9)")
    parser.add_argument(
        "--lr-step",
        type=float,
        default=0.75,
        metavar="F",
        help="multiply the rate by 0.1 after this fraction of the iterations",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--val-every", type=int, default=1000, metavar="K")
    parser.add_argument(
        "--val-frames",
        type=int,
        default=200,
        metavar="N",
        help="validation frames scored (spread over --val)",
    )


def _add_checkpoint_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint-every", type=int, default=500, metavar="K")
    parser.add_argument(
        "--checkpoint-dir", default=None, metavar="DIR", help="default: MODEL.onnx.ckpt/"
    )
    parser.add_argument("--resume", action="store_true", help="continue from the checkpoint")
    parser.add_argument(
        "--init",
        default=None,
        metavar="CKPT",
        help="fine-tune: start from the weights of this checkpoint (file or folder), "
        "iteration 0, fresh optimiser",
    )


def _add_model_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--threads", type=int, default=2, help="torch and onnxruntime threads")
    parser.add_argument(
        "--feature-stride",
        type=int,
        choices=(8, 16),
        default=16,
        help="backbone output stride (8: pool3 at stride 1)",
    )
    parser.add_argument("--width", type=float, default=1.0, help="channel width multiplier")
    parser.add_argument(
        "--encoding",
        choices=("fixed", "minmax"),
        default="fixed",
        help="jet over 0.5-8 m (default) or per-frame min-max (the authors')",
    )


def run(args: argparse.Namespace) -> int:
    try:
        from robotapp.tools.train.data import TrainDataError
        from robotapp.tools.train.trainer import train
    except ImportError as exc:
        return fail(
            f"training needs torch ({exc}); install the extra: pip install 'robotapp[train]'"
        )
    from robotapp.tools.progress import Progress

    setup_logging("INFO")
    try:
        config = _config(args)
    except ValueError as exc:
        return fail(str(exc))
    bar: Progress | None = None

    def progress(done: int, total: int, extra: str) -> None:
        nonlocal bar
        if bar is None:  # timing starts at the first iteration, after the data is loaded
            bar = Progress("train", unit="iterations", base=done - 1)
        bar.update(done, total, extra)

    try:
        summary = train(
            args.data,
            args.out,
            config,
            val=args.val,
            image_set=args.image_set,
            val_image_set=args.val_image_set,
            checkpoint_dir=args.checkpoint_dir,
            resume=args.resume,
            progress=progress,
            init=args.init,
        )
    except (TrainDataError, ValueError) as exc:
        return fail(str(exc))
    if int(os.environ.get("RANK", "0")) == 0:
        best = summary["best_validation"]
        print(
            f"trained {summary['iterations']} iterations in {summary['wall_s']} s on "
            f"{summary['train_frames']} frames; "
            + (
                f"best validation MAP {best['map']:.4f} at iteration {best['iteration']}; "
                if best
                else "no validation data; "
            )
            + f"model written to {args.out}"
        )
    return EXIT_OK


def _config(args: argparse.Namespace) -> TrainConfig:
    """The trainer's options from the arguments (ValueError where one is out of range)."""
    from robotapp.tools.train.data import Encoding
    from robotapp.tools.train.trainer import TrainConfig

    return TrainConfig(
        iterations=args.iterations,
        images_per_batch=args.images_per_batch,
        rois_per_batch=args.rois_per_batch,
        lr=args.lr,
        momentum=args.momentum,
        lr_step=args.lr_step,
        seed=args.seed,
        val_every=args.val_every,
        val_frames=args.val_frames,
        checkpoint_every=args.checkpoint_every,
        threads=args.threads,
        feature_stride=args.feature_stride,
        width=args.width,
        encoding=Encoding(mode=args.encoding),
    )
